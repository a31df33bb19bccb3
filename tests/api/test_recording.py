"""The MCAP layout of ``wamrt record`` without Zenoh: ``sim/cycles`` rows to JSON and back, the recorder's
channels and what it leaves out, the configuration's credentials, a recording cut off mid-write."""

from __future__ import annotations

import io
import json
import math
import tomllib
from pathlib import Path
from typing import NamedTuple

import pytest

from tests.api.conftest import validator
from wamrt.api import payloads, recording
from wamrt.api.record import McapRecorder, config_metadata
from wamrt.api.replay import open_recording, publications
from wamrt.config import ProcessConfig, ZenohSettings

T0_NS = 1_700_000_000_000_000_000


class FakeTruth(NamedTuple):
    """What ``payloads.cycles_payload`` reads of an emulator ``Truth``."""

    t: float
    q: tuple[float, float]
    qd: tuple[float, float]
    x: tuple[float, float]
    xd: tuple[float, float]
    f_contact: tuple[float, float]
    penetration: float


def fake_truth(k: int) -> FakeTruth:
    a = k / 3.0  # not a short decimal: the recorded JSON must give back the very same float64
    return FakeTruth(
        t=a, q=(a + 0.1, -a), qd=(a * 1e-3, 2.5), x=(0.4 + a, 0.2), xd=(-a, 1e-9), f_contact=(0.0, -a),
        penetration=a * 1e-4,
    )  # fmt: skip


def test_every_cycles_column_has_its_field_in_order() -> None:
    assert [c for _, cols in recording.CYCLE_FIELDS for c in cols] == list(payloads.CYCLE_COLUMNS)


def test_cycles_rows_go_to_json_and_back_to_the_same_bytes() -> None:
    payload = payloads.cycles_payload([(100.0 + i * 0.002, fake_truth(i)) for i in range(7)])
    rows = payloads.parse_cycles(payload)
    msgs = [recording.row_message(r) for r in rows]
    for m in msgs:
        validator("sim_cycles").validate(json.loads(m))
    assert json.loads(msgs[2])["f_contact"] == [0.0, -2 / 3.0]
    assert recording.batch_payload([recording.row_from_message(m) for m in msgs]) == payload


def test_a_non_finite_value_is_null_in_the_row_and_nan_again() -> None:
    payload = payloads.cycles_payload([(1.0, fake_truth(1)._replace(penetration=math.inf))])
    (row,) = payloads.parse_cycles(payload)
    msg = recording.row_message(row)
    assert json.loads(msg)["penetration"] is None
    validator("sim_cycles").validate(json.loads(msg))
    back = recording.row_from_message(msg)
    assert math.isnan(back[-1]) and back[:-1] == row[:-1]


@pytest.mark.parametrize("data", [b"not json", b'{"t": 1.0}', b'{"t_mono": 1, "t": 1, "q": [1]}'])
def test_a_malformed_row_is_refused(data: bytes) -> None:
    with pytest.raises(ValueError, match="not a recorded sim/cycles row"):
        recording.row_from_message(data)


def test_rows_are_stamped_back_from_the_batch_receive_time() -> None:
    rows = payloads.parse_cycles(
        payloads.cycles_payload([(5.0 + i * 0.004, fake_truth(i)) for i in range(4)])
    )
    assert recording.row_log_times(rows, T0_NS) == [
        T0_NS - 12_000_000,
        T0_NS - 8_000_000,
        T0_NS - 4_000_000,
        T0_NS,
    ]


def _read(buf: bytes) -> tuple[dict[str, str], dict[str, str], list[tuple[str, int, int]]]:
    from mcap.reader import make_reader

    reader = make_reader(io.BytesIO(buf))
    summary = reader.get_summary()
    assert summary is not None
    schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    encodings = {c.topic: c.message_encoding for c in summary.channels.values()}
    msgs = [(c.topic, m.log_time - T0_NS, m.sequence) for _, c, m in reader.iter_messages()]
    return schemas, encodings, msgs


