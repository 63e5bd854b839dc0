"""The autopilot's parameter table and the MAVLink parameter protocol over it.

Parameters are named as the flavour's autopilot names the same setting (ArduCopter / PX4);
where the autopilot has no such parameter the name starts with ``SCC_``. One table
(:data:`SPECS`) lists every parameter once, with both names, its MAVLink type, unit scale and
range; the autopilot reads values by key (``params["failsafe_timeout_s"]``) in SI units.

Protocol (https://mavlink.io/en/services/parameter.html): PARAM_REQUEST_LIST streams every
PARAM_VALUE with ``param_count`` and ``param_index``; PARAM_REQUEST_READ by name
(``param_index`` = -1) or by index answers one PARAM_VALUE; PARAM_SET of a known name with a
value in range (and of the parameter's type) sets it and answers the new PARAM_VALUE, like
ArduPilot and PX4; an unknown name or an index out of range gets no answer (the MAVLink
param protocol: "the component does not respond") and is counted; a value out of range or
not finite is refused: the current value is answered and a STATUSTEXT says why.

Value encoding (AUTOPILOT_VERSION capability bits): ArduPilot sends integers C-cast to float
(PARAM_ENCODE_C_CAST), PX4 copies their bytes into the float field
(PARAM_ENCODE_BYTEWISE); MAVProxy and MAVSDK decode both that way.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Mapping

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32
INT8 = mavlink2.MAV_PARAM_TYPE_INT8
INT16 = mavlink2.MAV_PARAM_TYPE_INT16
INT32 = mavlink2.MAV_PARAM_TYPE_INT32
_INT_TYPES = (INT8, INT16, INT32)
_INT_RANGE = {INT8: (-2**7, 2**7 - 1), INT16: (-2**15, 2**15 - 1), INT32: (-2**31, 2**31 - 1)}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its key in the code, its name per flavour, type, unit scale and range.

    ``scale`` converts the SI value the code uses into the parameter's unit (e.g. 100 for a
    speed the autopilot keeps in cm/s). ``low``/``high`` bound the parameter's value (in its
    unit). ``names`` maps flavour name to parameter name.
    """

    key: str
    names: Mapping[str, str]
    type: int
    low: float
    high: float
    scale: float = 1.0
    doc: str = ""
    choices: Mapping[str, frozenset[int]] | None = None


def _spec(key: str, ardupilot: str | None, px4: str | None, ptype: int, low: float, high: float,
          scale: float = 1.0, doc: str = "",
          choices: Mapping[str, frozenset[int]] | None = None) -> ParamSpec:
    """One row of the table; a flavour whose autopilot has no such parameter gets None."""
    names = {f: n for f, n in (("ardupilot", ardupilot), ("px4", px4)) if n is not None}
    return ParamSpec(key, names, ptype, low, high, scale, doc, choices)


#: SCC_FS_ACT (ArduPilot flavour): 0 stop in GUIDED (ArduCopter's own guided timeout),
#: 1 BRAKE, 2 LOITER, 3 LAND.
ARDUPILOT_FS_ACTIONS = {0: "GUIDED", 1: "BRAKE", 2: "LOITER", 3: "LAND"}
#: COM_OBL_RC_ACT (PX4): 0 Position, 1 Altitude, 3 Return, 4 Land, 5 Hold.
PX4_FS_ACTIONS = {0: "POSCTL", 1: "ALTCTL", 3: "RTL", 4: "LAND", 5: "LOITER"}


