"""Scenario configuration: every parameter of the paper (Sec. V) and of MODEL_NOTES as a named,
validated field. Units are in the field names (``_m``, ``_s``, ``_dbm``, ``_m2`` ...).

Loading goes through :func:`load_scenario`: the file read by :mod:`scc.scenario_file` (strict
YAML over its ``base:``), ``--set dotted.key=value`` overrides applied, and every validation
problem turned into a :class:`~scc.schema.ConfigError` naming the field.
"""
from __future__ import annotations

import copy
import ipaddress
import re
from pathlib import Path
from typing import Literal

from pydantic import Field, ValidationError, field_validator, model_validator

from . import scheme_registry as registry
from .events import Event, check_events
from .expectations import Expect
from .scenario_file import parse_value, read_mapping
from .schema import ConfigError
from .schema import Strict as _Strict


MAX_UAVS = 1000
_NAME = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"
_KEY_PREFIX = r"^[A-Za-z0-9_-]+(/[A-Za-z0-9_-]+)*$"
_LOCATOR = r"^(tcp|udp|tls|quic|ws)/[^/:\s]+:[0-9]{1,5}$"
_MAVLINK_URL = r"^(udpin|udpout|tcp|tcpin):[^:\s]+:[0-9]{1,5}$"
_LABEL = r"[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
_HOST_NAME = rf"^(?=.{{1,253}}$){_LABEL}(\.{_LABEL})*$"
_DAY_S = 86_400.0


def _matching(value: str | None, pattern: str, what: str) -> str | None:
    """``value`` if it matches ``pattern`` (None passes); else a ValueError saying ``what``."""
    if value is not None and not re.match(pattern, value):
        raise ValueError(f"must be {what}, got {value!r}")
    return value


class Geometry(_Strict):
    """Positions of the hovering points, beacons, base stations and UEs (Sec. V, Fig. 4)."""

    hovering_points_m: list[tuple[float, float]] = Field(
        description="horizontal coordinates q_j° of the UAV_A hovering points, in paper order")
    altitude_m: float = Field(50.0, gt=0, description="h_v: altitude of every UAV_A and UAV_B")
    beacon_count: int = Field(8, ge=3, le=1000, description="N_B: UAV_B evenly spaced on a circle")
    beacon_circle_radius_m: float = Field(2000.0, gt=0)
    beacon_first_angle_deg: float = Field(0.0, description="angle of UAV_B 1 on the circle")
    beacon_to_bs_distance_m: float = Field(
        1000.0, gt=0, description="BS of each UAV_B lies this far from it, radially outward")
    ue_positions_m: list[tuple[float, float]] | None = Field(
        None, description="explicit UE positions; when absent, ue_count UEs are drawn")
    ue_count: int = Field(15, ge=1, le=20_000)
    ue_square_side_m: float = Field(1000.0, gt=0, description="UEs uniform in this square")
    ue_seed: int = Field(19, ge=0, description="fixed seed of the UE placement draw")
    origin_lat_deg: float = Field(
        -35.363261, ge=-89.0, le=89.0,
        description="geodetic latitude of the scenario origin (x = y = 0); default: ArduPilot "
                    "SITL's home (CMAC, Canberra)")
    origin_lon_deg: float = Field(149.165230, ge=-180.0, le=180.0,
                                  description="geodetic longitude of the scenario origin")
    origin_alt_m: float = Field(584.0, description="ground altitude AMSL at the origin (home)")

    @field_validator("hovering_points_m")
    @classmethod
    def _at_least_three(cls, v: list) -> list:
        if len(v) < 3:
            raise ValueError("at least 3 hovering points are needed (N_A^U >= 3)")
        if len(v) > MAX_UAVS:
            raise ValueError(f"at most {MAX_UAVS} hovering points (UAV_A) are supported")
        if len(set(v)) != len(v):
            i = next(i for i, p in enumerate(v) if v.index(p) != i)
            raise ValueError(f"hovering point {i + 1} {list(v[i])} repeats point {v.index(v[i]) + 1}")
        return v


