"""The dashboard in headless Chromium against the real system (emulator, daemon, dashboard processes):
the page loads, the controller selector and the K_d inputs reach the daemon's ``state``, a rejected entry
shows the daemon's reason and changes nothing, the plots grow, CSV export, E-stop / reset / activate, and a
screenshot (for the README, ``docs/screenshots/dashboard.png``, with WAMRT_README_SCREENSHOT=1)."""

from __future__ import annotations

import csv
import io
import os
import re
import time
from pathlib import Path
from typing import Any

import pytest

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]

README_SCREENSHOT = Path(__file__).resolve().parents[2] / "docs" / "screenshots" / "dashboard.png"
"""Written only with ``WAMRT_README_SCREENSHOT=1`` (a test run leaves the tree as it found it)."""


def _kd(st: dict[str, Any], which: str) -> float:
    return float(st["impedance"][which]["K_d"][0][0])


def _banner_mode(page: Any, mode: str, timeout: float = 30_000) -> None:
    page.locator(f'#wamrt-banner[data-mode="{mode}"]').wait_for(timeout=timeout)


def _ensure_active(stack: Any) -> None:
    """A loaded machine can fault the arm (lost replies); reset and re-activate like an operator would."""
    mode = stack.activate(60.0)
    assert mode == "active", mode


def _retrying_a_stall(stack: Any, attempt: Any, tries: int = 4) -> None:
    """Run ``attempt()``; when it fails (an assertion, or the page not showing what it waits for) with the
    arm in a fault that came with a stall of the machine (a timing fault, or any fault just after the
    daemon's loop skipped releases or held cycles for late replies: the machine did not run the stack, and
    the arm faulted as a real one would), activate again and retry. Any other failure fails at once, and
    the last try's failure fails too."""
    from playwright.sync_api import TimeoutError as PageTimeout

    for k in range(tries):
        try:
            attempt()
            return
        except (AssertionError, PageTimeout) as e:
            if k == tries - 1 or not stack.watch.fault_after_machine_stall():
                # what the loop did just before (t_cycle, mode, fault, skipped releases, held cycles); logs
                recent = [
                    (
                        m.get("t_cycle"),
                        m.get("mode"),
                        m.get("fault"),
                        (m.get("loop") or {}).get("overruns"),
                        (m.get("loop") or {}).get("incomplete_cycles"),
                    )
                    for m in list(stack.watch.history)[-30:]
                ]
                raise AssertionError(
                    f"{e}\nrecent states: {recent}\n{stack.log_tail('daemon')}\n{stack.log_tail('emulator')}"
                ) from e


def _select_controller(page: Any, name: str) -> None:
    page.get_by_label("Controller", exact=True).click()
    page.get_by_role("option", name=name, exact=True).click()


def _set_number(page: Any, label: str, value: str) -> None:
    box = page.get_by_label(label, exact=True)
    box.fill(value)
    box.press("Enter")


def test_page_loads_with_the_active_arm(stack: Any, page: Any) -> None:
    def attempt() -> None:
        _ensure_active(stack)
        _banner_mode(page, "active")
        assert "controller smc" in page.locator("#wamrt-banner").inner_text()

    _retrying_a_stall(stack, attempt)
    assert page.get_by_text("Contact force x (N)").count() >= 1


def _switch_failure(stack: Any, page: Any) -> str:
    """What the daemon and the page said when a switch did not arrive (for the assertion message)."""
    st = stack.watch.latest
    shown = page.locator("p", has_text=re.compile(r"controller \S+( rejected)?:")).all_inner_texts()
    return (
        f"state: controller {st.get('controller')!r}, mode {st.get('mode')!r}, "
        f"fault {st.get('fault')!r}; page: {shown!r}"
    )


def test_controller_selector_changes_the_daemon_state(stack: Any, page: Any) -> None:
    # A stall of this 2-core machine (browser, dashboard, daemon and emulator on it) can fault the arm
    # between the activation and the switch: such a try is repeated; a switch refused for any other reason
    # fails at once.
    def attempt() -> None:
        _ensure_active(stack)
        _select_controller(page, "id")
        st = stack.watch.wait_for(lambda s: s.get("controller") == "id", 20.0)
        assert st is not None, _switch_failure(stack, page)

    _retrying_a_stall(stack, attempt)
    _banner_mode(page, "active")
    _select_controller(page, "smc")
    st = stack.watch.wait_for(lambda s: s.get("controller") == "smc", 20.0)
    assert st is not None, _switch_failure(stack, page)


def test_valid_kd_reaches_the_daemon_and_is_shown_effective(stack: Any, page: Any) -> None:
    reached: list[dict[str, Any]] = []

    def attempt() -> None:
        _ensure_active(stack)
        _set_number(page, "K_d x", "320")
        page.get_by_role("button", name="Apply impedance").click()
        st = stack.watch.wait_for(lambda s: abs(_kd(s, "effective") - 320.0) < 1e-6, 20.0)
        assert st is not None, f"effective K_d {stack.watch.latest.get('impedance')}"
        reached.append(st)

    _retrying_a_stall(stack, attempt)
    st = reached[-1]
    assert abs(_kd(st, "target") - 320.0) < 1e-6
    page.get_by_text("accepted").first.wait_for()
    row = page.locator("tr", has_text="K_d (N/m)")
    t_end = time.monotonic() + 20.0
    while time.monotonic() < t_end:  # requested | target | effective all show 320
        cells = row.locator("td").all_inner_texts()
        if len(cells) == 4 and all(c.startswith("320") for c in cells[1:]):
            break
        time.sleep(0.2)
    else:
        pytest.fail(f"impedance table row: {row.locator('td').all_inner_texts()}")


