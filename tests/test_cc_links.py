"""The CC's vehicle links: what goes out on cc/tx, one bundle per block, in order, signed per
vehicle, one sequence counter for all, every frame in the tlog."""
from __future__ import annotations

import struct
import threading
import time
from types import SimpleNamespace

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from cc.fleet import Fleet
from cc.flight_plan import FlightPlan
from cc.gcs import GcsOutput
from cc.links import VehicleLinks, together
from cc.service import ControlCentre
from cc.tlog import TlogWriter
from scc.mavlink import heartbeat, setpoints
from scc.mavlink.geodesy import Origin
from scc.mavlink.node import Node
from scc.mavlink.signing import KeyRing, secure
from scc.bus import protocol
from scc.bus.keys import Keys
from tests.interop import free_udp_port
from tests.test_mavlink import receiver, sent

K = Keys("t")


class RecordingBus:
    """Stands in for the Zenoh bus: records what is put, in order (with the putting thread)."""

    def __init__(self) -> None:
        self.puts: list[tuple[str, bytes, str]] = []

    def put(self, key: str, payload: bytes, attachment: bytes | None = None) -> None:
        assert attachment is None, "the bundle carries the attachments"
        self.puts.append((key, bytes(payload), threading.current_thread().name))


def bundles(bus: RecordingBus) -> list[tuple]:
    assert {key for key, _, _ in bus.puts} == {K.cc_tx()}
    return [protocol.LinkBundle.decode(data, "cc/tx", 9).entries for _, data, _ in bus.puts]


def target(x: float):
    return lambda mav: setpoints.send_accel_target(mav, 1, 0, x, 0.0)


def make(tmp_path, ring=None):
    bus = RecordingBus()
    tlog = TlogWriter(tmp_path / "cc.tlog")
    return bus, tlog, VehicleLinks(bus, K, range(1, 10), tlog, ring)


def test_a_send_outside_a_block_is_a_bundle_of_its_own(tmp_path):
    bus, _, links = make(tmp_path)
    links.send(4, target(0.5), attachment=protocol.slot_attachment(3))
    links.send(2, target(0.25))
    (first,), (second,) = bundles(bus)
    assert first[0] == 4 and first[2] == protocol.slot_attachment(3)
    assert second[0] == 2 and second[2] is None
    msgs = [receiver().feed(entry[1])[0] for entry in (first, second)]
    assert [m.afx for m in msgs] == [0.5, 0.25]
    assert [m.get_seq() for m in msgs] == [0, 1]           # one counter over every link


def test_a_block_sends_one_bundle_in_order_at_its_end(tmp_path):
    bus, tlog, links = make(tmp_path)
    with links.bundle():
        links.send(3, target(0.1))
        with links.bundle():                                 # nested: the outer one's
            links.send(1, together(target(0.2), target(0.3)), attachment=b"\x01" * 8)
        (station,) = receiver().feed(sent(Node(255, 230), setpoints.send_accel_target, 1, 0, 0.4, 0.0))
        links.forward(9, station)                            # a ground station's, as it sent it
        assert bus.puts == []                                # nothing before the block ends
    (entries,) = bundles(bus)
    assert [(j, att) for j, _, att in entries] == [(3, None), (1, b"\x01" * 8), (9, None)]
    assert [len(receiver().feed(frames)) for _, frames, _ in entries] == [1, 2, 1]
    tlog.close()
    logged = mavutil.mavlink_connection(str(tmp_path / "cc.tlog"))
    afx = []
    while (m := logged.recv_match(type="SET_POSITION_TARGET_LOCAL_NED")) is not None:
        afx.append(round(m.afx, 3))
    assert afx == [0.1, 0.2, 0.3]                            # what the CC packed; not the forward


def test_a_send_from_another_thread_waits_for_the_open_block(tmp_path):
    bus, _, links = make(tmp_path)
    entered = threading.Event()

    def other() -> None:
        entered.wait()
        links.send(5, target(0.9))

    t = threading.Thread(target=other, name="other")
    t.start()
    with links.bundle():
        links.send(6, target(0.1))
        entered.set()
        time.sleep(0.2)                                      # the other thread tries meanwhile
        links.send(7, target(0.2))
    t.join()
    assert [[j for j, _, _ in e] for e in bundles(bus)] == [[6, 7], [5]]
    assert [thread for _, _, thread in bus.puts] == ["MainThread", "other"]


def test_every_link_signs_with_its_own_vehicles_key(tmp_path):
    ring = KeyRing.generate(range(1, 10))
    bus, _, links = make(tmp_path, ring)
    with links.bundle():
        links.send(2, target(0.1))
        links.send(8, target(0.2))
    for j, frames, _ in bundles(bus)[0]:
        own, other = receiver(), receiver()
        secure(own.mav, ring.key(j))
        secure(other.mav, ring.key(10 - j))
        assert len(own.feed(frames)) == 1 and other.feed(frames) == []
        assert other.counters["bad_signature"] == 1 and other.counters["bad_crc"] == 0