class Radio(_Strict):
    """UAV_B -> BS links (eq. 69-72 and MODEL_NOTES channel model)."""

    tx_power_dbm: float = Field(30.0, description="P_t")
    noise_power_dbm: float = Field(-107.0, description="N_0")
    path_gain_db_at_1m: float = Field(-60.0, description="beta_0")
    path_loss_exponent: float = Field(2.0, gt=0, description="alpha")
    data_bits: int = Field(256, gt=0, description="D: bits of one UAV_B sensing report")
    max_blocklength_symbols: int = Field(2000, gt=0, description="per-link, per-slot cap on theta")
    integer_blocklength: bool = Field(
        False, description="round theta of eq. (72) up to whole symbols (the paper's theta is real)")


class Sensing(_Strict):
    """State sensing of UAV_A (eq. 2-10)."""

    range_variance_m2: float = Field(1.0, gt=0, description="sigma_d^2")
    velocity_std_mps: float = Field(0.5, ge=0, description="R_v = std^2 I_2")
    acceleration_std_mps2: float = Field(0.1, ge=0, description="R_a = std^2 I_2")
    ml_tolerance_m: float = Field(1e-4, gt=0, description="ML (iterative LS) step tolerance")
    ml_max_iterations: int = Field(20, ge=1)


class Positioning(_Strict):
    """UE positioning service (eq. 16-23, 32-39)."""

    ue_range_variance_m2: float = Field(1.0, gt=0, description="sigma_r^2")
    serving_uavs: int = Field(3, ge=3, description="N_A^U")
    mse_req_m2: float = Field(100.0, gt=0, description="MSE_req of every UE")
    ils_tolerance_m: float = Field(1e-4, gt=0)
    ils_max_iterations: int = Field(20, ge=1)


class Dynamics(_Strict):
    """UAV_A dynamics (eq. 11, 56-68)."""

    slot_s: float = Field(1.0, ge=0.01, le=10.0,
                          description="Delta t (the SIL ticks every process at least once a slot and "
                                      "command_rate_hz times a second: bounded so a run's tick count is)")
    lag_time_constant_s: float = Field(0.01, gt=0, description="rho")
    process_noise_intensity_x_m2ps3: float = Field(0.25, ge=0, description="varsigma_x^2")
    process_noise_intensity_y_m2ps3: float = Field(0.25, ge=0, description="varsigma_y^2")
    accel_limit_mps2: float = Field(
        100.0, gt=0, description="commanded acceleration is clipped to this (vehicle limit)")
    discretisation: Literal["exact", "paper"] = Field(
        "exact", description="A, B by exact ZOH, or B with eq. (59)/(65) as printed (plant and LQR)")


class Control(_Strict):
    """LQR weights (MODEL_NOTES: Q = I_6, R = I_2)."""

    lqr_state_weights: list[float] = Field([1.0] * 6, min_length=6, max_length=6)
    lqr_input_weights: list[float] = Field([1.0] * 2, min_length=2, max_length=2)

    @field_validator("lqr_state_weights", "lqr_input_weights")
    @classmethod
    def _positive(cls, v: list[float]) -> list[float]:
        if any(w < 0 for w in v):
            raise ValueError("weights must be >= 0")
        return v


class Scheme(_Strict):
    """Scheduling scheme and its parameters (eq. 50-52, Sec. V).

    `name` is one of the registered schemes (scc.scheme_registry); `options` are the chosen
    scheme's own parameters (its registry entry declares them with their defaults).
    """

    name: str = "proposed"
    scaling_factor: float = Field(0.8, gt=0, description="lambda of eq. (50)")
    success_rate: float = Field(0.95, ge=0.5, lt=1.0, description="P_req^(c) of eq. (52)")
    periodic_interval_slots: int = Field(7, ge=1)
    options: dict[str, float] = Field(default_factory=dict)

    @field_validator("name")
    @classmethod
    def _registered(cls, v: str) -> str:
        registry.spec(v)                    # a ValueError naming the registered schemes
        return v

    @model_validator(mode="after")
    def _known_options(self) -> "Scheme":
        known = registry.spec(self.name).options
        for key in self.options:
            if key not in known:
                raise ValueError(f"options.{key}: not an option of scheme {self.name!r}"
                                 + (f" (options: {', '.join(known)})" if known else " (it has none)"))
        return self