def test_invalid_kd_shows_the_reason_and_changes_nothing(stack: Any, page: Any) -> None:
    _ensure_active(stack)
    before = stack.watch.wait_for(lambda s: True, 5.0)
    assert before is not None
    kd_before = _kd(before, "target")
    _set_number(page, "K_d x", "99999")
    page.get_by_role("button", name="Apply impedance").click()
    msg = page.get_by_text("impedance rejected").first
    msg.wait_for()
    text = page.locator("p, div", has_text="impedance rejected").last.inner_text()
    assert "K_d" in text and "5000" in text, text  # the daemon's reason (bound K_d_max)
    time.sleep(0.5)
    after = stack.watch.latest
    assert _kd(after, "target") == kd_before
    assert _kd(after, "effective") == kd_before
    _set_number(page, "K_d x", str(kd_before))


def _export_rows(page: Any) -> list[list[str]]:
    with page.expect_download(timeout=30_000) as dl:
        page.get_by_role("button", name="Export CSV").click()
    return list(csv.reader(io.StringIO(Path(dl.value.path()).read_text())))


def test_plots_grow(stack: Any, page: Any) -> None:
    _ensure_active(stack)
    plot = page.locator(".uplot").first
    plot.scroll_into_view_if_needed()
    a = plot.screenshot()
    time.sleep(1.5)
    b = plot.screenshot()
    assert a != b, "the first plot did not change in 1.5 s"
    # pause freezes the plotted window (what Export CSV saves is what is plotted), unpausing resumes. The
    # window's data, not the pixels: other panel elements (the estimate marker) re-render the panel.
    page.get_by_label("Pause", exact=True).check()
    time.sleep(0.5)
    c = _export_rows(page)
    time.sleep(1.0)
    d = _export_rows(page)
    assert len(c) > 100 and c == d, "paused window still changing"
    page.get_by_label("Pause", exact=True).uncheck()
    time.sleep(1.0)
    assert _export_rows(page)[-1] != d[-1], "the window did not resume"


def test_csv_export_of_the_plotted_window(stack: Any, page: Any) -> None:
    with page.expect_download(timeout=30_000) as dl:
        page.get_by_role("button", name="Export CSV").click()
    path = dl.value.path()
    rows = list(csv.reader(io.StringIO(Path(path).read_text())))
    assert rows[0][:3] == ["t", "f_hat_x", "f_hat_z"]
    t = [float(r[0]) for r in rows[1:]]
    assert len(t) > 100, len(t)  # ~5 s at 100 Hz
    assert 3.0 < t[-1] - t[0] <= 5.05


def test_estop_reset_activate_and_screenshot(stack: Any, page: Any, tmp_path: Path) -> None:
    def attempt() -> None:
        _ensure_active(stack)
        _banner_mode(page, "active")
        page.get_by_role("button", name="E-stop", exact=True).click()
        st = stack.watch.wait_for(lambda s: s.get("mode") == "fault", 20.0)
        assert st is not None, "E-stop did not fault the daemon"
        _banner_mode(page, "fault")
        # the banner shows the daemon's reason (estop, unless a loaded machine faulted it first)
        assert str(st.get("fault")) in page.locator("#wamrt-banner").inner_text()
        # The daemon's E-stop latched the safety puck: released on the (emulated) pendant, then the fault
        # reset; the arm is activated on the pendant, as on a WAM (its safety module ignores a host's
        # activate).
        page.get_by_role("button", name="Pendant: release").click()
        page.get_by_role("button", name="Reset fault", exact=True).click()
        _banner_mode(page, "idle")
        page.get_by_role("button", name="Pendant: activate").click()
        _banner_mode(page, "active")
        assert stack.watch.wait_for(lambda s: s.get("mode") == "active", 20.0) is not None

    _retrying_a_stall(stack, attempt)
    # the estimate marker under the banner: the phase of the loop's reference, OK or DEGRADED
    marker = page.locator("#wamrt-estimate")
    marker.wait_for(timeout=30_000)
    # the attribute and the words agree: DEGRADED shown exactly when the marker says it is degraded
    text = marker.inner_text()
    assert marker.get_attribute("data-degraded") == ("1" if "DEGRADED" in text else "0"), text
    assert "phase:" in text
    time.sleep(6.0)  # let the arm move and the plots fill a window
    for close in page.locator("button.mantine-Notification-closeButton").all():
        close.click()
    shot = README_SCREENSHOT if os.environ.get("WAMRT_README_SCREENSHOT") else tmp_path / "dashboard.png"
    shot.parent.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(shot))
    assert shot.stat().st_size > 20_000
