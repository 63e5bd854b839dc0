"""The CC's vehicle links: what goes out on cc/tx, one bundle per block, in order, signed per
vehicle, one sequence counter for all, every frame in the tlog."""
from __future__ import annotations

import threading
import time

from pymavlink import mavutil

from cc.links import VehicleLinks, together
from cc.tlog import TlogWriter
from scc.mavlink import setpoints
from scc.mavlink.node import Node
from scc.mavlink.signing import KeyRing, secure
from scc.bus import protocol
from scc.bus.keys import Keys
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
