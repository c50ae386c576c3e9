"""The tables of a scenario file, each checked into its `beaconbot.config.schema` value:
`[robot]`, `[camera]`, `[[beacons]]`, `[[stages]]`, `[motion]`, `[estimate]`, `[control]`
(with `CONTROL_KEYS`, the ranges of its numbers), the lap count, and the checks across
tables (beacons overlapping each other or the robot's start, gates too narrow or too
wide, moving beacons for tasks that take them). The `[faults]` table is
`beaconbot.config.faults_table`'s.

Which task takes what comes from its registry entry (`beaconbot.config.names.TASKS`);
every problem raises `ScenarioError` through the `_Checker` (`beaconbot.config.checker`).
"""

from __future__ import annotations

import math
from typing import Any

from beaconbot.config.arena import (
    BEACON_RADIUS,
    FIELD_SIZE,
    MIN_GATE_WIDTH,
    ROBOT_START_RADIUS,
    ROBOT_WIDTH,
)
from beaconbot.config.checker import _Checker, _short, _tname
from beaconbot.config.names import (
    ASSOCIATORS,
    AUTOPILOTS,
    FILTERS,
    TASKS,
    check_plugin,
    is_plugin,
)
from beaconbot.config.schema import (
    ACTIVE_MODES,
    CAMERA_MODES,
    MOTION_MODES,
    Beacon,
    CameraConfig,
    EstimateConfig,
    MotionConfig,
    RobotConfig,
    Stage,
)


def _tasks_with(flag: str) -> list[str]:
    """The tasks whose registry entry sets `flag` (config.names.TaskEntry)."""
    return [t for t, e in TASKS.items() if getattr(e, flag) not in (False, "forbidden")]


def _laps(c: _Checker, doc: dict, task: str, entry) -> int | None:
    """The lap count (>= 1): required by the tasks with laps, refused by the others."""
    if "laps" in doc:
        if not entry.laps:
            c.fail("laps", f"only for task {' or '.join(_tasks_with('laps'))}, not {task}")
        return c.integer(doc["laps"], "laps", lo=1, hi=1000)
    if entry.laps:
        c.fail("laps", f"missing (task {task} needs a lap count >= 1)")
    return None


def _task_table(c: _Checker, doc: dict, task: str, key: str, parse, missing: str | None):
    """A table only some tasks take ([motion], [estimate]: TaskEntry.motion / .estimate):
    parsed if given, refused for other tasks; where the task needs it, `missing` (a
    reason) or, with missing None, the table's defaults."""
    wanted = getattr(TASKS[task], key)
    if key in doc:
        if not wanted:
            c.fail(key, f"only for task {' or '.join(_tasks_with(key))}, not {task}")
        return parse(c, doc[key])
    if wanted:
        if missing is not None:
            c.fail(key, f"missing (task {task} {missing})")
        return parse(c, {})
    return None


def _check_moving(c: _Checker, beacons: tuple[Beacon, ...], task: str, entry) -> None:
    """Moving beacons: required by some tasks, refused by those that forbid them."""
    moving = [i for i, b in enumerate(beacons) if b.velocity != (0.0, 0.0)]
    if entry.moving == "required" and not moving:
        c.fail("beacons", f"task {task} needs a beacon with a non-zero velocity")
    if entry.moving == "forbidden" and moving:
        c.fail(f"beacons[{moving[0]}].velocity",
               f"moving beacons only in task {' or '.join(_tasks_with('moving'))}, not {task}")


def _robot(c: _Checker, t: Any) -> RobotConfig:
    """[robot]: the start pose, `start = [x, y, heading]` in m, m, rad or `start_deg =
    [x, y, heading]` in m, m, deg (angles are radians unless the key ends in _deg): within
    1000 m of the origin (as beacons), the heading within +-2 pi (a larger one is most
    likely degrees, and the message says so) or +-360 deg."""
    t = c.table(t, "robot")
    c.keys(t, "robot", ("start", "start_deg"))
    if "start" in t and "start_deg" in t:
        c.fail("robot.start_deg", "give start (heading in rad) or start_deg, not both")
    key = "robot.start_deg" if "start_deg" in t else "robot.start"
    start = c.vector(t.get(key.split(".")[1], [0.0, 0.0, 0.0]), key, 3)
    if max(abs(start[0]), abs(start[1])) > 1000.0:
        c.fail(key, "the position must lie within 1000 m of the origin")
    if key == "robot.start_deg":
        if abs(start[2]) > 360.0:
            c.fail("robot.start_deg[2]", f"the heading is in degrees, within +-360; got {start[2]:g}")
        start = (start[0], start[1], math.radians(start[2]))
    elif abs(start[2]) > 2 * math.pi:
        c.fail("robot.start[2]", f"the heading is in radians, within +-2 pi; got {start[2]:g}"
               + (f" (in degrees? then write start_deg = [{start[0]:g}, {start[1]:g}, "
                  f"{start[2]:g}])" if abs(start[2]) <= 360 else ""))
    return RobotConfig(start=start)  # type: ignore[arg-type]


