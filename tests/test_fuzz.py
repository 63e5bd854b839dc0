"""Property-based fuzzing (Hypothesis) of everything that takes input from outside a process:
the Zenoh payload decoders, MAVLink parsing on a (signed) link, the autopilot and the payload
fed arbitrary MAVLink, and the scenario loader. Random and mutated inputs: the only way out
is the documented error (ProtocolError, ConfigError) or a clean drop, never another exception."""
from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scc.config import ConfigError, load_scenario, scenario_to_dict
from scc.mavlink import commands, heartbeat, setpoints, signing, statustext
from scc.mavlink.node import Node
from scc.mavlink.zenoh import MavZenoh
from scc.bus import protocol
from scc.bus import lockstep
from tests.conftest import CONFIGS

FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=False)
    | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=8), inner, max_size=6),
    max_leaves=30)


def _valid_payloads() -> list[bytes]:
    return [protocol.Tick(3, 2).encode(), protocol.Csi(3, np.ones(8)).encode(),
            protocol.Alloc(3, ((1, 0, 120.0), (1, 1, 80.5))).encode(),
            protocol.SlotDone(3, {"sense_delivered": 3}).encode(),
            protocol.Truth(3, np.arange(6.0)).encode(), protocol.UeErrors(3, np.ones(15)).encode(),
            protocol.EvalSummary(3, 1.5, 2.0, 45).encode(), protocol.encode_counters({"a": 1}),
            protocol.ReportParts(((0, b"\xfd" * 30), (2, b"\xfd" * 12))).encode(),
            protocol.LinkBundle(((3, b"\xfd" * 20, b"\x01" * 8), (1, b"\xfd" * 9, None))).encode(),
            lockstep.SlotSteps(3, ((0, ((1, b"\xfd" * 9, None),)), (1, ()), (2, ((3, b"\xfd" * 4, None),)))).encode(),
            lockstep.VehicleSteps(3, (b"\xfd" * 9, 1, 2, b"\xfd" * 3)).encode()]


DECODERS = [
    lambda d: protocol.Tick.decode(d, "k"),
    lambda d: protocol.Csi.decode(d, "k", 8),
    lambda d: protocol.Alloc.decode(d, "k", 8, 2000.0),
    lambda d: protocol.SlotDone.decode(d, "k"),
    lambda d: protocol.Truth.decode(d, "k"),
    lambda d: protocol.UeErrors.decode(d, "k", 15),
    lambda d: protocol.EvalSummary.decode(d, "k"),
    lambda d: protocol.decode_counters(d, "k"),
    lambda d: protocol.decode_slot_attachment(d, "k"),
    lambda d: protocol.ReportParts.decode(d, "k"),
    lambda d: protocol.LinkBundle.decode(d, "k", 8),
    lambda d: lockstep.decode_clock(d, "k", 8),
    lambda d: lockstep.VehicleSteps.decode(d, "k"),
    lambda d: protocol.json_object(d, "k"),
]


def _mutate(data: bytes, flips: list[tuple[int, int]], cut: int) -> bytes:
    buf = bytearray(data)
    for pos, val in flips:
        if buf:
            buf[pos % len(buf)] = val
    return bytes(buf[: max(0, len(buf) - cut)])


@FUZZ
@given(data=st.binary(max_size=400) | json_values.map(lambda v: json.dumps(v).encode()),
       which=st.integers(0, len(DECODERS) - 1))
def test_payload_decoders_raise_only_protocol_errors(data, which):
    try:
        DECODERS[which](data)
    except protocol.ProtocolError:
        pass


@FUZZ
@given(which=st.integers(0, len(DECODERS) - 1), base=st.integers(0, len(_valid_payloads()) - 1),
       flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=6),
       cut=st.integers(0, 8))
def test_mutated_valid_payloads_raise_only_protocol_errors(which, base, flips, cut):
    data = _mutate(_valid_payloads()[base], flips, cut)
    try:
        DECODERS[which](data)
    except protocol.ProtocolError:
        pass


def _frames() -> list[bytes]:
    node = Node(3, 1)
    sends = [lambda mav: heartbeat.send_heartbeat(mav, 0, 4, 3),
             lambda mav: setpoints.send_accel_target(mav, 3, 1000, 0.5, -0.5),
             lambda mav: statustext.send_statustext(mav, 4, "x" * 120),
             lambda mav: commands.send_arm(mav, 3, True)]
    out = []
    for send in sends:
        send(node.mav)
        out.append(node.take_bytes())
    return out


@FUZZ
@given(base=st.integers(0, 3), flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)),
                                             max_size=8),
       cut=st.integers(0, 20), junk=st.binary(max_size=64), signed=st.booleans())