class BlockedLink(_Strict):
    """The sensing links of one UAV_A are blocked during [from_s, to_s] (inclusive)."""

    uav: int = Field(ge=1, description="UAV_A number, 1-based as in the paper")
    from_s: float = Field(ge=0)
    to_s: float = Field(ge=0)

    @model_validator(mode="after")
    def _ordered(self) -> "BlockedLink":
        if self.to_s < self.from_s:
            raise ValueError("to_s must be >= from_s")
        return self


class Faults(_Strict):
    blocked_links: list[BlockedLink] = Field(default_factory=list)
    forced_loss_rate: float = Field(0.0, ge=0, le=1, description="extra loss on sensing links")
    command_loss_rate: float = Field(0.0, ge=0, le=1, description="loss on CC->UAV_A links")
    added_latency_ms: float = Field(0.0, ge=0)


class Vehicle(_Strict):
    """One UAV_A endpoint in the SIL: simulated by default, or a real MAVLink connection."""

    uav: int = Field(ge=1)
    mavlink: str | None = Field(None, description="udpin:HOST:PORT, udpout:, tcp: or tcpin: (pymavlink "
                                            "URLs), e.g. 'udpin:0.0.0.0:14550'; None = simulated")
    _url = field_validator("mavlink")(classmethod(lambda cls, v: _matching(
        v, _MAVLINK_URL, "a pymavlink URL udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or tcpin:HOST:PORT")))
    sysid: int | None = Field(None, ge=1, le=254,
                              description="the endpoint's own MAVLink system id (default: learnt "
                                          "from its HEARTBEAT; simulated vehicles: see sil.md)")
    clock: Literal["wall", "sil"] = Field(
        "wall", description="wall: a real autopilot on its own clock (real-time runs only; the "
                            "bridge publishes its ground truth and a ranging payload runs for it); "
                            "sil: our uav_sim on the SIL clock (it publishes truth and runs its payload)")


def _host_name(name: str) -> str:
    """``name`` if it is an IP address or a DNS host name; else a ValueError."""
    try:
        ipaddress.ip_address(name)
    except ValueError:
        if not re.match(_HOST_NAME, name):
            raise ValueError(f"{name!r} is neither an IP address nor a host name") from None
    return name


class Tls(_Strict):
    """TLS between the Zenoh router and every process (docs/sil.md, "Security"; ``sil.tls: on``
    is short for ``{mode: on}``)."""

    mode: Literal["auto", "on", "off"] = Field(
        "auto", description="auto: TLS when the router listens on tls/ (docker-compose does), "
                            "a plain-text locator beyond loopback refused; on: TLS (a free "
                            "loopback tls/ port by default); off: plain text")
    names: list[str] = Field(default_factory=list, max_length=64, description=(
        "more host names or addresses the generated router certificate holds (how other hosts "
        "reach the router)"))
    certificate: str | None = Field(None, description="the router's certificate (PEM, then any "
                                                      "intermediates) instead of a generated one")
    private_key: str | None = Field(None, description="its private key (PEM, unencrypted)")
    root_ca: str | None = Field(None, description="the root CA certificate the clients trust (PEM)")

    _mode = field_validator("mode", mode="before")(classmethod(
        lambda cls, v: ("on" if v else "off") if isinstance(v, bool) else v))
    _names = field_validator("names")(classmethod(lambda cls, v: [_host_name(n) for n in v]))

    @model_validator(mode="after")
    def _given_together(self) -> "Tls":
        given = [f for f in ("certificate", "private_key", "root_ca") if getattr(self, f) is not None]
        if given and len(given) < 3:
            missing = sorted({"certificate", "private_key", "root_ca"} - set(given))
            raise ValueError(f"{given[0]} given without {' and '.join(missing)} (give all three)")
        if given and self.mode == "off":
            raise ValueError("a certificate is given but mode is off")
        return self

    @property
    def given(self) -> bool:
        return self.certificate is not None


