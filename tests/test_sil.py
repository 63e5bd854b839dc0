"""The SIL system end to end: real OS processes, a real Zenoh router, real MAVLink frames.

In lockstep, a run reproduces `scc sim` with the same seed exactly: schedule, sensing outcomes,
summary metrics (MSE values to 1e-9)."""

import numpy as np
import pytest
from pymavlink import mavutil

from scc import engine
from scc.config import load_scenario
from scc.sil.launch import run_sil
from tests.conftest import CONFIGS

SLOTS = 120


def assert_same_metrics(batch: dict, sil: dict) -> None:
    for key, value in batch.items():
        other = sil[key]
        if key == "per_uav":
            for a, b in zip(value, other):
                assert a == pytest.approx(b, rel=1e-9, abs=1e-9)
        elif isinstance(value, float):
            assert other == pytest.approx(value, rel=1e-9, abs=1e-9), key
        elif isinstance(value, list):
            assert other == pytest.approx(value, rel=1e-9, abs=1e-9), key
        else:
            assert other == value, key


@pytest.mark.parametrize("name", ["paper", "low_success", "link_blocking"])
def test_lockstep_sil_reproduces_batch(tmp_path, name):
    sc = load_scenario(CONFIGS / f"{name}.yaml")
    sil = run_sil(str(CONFIGS / f"{name}.yaml"), sc, slots=SLOTS, out=str(tmp_path))
    batch = engine.run(sc, slots=SLOTS, traces=True)
    tr = np.load(tmp_path / "traces.npz")
    np.testing.assert_array_equal(tr["phi"], batch.traces["phi"])
    np.testing.assert_array_equal(tr["success"], batch.traces["success"])
    np.testing.assert_allclose(tr["exp_mse"], batch.traces["exp_mse"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(tr["ils_err"], batch.traces["ils_err"], rtol=1e-9, atol=1e-9)
    assert_same_metrics(batch.metrics.data, sil)
    assert sil["sil"]["mode"] == "lockstep"
    link = sil["sil"]["link"]
    dropped = sum(v for k, v in link.items() if k.startswith("sense_dropped_"))
    assert link["sense_delivered"] + dropped == 3 * sil["schedules"]   # every part accounted for
    assert link["sense_delivered"] >= 3 * sil["successes"]
    if name == "link_blocking":
        assert link["sense_dropped_blocked"] > 0
    # the CC's telemetry log is a real .tlog that pymavlink reads
    log = mavutil.mavlink_connection(str(tmp_path / "cc.tlog"))
    kinds = {}
    while (msg := log.recv_match()) is not None:
        kinds[msg.get_type()] = kinds.get(msg.get_type(), 0) + 1
    assert kinds["SET_POSITION_TARGET_LOCAL_NED"] >= SLOTS * sc.n_uav
    assert kinds["HEARTBEAT"] >= sc.n_uav
    assert kinds["NAMED_VALUE_FLOAT"] >= 3 * sil["successes"]
    assert kinds["COMMAND_ACK"] >= 2 * sc.n_uav
    resolved = (tmp_path / "config.yaml").read_text()
    assert f"name: {name}" in resolved
