"""MAVProxy, driven through its command line (stdin) as a user types, connects to a standalone
vehicle process: it fetches the whole parameter list, reads the version, sets a parameter,
sets the mode and arms; on the ground, ``signing setup PASSPHRASE`` installs the vehicle's key
(SETUP_SIGNING: refused while armed, so it disarms first): its signed commands are accepted,
unsigned ones refused; then, signed, (ArduCopter) it takes off and flies ``velocity 1 0 0``
(type_mask 0x0FC7: FORCE_SET with the acceleration ignored, which ArduCopter flies), loads its
system_time module (SYSTEM_TIME + TIMESYNC: the vehicle keeps going), and its ``link`` shows
0 % loss. Both
flavours."""
from __future__ import annotations

import queue
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.interop import free_udp_port, standalone_vehicle
from uav_sim.params import ParamTable, SPECS

MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
pytestmark = pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy is not installed")


class MavProxy:
    """A MAVProxy process: ``send`` a command line, ``expect`` a line of its output."""

    def __init__(self, port: int, state_dir: Path) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, str(MAVPROXY), f"--master=udpin:127.0.0.1:{port}",
             f"--state-basedir={state_dir}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line)

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout: float = 20.0) -> re.Match:
        """The first line (from now on) matching ``pattern``; fails showing the output."""
        deadline = time.monotonic() + timeout
        rx = re.compile(pattern)
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            self.seen.append(line)
            match = rx.search(line)
            if match:
                return match
        raise AssertionError(f"MAVProxy never printed {pattern!r}; output:\n{''.join(self.seen[-60:])}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)


PASSPHRASE = "a MAVProxy user's passphrase"


def signing_setup(mp: MavProxy, mode_command: str) -> None:
    """``signing setup`` is refused while armed (ArduPilot's rule), taken once disarmed; then
    signed commands are answered and, with MAVProxy's signing disabled, an unsigned disarm is
    refused: no ACK before the next signed command's, and the vehicle stays armed."""
    mp.send("module load signing")
    mp.send(f"signing setup {PASSPHRASE}")
    mp.expect(r"Won't setup signing when armed")
    mp.send("disarm")
    mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED")
    mp.send(f"signing setup {PASSPHRASE}")
    mp.expect(r"Setup signing key")
    mp.send("arm throttle")
    mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED")
    mp.send("signing disable")
    mp.expect(r"Disabled signing")
    start = len(mp.seen)
    mp.send("disarm")                # its ACK, were it accepted, would come before the next one's
    mp.send(f"signing key {PASSPHRASE}")
    mp.send(mode_command)
    mp.expect(r"DO_SET_MODE: ACCEPTED")
    assert not any("COMPONENT_ARM_DISARM" in line for line in mp.seen[start:]), mp.seen[start:]
    mp.send("status HEARTBEAT")
    heartbeat = mp.expect(r"HEARTBEAT \{type : 2, autopilot : (\d+), base_mode : (\d+)")
    assert int(heartbeat.group(2)) & 128                 # the unsigned disarm did nothing


#: MAVProxy's ``mode NAME`` works for ArduPilot; for PX4 this MAVProxy hands pymavlink's px4_map
#: tuple to set_mode ("required argument is not a float"), so a PX4 user sends DO_SET_MODE
#: with the cmdlong module: base mode CUSTOM_MODE_ENABLED, main mode 3 (POSCTL).
MODE_COMMANDS = {"ardupilot": "mode GUIDED", "px4": "long DO_SET_MODE 1 3 0"}


def fly_velocity_command(mp: MavProxy) -> None:
    """``takeoff 3``, then ``velocity 1 0 0`` in the air: the vehicle flies north at 1 m/s."""
    mp.send("takeoff 3")
    mp.expect(r"NAV_TAKEOFF: ACCEPTED")
    time.sleep(1.5)                                  # airborne (WPNAV_SPEED_UP 2.5 m/s)
    mp.send("velocity 1 0 0")
    time.sleep(2.0)                                  # the inner loop reaches 1 m/s
    for _ in range(6):                               # a loaded machine: MAVProxy's last sample
        mp.send("status LOCAL_POSITION_NED")         # may be older; wait for the steady state
        lpn = mp.expect(r"LOCAL_POSITION_NED \{.*?z : (-?[\d.]+), vx : (-?[\d.]+), vy : (-?[\d.]+)")
        if abs(float(lpn.group(2)) - 1.0) <= 0.2:
            break
        time.sleep(0.5)
    assert float(lpn.group(1)) < -1.0, "not airborne"
    assert float(lpn.group(2)) == pytest.approx(1.0, abs=0.2) and abs(float(lpn.group(3))) < 0.2


@pytest.mark.parametrize(("flavour", "mode", "timeout_param"),
                         [("ardupilot", "GUIDED", "GUID_TIMEOUT"), ("px4", "POSCTL", "COM_OF_LOSS_T")])
def test_mavproxy_drives_the_vehicle(tmp_path, flavour, mode, timeout_param):
    count = len(ParamTable(flavour, {s.key: 0.0 for s in SPECS}))
    port = free_udp_port()
    with standalone_vehicle(flavour, port) as vehicle:
        mp = MavProxy(port, tmp_path)
        try:
            mp.expect(r"online system 3")
            received = mp.expect(r"Received (\d+) parameters", timeout=15)
            assert int(received.group(1)) == count
            sysid = "SYSID_THISMAV" if flavour == "ardupilot" else "MAV_SYS_ID"
            mp.send(f"param show {sysid}")
            mp.expect(rf"{sysid}\s+3(\.0+)?\b")
            mp.send(f"param set {timeout_param} 2.5")
            time.sleep(1.0)
            mp.send(f"param fetch {timeout_param}")
            mp.expect(rf"{timeout_param} = 2\.5")
            mp.send("version")
            time.sleep(1.0)
            mp.send("status AUTOPILOT_VERSION")
            mp.expect(r"AUTOPILOT_VERSION \{capabilities : \d+, flight_sw_version : [1-9]\d*")
            mp.send(MODE_COMMANDS[flavour])
            mp.expect(r"DO_SET_MODE: ACCEPTED")
            mp.expect(rf"Mode {mode}")
            mp.send("arm throttle")
            mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED")
            mp.expect(r"ARMED")
            signing_setup(mp, MODE_COMMANDS[flavour])   # on the ground: disarming must be legal
            if flavour == "ardupilot":
                fly_velocity_command(mp)
            mp.send("module load system_time")   # SYSTEM_TIME and TIMESYNC from the GCS
            time.sleep(2.0)
            mp.send("status HEARTBEAT")
            heartbeat = mp.expect(r"HEARTBEAT \{type : 2, autopilot : (\d+), base_mode : (\d+)")
            assert int(heartbeat.group(2)) & 128       # still armed, still talking
            mp.send("link")
            link = mp.expect(r"link \S+ OK \((\d+) packets.*?(\d+) lost, ([\d.]+)% loss")
            assert int(link.group(1)) > 20 and int(link.group(2)) == 0 and float(link.group(3)) == 0.0
            assert vehicle.poll() is None
        finally:
            mp.stop()
