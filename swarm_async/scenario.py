"""Scenario files: TOML validated by strict pydantic v2 models.

Units are SI; angles in files carry a ``_deg`` suffix and are converted to radians by the
accessors (``*_rad`` properties). UAV ids are 1-based. Every model forbids unknown keys.
"""

from __future__ import annotations

import functools
import json
import math
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
    field_validator,
    model_validator,
)

# bursty_loss and ScenarioError are importable from here as before
from swarm_async.scenario_edits import ScenarioEdits
from swarm_async.scenario_edits import bursty_loss as bursty_loss
from swarm_async.scenario_error import ScenarioError as ScenarioError

TRIGGER_NAMES: dict[str, str] = {
    "E1": "every instant (time-triggered baseline)",
    "E2": "predictive state error above eps_x",
    "E3": "distance error to a neighbour above eps_p",
    "E4": "cost of the stored plan with the newest neighbour predictions above rho x last cost",
    "E5": "stored plan used up (N_max instants since the last solve)",
    "E6": "a new obstacle was detected",
    "E7": "this UAV's tracker role changed",
    "E8": "the rest of the stored plan breaks a hard safety constraint now (always on in safety.mode = hard)",
}

Probability = Annotated[float, Field(ge=0.0, le=1.0)]
PositiveFloat = Annotated[float, Field(gt=0.0)]
NonNegFloat = Annotated[float, Field(ge=0.0)]
Point = tuple[float, float]