def _camera(c: _Checker, t: Any) -> CameraConfig:
    """[camera]: the given keys checked, the others CameraConfig's defaults."""
    t = c.table(t, "camera")
    allowed = ("rate_hz", "noise_deg", "fov_deg", "mode", "identities",
               "detection_probability", "clutter_rate", "offset_d", "latency_s",
               "dropout_probability", "outlier_probability")
    c.keys(t, "camera", allowed)
    d = CameraConfig()
    kw: dict[str, Any] = {}
    if "rate_hz" in t:
        kw["rate_hz"] = c.number(t["rate_hz"], "camera.rate_hz", positive=True, hi=1000.0)
    if "noise_deg" in t:
        kw["noise_deg"] = c.number(t["noise_deg"], "camera.noise_deg", nonneg=True, hi=45.0)
    if "fov_deg" in t:
        kw["fov_deg"] = c.number(t["fov_deg"], "camera.fov_deg", lo=0.0, lo_open=True, hi=360.0)
    if "mode" in t:
        kw["mode"] = c.string(t["mode"], "camera.mode", CAMERA_MODES)
    if "identities" in t:
        kw["identities"] = c.boolean(t["identities"], "camera.identities")
    # a camera that detects nothing (0) or loses every frame (1) sees nothing
    for k, opens in (("detection_probability", dict(lo_open=True)),
                     ("dropout_probability", dict(hi_open=True)), ("outlier_probability", {})):
        if k in t:
            kw[k] = c.number(t[k], f"camera.{k}", lo=0.0, hi=1.0, **opens)
    if "clutter_rate" in t:
        kw["clutter_rate"] = c.number(t["clutter_rate"], "camera.clutter_rate", nonneg=True, hi=100.0)
    if "offset_d" in t:
        kw["offset_d"] = c.number(t["offset_d"], "camera.offset_d", lo=-1.0, hi=1.0)
    if "latency_s" in t:
        kw["latency_s"] = c.number(t["latency_s"], "camera.latency_s", nonneg=True, hi=10.0)
    return CameraConfig(**{**d.__dict__, **kw})


def _array_of_tables(c: _Checker, lst: Any, name: str, allowed: tuple[str, ...],
                     required: str):
    """The entries of an array of tables [[name]], one at a time: (its key `name[i]`, the
    table), each checked to be a table with only `allowed` keys and with `required`.
    A generator, so that entry i is checked, then used, before entry i + 1 is read."""
    if not isinstance(lst, list):
        c.fail(name, f"must be an array of tables ([[{name}]]), got {_tname(lst)}")
    for i, t in enumerate(lst):
        key = f"{name}[{i}]"
        t = c.table(t, key)
        c.keys(t, key, allowed)
        if required not in t:
            c.fail(f"{key}.{required}", "missing (required)")
        yield key, t


def _beacons(c: _Checker, lst: Any) -> tuple[Beacon, ...]:
    """[[beacons]]: positions (m, within 1000 m of the origin) and velocities (<= 10 m/s)."""
    out = []
    for key, b in _array_of_tables(c, lst, "beacons", ("pos", "velocity"), "pos"):
        pos = c.vector(b["pos"], f"{key}.pos", 2)
        if max(abs(pos[0]), abs(pos[1])) > 1000.0:
            c.fail(f"{key}.pos", "must lie within 1000 m of the origin")
        vel = c.vector(b.get("velocity", [0.0, 0.0]), f"{key}.velocity", 2)
        if math.hypot(*vel) > 10.0:
            c.fail(f"{key}.velocity", "speed must be <= 10 m/s")
        out.append(Beacon(pos=pos, velocity=vel))  # type: ignore[arg-type]
    return tuple(out)