def test_each_send_carries_its_own_frames_once(tmp_path):
    """The link's outbox is emptied by every send: a frame is never sent (or logged) twice."""
    bus, tlog, links = make(tmp_path)
    links.send(2, target(0.1))
    links.send(2, together(target(0.2), target(0.3)))
    entries = [entry for bundle in bundles(bus) for entry in bundle]
    assert [[round(m.afx, 3) for m in receiver().feed(frames)] for _, frames, _ in entries] == [
        [0.1], [0.2, 0.3]]
    tlog.close()
    logged = mavutil.mavlink_connection(str(tmp_path / "cc.tlog"))
    seqs = []
    while (m := logged.recv_match(type="SET_POSITION_TARGET_LOCAL_NED")) is not None:
        seqs.append(m.get_seq())
    assert seqs == [0, 1, 2]


def _tlog_records(data: bytes) -> list[tuple[int, bytes]]:
    """(time, frame) of every record, walked by the .tlog format alone (pymavlink's mavlogfile,
    read by mavlogdump.py): an 8-byte big-endian time in microseconds since the epoch, then one
    MAVLink 2 frame (10-byte header + payload + 2 CRC bytes, + 13 of signature if signed)."""
    out, i = [], 0
    while i < len(data):
        (usec,) = struct.unpack_from(">Q", data, i)
        stx, length, incompat = data[i + 8:i + 11]
        assert stx == 0xFD, f"record at byte {i}: no MAVLink 2 frame after its 8-byte time"
        end = i + 8 + 12 + length + (13 if incompat & 0x01 else 0)
        out.append((usec, data[i + 8:end]))
        i = end
    return out


def test_tlog_records_are_big_endian_microseconds_then_one_frame(tmp_path):
    """What the CC sends and receives is logged with the wall time of the epoch in us (link id
    0 in the two low bits), read the same by pymavlink."""
    bus, tlog, links = make(tmp_path)
    before = time.time()
    links.send(4, target(0.5))
    links.send(2, together(target(0.25), target(0.125)))
    links.receive(3, sent(Node(3, 1), setpoints.send_accel_target, 255, 0, 1.0, 0.0))
    after = time.time()
    tlog.close()
    records = _tlog_records((tmp_path / "cc.tlog").read_bytes())
    assert len(records) == 4
    for usec, frame in records:
        assert (int(before * 1e6) & ~3) <= usec <= after * 1e6 and usec & 3 == 0, usec
        assert len(receiver().feed(frame)) == 1
    log = mavutil.mavlink_connection(str(tmp_path / "cc.tlog"))
    stamps = []
    while (m := log.recv_match(type="SET_POSITION_TARGET_LOCAL_NED")) is not None:
        stamps.append(m._timestamp)
    assert stamps == pytest.approx([usec / 1e6 for usec, _ in records], abs=1e-6)


def test_a_ground_stations_frame_goes_to_the_vehicles_of_its_system_id(tmp_path):
    """A real ground station (pymavlink, over UDP) on the CC's --gcs output: its frames go, as
    MAVProxy routes them, to every link whose vehicle has the frame's target_system (0: all),
    never by the link's index. Links 1-4 fly system ids 3, 1, 3, 9 (two SITLs alike on 1 and 3)."""
    bus, _, links = make(tmp_path)
    fleet = Fleet(4, FlightPlan(Origin(0.0, 0.0, 0.0), [(0, 0), (10, 0), (20, 0), (30, 0)], 50.0, 1.0),
                  lost_s=30.0)
    for j, sysid in {1: 3, 2: 1, 3: 3, 4: 9}.items():
        beat = sent(Node(sysid, 1), heartbeat.send_heartbeat, 0, 0, M.MAV_STATE_ACTIVE,
                    M.MAV_AUTOPILOT_ARDUPILOTMEGA)
        fleet.on_message(j, receiver().feed(beat)[0], 0.0)
    cc = SimpleNamespace(links=links, fleet=fleet)
    port = free_udp_port()
    station = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=250,
                                         source_component=190)
    out = GcsOutput(f"udpout:127.0.0.1:{port}",
                    lambda frame, target_system: ControlCentre.from_gcs(cc, frame, target_system))
    try:
        out.heartbeat()                                  # the station learns where the CC is
        assert station.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None
        targets = {1: 3, 2: 1, 3: 0, 4: 9, 5: 7}         # param1 -> target_system
        for n, system in targets.items():
            station.mav.command_long_send(system, 1, M.MAV_CMD_DO_SET_MODE, 0, n, 0, 0, 0, 0, 0, 0)
        deadline = time.monotonic() + 5
        while len(bus.puts) < 4 and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.2)
    finally:
        station.close()
    reached: dict[int, list[int]] = {}
    for entries in bundles(bus):
        for j, frames, _ in entries:
            (msg,) = receiver().feed(frames)
            reached.setdefault(int(msg.param1), []).append(j)
    assert reached == {1: [1, 3], 2: [2], 3: [1, 2, 3, 4], 4: [4]}   # system 7: no vehicle
