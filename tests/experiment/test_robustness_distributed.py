"""The robustness map on a Dask distributed cluster: the same file as with local worker processes, and the
refusals (``jobs`` with a scheduler, a malformed ``local:N``, workers that run another wamrt)."""

from __future__ import annotations

import json
from typing import Any

import pytest

from wamrt.cli import main
from wamrt.experiment.cluster import check_workers, code_identity, local_workers
from wamrt.experiment.robustness import Grid, run_map

TINY = Grid(link_scale=(1.0, 1.3), friction_scale=(1.0,), payload_kg=(0.0,), models=("identified",))


def _tiny(tmp_path, name: str, **where: Any) -> tuple[dict[str, Any], str, str]:
    """The tiny map run ``where`` (jobs= or scheduler=): its JSON without provenance, parsed, serialized
    again, and the file's own text up to its provenance (the last key without plots)."""
    done: list[tuple[int, int]] = []
    run_map(
        tmp_path / name,
        grid=TINY,
        ensemble=2,
        duration=2.1,
        rate_hz=250.0,
        plots=False,
        seed=3,
        progress=lambda d, t: done.append((d, t)),
        **where,
    )
    assert done == [(i, 4) for i in range(1, 5)]
    raw = (tmp_path / name / "robustness.json").read_text()
    data = json.loads(raw)
    assert data.pop("provenance")["commit"] is not None and list(data)[-1] == "findings"
    head, _, _ = raw.partition('\n  "provenance": ')
    return data, json.dumps(data, indent=2, allow_nan=True), head


@pytest.mark.slow
@pytest.mark.process
def test_a_local_dask_cluster_writes_the_same_map_as_worker_processes(tmp_path):
    pytest.importorskip("distributed")
    pool, pool_text, pool_file = _tiny(tmp_path, "jobs", jobs=2)
    dask, dask_text, dask_file = _tiny(tmp_path, "dask", scheduler="local:2")
    assert dask == pool
    assert dask_text == pool_text
    assert dask_file == pool_file and len(dask_file) > 1000
    assert len(dask["cells"]) == 2 and dask["ensemble"] == 2


def test_jobs_and_a_scheduler_together_are_refused(tmp_path):
    with pytest.raises(ValueError, match="jobs and scheduler are exclusive"):
        run_map(tmp_path, grid=TINY, ensemble=1, jobs=2, scheduler="local:2")
    assert not tmp_path.joinpath("robustness.json").exists()


@pytest.mark.parametrize("bad", ["local:0", "local:x", "local:", " "])
def test_a_malformed_scheduler_is_refused_before_anything_runs(bad, tmp_path):
    with pytest.raises(ValueError, match="local:N"):
        run_map(tmp_path, grid=TINY, ensemble=1, scheduler=bad)


def test_local_n_is_a_loopback_cluster_and_anything_else_an_address():
    assert local_workers("local:3") == 3
    assert local_workers("tcp://10.0.0.5:8786") is None


class _FakeClient:
    """What ``check_workers`` asks of a Dask client: its workers, their threads, a function run on each."""

    def __init__(self, answers: dict[str, Any], threads: dict[str, int] | None = None) -> None:
        self.answers = answers
        self.threads = {a: 1 for a in answers} | (threads or {})

    def nthreads(self) -> dict[str, int]:
        return self.threads

    def wait_for_workers(self, n: int, timeout: float | None = None) -> None:
        if len(self.answers) < n:
            raise TimeoutError

    def run(self, fn: Any, on_error: str = "raise") -> dict[str, Any]:
        return self.answers


def test_workers_that_run_another_wamrt_are_refused():
    here = code_identity()
    ok = {"tcp://127.0.0.1:1": here, "tcp://127.0.0.1:2": dict(here)}
    assert check_workers(_FakeClient(ok), 2) == 2
    other = {**ok, "tcp://10.0.0.7:3": {**here, "code": "0" * 64}, "tcp://10.0.0.8:4": None}
    with pytest.raises(ValueError, match="same wamrt") as e:
        check_workers(_FakeClient(other), 1)
    assert "tcp://10.0.0.7:3: code 000000000000" in str(e.value)
    assert "tcp://10.0.0.8:4: cannot import" in str(e.value)
    assert "127.0.0.1" not in str(e.value)
    with pytest.raises(ValueError, match="fewer than 3 workers"):
        check_workers(_FakeClient(ok), 3)
    with pytest.raises(ValueError, match=r"127\.0\.0\.1:2: 4 threads"):
        check_workers(_FakeClient(ok, {"tcp://127.0.0.1:2": 4}), 2)


@pytest.mark.parametrize(
    ("argv", "reason"),
    [
        (["--scheduler", "local:2"], "--scheduler needs --robustness"),
        (["--compare", "--scheduler", "local:2"], "--scheduler needs --robustness"),
        (["--robustness", "--jobs", "2", "--scheduler", "local:2"], "--jobs and --scheduler are exclusive"),
    ],
)
def test_bad_scheduler_arguments_exit_2_with_a_reason(argv, reason, tmp_path, capsys):
    assert main(["experiment", "--out", str(tmp_path / "x"), *argv]) == 2
    assert reason in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
