"""The autopilot's parameter table and the MAVLink parameter protocol over it.

Parameters are named as the flavour's autopilot names the same setting (ArduCopter / PX4,
``Flavour.param_names``); where the autopilot has no such parameter the name starts with
``SCC_``. One table (:data:`SPECS`) lists every parameter once, with its MAVLink type, unit
scale and range; the autopilot reads values by key (``params["failsafe_timeout_s"]``) in SI units.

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

from scc.flavours import Flavour
from scc.flavours import flavour as flavour_named

REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32
INT8 = mavlink2.MAV_PARAM_TYPE_INT8
INT16 = mavlink2.MAV_PARAM_TYPE_INT16
INT32 = mavlink2.MAV_PARAM_TYPE_INT32
_INT_TYPES = (INT8, INT16, INT32)
_INT_RANGE = {INT8: (-2**7, 2**7 - 1), INT16: (-2**15, 2**15 - 1), INT32: (-2**31, 2**31 - 1)}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its key in the code, MAVLink type, unit scale and range.

    ``scale`` converts the SI value the code uses into the parameter's unit where the flavour
    does not keep it in SI (e.g. 100 for a speed ArduCopter keeps in cm/s; the flavour's
    ``param_si_keys`` say which it keeps in SI). ``low``/``high`` bound the parameter's value
    (in its unit). Its name is the flavour's (``Flavour.param_names``); a flavour without a
    name for the key has no such parameter.
    """

    key: str
    type: int
    low: float
    high: float
    scale: float = 1.0
    doc: str = ""


#: Every parameter of the simulated autopilot (values in SI units in the code).
SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("sysid", INT16, 1, 254,
              doc="own MAVLink system id (read at boot, as both autopilots do)"),
    ParamSpec("gcs_sysid", INT16, 1, 255, doc="the ground station's system id"),
    ParamSpec("gcs_enforce", INT8, 0, 1,
              doc="1: accept commands only from the GCS system id; 0: from any system"),
    ParamSpec("failsafe_timeout_s", REAL32, 0.1, 60.0, doc="setpoint-loss timeout (s)"),
    ParamSpec("failsafe_action", INT8, 0, 5,
              doc="setpoint-loss action (the flavour's failsafe_actions, see docs/mavlink.md)"),
    ParamSpec("accel_limit_mps2", REAL32, 0.01, 1e5, 100.0,
              doc="horizontal acceleration limit (ArduPilot cm/s^2, PX4 m/s^2)"),
    ParamSpec("speed_limit_mps", REAL32, 0.1, 1e4, 100.0,
              doc="horizontal speed limit of position targets (ArduPilot cm/s, PX4 m/s)"),
    ParamSpec("climb_mps", REAL32, 0.1, 1e4, 100.0,
              doc="climb speed of take-off and height changes (ArduPilot cm/s, PX4 m/s)"),
    ParamSpec("descent_mps", REAL32, 0.1, 1e4, 100.0, doc="descent speed (ArduPilot cm/s, PX4 m/s)"),
    ParamSpec("land_mps", REAL32, 0.1, 1e4, 100.0,
              doc="final descent speed of LAND (ArduPilot cm/s, PX4 m/s)"),
    ParamSpec("takeoff_alt_m", REAL32, 0.0, 1e4, 100.0,
              doc="take-off height when the command gives none (ArduPilot cm, PX4 m)"),
    ParamSpec("rtl_alt_m", REAL32, 0.0, 1e4, 100.0,
              doc="minimum return height of RTL (ArduPilot cm, PX4 m)"),
    ParamSpec("arming_check", INT32, 0, 2**31 - 1,
              doc="ArduPilot's arming-check bitmask (1: all); the simulated checks always pass"),
    ParamSpec("sr_ext_stat_hz", INT16, 0, 50, doc="SYS_STATUS, EXTENDED_SYS_STATE, GPS_RAW_INT rate (Hz)"),
    ParamSpec("sr_position_hz", INT16, 0, 50, doc="GLOBAL_POSITION_INT, LOCAL_POSITION_NED rate (Hz)"),
    ParamSpec("sr_extra1_hz", INT16, 0, 50,
              doc="ATTITUDE and the ground truth (SIM_STATE / HIL_STATE_QUATERNION) rate (Hz)"),
    ParamSpec("sr_extra3_hz", INT16, 0, 50, doc="SYSTEM_TIME, HOME_POSITION rate (Hz)"),
)
_BY_KEY = {s.key: s for s in SPECS}
#: Parameters whose value must be one of a table of the flavour (not just in range).
_CHOICES = {"failsafe_action": lambda f: frozenset(f.failsafe_actions)}


class ParamTable:
    """The parameter values of one autopilot, by key (SI units) and by MAVLink name.

    Args:
        flavour: the autopilot flavour (or its name): parameter names, units and value encoding.
        values: the initial value of every key the flavour has a parameter for, in SI units.
    """

    def __init__(self, flavour: Flavour | str, values: Mapping[str, float]) -> None:
        self.flavour = flavour_named(flavour) if isinstance(flavour, str) else flavour
        self._bytewise = self.flavour.param_bytewise
        self._specs = tuple(s for s in SPECS if s.key in self.flavour.param_names)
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
        return 1.0 if spec.key in self.flavour.param_si_keys else spec.scale

    def name(self, spec: ParamSpec) -> str:
        """The parameter's name in this flavour."""
        return self.flavour.param_names[spec.key]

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
        choices = _CHOICES[spec.key](self.flavour) if spec.key in _CHOICES else None
        if choices is not None and int(value) not in choices:
            return f"{self.name(spec)}: {value:g} not one of {sorted(choices)}"
        self._si[spec.key] = value / self.scale(spec)
        return None

    def set_key(self, key: str, value_si: float) -> None:
        """Set a parameter by key, in SI units (no range check: the code's own defaults)."""
        self._si[_BY_KEY[key].key] = float(value_si)

    def values(self) -> dict[str, float]:
        """Every parameter's value by key, in SI units (what a reboot keeps: the autopilot's
        parameter storage)."""
        return dict(self._si)
