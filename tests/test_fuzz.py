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
            protocol.Truth(3, np.arange(6.0)).encode(), protocol.UeErrors(3, np.ones(15), np.ones(8)).encode(),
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
    lambda d: protocol.UeErrors.decode(d, "k", 15, 8),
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


# --- the bounds themselves (each a protection a mutation once removed unnoticed) ------------------

def test_a_number_json_reads_as_infinite_is_refused():
    """``1e400`` is valid JSON that Python reads as inf (no NaN/Infinity literal needed): every
    float field refuses it, and a finite neighbour passes."""
    cases = [
        (lambda g: protocol.Csi.decode(b'{"slot": 1, "gain": [1.0, %s, 1.0]}' % g, "k", 3), "gain"),
        (lambda g: protocol.Alloc.decode(b'{"slot": 1, "links": [[1, 0, %s]]}' % g, "k", 2, 1e308),
         "theta"),
        (lambda g: protocol.EvalSummary.decode(
            b'{"slots": 1, "max_position_error": %s, "sum_err2": 1, "err_count": 1}' % g, "k"),
         "max_position_error"),
        (lambda g: protocol.EvalSummary.decode(
            b'{"slots": 1, "max_position_error": 1, "sum_err2": %s, "err_count": 1}' % g, "k"),
         "sum_err2"),
    ]
    assert json.loads("1e400") == float("inf")
    for decode, field in cases:
        decode(b"1e300")
        for text in (b"1e400", b"-1e400"):
            with pytest.raises(protocol.ProtocolError, match=f"{field} must be a finite number"):
                decode(text)


def test_an_allocation_names_uav_a_1_to_n_and_links_0_to_2():
    """j is 1-based (docs/sil.md: UAV_A indices are 1-based on the wire), k is 0..2."""
    def alloc(j, k):
        return protocol.Alloc.decode(b'{"slot": 4, "links": [[%d, %d, 10.5]]}' % (j, k), "link/alloc", 8,
                                     2000.0)
    assert alloc(1, 0).links == ((1, 0, 10.5),) and alloc(8, 2).links == ((8, 2, 10.5),)
    for j, k, says in ((0, 0, r"j must be an integer in \[1, 8\], got 0"), (9, 0, "got 9"),
                       (-1, 1, "got -1"), (1, 3, r"k must be an integer in \[0, 2\], got 3"),
                       (1, -1, "got -1")):
        with pytest.raises(protocol.ProtocolError, match=says):
            alloc(j, k)


def test_slot_numbers_past_2_40_are_refused_everywhere():
    """A slot is an int64 on the wire, but anything past 2^40 (35,000 years of 1 s slots) is
    garbage: every decoder that reads a slot refuses 2^40 + 1 and 2^63 - 1, and takes 2^40."""
    big, top, ok = 2**40 + 1, 2**63 - 1, 2**40
    decoders = {
        "tick": lambda t: protocol.Tick.decode(b'{"slot": %d, "final": false}' % t, "k"),
        "csi": lambda t: protocol.Csi.decode(b'{"slot": %d, "gain": [1.0]}' % t, "k", 1),
        "alloc": lambda t: protocol.Alloc.decode(b'{"slot": %d, "links": []}' % t, "k", 1, 10.0),
        "slot done": lambda t: protocol.SlotDone.decode(b'{"slot": %d, "counts": {}}' % t, "k"),
        "attachment": lambda t: protocol.decode_slot_attachment(struct.pack("<q", t), "k"),
        "truth": lambda t: protocol.Truth.decode(struct.pack("<q6d", t, *range(6)), "k"),
        "ue errors": lambda t: protocol.UeErrors.decode(struct.pack("<q3d", t, 1.0, 2.0, 3.0), "k", 2, 1),
    }
    for decode in decoders.values():
        decode(ok)
    accepted = [(what, t) for what, decode in decoders.items() for t in (big, top)
                if not _refuses(decode, t, "slot must be an integer")]
    assert accepted == []


def _refuses(decode, value, says: str) -> bool:
    try:
        decode(value)
    except protocol.ProtocolError as err:
        return says in str(err)
    return False