def _stages(c: _Checker, lst: Any, n_beacons: int, task: str) -> tuple[Stage, ...]:
    """[[stages]]: 1 or 2 beacon indices each, as many and as large as the task needs."""
    out = []
    for key, s in _array_of_tables(c, lst, "stages", ("beacons",), "beacons"):
        idx = s["beacons"]
        if not isinstance(idx, list) or len(idx) not in (1, 2):
            c.fail(f"{key}.beacons", f"must be a list of 1 or 2 beacon indices, got {_short(idx)}")
        ids = tuple(c.integer(j, f"{key}.beacons[{k}]", lo=0) for k, j in enumerate(idx))
        for k, j in enumerate(ids):
            if j >= n_beacons:
                c.fail(f"{key}.beacons[{k}]",
                       f"index {j} out of range: there are {n_beacons} beacons (0..{n_beacons - 1})")
        if len(ids) == 2 and ids[0] == ids[1]:
            c.fail(f"{key}.beacons", "a gate needs two different beacons")
        out.append(Stage(beacons=ids))
    entry = TASKS[task]
    if entry.stages == "required" and not out:
        c.fail("stages", f"task {task} needs at least one [[stages]] entry")
    if entry.one_gate and (len(out) != 1 or len(out[0].beacons) != 2):
        c.fail("stages", f"task {task} needs exactly one stage with two beacons")
    for i, s in enumerate(out):
        if len(s.beacons) not in entry.stage_sizes:
            c.fail(f"stages[{i}].beacons", f"task {task} needs gates: two beacon indices"
                   if entry.stage_sizes == (2,) else f"task {task} needs one beacon index per stage")
    return tuple(out)


def _motion(c: _Checker, t: Any) -> MotionConfig:
    """[motion]: mode, v (m/s), omega amplitude (rad/s) and angular frequency (rad/s)."""
    t = c.table(t, "motion")
    c.keys(t, "motion", ("mode", "v", "omega_amplitude", "omega_frequency"))
    d = MotionConfig()
    return MotionConfig(
        mode=c.string(t.get("mode", d.mode), "motion.mode", MOTION_MODES),
        v=c.number(t.get("v", d.v), "motion.v", lo=-5.0, hi=5.0),
        omega_amplitude=c.number(t.get("omega_amplitude", d.omega_amplitude),
                                 "motion.omega_amplitude", lo=-20.0, hi=20.0),
        omega_frequency=c.number(t.get("omega_frequency", d.omega_frequency),
                                 "motion.omega_frequency", nonneg=True, hi=100.0),
    )


def _estimate(c: _Checker, t: Any) -> EstimateConfig:
    """[estimate]: the filters (each once) and their prior (range sigma up to 100 m, the
    nominal range up to 1000 m: the field is 20 m), gate and substep."""
    t = c.table(t, "estimate")
    c.keys(t, "estimate", ("filters", "prior_sigma_range", "prior_sigma_bearing_deg",
                           "prior_range", "gate_nis", "substep_s"))
    d = EstimateConfig()
    filters = t.get("filters", list(d.filters))
    if not isinstance(filters, list) or not filters:
        c.fail("estimate.filters", f"must be a non-empty list of filter names, got {_short(filters)}")
    names = tuple(_plugin_or(c, f, f"estimate.filters[{i}]", FILTERS)
                  for i, f in enumerate(filters))
    if len(set(names)) != len(names):
        c.fail("estimate.filters", "lists a filter twice")
    gate = t.get("gate_nis", None)
    if gate is not None:
        gate = c.number(gate, "estimate.gate_nis", positive=True, hi=1e6)
    return EstimateConfig(
        filters=names,
        prior_sigma_range=c.number(t.get("prior_sigma_range", d.prior_sigma_range),
                                   "estimate.prior_sigma_range", positive=True, hi=100.0),
        prior_sigma_bearing_deg=c.number(t.get("prior_sigma_bearing_deg", d.prior_sigma_bearing_deg),
                                         "estimate.prior_sigma_bearing_deg", positive=True, hi=90.0),
        prior_range=c.number(t.get("prior_range", d.prior_range), "estimate.prior_range",
                             positive=True, hi=1000.0),
        gate_nis=gate,
        substep_s=c.number(t.get("substep_s", d.substep_s), "estimate.substep_s",
                           positive=True, hi=1.0),
    )