class Strict(BaseModel):
    """Base: unknown keys are errors, NaN/inf are errors, models are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


#: the most ticks a run may have (``round(duration_s / ts_s)``); more is a scenario error
MAX_TICKS = 10_000_000

#: the largest scenario file read, bytes (a bigger one, or a device, is an error)
MAX_FILE_BYTES = 4 * 1024 * 1024


class RunConfig(Strict):
    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_-]+$")
    seed: int = Field(ge=0)
    duration_s: PositiveFloat
    ts_s: PositiveFloat = Field(description="sample time Ts, s")

    @model_validator(mode="after")
    def _tick_count(self) -> RunConfig:
        ratio = self.duration_s / self.ts_s
        if not math.isfinite(ratio) or ratio >= MAX_TICKS + 0.5:
            raise ValueError(
                f"duration_s / ts_s = {self.duration_s:g} / {self.ts_s:g} makes more than "
                f"{MAX_TICKS:,} ticks (the limit)"
            )
        if round(ratio) < 1:
            raise ValueError(
                f"duration_s ({self.duration_s:g}) / ts_s ({self.ts_s:g}) makes 0 ticks; "
                "a run needs at least one (ts_s must not exceed duration_s)"
            )
        return self

    @property
    def ticks(self) -> int:
        return int(round(self.duration_s / self.ts_s))


class UavConfig(Strict):
    id: int = Field(ge=1)
    position_m: Point
    speed_mps: NonNegFloat
    heading_deg: float
    detection_range_m: PositiveFloat | None = None
    flies_alone: bool = Field(
        default=False, description="this UAV is in no formation edge, on purpose"
    )

    @property
    def heading_rad(self) -> float:
        return math.radians(self.heading_deg)


class EdgeConfig(Strict):
    a: int = Field(ge=1)
    b: int = Field(ge=1)
    distance_m: PositiveFloat
    angle_deg: float = Field(description="bearing of p_b - p_a from the reference heading, CCW")

    @property
    def angle_rad(self) -> float:
        return math.radians(self.angle_deg)

    @model_validator(mode="after")
    def _distinct(self) -> EdgeConfig:
        if self.a == self.b:
            raise ValueError(f"edge joins UAV {self.a} to itself")
        return self


class FormationConfig(Strict):
    edges: list[EdgeConfig] = Field(min_length=1)
    settle_threshold_m: PositiveFloat = 20.0
    settle_hold_s: PositiveFloat = 10.0
    heading_on_detour: Literal["path", "nominal"] = Field(
        default="path",
        description="the reference heading of the formation's bearings and heading term while "
        "the virtual target is on an obstacle's detour arc: 'path' (the paper: the arc's, so "
        "the formation turns with the arc) or 'nominal' (the heading of the path the detour "
        "replaced, so the formation translates round the obstacle as one body)")


class LimitsConfig(Strict):
    a_max: PositiveFloat = 2.0
    omega_max: PositiveFloat = 0.25
    v_min: NonNegFloat = 15.0
    v_max: PositiveFloat = 35.0

    @model_validator(mode="after")
    def _band(self) -> LimitsConfig:
        if self.v_min >= self.v_max:
            raise ValueError(f"v_min ({self.v_min}) must be below v_max ({self.v_max})")
        return self


class WeightsConfig(Strict):
    distance: NonNegFloat = 1.0
    angle: NonNegFloat = 30000.0
    tracking: NonNegFloat = 5.0
    speed: NonNegFloat = 2.0
    heading: NonNegFloat = 200.0
    effort: NonNegFloat = 5.0
    smoothness: NonNegFloat = 0.0
    speed_band: NonNegFloat = 1000.0
    separation: NonNegFloat = 100.0
    obstacle: NonNegFloat = 1000.0


class MpcConfig(Strict):
    horizon: int = Field(default=10, ge=2, le=100)
    v_cruise_mps: PositiveFloat = 25.0
    separation_m: PositiveFloat = Field(default=60.0, description="d_safe, the distance kept")
    traffic_range_m: NonNegFloat = Field(
        default=300.0,
        description="UAVs that are not neighbours are sensed within this range (m) and kept "
        "apart by the separation penalty (0: never)",
    )
    separation_buffer: Annotated[float, Field(ge=1.0, le=3.0)] = Field(
        default=1.25, description="the penalty starts at separation_buffer x separation_m"
    )
    neighbour_lost_age_s: PositiveFloat | None = Field(
        default=None,
        description="a neighbour whose newest prediction is older than this (s) is lost: "
        "no formation partner, only kept apart (None: never)",
    )
    obstacle_lookahead_s: Annotated[float, Field(ge=0.0, le=60.0)] = Field(
        default=0.0,
        description="the plan's end state is coasted this long (s) at constant speed and "
        "heading and charged the obstacle penalty too (0: off)",
    )
    solver: Literal["pso", "sqp"] = Field(
        default="pso",
        description="the FHOCP solver: the constrained PSO, or CasADi/IPOPT (the sqp extra)",
    )
    limits: LimitsConfig = LimitsConfig()
    weights: WeightsConfig = WeightsConfig()

    @model_validator(mode="after")
    def _cruise(self) -> MpcConfig:
        if not self.limits.v_min <= self.v_cruise_mps <= self.limits.v_max:
            raise ValueError("v_cruise_mps must lie within [limits.v_min, limits.v_max]")
        return self


class PsoConfig(Strict):
    particles: int = Field(default=40, ge=2, le=2000)
    iterations: int = Field(default=40, ge=1, le=2000)
    inertia_start: Annotated[float, Field(ge=0.0, le=1.5)] = 0.9
    inertia_end: Annotated[float, Field(ge=0.0, le=1.5)] = 0.4
    c1: Annotated[float, Field(ge=0.0, le=4.0)] = 1.8
    c2: Annotated[float, Field(ge=0.0, le=4.0)] = 1.8
    velocity_fraction: Annotated[float, Field(gt=0.0, le=1.0)] = 0.5
    warm_start_fraction: Probability = 0.5
    warm_start_spread: Probability = 0.1


class LineSpec(Strict):
    kind: Literal["line"]
    length_m: PositiveFloat


class ArcSpec(Strict):
    kind: Literal["arc"]
    radius_m: PositiveFloat
    angle_deg: float = Field(description="signed sweep: + left (CCW), - right")

    @field_validator("angle_deg")
    @classmethod
    def _nonzero(cls, value: float) -> float:
        if value == 0.0 or abs(value) >= 360.0:
            raise ValueError("arc angle_deg must be non-zero and below 360 in magnitude")
        return value


class VtgConfig(Strict):
    start_m: Point = (0.0, 0.0)
    start_heading_deg: float = 0.0
    segments: list[Annotated[LineSpec | ArcSpec, Field(discriminator="kind")]] = Field(
        min_length=1
    )
    t_h_line_s: PositiveFloat = 1.0
    t_h_arc_s: PositiveFloat = 2.0
    k_v: PositiveFloat = 0.5
    default_tracker: int = Field(ge=1)


class TriggerConfig(Strict):
    conditions: list[str] = Field(min_length=1)
    eps_x_m: PositiveFloat = 8.0
    state_error_speed_weight_s: NonNegFloat = 1.0
    state_error_heading_weight_m: NonNegFloat = 25.0
    eps_p_m: PositiveFloat = 30.0
    rho: Annotated[float, Field(gt=1.0)] = 1.2
    cost_floor: NonNegFloat = 50.0
    n_max: int | None = Field(default=None, ge=1)

    @field_validator("conditions")
    @classmethod
    def _known(cls, names: list[str]) -> list[str]:
        unknown = [n for n in names if n not in TRIGGER_NAMES]
        if unknown:
            raise ValueError(
                f"unknown trigger condition(s) {unknown}; known: {sorted(TRIGGER_NAMES)}"
            )
        if len(set(names)) != len(names):
            raise ValueError("trigger conditions listed twice")
        return names


class Obstacle(Strict):
    """A circular obstacle: centre O (m), radius R (m, > 0) and safe distance dR (m, > 0).

    The one obstacle type of the project: the scenario's ``obstacles.items``, the detour
    geometry (swarm_async.obstacles), the controllers, the scene and what UAVs learn from
    messages. The fields carry the file names; ``center``, ``radius``, ``safe_distance`` and
    ``avoid_radius`` are the names the geometry reads.
    """

    id: int = Field(ge=1)
    center_m: Point
    radius_m: PositiveFloat
    safe_distance_m: PositiveFloat

    @property
    def avoid_radius(self) -> float:
        """Radius of the avoidance circle R + dR (the detour arc), m."""
        return self.radius_m + self.safe_distance_m


class ObstaclesConfig(Strict):
    detection_range_m: PositiveFloat = 350.0
    items: tuple[Obstacle, ...] = ()
    handover_margin_ticks: int = Field(default=12, ge=1)
    handover_lead_m: NonNegFloat = Field(
        default=150.0, description="the lease starts when the target is this far before the arc"
    )

    @model_validator(mode="after")
    def _unique(self) -> ObstaclesConfig:
        ids = [o.id for o in self.items]
        if len(set(ids)) != len(ids):
            raise ValueError(f"duplicate obstacle ids in {ids}")
        return self


class BernoulliSpec(Strict):
    model: Literal["bernoulli"]
    probability: Probability = 0.0


class GilbertElliottSpec(Strict):
    model: Literal["gilbert_elliott"]
    p_good_to_bad: Probability
    p_bad_to_good: Probability
    loss_in_good: Probability = 0.0
    loss_in_bad: Probability = 1.0


LossSpec = Annotated[BernoulliSpec | GilbertElliottSpec, Field(discriminator="model")]


class LinkConfig(Strict):
    delay_ticks: int = Field(default=0, ge=0)
    jitter_ticks: int = Field(default=0, ge=0)
    loss: LossSpec | None = None
    duplicate_probability: Probability = 0.0
    reorder_probability: Probability = 0.0
    reorder_extra_ticks: int = Field(default=2, ge=1)

    @property
    def impairs(self) -> bool:
        """Whether this link delays, loses, duplicates or reorders messages."""
        if self.delay_ticks or self.jitter_ticks or self.duplicate_probability or self.reorder_probability:
            return True
        if isinstance(self.loss, GilbertElliottSpec):
            return self.loss.loss_in_good > 0 or (self.loss.p_good_to_bad > 0 and self.loss.loss_in_bad > 0)
        return self.loss is not None and self.loss.probability > 0


class LinkOverride(LinkConfig):
    sender: int = Field(ge=1)
    receiver: int = Field(ge=1)


class RadioConfig(Strict):
    """``[network.radio]``: every UAV-UAV message meets a radio link whose loss depends on
    the two UAVs' positions (swarm_async/radio.py), and each sender's transmit capacity
    (transport/capacity.py). Defaults: ns-3's LogDistance loss model and WifiPhy power and
    sensitivity. Absent: no radio (every existing scenario)."""

    path_loss_exponent: PositiveFloat = Field(default=3.0, description="n of L0 + 10 n log10(d/d0)")
    reference_distance_m: PositiveFloat = Field(default=1.0, description="d0, m")
    reference_loss_db: float = Field(default=46.6777, description="L0, dB at d0")
    tx_power_dbm: float = Field(default=16.0206, description="transmit power, dBm")
    rx_threshold_dbm: float = Field(default=-101.0, description="receiver threshold, dBm")
    fade_width_db: PositiveFloat = Field(
        default=2.0, description="w of the loss curve 1 / (1 + exp(margin / w)), dB")
    shadowing_std_db: NonNegFloat = Field(default=4.0, description="log-normal shadowing std, dB")
    shadowing_correlation_s: NonNegFloat = Field(
        default=5.0, description="correlation time of the shadowing, s (0: afresh each tick)")
    range_m: PositiveFloat | None = Field(
        default=None, description="hard range: nothing arrives from farther, m (None: none)")
    obstacle_loss_db: NonNegFloat = Field(
        default=20.0, description="extra loss when the segment between the UAVs crosses an obstacle, dB")
    obstacle_blocks: bool = Field(default=False, description="an obstacle in between cuts the link")
    capacity_bps: PositiveFloat | None = Field(
        default=None, description="each UAV's transmit capacity, bytes per second (None: unlimited)")
    queue_messages: int = Field(
        default=8, ge=1, le=100_000,
        description="messages a sender's queue holds (waiting or in transmission); more: queue_full")


class NetworkConfig(Strict):
    default: LinkConfig = LinkConfig()
    links: list[LinkOverride] = []
    radio: RadioConfig | None = None
    max_message_bytes: int = Field(default=65536, ge=1024)
    publish: Literal["every_tick", "on_event"] = Field(
        default="every_tick",
        description="every_tick: a prediction at every tick; on_event: only when it changed "
        "(swarm_async/publish.py), else a heartbeat every heartbeat_ticks",
    )
    publish_drift_m: PositiveFloat = Field(
        default=4.0,
        description="on_event: publish afresh when the measured state is this far (E2's "
        "weighted state error, m) from the last published prediction",
    )
    heartbeat_ticks: int = Field(
        default=4, ge=1, le=1000,
        description="on_event: the longest gap, ticks, between two messages of a UAV",
    )

    @model_validator(mode="before")
    @classmethod
    def _links_inherit_the_default(cls, data: Any) -> Any:
        """A link override starts from ``default``: the keys it gives replace the default's
        (a loss table whole), the rest are the default's. Resolved here, so a dumped scenario
        carries every link in full and means the same in every process."""
        if not isinstance(data, dict) or not isinstance(data.get("links"), list):
            return data
        default = data.get("default", {})
        if isinstance(default, BaseModel):
            default = default.model_dump()
        if not isinstance(default, dict):
            return data
        links = [
            {**default, **link} if isinstance(link, dict) else link for link in data["links"]
        ]
        return {**data, "links": links}

    @property
    def impaired(self) -> bool:
        """Whether any link (the default or an override) impairs messages."""
        return any(link.impairs for link in (self.default, *self.links))


class ClockConfig(Strict):
    mode: Literal["lockstep", "realtime"] = "lockstep"
    speed: PositiveFloat = Field(default=1.0, description="realtime: simulated s per wall s")
    deadline_s: PositiveFloat = Field(default=5.0, description="lockstep: wall-time wait, s")


class TransportConfig(Strict):
    kind: Literal["memory", "zenoh"] = "zenoh"
    base_port: int | None = Field(default=None, ge=1024, le=65000)


class SafetyConfig(Strict):
    """The safety layer (swarm_async.safety): hard constraints or the paper's penalties."""

    mode: Literal["hard", "soft"] = Field(
        default="hard",
        description="hard: obstacles and separation are constraints of the local problem "
        "(feasibility-first ranking, terminal loiter check, escape fallback); soft: penalties only",
    )
    obstacle_margin_m: NonNegFloat = Field(
        default=5.0, description="no plan point closer than R + this to an obstacle centre, m"
    )
    separation_margin_m: NonNegFloat = Field(
        default=5.0, description="no plan point closer than separation_m + this (+ r(age)) to another UAV, m"
    )
    terminal_loiter: bool = Field(
        default=True,
        description="the plan must end where a loiter circle (radius v/omega_max, either side) "
        "keeps out of every known obstacle",
    )
    stale_uncertainty: bool = Field(
        default=True,
        description="inflate the kept distance by r(age) = min(2 v_max tau, (a_max + v_max "
        "omega_max) tau^2), tau = age of the newest prediction beyond one tick",
    )
    uncertainty_max_m: NonNegFloat = Field(
        default=50.0, description="cap on the staleness radius r(age), m"
    )
    separation_tightening_mps: Annotated[float, Field(ge=0.0, le=50.0)] = Field(
        default=0.0,
        description="constraint tightening: no keep-out from another UAV below the floor "
        "(separation_m + separation_margin_m) + this x the lookahead, (k + 1) Ts at step k, m/s; "
        "room for the others to change their plans between ticks (a stale prediction's larger "
        "inflated radius stays as it is; 0: off)",
    )
    stale_yield: bool = Field(
        default=False,
        description="who yields: from a stale prediction of a UAV with a lower id, keep the "
        "full staleness radius r(age + Ts), neither capped nor limited to the gap now",
    )