#: Every parameter of the simulated autopilot (values in SI units in the code).
SPECS: tuple[ParamSpec, ...] = (
    _spec("sysid", "SYSID_THISMAV", "MAV_SYS_ID", INT16, 1, 254,
          doc="own MAVLink system id (read at boot, as both autopilots do)"),
    _spec("gcs_sysid", "SYSID_MYGCS", "SCC_GCS_SYSID", INT16, 1, 255,
          doc="the ground station's system id"),
    _spec("gcs_enforce", "SYSID_ENFORCE", "SCC_GCS_ENFORCE", INT8, 0, 1,
          doc="1: accept commands only from the GCS system id; 0: from any system"),
    _spec("failsafe_timeout_s", "GUID_TIMEOUT", "COM_OF_LOSS_T", REAL32, 0.1, 60.0,
          doc="setpoint-loss timeout (s)"),
    _spec("failsafe_action", "SCC_FS_ACT", "COM_OBL_RC_ACT", INT8, 0, 5,
          doc="setpoint-loss action (values per flavour, see docs/mavlink.md)",
          choices={"ardupilot": frozenset(ARDUPILOT_FS_ACTIONS), "px4": frozenset(PX4_FS_ACTIONS)}),
    _spec("accel_limit_mps2", "WPNAV_ACCEL", "MPC_ACC_HOR_MAX", REAL32, 0.01, 1e5, 100.0,
          doc="horizontal acceleration limit (ArduPilot cm/s^2, PX4 m/s^2)"),
    _spec("speed_limit_mps", "WPNAV_SPEED", "MPC_XY_VEL_MAX", REAL32, 0.1, 1e4, 100.0,
          doc="horizontal speed limit of position targets (ArduPilot cm/s, PX4 m/s)"),
    _spec("climb_mps", "WPNAV_SPEED_UP", "MPC_TKO_SPEED", REAL32, 0.1, 1e4, 100.0,
          doc="climb speed of take-off and height changes (ArduPilot cm/s, PX4 m/s)"),
    _spec("descent_mps", "WPNAV_SPEED_DN", "MPC_Z_VEL_MAX_DN", REAL32, 0.1, 1e4, 100.0,
          doc="descent speed (ArduPilot cm/s, PX4 m/s)"),
    _spec("land_mps", "LAND_SPEED", "MPC_LAND_SPEED", REAL32, 0.1, 1e4, 100.0,
          doc="final descent speed of LAND (ArduPilot cm/s, PX4 m/s)"),
    _spec("takeoff_alt_m", "PILOT_TKOFF_ALT", "MIS_TAKEOFF_ALT", REAL32, 0.0, 1e4, 100.0,
          doc="take-off height when the command gives none (ArduPilot cm, PX4 m)"),
    _spec("rtl_alt_m", "RTL_ALT", "RTL_RETURN_ALT", REAL32, 0.0, 1e4, 100.0,
          doc="minimum return height of RTL (ArduPilot cm, PX4 m)"),
    _spec("arming_check", "ARMING_CHECK", None, INT32, 0, 2**31 - 1,
          doc="ArduPilot's arming-check bitmask (1: all); the simulated checks always pass"),
    _spec("sr_ext_stat_hz", "SR0_EXT_STAT", "SCC_SR_EXT_STAT", INT16, 0, 50,
          doc="SYS_STATUS, EXTENDED_SYS_STATE, GPS_RAW_INT rate (Hz)"),
    _spec("sr_position_hz", "SR0_POSITION", "SCC_SR_POSITION", INT16, 0, 50,
          doc="GLOBAL_POSITION_INT, LOCAL_POSITION_NED rate (Hz)"),
    _spec("sr_extra1_hz", "SR0_EXTRA1", "SCC_SR_EXTRA1", INT16, 0, 50,
          doc="ATTITUDE and the ground truth (SIM_STATE / HIL_STATE_QUATERNION) rate (Hz)"),
    _spec("sr_extra3_hz", "SR0_EXTRA3", "SCC_SR_EXTRA3", INT16, 0, 50,
          doc="SYSTEM_TIME, HOME_POSITION rate (Hz)"),
)
_BY_KEY = {s.key: s for s in SPECS}

#: PX4 parameter names need the PX4 scale: the table's scales are ArduPilot's (cm) where they
#: differ; PX4 keeps these in SI units.
_PX4_SI = frozenset({"accel_limit_mps2", "speed_limit_mps", "climb_mps", "descent_mps",
                     "land_mps", "takeoff_alt_m", "rtl_alt_m"})


