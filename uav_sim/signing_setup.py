"""SETUP_SIGNING (256): a ground station installs the vehicle's MAVLink 2 signing key, as
MAVProxy's ``signing setup PASSPHRASE`` and QGroundControl's signing page do
(https://mavlink.io/en/guide/message_signing.html, "Handling SETUP_SIGNING").

ArduPilot's rules (``GCS_MAVLINK::handle_setup_signing`` / ``load_signing_key``,
libraries/GCS_MAVLink/GCS_Signing.cpp), which PX4's message-signing page states alike:

* refused while armed, with the STATUSTEXT ``ERROR: Won't setup signing when armed``;
* otherwise the key is stored and active at once on the autopilot's link: it signs what it
  sends and accepts only validly signed, fresh frames; its signing clock starts one minute past
  the message's ``initial_timestamp`` (ArduPilot's guard against replays of frames recorded
  before a restart);
* an all-zero key with ``initial_timestamp`` 0 turns signing off;
* the message itself passes the link's own check first: over an unsigned link anyone may send
  it (no key installed yet), over a signed one only a validly signed one reaches here (an
  unsigned or wrongly signed SETUP_SIGNING is refused by the parser and counted there), so a
  key is changed or removed only by who holds the current one.

ArduPilot sends no reply to SETUP_SIGNING (it is a message, not a command); neither does this.
"""
from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.mavlink.ids import Message
from scc.mavlink.signing import secure, unsecure

from .component import Component
from .modes import ModeMachine

M = mavlink2
NEW_KEY_AHEAD = 60 * 100_000          # 1 minute in 10 us units (ArduPilot's load_signing_key)
ARMED_TEXT = "ERROR: Won't setup signing when armed"


def _blank(msg: Message) -> bool:
    """All-zero key and zero timestamp: signing off (the message's definition)."""
    return msg.initial_timestamp == 0 and not any(msg.secret_key)


class SigningSetup:
    """The autopilot's answer to SETUP_SIGNING: install, replace or remove its key."""

    def __init__(self, core: Component, modes: ModeMachine) -> None:
        self.core, self.modes = core, modes

    def on_setup_signing(self, msg: Message, now: float, wall: float) -> None:
        core = self.core
        if self.modes.armed:
            core.count("signing_refused")
            core.text(M.MAV_SEVERITY_ERROR, ARMED_TEXT, "signing_refused", wall)
            return
        if _blank(msg):
            unsecure(core.mav)
            return
        secure(core.mav, bytes(msg.secret_key), core.mav.signing.link_id,
               timestamp=msg.initial_timestamp + NEW_KEY_AHEAD)