class Sil(_Strict):
    key_prefix: str = Field("scc", max_length=64, description="first chunk(s) of every Zenoh key")
    router_listen: str | None = Field(
        None, description="where the local router listens, e.g. tcp/127.0.0.1:7447 (default: a "
                          "free loopback port per run); docker-compose listens on its own network")
    _prefix = field_validator("key_prefix")(classmethod(lambda cls, v: _matching(
        v, _KEY_PREFIX, "Zenoh key chunks of letters, digits, _ and -, separated by /")))
    _listen = field_validator("router_listen")(classmethod(lambda cls, v: _matching(
        v, _LOCATOR, "a Zenoh locator such as tcp/127.0.0.1:7447")))
    tls: Tls = Tls()
    _tls = field_validator("tls", mode="before")(classmethod(
        lambda cls, v: {"mode": v} if isinstance(v, (bool, str)) else v))
    signing_key_file: str | None = Field(
        None, description="MAVLink signing passphrases per UAV_A (default: fresh ones per run)")
    autopilot: Literal["ardupilot", "px4"] = Field(
        "ardupilot", description="flavour of the simulated vehicles' autopilot")
    command_rate_hz: float = Field(10.0, ge=2.0, le=50.0,
                                   description="acceleration targets streamed at this rate (PX4's offboard "
                                               "minimum 2 Hz; 50 Hz is what autopilots take from a GCS link)")
    mission_telemetry_interval_s: float | None = Field(
        None, gt=0, le=3600, description="from slot 0 the CC asks every vehicle for its status and "
        "position streams at this interval (a large fleet's radio budget); default: as the "
        "autopilot streams them. Not with a ground station (--gcs), which wants them")
    report_deadline_fraction: float = Field(0.5, gt=0, lt=1, description="of a slot, real-time mode")
    lockstep_timeout_s: float = Field(20.0, gt=0, le=_DAY_S)
    failsafe_timeout_s: float = Field(3.0, gt=0, le=_DAY_S)
    connect_timeout_s: float = Field(
        180.0, gt=0, le=_DAY_S, description="every vehicle's first HEARTBEAT within this (wall clock)")
    arrival_tolerance_m: float = Field(
        1.0, gt=0, description="flight phase: a vehicle is at its hovering point within this")
    flight_timeout_s: float = Field(
        300.0, gt=0, le=_DAY_S, description="flight phase: every vehicle ready within this (sim time in lockstep)")
    vehicle_lost_s: float = Field(
        10.0, gt=0, le=_DAY_S, description="a vehicle silent or out of the CC's control this long is lost")
    failsafe_action: Literal["hold", "brake"] = "brake"
    vehicles_per_process: int = Field(1, ge=1, le=100)
    restart: Literal["no", "on-failure"] = Field(
        "no", description="on-failure: a crashed vehicle process is started again (it rejoins, "
                          "degraded) and a crashed CC with --resume (it continues from its checkpoint)")
    max_restarts: int = Field(3, ge=0, le=100, description="restarts per process at most (on-failure)")
    vehicles: list[Vehicle] = Field(default_factory=list)