#: [control] keys and their ranges; the values override `beaconbot.control.ControlConfig`.
CONTROL_KEYS = {
    "rate_hz": (1.0, 1000.0),        # control rate; physics runs at the MJCF timestep
    "v_max": (0.05, 2.0),            # m/s cruise speed
    "omega_max": (0.1, 20.0),        # rad/s turn-rate limit
    "k_psi": (0.1, 50.0),            # 1/s steering gain k of (36)
    "accel_max": (0.05, 20.0),       # m/s^2
    "active_weight": (0.01, 1000.0),  # nats/m: blend mode's goal weight (active_control.py)
}


def _control(c: _Checker, t: Any) -> dict:
    """[control]: the CONTROL_KEYS numbers, the filter, autopilot and associator (a name
    or a module:Class), the active mode ("off" left out)."""
    t = c.table(t, "control")
    c.keys(t, "control", tuple(CONTROL_KEYS) + ("filter", "active", "autopilot", "associator"))
    out = {}
    for k, (lo, hi) in CONTROL_KEYS.items():
        if k in t:
            out[k] = c.number(t[k], f"control.{k}", positive=True, lo=lo, hi=hi)
    for key, registry in (("filter", FILTERS), ("autopilot", AUTOPILOTS),
                          ("associator", ASSOCIATORS)):
        if key in t:
            out[key] = _plugin_or(c, t[key], f"control.{key}", registry)
    if "active" in t:
        mode = c.string(t["active"], "control.active", ACTIVE_MODES)
        if mode != "off":          # "off" is the default: the same scenario as no key
            out["active"] = mode
    return out


def _plugin_or(c: _Checker, value: Any, key: str, registry: dict) -> str:
    """A registry name, or a user's class as "module:Class" that can be imported."""
    if isinstance(value, str) and is_plugin(value):
        why = check_plugin(value)
        if why is not None:
            c.fail(key, why)
        return value
    return c.string(value, key, tuple(registry))


def _check_overlaps(c: _Checker, beacons: tuple[Beacon, ...], robot: RobotConfig):
    """Refuse a beacon on the robot's start or on another beacon."""
    x0, y0, _ = robot.start
    for i, b in enumerate(beacons):
        gap = math.hypot(b.pos[0] - x0, b.pos[1] - y0) - BEACON_RADIUS - ROBOT_START_RADIUS
        if gap < 0:
            c.fail(f"beacons[{i}].pos",
                   f"overlaps the robot's start {list(robot.start[:2])} (centres must be "
                   f">= {BEACON_RADIUS + ROBOT_START_RADIUS:.2f} m apart)")
        for j in range(i):
            a = beacons[j]
            if math.hypot(b.pos[0] - a.pos[0], b.pos[1] - a.pos[1]) < 2 * BEACON_RADIUS:
                c.fail(f"beacons[{i}].pos",
                       f"overlaps beacons[{j}] (centres must be >= {2 * BEACON_RADIUS:.2f} m apart)")


def _check_gates(c: _Checker, beacons: tuple[Beacon, ...], stages: tuple[Stage, ...]):
    """Refuse a gate the robot cannot pass or wider than the field."""
    for k, st in enumerate(stages):
        if len(st.beacons) != 2:
            continue
        a, b = (beacons[i].pos for i in st.beacons)
        w = math.hypot(a[0] - b[0], a[1] - b[1])
        if w < MIN_GATE_WIDTH:
            c.fail(f"stages[{k}].beacons",
                   f"gate {list(st.beacons)} is {w:.3f} m wide (between centres): narrower "
                   f"than the robot can pass; it needs >= {MIN_GATE_WIDTH:.2f} m "
                   f"(robot {ROBOT_WIDTH} m + 2 x beacon radius {BEACON_RADIUS} m)")
        if w > FIELD_SIZE:
            c.fail(f"stages[{k}].beacons",
                   f"gate {list(st.beacons)} is {w:.1f} m wide: wider than the field "
                   f"(<= {FIELD_SIZE:g} m)")

