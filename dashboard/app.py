"""The operator dashboard: a viser app that talks to the daemon and the emulator only through Zenoh.

- 3D view: the arm from the shared URDF (``sim_backend/urdf/planar_wam.urdf``), the surface at
  ``[emulator] surface_x``, the reference point, and force arrows on the tool (estimated, orange; true
  from the emulator, green).
- Live plots (uPlot) over a sliding window (default 5 s): contact force x and z (estimated vs true), I_e,
  joint angles, joint torques, observer gains, loop period error. Pause freezes the plots while the
  buffer keeps filling; while paused, drag on a plot to zoom (double-click resets). CSV export of the
  plotted window.
- Controls: controller selector, M_d / B_d / K_d inputs (with the daemon's bounds; requested, target and
  effective values and the daemon's reason on a rejection), pendant buttons (activate, idle, E-stop) on the
  emulator, reset fault; a banner with the mode and any fault.

Security: bound to 127.0.0.1 by default; viser's share tunnel is disabled (button hidden and the request
handler removed); state-changing RPCs carry the token from ``[auth] token_file``; without a token the
dashboard is read-only (controls disabled, nothing sent).
"""

from __future__ import annotations

import collections
import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np

from dashboard.client import DaemonClient, RpcResult
from dashboard.store import TelemetryStore, column
from wamrt.config import ProcessConfig
from wamrt.control.factory import CONTROLLER_NAMES
from wamrt.impedance_rules import NAMES, UNITS, ImpedanceBounds

log = logging.getLogger(__name__)

CONTROLLERS = CONTROLLER_NAMES
"""The controller selector's choices: the control package's registry."""
IMPEDANCE_NAMES = NAMES
IMPEDANCE_UNITS = UNITS
DEFAULT_BOUNDS = {name: ImpedanceBounds().range(name) for name in NAMES}
"""The input ranges until the daemon's own bounds arrive (``rpc/get``): the rules' defaults
(``wamrt.impedance_rules``)."""
FORCE_SCALE_M_PER_N = 0.02
"""Arrow length per newton."""
STALE_S = 1.0
"""No ``state`` for this long: the banner says the daemon is not reachable."""
CTRL_HOLD_S = 2.5
"""After an operator picks a controller, the selector is not synced back from ``state`` for this long (s):
viser sets the value on its event loop but runs the callback later on a worker thread, and a sync in
between would put the old controller back and make the callback request it."""
TRUST_WINDOW_S = 1.0
"""The estimate marker looks for held and late cycles over this long, s."""
TRUST_HOLD_S = 2.0
"""A cause of the estimate marker stays shown this long after it was last seen, s."""
_ESTIMATE_HIDDEN = (
    '<div id="wamrt-estimate" data-degraded="" style="box-sizing:border-box;height:3.4em"></div>'
)
"""The marker while the arm is not active: empty, the same height (what is below it does not move)."""
PHASE_LABELS = {
    "approach": "approach (joint-space move)",
    "paper": "the paper's motion",
    "stop": "stop",
    "return": "return (joint-space move)",
    "pose": "operator's pose (position control)",
    "none": "no task",
}


def payload_warning(st: dict[str, Any]) -> str:
    """The state's payload flag (``payload_change_n``: a persistent free-space force along z) as the
    operator's warning, or "" when none."""
    v = st.get("payload_change_n")
    if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
        return ""
    return (
        f"PAYLOAD CHANGED? f_z {v:+.1f} N in free space (about {abs(v) / 9.81:.1f} kg): "
        "re-run wamrt calibrate"
    )


def urdf_path() -> Path:
    from sim_backend.urdf import URDF_PATH

    return URDF_PATH


def _diag(v: Any) -> tuple[float, float]:
    """The diagonal of a 2x2 list (or a 2-list) as floats."""
    try:
        if isinstance(v[0], list | tuple):
            return float(v[0][0]), float(v[1][1])
        return float(v[0]), float(v[1])
    except (TypeError, ValueError, IndexError, KeyError):
        return math.nan, math.nan