class WindConfig(Strict):
    """``[world.wind]``: a steady wind plus Dryden-style turbulence on the world's dynamics
    (swarm_async/wind.py); the MPC's model does not know it."""

    speed_mps: NonNegFloat = Field(default=0.0, description="steady wind speed, m/s")
    direction_deg: float = Field(
        default=0.0, description="where the steady wind blows toward, CCW from east, deg")
    turbulence_w20_mps: NonNegFloat = Field(
        default=0.0, description="MIL-F-8785C W20 (wind at 20 ft) setting the gusts, m/s "
        "(7.7 light, 15.4 moderate, 23.1 severe; 0: none)")
    altitude_m: PositiveFloat = Field(default=100.0, description="altitude for the scales, m")


class SensingConfig(Strict):
    """``[world.sensing]``: white noise on the state each UAV measures (swarm_async/sensing.py)."""

    position_std_m: NonNegFloat = 0.0
    speed_std_mps: NonNegFloat = 0.0
    heading_std_deg: NonNegFloat = 0.0


class ControllerConfig(Strict):
    """The controller every UAV flies: a registered name (swarm_async.controllers: the
    Python registry or the ``swarm_async.controllers`` entry points), never a path."""

    kind: str = Field(default="vtg_dmpc", min_length=1, max_length=100,
                      pattern=r"^[A-Za-z0-9_.-]+$")
    options: dict[str, float | int | bool | str] = Field(
        default={}, description="handed to the controller's factory as they are"
    )