def test_the_recorder_leaves_out_rpc_keys_non_json_and_malformed_batches() -> None:
    buf = io.BytesIO()
    rec = McapRecorder(buf)
    rec.add(T0_NS, "wam/a/state", b'{"seq": 1}')
    rec.add(T0_NS + 1, "wam/a/rpc/set_impedance", b'{"K_d": [1, 1]}')
    rec.add(T0_NS + 2, "wam/a/sim/rpc/pendant", b'{"button": "estop"}')
    rec.add(T0_NS + 3, "wam/a/custom", b"\x00\x01")
    rec.add(T0_NS + 4, "wam/a/custom", b"[1, 2]")
    rec.add(T0_NS + 5, "wam/a/sim/cycles", b"WCY1abc")
    rec.add(
        T0_NS + 6, "wam/a/sim/cycles", payloads.cycles_payload([(1.0, fake_truth(0)), (1.002, fake_truth(1))])
    )
    rec.add(T0_NS + 7, "wam/a/state", b'{"seq": 2}')
    rec.finish()
    assert rec.skipped == {
        "wam/a/rpc/set_impedance": 1, "wam/a/sim/rpc/pendant": 1, "wam/a/custom": 1, "wam/a/sim/cycles": 1,
    }  # fmt: skip
    assert rec.messages == {"wam/a/state": 2, "wam/a/custom": 1, "wam/a/sim/cycles": 2}
    schemas, encodings, msgs = _read(buf.getvalue())
    assert schemas == {"wam/a/state": "state", "wam/a/custom": "any_json", "wam/a/sim/cycles": "sim_cycles"}
    assert set(encodings.values()) == {"json"}
    # in log-time order: the batch's first row 2 ms (its t_mono distance to the last) before the batch
    # arrived; sequence: the Zenoh publication's number on its key (the batch's rows share it)
    assert msgs == [
        ("wam/a/sim/cycles", 6 - 2_000_000, 0), ("wam/a/state", 0, 0), ("wam/a/custom", 4, 0),
        ("wam/a/sim/cycles", 6, 0), ("wam/a/state", 7, 1),
    ]  # fmt: skip


def test_the_configuration_metadata_hides_zenoh_credentials() -> None:
    cfg = ProcessConfig(zenoh=ZenohSettings(username="operator", password="s3cret-pw"))
    text = config_metadata(cfg)["toml"]
    assert "s3cret-pw" not in text and "operator" not in text
    assert tomllib.loads(text)["zenoh"]["password"] == recording.REDACTED
    assert tomllib.loads(config_metadata(ProcessConfig())["toml"])["zenoh"]["password"] == ""


def test_a_cut_off_recording_replays_its_complete_chunks(tmp_path: Path) -> None:
    full = tmp_path / "full.mcap"
    with full.open("wb") as f:
        rec = McapRecorder(f, chunk_size=2048)
        for i in range(400):
            rec.add(T0_NS + i * 10_000_000, "wam/a/state", payloads.dumps({"seq": i + 1, "pad": "x" * 40}))
        rec.finish()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full.read_bytes()[: full.stat().st_size * 6 // 10])
    info = open_recording(cut)
    assert info.truncated and not open_recording(full).truncated
    got = [p for _, _, p in publications(info)]
    want = [p for _, _, p in publications(open_recording(full))]
    assert 0 < len(got) < len(want) and got == want[: len(got)]
    assert json.loads(want[-1])["seq"] == 400


def test_a_recording_without_telemetry_messages_is_nothing_to_replay(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "channels-only.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("state", "jsonschema", b"{}")
        w.register_channel("wam/a/state", "json", sid)
        w.add_message(w.register_channel("wam/a/rpc/get", "json", sid), T0_NS, b"{}", T0_NS)
        w.finish()
    with pytest.raises(ValueError, match="nothing to replay"):
        open_recording(path)