class Scenario(_Strict):
    """A complete scenario: what ``configs/*.yaml`` holds."""

    name: str = Field("scenario", description="letters, digits, _ . - (it names run directories)")
    _name = field_validator("name")(classmethod(lambda cls, v: _matching(
        v, _NAME, "1-64 letters, digits, _ . - starting with a letter or digit (it names run directories)")))
    slots: int = Field(60, ge=1, le=10**9, description="number of slots of a run")
    seed: int = Field(1, ge=0, le=2**63 - 1, description="seed of all random streams of a run")
    geometry: Geometry
    radio: Radio = Radio()
    sensing: Sensing = Sensing()
    positioning: Positioning = Positioning()
    dynamics: Dynamics = Dynamics()
    control: Control = Control()
    scheme: Scheme = Scheme()
    faults: Faults = Faults()
    events: list[Event] = Field(default_factory=list, description="timed events (scc/events.py)")
    expect: Expect | None = Field(None, description="what the run must achieve (scc/expectations.py)")
    sil: Sil = Sil()

    @model_validator(mode="after")
    def _consistent(self) -> "Scenario":
        n_a = len(self.geometry.hovering_points_m)
        if self.positioning.serving_uavs > n_a:
            raise ValueError(f"positioning.serving_uavs={self.positioning.serving_uavs} exceeds "
                             f"the {n_a} hovering points")
        for b in self.faults.blocked_links:
            if b.uav > n_a:
                raise ValueError(f"faults.blocked_links: uav {b.uav} does not exist (N_A = {n_a})")
        check_events(self.events, n_a, self.geometry.beacon_count,
                     self.slots * self.dynamics.slot_s, self.sil.flight_timeout_s)
        if self.expect is not None:
            self.expect.check_targets(n_a, self.geometry.ue_count)
        seen: set[int] = set()
        endpoints: dict[tuple[str, str], int] = {}
        for i, v in enumerate(self.sil.vehicles):
            where = f"sil.vehicles[{i}]"
            if v.uav > n_a:
                raise ValueError(f"{where}.uav: UAV_A {v.uav} does not exist (N_A = {n_a})")
            if v.uav in seen:
                raise ValueError(f"{where}.uav: UAV_A {v.uav} is listed twice")
            seen.add(v.uav)
            if v.mavlink is None and (v.sysid is not None or v.clock != "wall"):
                raise ValueError(f"{where}: sysid and clock describe an endpoint; give its mavlink URL")
            if v.mavlink is not None and not 1 <= int(v.mavlink.rsplit(":", 1)[1]) <= 65535:
                raise ValueError(f"{where}.mavlink: port must be in 1..65535")
            if v.mavlink is not None:
                same = endpoints.setdefault(_endpoint_key(v.mavlink), i)
                if same != i:
                    raise ValueError(f"{where}.mavlink: {v.mavlink} is the endpoint of "
                                     f"sil.vehicles[{same}] too (one endpoint flies one UAV_A)")
        return self

    @property
    def n_uav(self) -> int:
        return len(self.geometry.hovering_points_m)


def _endpoint_key(url: str) -> tuple[str, str]:
    """What makes two MAVLink endpoints the same: a listening one (udpin:, tcpin:) by its kind and
    port, whatever address it binds; a connecting one by its whole URL."""
    kind, _, rest = url.partition(":")
    if kind in ("udpin", "tcpin"):
        return kind, rest.rsplit(":", 1)[1]
    return kind, rest


def _format_error(err: ValidationError, source: str) -> str:
    first = err.errors()[0]
    loc = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in first["loc"]).lstrip(".")
    msg = first["msg"].removeprefix("Value error, ")
    if first["type"] == "extra_forbidden":
        msg = "unknown field"
    return f"{source}: {loc}: {msg}" if loc else f"{source}: {msg}"


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Apply ``dotted.key=value`` overrides (values parsed as YAML) to a nested dict."""
    data = copy.deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected dotted.key=value")
        key, value = item.split("=", 1)
        parts = key.strip().split(".")
        node = data
        for p in parts[:-1]:
            if not isinstance(node.get(p, {}), dict):
                raise ConfigError(f"--set {key}: {p} is not a section")
            node = node.setdefault(p, {})
        node[parts[-1]] = parse_value(value)
    return data


def scenario_from_dict(data: dict, source: str = "config") -> Scenario:
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_format_error(err, source)) from None


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read a YAML scenario (over the file its ``base:`` names, if any: a scenario file holds
    what differs from its base), apply overrides, validate. Raises ConfigError with one clear
    line."""
    path = Path(path)
    data = read_mapping(path)
    if overrides:
        data = apply_overrides(data, overrides)
    return scenario_from_dict(data, str(path) + (" with --set" if overrides else ""))


def with_scheme(sc: Scenario, name: str) -> Scenario:
    """`sc` under scheme `name` (validated: the scheme's options must fit it)."""
    if name == sc.scheme.name:
        return sc
    data = sc.model_dump(mode="json")
    data["scheme"]["name"] = name
    return scenario_from_dict(data, f"{sc.name} with scheme {name}")


def scenario_to_dict(sc: Scenario) -> dict:
    """The fully resolved scenario (defaults filled in), JSON/YAML serialisable."""
    return sc.model_dump(mode="json")