def _fmt_pair(p: tuple[float, float] | None) -> str:
    if p is None:
        return "-"
    return ", ".join("-" if math.isnan(v) else f"{v:.4g}" for v in p)


def disable_share(server: Any) -> None:
    """Hide viser's Share button and refuse what its handler would do: viser's share-URL message calls the
    server's public ``request_share_url`` at the time it arrives, and on this server that opens no tunnel."""
    server.gui.configure_theme(show_share_button=False, dark_mode=False, control_width="large")

    def refuse(*args: Any, **kwargs: Any) -> None:
        log.warning("share URL requested: the share feature is disabled")
        return None

    server.request_share_url = refuse


PLOTS: tuple[tuple[str, tuple[tuple[str, str, str], ...]], ...] = (
    (
        "Contact force x (N)",
        (("f_hat_x", "estimated", "#e8590c"), ("f_true_x", "true", "#2b8a3e")),
    ),
    (
        "Contact force z (N)",
        (("f_hat_z", "estimated", "#e8590c"), ("f_true_z", "true", "#2b8a3e")),
    ),
    ("Impedance error I_e (N)", (("i_e_x", "x", "#1971c2"), ("i_e_z", "z", "#c2255c"))),
    ("Joint angles (rad)", (("q1", "q1 (J2)", "#1971c2"), ("q2", "q2 (J4)", "#c2255c"))),
    ("Joint torques (N m)", (("tau1", "tau1", "#1971c2"), ("tau2", "tau2", "#c2255c"))),
    ("Observer gains", (("gain1", "gain 1", "#5f3dc4"), ("gain2", "gain 2", "#087f5b"))),
    (
        "Loop (us)",
        (("period_error_us_p99", "period error p99", "#c92a2a"), ("compute_us", "compute", "#495057")),
    ),
)
PLOT_TABS: tuple[tuple[str, tuple[int, ...]], ...] = (
    ("Force", (0, 1, 2)),
    ("Joints", (3, 4)),
    ("Observer, loop", (5, 6)),
)
"""The plot panel's tabs: (title, indices into PLOTS), in PLOTS order."""