class ParamTable:
    """The parameter values of one autopilot, by key (SI units) and by MAVLink name.

    Args:
        flavour: ``ardupilot`` or ``px4`` (names and value encoding).
        values: the initial value of every key of :data:`SPECS`, in SI units.
    """

    def __init__(self, flavour: str, values: Mapping[str, float]) -> None:
        self.flavour = flavour
        self._bytewise = flavour == "px4"
        self._specs = tuple(s for s in SPECS if flavour in s.names)
        missing = [s.key for s in self._specs if s.key not in values]
        if missing:
            raise ValueError(f"parameter values missing: {missing}")
        self._si = {s.key: float(values[s.key]) for s in self._specs}
        self._index = {self.name(s): i for i, s in enumerate(self._specs)}

    # --- access ------------------------------------------------------------------------------
    def __getitem__(self, key: str) -> float:
        return self._si[key]

    def __len__(self) -> int:
        return len(self._specs)

    def scale(self, spec: ParamSpec) -> float:
        """Unit scale of ``spec`` in this flavour."""
        return 1.0 if self._bytewise and spec.key in _PX4_SI else spec.scale

    def name(self, spec: ParamSpec) -> str:
        """The parameter's name in this flavour."""
        return spec.names[self.flavour]

    def names(self) -> list[str]:
        """All parameter names, in index order."""
        return [self.name(s) for s in self._specs]

    def index_of(self, name: str) -> int | None:
        """Index of the parameter called ``name``, None if there is none."""
        return self._index.get(name)

    def value(self, index: int) -> float:
        """Value of parameter ``index`` in the parameter's unit."""
        spec = self._specs[index]
        return self._si[spec.key] * self.scale(spec)

    # --- wire encoding ----------------------------------------------------------------------------
    def encode(self, index: int) -> tuple[str, float, int]:
        """(name, float field, type) of PARAM_VALUE for parameter ``index``."""
        spec = self._specs[index]
        value = self.value(index)
        if spec.type in _INT_TYPES:
            value = int(round(value))
            if self._bytewise:
                value = struct.unpack("<f", struct.pack("<i", value))[0]
        return self.name(spec), float(value), spec.type

    def decode(self, index: int, field: float, ptype: int) -> float | None:
        """The value a PARAM_SET carries for parameter ``index`` (None if undecodable)."""
        spec = self._specs[index]
        if spec.type in _INT_TYPES and self._bytewise and ptype in _INT_TYPES:
            return float(struct.unpack("<i", struct.pack("<f", field))[0])
        return float(field)

    # --- setting ---------------------------------------------------------------------------------
    def set(self, index: int, value: float) -> str | None:
        """Set parameter ``index`` to ``value`` (its unit); None if done, else why not."""
        spec = self._specs[index]
        if not math.isfinite(value):
            return f"{self.name(spec)}: value must be finite"
        if spec.type in _INT_TYPES:
            if value != math.floor(value):
                return f"{self.name(spec)}: integer parameter, got {value:g}"
            lo, hi = _INT_RANGE[spec.type]
            if not lo <= value <= hi:
                return f"{self.name(spec)}: {value:g} outside the type's range"
        if not spec.low <= value <= spec.high:
            return f"{self.name(spec)}: {value:g} outside [{spec.low:g}, {spec.high:g}]"
        if spec.choices is not None and int(value) not in spec.choices[self.flavour]:
            return f"{self.name(spec)}: {value:g} not one of {sorted(spec.choices[self.flavour])}"
        self._si[spec.key] = value / self.scale(spec)
        return None

    def set_key(self, key: str, value_si: float) -> None:
        """Set a parameter by key, in SI units (no range check: the code's own defaults)."""
        self._si[_BY_KEY[key].key] = float(value_si)
