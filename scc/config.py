"""Scenario configuration: every parameter of the paper (Sec. V) and of MODEL_NOTES as a named,
validated field. Units are in the field names (``_m``, ``_s``, ``_dbm``, ``_m2`` ...).

Loading goes through :func:`load_scenario`, which applies ``--set dotted.key=value`` overrides
and turns every validation problem into a :class:`ConfigError` naming the field.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

class ConfigError(ValueError):
    """A scenario file or override is invalid; the message names the field and the problem."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Geometry(_Strict):
    """Positions of the hovering points, beacons, base stations and UEs (Sec. V, Fig. 4)."""

    hovering_points_m: list[tuple[float, float]] = Field(
        description="horizontal coordinates q_j° of the UAV_A hovering points, in paper order")
    altitude_m: float = Field(50.0, gt=0, description="h_v: altitude of every UAV_A and UAV_B")
    beacon_count: int = Field(8, ge=3, description="N_B: UAV_B evenly spaced on a circle")
    beacon_circle_radius_m: float = Field(2000.0, gt=0)
    beacon_first_angle_deg: float = Field(0.0, description="angle of UAV_B 1 on the circle")
    beacon_to_bs_distance_m: float = Field(
        1000.0, gt=0, description="BS of each UAV_B lies this far from it, radially outward")
    ue_positions_m: list[tuple[float, float]] | None = Field(
        None, description="explicit UE positions; when absent, ue_count UEs are drawn")
    ue_count: int = Field(15, ge=1)
    ue_square_side_m: float = Field(1000.0, gt=0, description="UEs uniform in this square")
    ue_seed: int = Field(19, ge=0, description="fixed seed of the UE placement draw")

    @field_validator("hovering_points_m")
    @classmethod
    def _at_least_three(cls, v: list) -> list:
        if len(v) < 3:
            raise ValueError("at least 3 hovering points are needed (N_A^U >= 3)")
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

    slot_s: float = Field(1.0, gt=0, description="Delta t")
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

    `name` is one of the registered schemes (scc.schemes); `options` are the chosen scheme's own
    parameters (each scheme module declares them with their defaults).
    """

    name: str = "proposed"
    scaling_factor: float = Field(0.8, gt=0, description="lambda of eq. (50)")
    success_rate: float = Field(0.95, ge=0.5, lt=1.0, description="P_req^(c) of eq. (52)")
    periodic_interval_slots: int = Field(7, ge=1)
    options: dict[str, float] = Field(default_factory=dict)

    @field_validator("name")
    @classmethod
    def _registered(cls, v: str) -> str:
        from .schemes import names
        if v not in names():
            raise ValueError(f"unknown scheme {v!r}; registered: {', '.join(names())}")
        return v

    @model_validator(mode="after")
    def _known_options(self) -> "Scheme":
        from .schemes import get
        known = get(self.name).OPTIONS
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
    mavlink: str | None = Field(None, description="e.g. 'udpout:127.0.0.1:14550'; None = simulated")


class Sil(_Strict):
    key_prefix: str = "scc"
    router_listen: str = "tcp/127.0.0.1:7447"
    command_rate_hz: float = Field(4.0, ge=2.0, description="acceleration targets streamed at this rate")
    report_deadline_fraction: float = Field(0.5, gt=0, lt=1, description="of a slot, real-time mode")
    lockstep_timeout_s: float = Field(20.0, gt=0)
    failsafe_timeout_s: float = Field(3.0, gt=0)
    failsafe_action: Literal["hold", "brake"] = "brake"
    vehicles_per_process: int = Field(1, ge=1)
    vehicles: list[Vehicle] = Field(default_factory=list)


class Scenario(_Strict):
    """A complete scenario: what ``configs/*.yaml`` holds."""

    name: str = "scenario"
    slots: int = Field(60, ge=1, description="number of slots of a run")
    seed: int = Field(1, ge=0, description="seed of all random streams of a run")
    geometry: Geometry
    radio: Radio = Radio()
    sensing: Sensing = Sensing()
    positioning: Positioning = Positioning()
    dynamics: Dynamics = Dynamics()
    control: Control = Control()
    scheme: Scheme = Scheme()
    faults: Faults = Faults()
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
        return self

    @property
    def n_uav(self) -> int:
        return len(self.geometry.hovering_points_m)


def _format_error(err: ValidationError, source: str) -> str:
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"]) or "(top level)"
    msg = first["msg"]
    if first["type"] == "extra_forbidden":
        msg = "unknown field"
    return f"{source}: {loc}: {msg}"


def _parse_value(text: str) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Apply ``dotted.key=value`` overrides (values parsed as YAML) to a nested dict."""
    data = json.loads(json.dumps(data))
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
        node[parts[-1]] = _parse_value(value)
    return data


def scenario_from_dict(data: dict, source: str = "config") -> Scenario:
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_format_error(err, source)) from None


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read a YAML scenario, apply overrides, validate. Raises ConfigError with one clear line."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML ({str(err).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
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
