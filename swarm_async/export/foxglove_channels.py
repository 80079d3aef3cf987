"""The Foxglove channels of a swarm run, written the same way to an MCAP file (export) and to
a live WebSocket server (``--foxglove``): both log into a ``foxglove.Context`` through
:class:`SwarmChannels`; only the sink differs.

Topics (docs/results-format.md, "MCAP export"):

| topic | schema | when |
|---|---|---|
| ``/scene/static`` | foxglove.SceneUpdate | path (line strip), obstacles (cylinders R and R + dR) |
| ``/scene/swarm`` | foxglove.SceneUpdate | per tick: an arrow per UAV (tracker yellow, dead red), its id, the virtual target, the formation edges |
| ``/tf`` | foxglove.FrameTransforms | per tick: ``world`` -> ``uav<id>`` for every UAV |
| ``/uav/<id>/pose`` | foxglove.PoseInFrame | per tick, one per UAV (frame ``world``) |
| ``/uav/<id>/numbers`` | swarm_async.UavNumbers (JSON) | per tick: that UAV's numbers |
| ``/formation`` | swarm_async.Formation (JSON) | per tick: distance and shape error per edge, worst ones, separation, clearance, trackers |
| ``/events/solve`` | swarm_async.Solve (JSON) | a UAV solved its FHOCP: which triggers fired |
| ``/events/handover`` | swarm_async.Handover (JSON) | tracker handovers |
| ``/links`` | swarm_async.LinkQuality (JSON) | with radio or wind, every second: each formation link's chance of loss over the last 5 s, the wind at each UAV |
| ``/events/log`` | swarm_async.Event (JSON) | every other event line |
| ``/summary`` | swarm_async.Summary (JSON) | once, at the end (export only) |

Times: ``log_time`` and every message timestamp are the simulated time (ns since t = 0,
which Foxglove shows as 1970-01-01 00:00:00). Positions in m (east, north), z = 0.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from swarm_async.scene import Scene

FRAME = "world"

STATIC_TOPIC = "/scene/static"
SWARM_TOPIC = "/scene/swarm"
TF_TOPIC = "/tf"
FORMATION_TOPIC = "/formation"
SOLVE_TOPIC = "/events/solve"
HANDOVER_TOPIC = "/events/handover"
EVENT_TOPIC = "/events/log"
LINKS_TOPIC = "/links"
SUMMARY_TOPIC = "/summary"


def pose_topic(uav: int) -> str:
    return f"/uav/{uav}/pose"


def numbers_topic(uav: int) -> str:
    return f"/uav/{uav}/numbers"


def _object(title: str, props: Mapping[str, Any]) -> dict[str, Any]:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
            "type": "object", "properties": dict(props)}


NUM = {"type": ["number", "null"]}
INT = {"type": "integer"}
BOOL = {"type": ["boolean", "null"]}
EDGE_MAP = {"type": "object", "additionalProperties": {"type": "number"}}

#: JSON schemas of the project's own channels (name -> schema)
JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    "swarm_async.UavNumbers": _object("one UAV at one tick (trajectory.csv row; live: the snapshot's subset)", {
        "t": NUM, "tick": INT, "uav": INT, "px": NUM, "py": NUM, "v": NUM, "theta": NUM,
        "a": NUM, "omega": NUM, "tracker": BOOL, "solved": BOOL, "fired": {"type": "string"},
        "vt_s": NUM, "vt_x": NUM, "vt_y": NUM, "vt_speed": NUM, "S": NUM, "S_star": NUM,
        "on_arc": BOOL, "msg_sent": NUM, "msg_received": NUM, "msg_dropped": NUM,
        "msg_late": NUM, "msg_rejected": NUM, "agent_alive": BOOL, "solves": NUM,
        "solve_ms": NUM, "missed": NUM,
    }),
    "swarm_async.Formation": _object("swarm-wide figures at one tick", {
        "t": NUM, "tick": INT, "distance_error_m": EDGE_MAP, "shape_error_m": EDGE_MAP,
        "max_abs_distance_error_m": NUM, "max_shape_error_m": NUM, "min_separation_m": NUM,
        "min_clearance_m": NUM, "trackers": {"type": "array", "items": INT},
    }),
    "swarm_async.Solve": _object("a solve of one UAV", {
        "t": NUM, "tick": INT, "uav": INT, "fired": {"type": "array", "items": {"type": "string"}},
        "cost": NUM, "solve_ms": NUM,
    }),
    "swarm_async.Handover": _object("a tracker handover", {
        "t": NUM, "tick": INT, "from": INT, "to": INT, "obstacle": {"type": ["integer", "null"]},
        "phase": {"type": "string"}, "messages": NUM,
    }),
    "swarm_async.LinkQuality": _object("radio link quality and wind (a link_quality event)", {
        "t": NUM, "tick": INT, "loss": EDGE_MAP,
        "edges": {"type": "array", "items": _object("one directed link", {
            "link": {"type": "string"}, "loss": NUM})},
        "wind": {"type": "array", "items": _object("the wind at one UAV, m/s", {
            "uav": INT, "x": NUM, "y": NUM, "speed": NUM})},
    }),
    "swarm_async.Event": _object("an events.jsonl line", {
        "t": NUM, "tick": INT, "type": {"type": "string"},
    }),
    "swarm_async.Summary": _object("summary.json", {"schema": INT, "scenario": {"type": "string"}}),
}


@dataclass(frozen=True)
class UavFrame:
    """One UAV at one tick: position (m), heading (rad, CCW from east), role, liveness and
    the numbers of its ``/uav/<id>/numbers`` message."""

    id: int
    x: float
    y: float
    theta: float
    tracker: bool
    alive: bool
    numbers: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class TickFrame:
    """Everything logged at one tick; ``t`` simulated time (s)."""

    tick: int
    t: float
    uavs: Sequence[UavFrame]
    vt: tuple[float, float] | None
    formation: Mapping[str, Any]


def ns(t: float) -> int:
    """Simulated seconds -> integer nanoseconds."""
    return int(round(t * 1e9))


class SwarmChannels:
    """Creates the run's channels in ``context`` and logs frames, events and the summary."""

    def __init__(self, context: Any, scene: Scene) -> None:
        import foxglove
        from foxglove import channels as fc

        self.scene = scene
        self._m = __import__("foxglove.messages", fromlist=["messages"])
        self.static = fc.SceneUpdateChannel(STATIC_TOPIC, context=context)
        self.swarm = fc.SceneUpdateChannel(SWARM_TOPIC, context=context)
        self.tf = fc.FrameTransformsChannel(TF_TOPIC, context=context)
        self.poses = {i: fc.PoseInFrameChannel(pose_topic(i), context=context) for i in scene.uav_ids}

        def json_channel(topic: str, schema: str) -> Any:
            return foxglove.Channel(
                topic, context=context, message_encoding="json",
                schema=foxglove.Schema(name=schema, encoding="jsonschema",
                                       data=json.dumps(JSON_SCHEMAS[schema]).encode()),
            )

        self.numbers = {i: json_channel(numbers_topic(i), "swarm_async.UavNumbers")
                        for i in scene.uav_ids}
        self.formation = json_channel(FORMATION_TOPIC, "swarm_async.Formation")
        self.solve = json_channel(SOLVE_TOPIC, "swarm_async.Solve")
        self.handover = json_channel(HANDOVER_TOPIC, "swarm_async.Handover")
        self.events = json_channel(EVENT_TOPIC, "swarm_async.Event")
        self.links = json_channel(LINKS_TOPIC, "swarm_async.LinkQuality")
        self.summary = json_channel(SUMMARY_TOPIC, "swarm_async.Summary")

    # -- message builders ----------------------------------------------------------------

    def _stamp(self, t: float) -> Any:
        n = ns(t)
        return self._m.Timestamp(n // 1_000_000_000, n % 1_000_000_000)

    def _pose(self, x: float, y: float, yaw: float = 0.0, z: float = 0.0) -> Any:
        m = self._m
        return m.Pose(position=m.Vector3(x=x, y=y, z=z),
                      orientation=m.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))

    def _color(self, r: float, g: float, b: float, a: float = 1.0) -> Any:
        return self._m.Color(r=r, g=g, b=b, a=a)

    def static_update(self, t: float) -> Any:
        """Path and obstacles (entities that never expire)."""
        m = self._m
        stamp = self._stamp(t)
        entities = [m.SceneEntity(
            timestamp=stamp, frame_id=FRAME, id="path",
            lines=[m.LinePrimitive(
                type=m.LinePrimitiveLineType.LineStrip, pose=self._pose(0, 0), thickness=2.0,
                scale_invariant=True, color=self._color(0.3, 0.8, 0.3),
                points=[m.Point3(x=float(x), y=float(y), z=0.0) for x, y in self.scene.path_xy])],
        )]
        for o in self.scene.obstacles:
            cx, cy = o.center_m
            entities.append(m.SceneEntity(
                timestamp=stamp, frame_id=FRAME, id=f"obstacle-{o.id}",
                cylinders=[
                    m.CylinderPrimitive(pose=self._pose(cx, cy, z=10.0),
                                        size=m.Vector3(x=2 * o.radius_m, y=2 * o.radius_m, z=20.0),
                                        bottom_scale=1.0, top_scale=1.0, color=self._color(0.9, 0.2, 0.2, 0.7)),
                    m.CylinderPrimitive(pose=self._pose(cx, cy, z=1.0),
                                        size=m.Vector3(x=2 * o.avoid_radius, y=2 * o.avoid_radius, z=2.0),
                                        bottom_scale=1.0, top_scale=1.0, color=self._color(1.0, 0.8, 0.1, 0.25)),
                ],
                texts=[m.TextPrimitive(pose=self._pose(cx, cy, z=25.0), billboard=True, font_size=14.0,
                                       scale_invariant=True, color=self._color(1, 1, 1),
                                       text=f"O{o.id} R {o.radius_m:.0f} m + {o.safe_distance_m:.0f} m")],
            ))
        return m.SceneUpdate(entities=entities)

    def swarm_update(self, frame: TickFrame) -> Any:
        m = self._m
        stamp = self._stamp(frame.t)
        entities = []
        for u in frame.uavs:
            color = (self._color(1.0, 0.85, 0.0) if u.tracker else self._color(0.2, 0.8, 1.0))
            if not u.alive:
                color = self._color(1.0, 0.1, 0.1)
            entities.append(m.SceneEntity(
                timestamp=stamp, frame_id=FRAME, id=f"uav-{u.id}",
                arrows=[m.ArrowPrimitive(pose=self._pose(u.x, u.y, u.theta), shaft_length=24.0,
                                         shaft_diameter=6.0, head_length=16.0, head_diameter=16.0,
                                         color=color)],
                texts=[m.TextPrimitive(pose=self._pose(u.x, u.y, z=20.0), billboard=True, font_size=12.0,
                                       scale_invariant=True, color=self._color(1, 1, 1),
                                       text=f"{u.id}{' T' if u.tracker else ''}")],
            ))
        if frame.vt is not None:
            entities.append(m.SceneEntity(
                timestamp=stamp, frame_id=FRAME, id="virtual-target",
                spheres=[m.SpherePrimitive(pose=self._pose(*frame.vt), size=m.Vector3(x=20.0, y=20.0, z=20.0),
                                           color=self._color(0.9, 0.2, 0.9))],
            ))
        pos = {u.id: (u.x, u.y) for u in frame.uavs}
        points = []
        for e in self.scene.edges:
            if e.a in pos and e.b in pos:
                points += [m.Point3(x=pos[e.a][0], y=pos[e.a][1], z=0.0),
                           m.Point3(x=pos[e.b][0], y=pos[e.b][1], z=0.0)]
        if points:
            entities.append(m.SceneEntity(
                timestamp=stamp, frame_id=FRAME, id="edges",
                lines=[m.LinePrimitive(type=m.LinePrimitiveLineType.LineList, pose=self._pose(0, 0),
                                       thickness=1.0, scale_invariant=True,
                                       color=self._color(0.7, 0.7, 0.7, 0.6), points=points)],
            ))
        return m.SceneUpdate(entities=entities)

    # -- logging ---------------------------------------------------------------------------

    def log_static(self, t: float) -> None:
        self.static.log(self.static_update(t), log_time=ns(t))

    def log_frame(self, frame: TickFrame) -> None:
        """Scene, transforms, one pose and one numbers message per UAV, the formation."""
        m = self._m
        when = ns(frame.t)
        stamp = self._stamp(frame.t)
        self.swarm.log(self.swarm_update(frame), log_time=when)
        transforms = []
        for u in frame.uavs:
            pose = self._pose(u.x, u.y, u.theta)
            transforms.append(m.FrameTransform(
                timestamp=stamp, parent_frame_id=FRAME, child_frame_id=f"uav{u.id}",
                translation=m.Vector3(x=u.x, y=u.y, z=0.0),
                rotation=m.Quaternion(x=0.0, y=0.0, z=math.sin(u.theta / 2), w=math.cos(u.theta / 2)),
            ))
            if u.id in self.poses:
                self.poses[u.id].log(m.PoseInFrame(timestamp=stamp, frame_id=FRAME, pose=pose),
                                     log_time=when)
                self.numbers[u.id].log(_jsonable(dict(u.numbers)), log_time=when)
        self.tf.log(m.FrameTransforms(transforms=transforms), log_time=when)
        self.formation.log(_jsonable(dict(frame.formation)), log_time=when)

    def log_event(self, event: Mapping[str, Any]) -> None:
        """One events.jsonl line on its channel (solve, handover, or the log)."""
        if event.get("type") == "link_quality":
            self.links.log(_jsonable(link_quality_message(event)),
                           log_time=ns(float(event.get("t", 0.0))))
            return
        by_type: dict[str, Any] = {"solve": self.solve, "handover": self.handover}
        channel = by_type.get(str(event.get("type")), self.events)
        channel.log(_jsonable(dict(event)), log_time=ns(float(event.get("t", 0.0))))

    def log_summary(self, t: float, summary: Mapping[str, Any]) -> None:
        self.summary.log(_jsonable(dict(summary)), log_time=ns(t))


