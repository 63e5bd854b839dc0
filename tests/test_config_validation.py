"""Bad input to `scc`: every case exits 2 with one line that names the field (or the file, or
the option) and what is wrong, never a traceback, never a hang, never a silent acceptance;
the SIL's cross-field checks happen at load time in `scc`, not in a child process."""
from __future__ import annotations

import contextlib
import io
import time

import pytest

from scc import cli
from scc.config import load_scenario
from tests.conftest import CONFIGS

PAPER = str(CONFIGS / "paper.yaml")

# (--set override, text the error line must contain)
BAD_OVERRIDES = [
    ("slots=true", "slots: must be a number"),
    ("slots=2.5", "slots: must be an integer"),
    ("slots=0", "slots: Input should be greater than or equal to 1"),
    ("seed=-3", "seed: Input should be greater than or equal to 0"),
    ("dynamics.slot_s=.nan", "dynamics.slot_s"),
    ("radio.tx_power_dbm=.nan", "radio.tx_power_dbm: Input should be a finite number"),
    ("geometry.altitude_m=.inf", "geometry.altitude_m: Input should be a finite number"),
    ("geometry.origin_alt_m=-.inf", "geometry.origin_alt_m: Input should be a finite number"),
    ("dynamics.slot_s='1'", "dynamics.slot_s: must be a number, not str"),
    ("scheme.scaling_factor=yes", "scheme.scaling_factor: must be a number"),
    ("geometry.ue_count=100000", "geometry.ue_count: Input should be less than or equal to 20000"),
    ("geometry.hovering_points_m=[[0,0],[0,0],[5,5]]", "geometry.hovering_points_m: hovering point 2"),
    ("geometry.hovering_points_m=[[0,0],[1,1]]", "at least 3 hovering points"),
    ("name=../etc", "name: must be 1-64 letters"),
    ("name=a/b", "name: must be 1-64 letters"),
    ("sil.key_prefix='a*b'", "sil.key_prefix: must be Zenoh key chunks"),
    ("sil.key_prefix=/scc", "sil.key_prefix: must be Zenoh key chunks"),
    ("sil.router_listen=localhost", "sil.router_listen: must be a Zenoh locator"),
    ("sil.lockstep_timeout_s=.inf", "sil.lockstep_timeout_s: Input should be a finite number"),
    ("sil.vehicle_lost_s=1.0e+9", "sil.vehicle_lost_s: Input should be less than or equal to 86400"),
    ("sil.vehicles_per_process=500", "sil.vehicles_per_process: Input should be less than or equal to 100"),
    ("sil.command_rate_hz=1", "sil.command_rate_hz: Input should be greater than or equal to 2"),
    # accepted once and hung `scc sil` (issue 18, item 9): a run's tick count must be bounded
    ("sil.command_rate_hz=1.0e+4", "sil.command_rate_hz: Input should be less than or equal to 50"),
    ("dynamics.slot_s=1.0e-6", "dynamics.slot_s: Input should be greater than or equal to 0.01"),
    ("dynamics.slot_s=1.0e+6", "dynamics.slot_s: Input should be less than or equal to 10"),
    ("sil.vehicles=[{uav: 2, mavlink: 'udpout:10.0.0.5:14550'}, {uav: 3, mavlink: 'udpout:10.0.0.5:14550'}]",
     "sil.vehicles[1].mavlink: udpout:10.0.0.5:14550 is the endpoint of sil.vehicles[0] too"),
    ("sil.vehicles=[{uav: 2, mavlink: 'udpin:0.0.0.0:14550'}, {uav: 3, mavlink: 'udpin:127.0.0.1:14550'}]",
     "sil.vehicles[1].mavlink: udpin:127.0.0.1:14550 is the endpoint of sil.vehicles[0] too"),
    ("sil.vehicles=[{uav: 9, mavlink: 'udpin:0.0.0.0:14550'}]", "sil.vehicles[0].uav: UAV_A 9 does not exist"),
    ("sil.vehicles=[{uav: 0, mavlink: 'udpin:0.0.0.0:14550'}]", "sil.vehicles[0].uav: Input should be greater"),
    ("sil.vehicles=[{uav: 2, mavlink: 'http://host'}]", "sil.vehicles[0].mavlink: must be a pymavlink URL"),
    ("sil.vehicles=[{uav: 2, mavlink: 'udpin:host:70000'}]", "sil.vehicles[0].mavlink: port must be in 1..65535"),
    ("sil.vehicles=[{uav: 2, mavlink: 'udpin:h:1'}, {uav: 2, mavlink: 'udpin:h:2'}]",
     "sil.vehicles[1].uav: UAV_A 2 is listed twice"),
    ("sil.vehicles=[{uav: 2, sysid: 7}]", "sil.vehicles[0]: sysid and clock describe an endpoint"),
    ("sil.vehicles=[{uav: 2, mavlink: 'udpin:h:1', sysid: 300}]", "sil.vehicles[0].sysid"),
    ("sil.vehicles=[{uav: 2, mavlink: 'udpin:h:1', clock: moon}]", "sil.vehicles[0].clock"),
    ("sil.autopilot=apm", "sil.autopilot: Input should be 'ardupilot' or 'px4'"),
    ("faults.blocked_links=[{uav: 12, from_s: 1, to_s: 2}]", "faults.blocked_links: uav 12 does not exist"),
    ("faults.forced_loss_rate=2", "faults.forced_loss_rate"),
    ("geometry.bogus=1", "geometry.bogus: unknown field"),
    ("geometry=3", "geometry: Input should be a valid dictionary"),
    ("nodot", "expected dotted.key=value"),
]