class WorldConfig(Strict):
    integrator: Literal["rk4", "euler"] = "rk4"
    accel_noise_std: NonNegFloat = 0.0
    turn_noise_std: NonNegFloat = 0.0
    wind: WindConfig | None = None
    sensing: SensingConfig | None = None


class KillFault(Strict):
    kind: Literal["kill"]
    uav: int = Field(ge=1)
    at_s: NonNegFloat


class RestartFault(Strict):
    kind: Literal["restart"]
    uav: int = Field(ge=1)
    at_s: NonNegFloat


class PauseFault(Strict):
    kind: Literal["pause"]
    uav: int = Field(ge=1)
    at_s: NonNegFloat
    duration_s: PositiveFloat


class PartitionFault(Strict):
    kind: Literal["partition"]
    uavs: list[Annotated[int, Field(ge=1)]] = Field(min_length=1)
    at_s: NonNegFloat
    duration_s: PositiveFloat

    @field_validator("uavs")
    @classmethod
    def _once(cls, uavs: list[int]) -> list[int]:
        if len(set(uavs)) != len(uavs):
            raise ValueError(f"a UAV listed twice in {uavs}")
        return uavs


class StallFault(Strict):
    kind: Literal["stall"]
    uav: int = Field(ge=1)
    at_s: NonNegFloat
    duration_s: PositiveFloat