def link_quality_message(event: Mapping[str, Any]) -> dict[str, Any]:
    """A ``link_quality`` event as the ``/links`` message: its maps, and the same as lists
    (``edges[k].loss``, ``wind[k].speed``) for Foxglove's plots."""
    loss = dict(event.get("loss", {}))
    wind = dict(event.get("wind_mps", {}))
    return {
        "t": event.get("t"), "tick": event.get("tick"), "loss": loss,
        "edges": [{"link": k, "loss": v} for k, v in loss.items()],
        "wind": [{"uav": int(u), "x": w[0], "y": w[1], "speed": math.hypot(w[0], w[1])}
                 for u, w in wind.items()],
    }


def _jsonable(value: Any) -> Any:
    """NaN and infinities as null (JSON has neither)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def formation_figures(
    scene: Scene,
    tick: int,
    t: float,
    xy: Mapping[int, tuple[float, float]],
    psi: float | None,
    trackers: Sequence[int],
) -> dict[str, Any]:
    """The ``/formation`` message of one instant: per-edge distance and shape errors (m),
    their worst, the smallest separation and obstacle clearance at this instant (m)."""
    import numpy as np

    from swarm_async.scene import distance_errors, min_clearance, min_separation, shape_errors

    edges = [e for e in scene.edges if e.a in xy and e.b in xy]
    dist = distance_errors(edges, xy)
    shape = shape_errors(edges, xy, psi) if psi is not None else {}
    pts = np.array([xy[i] for i in sorted(xy)], dtype=float).reshape(-1, 2)
    return {
        "t": t, "tick": tick, "distance_error_m": dist, "shape_error_m": shape,
        "max_abs_distance_error_m": max((abs(v) for v in dist.values()), default=None),
        "max_shape_error_m": max(shape.values(), default=None),
        "min_separation_m": min_separation(pts), "min_clearance_m": min_clearance(pts, scene.obstacles),
        "trackers": sorted(trackers),
    }