class Dashboard:
    """The viser server, its GUI and the update thread."""

    def __init__(
        self,
        cfg: ProcessConfig,
        host: str = "127.0.0.1",
        port: int = 8080,
        token: str | None = None,
        client: DaemonClient | None = None,
        plot_hz: float = 10.0,
        scene_hz: float = 20.0,
        verbose: bool = False,
    ) -> None:
        import viser

        self.cfg = cfg
        self.store = client.store if client is not None else TelemetryStore()
        self.client = client if client is not None else DaemonClient(cfg, self.store, token)
        self.read_only = self.client.read_only
        self.plot_hz = plot_hz
        self.scene_hz = scene_hz
        self.server = viser.ViserServer(host=host, port=port, label="wamrt", verbose=verbose)
        self.host = host
        self.port = self.server.get_port()
        disable_share(self.server)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._frozen: np.ndarray | None = None
        self._requested: dict[str, tuple[float, float]] = {}
        self._imp_message = ""
        self._ctrl_message = ""
        self._arm_message = ""
        self._pending_ctrl_until = 0.0
        self._trust_hist: collections.deque[tuple[float, int, int]] = collections.deque()
        """(monotonic s, held cycles, late cycles) of recent states, for the estimate marker."""
        self._trust_seen: dict[str, float] = {}
        """When each cause of the estimate marker was last seen (monotonic s)."""
        self._bounds = dict(DEFAULT_BOUNDS)
        self.plot_updates = 0
        self._build_scene()
        self._build_gui()
        self._seed_from_daemon()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    # -- scene ----------------------------------------------------------------------------------------

    def _build_scene(self) -> None:
        from dashboard.camera import ArmFraming
        from dashboard.urdf_scene import UrdfArm

        sc = self.server.scene
        sc.set_up_direction("+z")
        # No HDRI: drei fetches environment maps from a CDN, which an offline machine cannot reach.
        sc.configure_environment_map(None)
        sc.configure_default_lights(True, cast_shadow=False)
        sc.add_light_ambient("/light/ambient", intensity=0.6)
        sc.add_light_directional("/light/key", intensity=1.5, position=(-1.0, -2.0, 2.0))
        sc.add_grid("/grid", width=2.0, height=2.0, position=(0.0, 0.0, -0.2))
        self.arm = UrdfArm(self.server, urdf_path(), root="/arm")
        from sim_backend.urdf import TOOL_RADIUS

        face = self.cfg.emulator.surface_x + TOOL_RADIUS
        self.framing = ArmFraming(self.server, face)
        self.surface = sc.add_box(
            "/surface",
            color=(230, 150, 140),
            dimensions=(0.02, 0.4, 1.2),
            position=(face + 0.01, 0.0, 0.5),
            opacity=0.6,
            visible=self.cfg.emulator.surface,
        )
        self.ref_marker = sc.add_icosphere("/reference", radius=0.012, color=(25, 113, 194))
        zero = np.zeros((1, 2, 3), dtype=np.float32)
        self.arrow_est = sc.add_arrows(
            "/force/estimated", zero, (232, 89, 12), shaft_radius=0.008, head_radius=0.02, head_length=0.04
        )
        self.arrow_true = sc.add_arrows(
            "/force/true", zero, (43, 138, 62), shaft_radius=0.008, head_radius=0.02, head_length=0.04
        )

    # -- GUI ------------------------------------------------------------------------------------------

    def _build_gui(self) -> None:
        gui = self.server.gui
        self.banner = gui.add_html(self._banner_html(None))
        self.estimate = gui.add_html(self._estimate_html(None))
        with gui.add_folder("Arm", expand_by_default=True):
            self.btn_estop = gui.add_button(
                "E-stop", color="red", hint="the daemon stops the arm: zero torque, the safety puck to E-stop"
            )
            self.btn_idle = gui.add_button(
                "Idle",
                color="gray",
                hint="the daemon stops its controller (holding torque), the safety puck idles",
            )
            self.btn_activate = gui.add_button(
                "Activate",
                color="green",
                hint="resume the controller (a WAM's safety module activates only from its pendant)",
            )
            self.btn_reset = gui.add_button(
                "Reset fault",
                color="yellow",
                hint="clear the daemon's fault (an E-stop must be released first)",
            )
            self.arm_status = gui.add_markdown("")
            self.events_md = gui.add_markdown("")
        self.pendant_folder = gui.add_folder("Emulated pendant", expand_by_default=True, visible=False)
        with self.pendant_folder:
            pendant = gui.add_button
            self.pendant_buttons = {
                "activate": pendant(
                    "Pendant: activate", color="green", hint="the emulated pendant's Shift-Activate"
                ),
                "idle": pendant("Pendant: idle", color="gray", hint="the emulated pendant's Shift-Idle"),
                "estop": pendant("Pendant: E-stop", color="red", hint="the emulated pendant's E-stop button"),
                "release": pendant("Pendant: release", color="yellow", hint="release the emulated E-stop"),
            }
        with gui.add_folder("Controller", expand_by_default=True):
            self.ctrl: Any = gui.add_dropdown("Controller", CONTROLLERS, initial_value="smc")
            self.ctrl_status = gui.add_markdown("")
        with gui.add_folder("Impedance", expand_by_default=True):
            self.imp_inputs: dict[str, tuple[Any, Any]] = {}
            for name in IMPEDANCE_NAMES:
                lo, hi = self._bounds[name]
                unit = IMPEDANCE_UNITS[name]
                hint = f"{name} ({unit}), daemon bounds {lo:g} .. {hi:g}"
                self.imp_inputs[name] = (
                    gui.add_number(f"{name} x", 0.0, step=0.1, hint=hint),
                    gui.add_number(f"{name} z", 0.0, step=0.1, hint=hint),
                )
            self.btn_apply = gui.add_button("Apply impedance")
            self.imp_table = gui.add_markdown("")
            self.imp_status = gui.add_markdown("")
        self.plot_panel = gui.add_panel()
        plots: dict[int, Any] = {}
        empty = (np.zeros(1), np.full(1, np.nan), np.full(1, np.nan))
        # A few plots per tab: the browser lays out and paints only the visible tab's (the hidden ones still
        # receive their data).
        for k, (tab, indices) in enumerate(PLOT_TABS):
            with self.plot_panel.add_tab(tab):
                if k == 0:
                    self.pause = gui.add_checkbox(
                        "Pause", False, hint="freeze the plots; drag to zoom, double-click resets"
                    )
                    self.window_s = gui.add_number("Window (s)", 5.0, min=0.5, max=60.0, step=0.5)
                    self.btn_csv = gui.add_button("Export CSV", hint="the plotted window as CSV (all plots)")
                for i in indices:
                    title, series = PLOTS[i]
                    plots[i] = gui.add_uplot(
                        data=empty,
                        series=cast(
                            Any,
                            (
                                {"label": "t - now (s)"},
                                *({"label": lab, "stroke": col, "width": 1.5} for _, lab, col in series),
                            ),
                        ),
                        title=title,
                        scales={"x": {"time": False}},
                        legend={"show": True},
                        aspect=2.6,
                    )
        self.plots = [plots[i] for i in range(len(PLOTS))]  # in PLOTS order, whatever the tabs
        self.plot_panel.dock_left()
        self.plot_panel.set_width(620)
        self.btn_estop.on_click(lambda e: self._estop())
        self.btn_idle.on_click(lambda e: self._arm_request("idle", self.client.idle))
        self.btn_activate.on_click(lambda e: self._arm_request("activate", self.client.activate))
        self.btn_reset.on_click(lambda e: self._arm_request("reset fault", self.client.reset_fault))
        for button, handle in self.pendant_buttons.items():
            handle.on_click(self._pendant_handler(button))
        self.ctrl.on_update(self._on_controller)
        self.btn_apply.on_click(lambda e: self._apply_impedance())
        self.btn_csv.on_click(self._export_csv)
        self.pause.on_update(self._on_pause)
        if self.read_only:
            for h in (
                self.btn_activate,
                self.btn_idle,
                self.btn_estop,
                self.btn_reset,
                *self.pendant_buttons.values(),
                self.ctrl,
                self.btn_apply,
            ):
                h.disabled = True
            for a, b in self.imp_inputs.values():
                a.disabled = True
                b.disabled = True

    def _seed_from_daemon(self) -> None:
        """Bounds and the current target from ``rpc/get`` (best effort: the daemon may not be up yet)."""
        r = self.client.get()
        if not r.ok:
            return
        bounds = r.get("impedance_bounds")
        if isinstance(bounds, dict):
            for name in IMPEDANCE_NAMES:
                b = bounds.get(name)
                if isinstance(b, list | tuple) and len(b) == 2:
                    self._bounds[name] = (float(b[0]), float(b[1]))
            for name in IMPEDANCE_NAMES:
                lo, hi = self._bounds[name]
                hint = f"{name} ({IMPEDANCE_UNITS[name]}), daemon bounds {lo:g} .. {hi:g}"
                for h in self.imp_inputs[name]:
                    h.hint = hint
        imp = r.get("impedance")
        if isinstance(imp, dict):
            target = imp.get("target", {})
            for name in IMPEDANCE_NAMES:
                if name in target:
                    vx, vz = _diag(target[name])
                    hx, hz = self.imp_inputs[name]
                    hx.value, hz.value = vx, vz
        ctrl = r.get("controller")
        if isinstance(ctrl, str) and ctrl in CONTROLLERS:
            self.ctrl.value = ctrl

    # -- actions (viser's callback threads) -----------------------------------------------------------

    def _show(self, r: RpcResult, what: str) -> str:
        return f"**{what}**: ok" if r.ok else f"**{what} rejected**: {r.error}"

    def _arm_request(self, what: str, call: Callable[[], RpcResult]) -> None:
        self._arm_message = self._show(call(), what)
        self.arm_status.content = self._arm_message

    def _estop(self) -> None:
        self._arm_request("E-stop", self.client.estop)

    def _pendant_handler(self, button: str) -> Callable[[Any], None]:
        return lambda event: self._pendant(button)

    def _pendant(self, button: str) -> None:
        self._arm_request(f"pendant {button}", lambda: self.client.pendant(button))

    def _on_controller(self, event: Any) -> None:
        if event.client is None:  # set by the server (sync from state), not by an operator
            return
        name = str(self.ctrl.value)
        self._pending_ctrl_until = time.monotonic() + CTRL_HOLD_S
        r = self.client.set_controller(name)
        self._pending_ctrl_until = time.monotonic() + 0.5
        self._ctrl_message = self._show(r, f"controller {name}")
        self.ctrl_status.content = self._ctrl_message

    def impedance_request(self) -> dict[str, list[float]]:
        """The request the inputs describe (diagonal M_d, B_d, K_d)."""
        return {name: [float(a.value), float(b.value)] for name, (a, b) in self.imp_inputs.items()}

    def _apply_impedance(self) -> None:
        req = self.impedance_request()
        with self._lock:
            self._requested = {k: (v[0], v[1]) for k, v in req.items()}
        r = self.client.set_impedance(req)
        if r.ok:
            self._imp_message = "**impedance**: accepted (ramping to the target)"
        else:
            self._imp_message = f"**impedance rejected**: {r.error} (nothing changed)"
        self.imp_status.content = self._imp_message
        self._update_status()

    def _on_pause(self, event: Any) -> None:
        with self._lock:
            self._frozen = self.store.window(float(self.window_s.value)) if self.pause.value else None

    def plotted_window(self) -> np.ndarray:
        with self._lock:
            frozen = self._frozen
        return frozen if frozen is not None else self.store.window(float(self.window_s.value))

    def _export_csv(self, event: Any) -> None:
        data = self.plotted_window()
        text = TelemetryStore.to_csv(data, self.store.gain_labels)
        name = f"wamrt-{self.cfg.zenoh.arm}-{time.strftime('%Y%m%d-%H%M%S')}.csv"
        target = event.client if event.client is not None else self.server
        target.send_file_download(name, text.encode(), save_immediately=True)

    # -- periodic updates -----------------------------------------------------------------------------

    def _banner_html(self, st: dict[str, Any] | None) -> str:
        stale = st is None or time.monotonic() - self.store.last_state_wall > STALE_S
        ro = " &middot; read-only (no control token)" if self.read_only else ""
        if stale:
            colour, text = "#e67700", "NO TELEMETRY: the daemon is not reachable on Zenoh"
        else:
            assert st is not None
            mode = str(st.get("mode", "?"))
            ctrl = str(st.get("controller", "?"))
            fault = st.get("fault") or ""
            if mode == "fault":
                colour, text = (
                    "#c92a2a",
                    f"FAULT: {fault or 'unknown'} &middot; press Reset fault, then Activate",
                )
            elif mode == "active":
                colour, text = "#2b8a3e", f"ACTIVE &middot; controller {ctrl}"
            elif mode == "idle":
                colour, text = "#495057", f"IDLE &middot; controller {ctrl} &middot; press Activate"
            else:
                colour, text = "#e67700", f"{mode.upper()} &middot; waiting for the arm"
        return (
            f'<div id="wamrt-banner" data-mode="{"stale" if stale else (st or {}).get("mode", "")}" '
            f'style="background:{colour};color:white;padding:8px 10px;border-radius:6px;'
            f'font-weight:600;font-family:sans-serif">{text}{ro}</div>'
        )

    def _estimate_html(self, st: dict[str, Any] | None) -> str:
        """What the operator needs to trust the force estimate: the task's phase, joints stuck in friction
        (their share of the estimate is uncertain by their stiction) and incomplete or late cycles in the
        last ``TRUST_WINDOW_S`` (the loop ran without a complete reading, or late). A cause stays shown for
        ``TRUST_HOLD_S`` after it was last seen: the marker changes a few times a second at most (each change
        re-renders the panel, plots included)."""
        if st is None or st.get("mode") != "active":
            self._trust_seen.clear()
            return _ESTIMATE_HIDDEN
        now = time.monotonic()
        raw = st.get("loop")
        loop: dict[str, Any] = raw if isinstance(raw, dict) else {}
        counts = (int(loop.get("incomplete_cycles") or 0), int(loop.get("late_cycles") or 0))
        hist = self._trust_hist
        hist.append((now, *counts))
        while len(hist) > 2 and now - hist[1][0] >= TRUST_WINDOW_S:
            hist.popleft()
        seen = self._trust_seen
        stuck = st.get("stuck")
        if isinstance(stuck, list):
            for name, h in zip(("q1", "q2"), stuck, strict=False):
                if h:
                    seen[name] = now
        if counts[0] > hist[0][1]:
            seen["incomplete"] = now
        if counts[1] > hist[0][2]:
            seen["late"] = now
        recent = {k for k, t in seen.items() if now - t < TRUST_HOLD_S}
        warnings = []
        joints = [j for j in ("q1", "q2") if j in recent]
        if joints:
            warnings.append(
                f"{' and '.join(joints)} stuck in friction: the force estimate along "
                f"{'them' if len(joints) > 1 else 'it'} is uncertain by the joint's stiction"
            )
        if "incomplete" in recent:
            warnings.append("incomplete cycles (position replies missing)")
        if "late" in recent:
            warnings.append("late cycles")
        payload = payload_warning(st)
        if payload:
            warnings.insert(0, payload)
        phase = str(st.get("phase", ""))
        label = PHASE_LABELS.get(phase, phase)
        colour = "#e67700" if warnings else "#2b8a3e"
        head = "ESTIMATE DEGRADED" if warnings else "ESTIMATE OK"
        body = " &middot; ".join([f"phase: {label}", *warnings])
        return (
            f'<div id="wamrt-estimate" data-degraded="{1 if warnings else 0}" '
            f'data-payload="{1 if payload else 0}" '
            f'style="border:2px solid {colour};color:{colour};padding:4px 10px;border-radius:6px;'
            "font-family:sans-serif;font-size:0.85em;line-height:1.3em;box-sizing:border-box;height:3.4em;"
            f'overflow:hidden"><b>{head}</b> &middot; {body}</div>'
        )

    def _update_status(self) -> None:
        st = self.store.latest_state
        present = self.client.emulator_present
        if self.pendant_folder.visible != present:
            self.pendant_folder.visible = present  # the emulated pendant only where an emulator answers
        self.banner.content = self._banner_html(st)
        marker = self._estimate_html(st)
        if marker != self.estimate.content:
            self.estimate.content = marker
        if st is None:
            return
        ctrl = st.get("controller")
        if (
            isinstance(ctrl, str)
            and ctrl in CONTROLLERS
            and ctrl != self.ctrl.value
            and time.monotonic() > self._pending_ctrl_until
            and time.time() - self.ctrl.update_timestamp > CTRL_HOLD_S  # viser's clock is time.time()
        ):
            self.ctrl.value = ctrl  # another operator (or the daemon's fallback) changed it
        evs = list(self.client.events)[-5:]
        if evs:
            lines = ["**events** (newest last)"]
            for ev in evs:
                detail = ev.get("detail")
                text = (
                    ", ".join(f"{k}: {v}" for k, v in detail.items()) if isinstance(detail, dict) else detail
                )
                lines.append(f"- `{ev.get('kind', '?')}` {text}")
            self.events_md.content = "\n".join(lines)
        imp = st.get("impedance", {})
        eff = imp.get("effective", {}) if isinstance(imp, dict) else {}
        tgt = imp.get("target", {}) if isinstance(imp, dict) else {}
        with self._lock:
            requested = dict(self._requested)
        rows = ["| | requested | target | effective |", "|---|---|---|---|"]
        for name in IMPEDANCE_NAMES:
            t = _diag(tgt[name]) if name in tgt else None
            e = _diag(eff[name]) if name in eff else None
            rows.append(
                f"| {name} ({IMPEDANCE_UNITS[name]}) | {_fmt_pair(requested.get(name))} | "
                f"{_fmt_pair(t)} | {_fmt_pair(e)} |"
            )
        self.imp_table.content = "\n".join(rows)

    def _update_scene(self) -> None:
        st = self.store.latest_state
        if st is None:
            return
        q = st.get("q")
        if isinstance(q, list) and len(q) >= 2:
            self.arm.update((float(q[0]), float(q[1])))
        x = st.get("x")
        f = st.get("f_hat")
        if isinstance(x, list) and isinstance(f, list) and len(x) >= 2 and len(f) >= 2:
            p0 = np.array([x[0], 0.0, x[1]], dtype=np.float32)
            p1 = p0 + FORCE_SCALE_M_PER_N * np.array([f[0], 0.0, f[1]], dtype=np.float32)
            self.arrow_est.points = np.stack([p0, p1])[None]
        xd = st.get("x_d")
        if isinstance(xd, list) and len(xd) >= 2:
            self.ref_marker.position = (float(xd[0]), 0.0, float(xd[1]))
        tr = self.store.latest_truth
        if tr is not None:
            tx, tf = tr.get("x"), tr.get("f_contact")
            if isinstance(tx, list) and isinstance(tf, list) and len(tx) >= 2 and len(tf) >= 2:
                p0 = np.array([tx[0], 0.0, tx[1]], dtype=np.float32)
                p1 = p0 + FORCE_SCALE_M_PER_N * np.array([tf[0], 0.0, tf[1]], dtype=np.float32)
                self.arrow_true.points = np.stack([p0, p1])[None]

    def _update_plots(self) -> None:
        if self.pause.value:
            return
        data = self.store.window(float(self.window_s.value))
        if len(data) < 2:
            return
        t = column(data, "t")
        t = t - t[-1]  # seconds before the newest sample (the CSV keeps the daemon's clock)
        for handle, (_, series) in zip(self.plots, PLOTS, strict=True):
            handle.data = (t, *(column(data, name) for name, _, _ in series))
        self.plot_updates += 1

    def _run(self) -> None:
        scene_dt = 1.0 / self.scene_hz
        plot_every = max(1, round(self.scene_hz / self.plot_hz))
        k = 0
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                # One batch per tick: the browser applies it in one frame (frames are what a
                # software-rendered browser cannot afford many of).
                with self.server.atomic():
                    self._update_scene()
                    if k % plot_every == 0:
                        self._update_plots()
                        self._update_status()
            except Exception:
                log.exception("dashboard update failed")
            k += 1
            next_t += scene_dt
            delay = next_t - time.monotonic()
            if delay < 0:
                next_t = time.monotonic()
                delay = 0.0
            self._stop.wait(delay)

    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="dashboard-update", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        with contextlib.suppress(Exception):
            self.server.stop()
        self.client.close()