class ClockSkewFault(Strict):
    kind: Literal["clock_skew"]
    uav: int = Field(ge=1)
    offset_s: Annotated[float, Field(ge=-60.0, le=60.0)]
    at_s: NonNegFloat = 0.0


FaultSpec = Annotated[
    KillFault | RestartFault | PauseFault | PartitionFault | StallFault | ClockSkewFault,
    Field(discriminator="kind"),
]


class Scenario(Strict, ScenarioEdits):
    """A whole scenario file (typed overrides: :class:`~swarm_async.scenario_edits.ScenarioEdits`)."""

    run: RunConfig
    uavs: list[UavConfig] = Field(min_length=1)
    formation: FormationConfig
    mpc: MpcConfig = MpcConfig()
    pso: PsoConfig = PsoConfig()
    vtg: VtgConfig
    trigger: TriggerConfig
    obstacles: ObstaclesConfig = ObstaclesConfig()
    network: NetworkConfig = NetworkConfig()
    clock: ClockConfig = ClockConfig()
    transport: TransportConfig = TransportConfig()
    world: WorldConfig = WorldConfig()
    safety: SafetyConfig = SafetyConfig()
    controller: ControllerConfig = ControllerConfig()
    faults: list[FaultSpec] = []

    @model_validator(mode="after")
    def _cross_checks(self) -> Scenario:
        problems = self.cross_check_problems()
        if problems:
            # one line per problem; _format_errors splits them back into separate problems
            raise ValueError("\n".join(problems))
        return self

    def cross_check_problems(self) -> list[str]:
        """Every problem that involves more than one field, each ``path: message``."""
        problems: list[str] = []
        ids = [u.id for u in self.uavs]
        if len(set(ids)) != len(ids):
            dupes = sorted({i for i in ids if ids.count(i) > 1})
            problems.append(f"uavs: duplicate UAV ids {dupes}")
        known = set(ids)
        for k, edge in enumerate(self.formation.edges):
            for end in ("a", "b"):
                if getattr(edge, end) not in known:
                    problems.append(
                        f"formation.edges.{k}.{end}: UAV {getattr(edge, end)} is not in uavs"
                    )
        pairs = [frozenset((e.a, e.b)) for e in self.formation.edges]
        if len(set(pairs)) != len(pairs):
            problems.append("formation.edges: the same pair of UAVs appears twice")
        if self.vtg.default_tracker not in known:
            problems.append(f"vtg.default_tracker: UAV {self.vtg.default_tracker} is not in uavs")
        for k, link in enumerate(self.network.links):
            for end in ("sender", "receiver"):
                if getattr(link, end) not in known:
                    problems.append(
                        f"network.links.{k}.{end}: UAV {getattr(link, end)} is not in uavs"
                    )
        in_edges = {e.a for e in self.formation.edges} | {e.b for e in self.formation.edges}
        for k, u in enumerate(self.uavs):
            if u.id not in in_edges and not u.flies_alone:
                problems.append(
                    f"uavs.{k}: UAV {u.id} is in no formation edge (add one, or set "
                    "flies_alone = true)"
                )
            elif u.id in in_edges and u.flies_alone:
                problems.append(f"uavs.{k}.flies_alone: UAV {u.id} is in a formation edge")
        problems += self._start_problems()
        problems += self._fault_problems(known)
        n_max = self.trigger.n_max
        if n_max is not None and n_max > self.mpc.horizon:
            problems.append(f"trigger.n_max: {n_max} must not exceed mpc.horizon")
        base = self.transport.base_port
        if base is not None and base + len(self.uavs) + 1 > 65535:
            problems.append(
                f"transport.base_port: {base} + {len(self.uavs) + 2} sessions runs past port 65535"
            )
        return problems

    def _start_problems(self) -> list[str]:
        """No UAV starts inside an obstacle's radius R (it could never leave it safely)."""
        problems: list[str] = []
        for k, u in enumerate(self.uavs):
            for o in self.obstacles.items:
                d = math.hypot(u.position_m[0] - o.center_m[0], u.position_m[1] - o.center_m[1])
                if d < o.radius_m:
                    problems.append(
                        f"uavs.{k}.position_m: UAV {u.id} starts inside obstacle {o.id} "
                        f"(obstacles.items, R = {o.radius_m:g} m): {d:.1f} m from its centre "
                        f"{list(o.center_m)}")
        return problems

    def _fault_problems(self, known: set[int]) -> list[str]:
        """Faults name UAVs of the run, happen before its end, restart only a killed UAV."""
        problems: list[str] = []
        end = self.run.duration_s
        down: dict[int, float] = {}  # UAV -> time of its kill, while it is down
        order = sorted(range(len(self.faults)), key=lambda k: self.faults[k].at_s)
        for k in order:
            f = self.faults[k]
            where = f"faults.{k}"
            uavs = f.uavs if isinstance(f, PartitionFault) else [f.uav]
            unknown = [u for u in uavs if u not in known]
            if unknown:
                problems.append(f"{where}: UAV(s) {unknown} not in uavs")
                continue
            if f.at_s >= end:
                problems.append(
                    f"{where}.at_s: {f.at_s:g} s is not before the end of the run ({end:g} s)"
                )
            if isinstance(f, PartitionFault) and len(set(uavs)) >= len(known):
                problems.append(f"{where}.uavs: a partition must leave some UAV on the other side")
            if isinstance(f, ClockSkewFault) and self.clock.mode != "realtime":
                problems.append(f"{where}: clock_skew needs clock.mode = \"realtime\"")
            if isinstance(f, KillFault):
                if f.uav in down:
                    problems.append(f"{where}: UAV {f.uav} is already killed at {f.at_s:g} s")
                down[f.uav] = f.at_s
            elif isinstance(f, RestartFault):
                if f.uav not in down or down[f.uav] >= f.at_s:
                    problems.append(
                        f"{where}: restart of UAV {f.uav} at {f.at_s:g} s needs an earlier kill"
                    )
                down.pop(f.uav, None)
        return problems

    @property
    def uav_ids(self) -> list[int]:
        return list(_topology_of(self)[0])

    def _data(self) -> dict[str, Any]:
        """The JSON form the typed overrides patch (:class:`ScenarioEdits`)."""
        return self.model_dump(mode="json")

    def _revalidated(self, data: dict[str, Any], source: str) -> Scenario:
        """``data`` validated as a scenario; a problem is a ScenarioError from ``source``."""
        return parse_scenario(data, source)

    def neighbours(self, uav: int) -> list[int]:
        """Ids of the UAVs joined to ``uav`` by a formation edge, sorted."""
        return list(_topology_of(self)[1].get(uav, ()))

    def edges_of(self, uav: int) -> list[EdgeConfig]:
        """The formation edges with ``uav`` at one end, in the file's order."""
        return list(_topology_of(self)[2].get(uav, ()))

    @property
    def n_max(self) -> int:
        return self.trigger.n_max or self.mpc.horizon

    def summary_line(self) -> str:
        return (
            f"{self.run.name}: {len(self.uavs)} UAVs, {len(self.formation.edges)} edges, "
            f"{self.run.duration_s:g} s at Ts={self.run.ts_s:g} s ({self.run.ticks} ticks), "
            f"trigger {{{', '.join(self.trigger.conditions)}}}, "
            f"{len(self.vtg.segments)} path segments, {len(self.obstacles.items)} obstacles, "
            f"seed {self.run.seed}"
        )


