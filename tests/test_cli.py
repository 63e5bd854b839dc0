"""The `scc sim` command line: JSON keys, outputs, and clear errors for bad input."""
import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from scc.config import load_scenario
from tests.conftest import CONFIGS, ROOT
from tests.test_run_figure import png_size

KEYS = {"scheme", "slots", "seed", "scheduling_rate", "symbols_rate", "sensing_success_rate",
        "service_failure_rate", "service_failure_rate_per_ue", "max_expected_mse",
        "max_position_error", "blocklength_cap_hits", "per_uav"}


def scc(*args, **kw):
    return subprocess.run([sys.executable, "-m", "scc.cli", *args], cwd=ROOT, text=True,
                          capture_output=True, timeout=300, **kw)


def test_sim_json_and_out(tmp_path):
    r = scc("sim", "configs/paper.yaml", "--scheme", "periodic", "--slots", "90", "--seed", "7",
            "--set", "scheme.periodic_interval_slots=5", "--json", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout)
    assert KEYS <= set(m)
    assert (m["scheme"], m["slots"], m["seed"]) == ("periodic", 90, 7)
    assert len(m["service_failure_rate_per_ue"]) == 15 and len(m["per_uav"]) == 8
    assert m["scheduling_rate"] == pytest.approx(18 / 90)       # every 5th slot from slot 0
    assert json.loads((tmp_path / "metrics.json").read_text()) == m
    resolved = yaml.safe_load((tmp_path / "config.yaml").read_text())
    assert resolved["scheme"]["periodic_interval_slots"] == 5
    assert resolved["sensing"]["ml_max_iterations"] == 20          # defaults filled in
    tr = np.load(tmp_path / "traces.npz")
    assert tr["phi"].shape == (90, 8) and tr["exp_mse"].shape == (90, 15)
    assert r.stderr == ""                                          # no progress bar off a TTY
    width, height = png_size(tmp_path / "run.png")                 # and the run's picture
    assert width > 1000 and height > 800 and (tmp_path / "run.png").stat().st_size > 20_000


@pytest.mark.parametrize("args,needle", [
    (["--set", "scheme.scaling_factor=-1"], "scheme.scaling_factor"),
    (["--set", "geometry.bogus=3"], "geometry.bogus: unknown field"),
    (["--set", "radio.data_bits=lots"], "radio.data_bits"),
    (["--set", "faults.blocked_links=[{uav: 9, from_s: 1, to_s: 2}]"], "uav 9 does not exist"),
    (["--set", "noequals"], "expected dotted.key=value"),
])
def test_bad_overrides_exit_2_with_one_line(args, needle):
    r = scc("sim", "configs/paper.yaml", *args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_bad_files(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("geometry: [unclosed\n")
    for path, needle in ((bad, "not valid YAML"), (tmp_path / "missing.yaml", "no such file")):
        r = scc("sim", str(path))
        assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr
    (tmp_path / "c.yaml").write_text(yaml.safe_dump({"geometry": {"hovering_points_m": [[0, 0]]}}))
    r = scc("sim", str(tmp_path / "c.yaml"))
    assert r.returncode == 2 and "geometry.hovering_points_m" in r.stderr


def test_shipped_scenarios_match_the_paper():
    p = load_scenario(CONFIGS / "paper.yaml")
    assert p.geometry.hovering_points_m[6] == (-836, -820) and p.n_uav == 8
    assert (p.geometry.altitude_m, p.radio.tx_power_dbm, p.radio.noise_power_dbm) == (50, 30, -107)
    assert (p.positioning.serving_uavs, p.positioning.mse_req_m2, p.scheme.scaling_factor,
            p.scheme.success_rate, p.dynamics.lag_time_constant_s) == (3, 100, 0.8, 0.95, 0.01)
    low = load_scenario(CONFIGS / "low_success.yaml")
    assert (low.scheme.success_rate, low.slots) == (0.70, 120)
    blk = load_scenario(CONFIGS / "link_blocking.yaml")
    assert [(b.uav, b.from_s, b.to_s) for b in blk.faults.blocked_links] == \
        [(4, 63, 72), (6, 98, 103), (7, 20, 24)]


def test_warmup_runs_as_the_set_up_runs_it_and_names_a_bad_config(tmp_path):
    """`python -m scc.warmup CONFIG` (what `make` runs on a fresh machine) exits 0 and says what
    it compiled; a config it cannot read exits 2 naming it (it once failed on an import moved
    away, and nothing but a fresh install noticed)."""
    ok = subprocess.run([sys.executable, "-m", "scc.warmup", str(CONFIGS / "low_success.yaml")],
                        cwd=ROOT, text=True, capture_output=True, timeout=600)
    assert ok.returncode == 0, ok.stderr
    assert "compiled for 1 scenario(s)" in ok.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("radio: {snr_db: oops}\n")
    out = subprocess.run([sys.executable, "-m", "scc.warmup", str(bad)], cwd=ROOT, text=True,
                         capture_output=True, timeout=120)
    assert out.returncode == 2 and "bad.yaml" in out.stderr and "Traceback" not in out.stderr


@pytest.fixture
def mounted(tmp_path):
    """A tmpfs of our own at tmp_path/mnt with the given options (skip where mounting is not
    permitted); unmounted after the test."""
    made = []

    def mount(options: str):
        point = tmp_path / f"mnt{len(made)}"
        point.mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(point)],
                           capture_output=True, text=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
        made.append(point)
        return point
    yield mount
    for point in made:
        subprocess.run(["umount", str(point)], capture_output=True)


@pytest.mark.parametrize("options, reason", [("ro,size=1m", "Read-only file system"),
                                             ("size=16k", "No space left on device")])
def test_a_read_only_or_full_out_is_exit_2_in_one_line_and_the_results_still_print(mounted, options, reason):
    out = mounted(options) / "run"
    if "ro" not in options.split(","):
        out.mkdir()
    r = scc("sim", str(CONFIGS / "paper.yaml"), "--slots", "400", "--json", "--out", str(out))
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and reason in r.stderr and "Traceback" not in r.stderr
    assert json.loads(r.stdout)["slots"] == 400                       # the results are not lost


def test_scc_sil_refuses_a_read_only_out_before_starting_anything(mounted):
    point = mounted("ro,size=1m")
    r = scc("sil", str(CONFIGS / "paper.yaml"), "--slots", "2", "--out", str(point))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Read-only file system" in r.stderr
