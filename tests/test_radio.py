"""The radio's forwarding path (link_emulator.radio.Radio) on a recording bus: what a vehicle's
credential can put on its own keys (empty, oversized or garbage datagrams) is refused or carried
per datagram, never breaking the bundle other vehicles' frames travel in, never the radio."""
import argparse

import pytest

from link_emulator.radio import Radio
from scc.bus import protocol
from scc.bus.keys import Keys
from scc.node import Context


class Bus:
    """Records what the radio puts; subscriptions are accepted and never fed."""

    def __init__(self) -> None:
        self.puts = []

    def subscribe_queue(self, key, q=None):
        return q

    def put(self, key, payload, attachment=None) -> None:
        self.puts.append((key, bytes(payload), attachment))


@pytest.fixture
def radio(paper, paper_world):
    ctx = Context("link_emulator", argparse.Namespace(slots=None), paper, paper_world, Keys(), Bus(), 2)
    return Radio(ctx, realtime=False)


def _bundles(radio):
    k = radio.ctx.keys
    return [protocol.LinkBundle.decode(p, k.cc_rx(), radio.ctx.world.n_uav).entries
            for key, p, _ in radio.ctx.bus.puts if key == k.cc_rx()]


@pytest.mark.parametrize("size", [0, 65536, 200_000])
def test_a_datagram_no_link_carries_is_refused_alone(radio, size):
    k = radio.ctx.keys
    radio.handle(k.uav_tx(2), b"\xfd" * 40, None)               # another vehicle's good frames
    radio.handle(k.uav_tx(3), b"\x00" * size, None)              # UAV_A 3's credential, abused
    radio.handle(k.uav_tx(4), b"\xfe" * 30, None)
    radio.to_cc.flush()
    assert radio.model.counts["bad_input"] == 1
    assert radio.model.counts["telemetry_passed"] == 2
    (entries,) = _bundles(radio)
    assert [(j, len(f)) for j, f, _ in entries] == [(2, 40), (4, 30)]


def test_the_largest_datagram_and_garbage_cross_as_they_are(radio):
    """65,535 bytes is what a bundle entry holds; the radio never parses MAVLink, so garbage of
    a carriable size reaches the CC, which counts it (its parser's job)."""
    k = radio.ctx.keys
    radio.handle(k.uav_tx(3), b"\x01" * 65535, None)
    radio.handle(k.uav_tx(5), b"not mavlink at all", None)
    radio.to_cc.flush()
    assert radio.model.counts["bad_input"] == 0
    entries = [e for bundle in _bundles(radio) for e in bundle]
    assert [(j, len(f)) for j, f, _ in entries] == [(3, 65535), (5, 18)]


def test_a_bundle_refuses_an_entry_its_decoder_would(radio):
    with pytest.raises(protocol.ProtocolError, match="65536 bytes"):
        protocol.LinkBundle(((1, b"x" * 65536, None),)).encode()
    with pytest.raises(protocol.ProtocolError, match="0 bytes"):
        protocol.LinkBundle(((1, b"", None),)).encode()
    with pytest.raises(protocol.ProtocolError, match="attachment"):
        protocol.LinkBundle(((1, b"x", b"a" * 256),)).encode()