def _printable(part: object) -> str:
    """A path part as text; a key with control characters (a newline...) as its repr, so
    every problem stays on one line."""
    text = str(part)
    return text if text.isprintable() else repr(text)


def _format_errors(error: ValidationError) -> list[str]:
    problems = []
    for item in error.errors():
        loc = ".".join(_printable(p) for p in item["loc"] if not str(p).startswith("function-"))
        # discriminated unions put the tag in the path; keep the path readable
        msg = item["msg"].removeprefix("Value error, ")
        for line in msg.split("\n"):  # cross-checks: one problem per line, own path
            problems.append(f"{loc}: {line}" if loc else line)
    return problems


def parse_scenario(data: dict[str, Any], file: Path | str = "<scenario>") -> Scenario:
    """Validate an already-parsed mapping; raises :class:`ScenarioError`.

    Strict types, as in JSON: a boolean is not a number, a number is not a string, a string
    is not a list (an integer is a number; a whole float is not an integer count)."""
    try:
        text = json.dumps(data, allow_nan=True)
    except (TypeError, ValueError) as exc:  # e.g. a TOML date or time: no scenario value
        raise ScenarioError(Path(file), [f"a value that is not a number, string, boolean, "
                                         f"list or table: {exc}"]) from None
    try:
        return Scenario.model_validate_json(text, strict=True)
    except ValidationError as exc:
        raise ScenarioError(Path(file), _format_errors(exc)) from None