def run_cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli.main(list(argv))
    return rc, out.getvalue(), err.getvalue()


def assert_one_clear_line(rc: int, err: str, expected: str) -> None:
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("scc: error: "), err
    assert expected in lines[0] and "Traceback" not in err, lines[0]


@pytest.mark.parametrize(("override", "expected"), BAD_OVERRIDES, ids=[o for o, _ in BAD_OVERRIDES])
def test_bad_override_exits_2_naming_the_field(override, expected):
    rc, out, err = run_cli("sim", PAPER, "--slots", "2", "--set", override)
    assert_one_clear_line(rc, err, expected)
    assert out == ""


@pytest.mark.parametrize("command", ["sim", "sil"])
def test_the_sil_checks_fields_before_starting_any_process(tmp_path, command):
    rc, _, err = run_cli(command, PAPER, "--out", str(tmp_path / "x"),
                         "--set", "sil.vehicles=[{uav: 2, mavlink: 'udpin:h:1'}, {uav: 2, mavlink: 'udpin:h:2'}]")
    assert_one_clear_line(rc, err, "listed twice")
    assert not (tmp_path / "x" / "logs").exists()


def test_a_wall_clock_endpoint_needs_realtime(tmp_path):
    rc, _, err = run_cli("sil", PAPER, "--out", str(tmp_path / "x"),
                         "--set", "sil.vehicles=[{uav: 2, mavlink: 'udpin:127.0.0.1:14550'}]")
    assert rc == 2 and "sil.vehicles[0]" in err and "--realtime" in err and "Traceback" not in err


BAD_FILES = [
    (b"\xff\xfe\x00garbage", "not UTF-8"),
    (b"a: [1, 2", "not valid YAML"),
    (b"- 1\n- 2\n", "top level must be a mapping"),
    (b"a: &x [1]\nb: *x\n", "aliases (*name) are not supported"),
    (b"name: a\nname: b\n", "duplicate key 'name'"),
]


@pytest.mark.parametrize(("content", "expected"), BAD_FILES, ids=[e for _, e in BAD_FILES])
def test_bad_file_exits_2_naming_the_file(tmp_path, content, expected):
    path = tmp_path / "bad.yaml"
    path.write_bytes(content)
    rc, _, err = run_cli("sim", str(path))
    assert_one_clear_line(rc, err, expected)
    assert str(path) in err


def test_missing_file_directory_and_huge_file(tmp_path):
    assert_one_clear_line(*run_cli("sim", str(tmp_path / "nope.yaml"))[::2], "no such file")
    assert_one_clear_line(*run_cli("sim", str(tmp_path))[::2], "is a directory")
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * (2 << 20))
    assert_one_clear_line(*run_cli("sim", str(big))[::2], "larger than")


def test_an_alias_bomb_is_refused_at_once(tmp_path):
    """The billion-laughs document: refused before anything expands it (no hang)."""
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    lines += [f"a{i}: &a{i} [*a{i-1}, *a{i-1}, *a{i-1}, *a{i-1}, *a{i-1}, *a{i-1}, *a{i-1}, *a{i-1}]"
              for i in range(1, 9)]
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(lines) + "\n")
    t0 = time.monotonic()
    rc, _, err = run_cli("sim", str(path), "--set", "slots=2")
    assert_one_clear_line(rc, err, "aliases")
    assert time.monotonic() - t0 < 5


@pytest.mark.parametrize(("argv", "expected"), [
    (["--seed", "-1"], "--seed must be"), (["--slots", "0"], "--slots must be >= 1"),
    (["--slots", "-5"], "--slots must be >= 1")])
def test_bad_options_exit_2(argv, expected):
    assert_one_clear_line(*run_cli("sim", PAPER, *argv)[::2], expected)


def test_the_largest_allowed_ue_count_loads_quickly():
    """20,000 UEs (the bound): the serving-UAV_A search is vectorised, not a hang."""
    from scc.config import load_scenario
    from scc.world import World
    sc = load_scenario(PAPER, ["geometry.ue_count=20000"])
    t0 = time.monotonic()
    w = World.build(sc)
    assert w.n_ue == 20000 and time.monotonic() - t0 < 60


def test_distinct_endpoints_and_the_bounds_themselves_are_accepted():
    sc = load_scenario(PAPER, ["sil.vehicles=[{uav: 2, mavlink: 'udpin:0.0.0.0:14550'}, "
                               "{uav: 3, mavlink: 'udpin:0.0.0.0:14551'}, "
                               "{uav: 4, mavlink: 'tcpin:0.0.0.0:14550'}]",
                               "sil.command_rate_hz=50", "dynamics.slot_s=0.01"])
    assert [v.uav for v in sc.sil.vehicles] == [2, 3, 4]
    assert load_scenario(PAPER, ["dynamics.slot_s=10"]).dynamics.slot_s == 10.0