def test_mavlink_links_drop_garbage_without_raising(base, flips, cut, junk, signed):
    link = MavZenoh(lambda frames, attachment: None, "fuzz", source_system=255, source_component=190)
    if signed:
        signing.secure(link.mav, signing.key_of("fuzzing passphrase"))
    frame = _mutate(_frames()[base], flips, cut)
    for data in (frame, junk + frame, frame + junk, junk):
        msgs = link.messages(data)
        assert all(m.get_type() != "BAD_DATA" for m in msgs)
    stream = Node(255, 190, datagram=False)
    for data in (junk, frame, junk + frame):
        assert all(m.get_type() != "BAD_DATA" for m in stream.parse(data))


@FUZZ
@given(doc=st.dictionaries(st.sampled_from(["name", "slots", "seed", "geometry", "radio", "scheme",
                                            "sil", "faults", "dynamics", "bogus"]),
                           json_values, max_size=6))
def test_config_loader_raises_only_config_errors(tmp_path_factory, doc):
    base = scenario_to_dict(load_scenario(CONFIGS / "paper.yaml"))
    base.update(doc)
    path = tmp_path_factory.mktemp("cfg") / "c.yaml"
    path.write_text(json.dumps(base))
    try:
        load_scenario(path)
    except ConfigError:
        pass


@FUZZ
@given(raw=st.binary(max_size=300))
def test_config_loader_on_arbitrary_bytes(tmp_path_factory, raw):
    path = tmp_path_factory.mktemp("raw") / "c.yaml"
    path.write_bytes(raw)
    with pytest.raises(ConfigError):
        load_scenario(path)


def test_truth_codec_round_trip_is_exact():
    x = np.array([1e-300, -2.5, np.pi, 1e300, -0.0, 7.0])
    back = protocol.Truth.decode(protocol.Truth(5, x).encode(), "k")
    assert back.slot == 5 and np.array_equal(back.x, x)
    with pytest.raises(protocol.ProtocolError):
        protocol.Truth.decode(struct.pack("<q6d", 1, *([np.nan] * 6)), "k")


def test_report_parts_round_trip_and_every_malformed_shape_refused():
    parts = ((2, b"\xfd" + bytes(range(40))), (0, b"\xfd\x01"), (1, b"\xfd" * 300))
    assert protocol.ReportParts.decode(protocol.ReportParts(parts).encode(), "k").parts == parts
    good = protocol.ReportParts(parts[:1]).encode()
    bad = {
        "empty": b"",
        "truncated header": good[:2],
        "truncated part": good[:-1],
        "trailing byte": good + b"\x00",
        "link 3": struct.pack("<BH", 3, 1) + b"x",
        "link repeated": protocol.ReportParts(((1, b"a"), (1, b"b"))).encode(),
        "zero length": struct.pack("<BH", 0, 0),
        "too long": struct.pack("<BH", 0, protocol.MAX_PART_BYTES + 1) + bytes(protocol.MAX_PART_BYTES + 1),
    }
    for what, data in bad.items():
        with pytest.raises(protocol.ProtocolError):
            protocol.ReportParts.decode(data, what)


def test_link_bundle_round_trip_and_every_malformed_shape_refused():
    entries = ((7, b"\xfd" + bytes(range(60)), protocol.slot_attachment(12)), (1, b"\xfd\x01", None),
               (7, b"\xfd" * 65_535, None))
    back = protocol.LinkBundle.decode(protocol.LinkBundle(entries).encode(), "k", 7)
    assert back.entries == entries                       # order, vehicle, frames and attachment kept
    one = protocol.LinkBundle(entries[1:2]).encode()
    assert one == struct.pack("<HHB", 1, 2, 0) + b"\xfd\x01"
    bad = {
        "empty": (b"", "empty bundle"),
        "truncated header": (one[:4], "truncated entry header"),
        "truncated frames": (one[:-1], "1 bytes left"),
        "trailing byte": (one + b"\x00", "truncated entry header at byte 7"),
        "vehicle 0": (struct.pack("<HHB", 0, 1, 0) + b"x", "UAV_A 0"),
        "vehicle past the fleet": (struct.pack("<HHB", 8, 1, 0) + b"x", "UAV_A 8, the scenario has 1..7"),
        "no frames": (struct.pack("<HHB", 2, 0, 0), "0 bytes of frames"),
        "attachment past the end": (struct.pack("<HHB", 2, 1, 9) + b"x" * 5, "9 of attachment"),
    }
    for what, (data, says) in bad.items():
        with pytest.raises(protocol.ProtocolError, match=says):
            protocol.LinkBundle.decode(data, what, 7)
    # a datagram past u16 is not encoded short: refused with a ProtocolError, as the decoder would
    with pytest.raises(protocol.ProtocolError, match="65536 bytes"):
        protocol.LinkBundle(((1, bytes(65_536), None),)).encode()