def scenario_from_bytes(raw: bytes, file: Path | str = "<scenario>") -> Scenario:
    """Decode (UTF-8), parse (TOML; JSON when ``file`` ends in ``.json``, as a results
    folder's ``scenario.json``) and validate the bytes of a scenario file; any input either
    gives a Scenario or raises :class:`ScenarioError` (never another exception)."""
    file = Path(file)
    kind = "JSON" if file.suffix.lower() == ".json" else "TOML"  # scenario.json: as flown
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        hint = " (it looks like UTF-16)" if raw[:2] in (b"\xff\xfe", b"\xfe\xff") else ""
        raise ScenarioError(
            file, [f"not a UTF-8 {kind} file{hint}: byte {exc.start} cannot be decoded"]
        ) from None
    text = text.removeprefix("\ufeff")  # a UTF-8 byte-order mark is harmless
    try:
        data = json.loads(text) if kind == "JSON" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(file, [f"not valid {kind}: {exc}"]) from None
    except RecursionError:
        raise ScenarioError(file, [f"not valid {kind}: nested too deeply"]) from None
    if not isinstance(data, dict):
        raise ScenarioError(file, [f"a {kind} scenario must be an object"])
    try:
        return parse_scenario(data, file)
    except RecursionError:
        raise ScenarioError(file, ["nested too deeply to be a scenario"]) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (TOML, or a results folder's ``scenario.json``);
    raises :class:`ScenarioError`."""
    file = Path(path)
    try:
        with file.open("rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ScenarioError(file, [f"cannot read file: {exc.strerror or exc}"]) from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(file, [f"file larger than {MAX_FILE_BYTES} bytes: not a scenario"])
    return scenario_from_bytes(raw, file)


def with_overrides(
    scenario: Scenario,
    *,
    seed: int | None = None,
    trigger: list[str] | None = None,
    loss: float | None = None,
    delay_ticks: int | None = None,
    transport: str | None = None,
    clock: str | None = None,
    speed: float | None = None,
    duration_s: float | None = None,
    burst_length: float | None = None,
    safety_mode: str | None = None,
    faults: list[dict[str, Any]] | None = None,
    publish: str | None = None,
) -> Scenario:
    """A re-validated copy with command-line overrides applied (loss/delay on every link).

    ``faults`` (``[[faults]]`` entries, e.g. the command line's ``--fault``) are appended to the scenario's ``[[faults]]``.

    ``burst_length`` (with ``loss``): Gilbert–Elliott loss with that mean burst, in
    messages, and ``loss`` as its stationary loss rate, instead of Bernoulli loss.
    """
    data = scenario.model_dump(mode="json")
    loss_spec = None if loss is None else bursty_loss(loss, burst_length)
    if seed is not None:
        data["run"]["seed"] = seed
    if duration_s is not None:
        data["run"]["duration_s"] = duration_s
    if trigger is not None:
        data["trigger"]["conditions"] = trigger
    links = [data["network"]["default"], *data["network"]["links"]]
    for link in links:
        if loss_spec is not None:
            link["loss"] = dict(loss_spec)
        if delay_ticks is not None:
            link["delay_ticks"] = delay_ticks
    if publish is not None:
        data["network"]["publish"] = publish
    if transport is not None:
        data["transport"]["kind"] = transport
    if clock is not None:
        data["clock"]["mode"] = clock
    if speed is not None:
        data["clock"]["speed"] = speed
    if safety_mode is not None:
        data["safety"]["mode"] = safety_mode
    if faults:
        data["faults"] = [*data["faults"], *faults]
    return parse_scenario(data, "<command line>")


def fault_problems(entry: dict[str, Any]) -> list[str]:
    """What is wrong with one ``[[faults]]`` entry, one problem per line with its field
    (empty when it is a valid fault)."""
    try:
        _FAULT_ADAPTER.validate_python(entry)
    except ValidationError as exc:
        return _format_errors(exc)
    return []


_FAULT_ADAPTER: TypeAdapter[Any] = TypeAdapter(FaultSpec)


_T = TypeVar("_T")

#: scenarios whose derived facts :func:`once_per_scenario` keeps, per function
SCENARIOS_KEPT = 8


def once_per_scenario(fact: Callable[[Scenario], _T]) -> Callable[[Scenario], _T]:
    """``fact(scenario)`` computed once per scenario object (for the last
    :data:`SCENARIOS_KEPT`): a scenario is frozen, and every agent of a process asks the same
    facts of the same one (at N = 1,000, asked afresh, they made start-up O(N^2)). The
    scenario is held, so its id is not reused while its fact is kept; the fact must not be
    changed by its callers."""
    kept: dict[int, tuple[Scenario, _T]] = {}

    @functools.wraps(fact)
    def once(scenario: Scenario) -> _T:
        known = kept.get(id(scenario))
        if known is not None and known[0] is scenario:
            return known[1]
        value = fact(scenario)
        if len(kept) >= SCENARIOS_KEPT:
            del kept[next(iter(kept))]
        kept[id(scenario)] = (scenario, value)
        return value

    return once


_Topology = tuple[tuple[int, ...], dict[int, tuple[int, ...]],
                  dict[int, tuple[EdgeConfig, ...]]]


@once_per_scenario
def _topology_of(scenario: Scenario) -> _Topology:
    """``scenario``'s sorted UAV ids, each UAV's sorted neighbours and its edges in the
    file's order."""
    joined: dict[int, set[int]] = {}
    edges_of: dict[int, list[EdgeConfig]] = {}
    for edge in scenario.formation.edges:
        joined.setdefault(edge.a, set()).add(edge.b)
        joined.setdefault(edge.b, set()).add(edge.a)
        edges_of.setdefault(edge.a, []).append(edge)
        edges_of.setdefault(edge.b, []).append(edge)  # a != b (EdgeConfig's check)
    return (tuple(sorted(u.id for u in scenario.uavs)),
            {uav: tuple(sorted(ends)) for uav, ends in joined.items()},
            {uav: tuple(edges) for uav, edges in edges_of.items()})
