"""Scenario files: load and validate them into `beaconbot.config.schema.Scenario`.

The format is TOML, one file a scenario (the files in `scenarios/` show every table).
Everything is checked before anything runs: unknown keys, wrong types, impossible values, unknown
tasks, beacons overlapping each other or the robot's start, stage indices out of range,
tasks that need stages without them. Every problem raises `ScenarioError(file, key,
reason)`, whose `.line()` is the one line the command line prints.

Units: metres, seconds, radians -- except the camera's `noise_deg` / `fov_deg` and the
estimate prior's `prior_sigma_bearing_deg`, which are degrees as their names say.

Optional keys added on top of interfaces.md (documented in docs/estimation.md):
- `[camera] offset_d` (m): the camera sits at x' = -offset_d on the body X' axis
  (errata 4 of the paper: alpha = atan2(y', x' + d)); `latency_s` (s);
  `dropout_probability` (whole frames lost); `outlier_probability` (a bearing replaced by a
  uniform one inside the field of view).
- `[estimate]` (task `estimate` only): `filters`, `prior_sigma_range` (m),
  `prior_sigma_bearing_deg`, `prior_range` (m, nominal range when the prior comes from the
  first bearing), `gate_nis`, `substep_s`.
- `[faults]` (docs/robustness.md): camera blackouts (`drop_bursts`, `drop_burst_rate`,
  `drop_burst_s`), `beacon_off`, `slip_patches`, `saturation`, `stuck_wheel`.

Where the TOML text is at hand, an error also gives the line of the offending key
(` (line N)` at the end; syntax errors carry tomllib's own line and column).
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any

from beaconbot.config.arena import (
    BEACON_RADIUS,
    FIELD_SIZE,
    MIN_GATE_WIDTH,
    ROBOT_START_RADIUS,
    ROBOT_WIDTH,
)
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
    WHEELS,
    Beacon,
    CameraConfig,
    EstimateConfig,
    FaultsConfig,
    MotionConfig,
    RobotConfig,
    Scenario,
    SlipPatch,
    Stage,
)
from beaconbot.errors import BeaconbotError


class ScenarioError(BeaconbotError):
    """A scenario file is wrong: which file, which key, and why."""

    def __init__(self, file: str | Path, key: str, reason: str, lineno: int | None = None):
        self.file = str(file)
        self.key = key
        self.reason = reason
        self.lineno = lineno
        super().__init__(self.line())

    def line(self) -> str:
        where = f" (line {self.lineno})" if self.lineno else ""
        return f"{self.file}: {self.key}: {self.reason}{where}".replace("\n", " ")


class _Checker:
    def __init__(self, file: str):
        self.file = file

    def fail(self, key: str, reason: str):
        raise ScenarioError(self.file, key, reason)

    def table(self, doc: Any, key: str) -> dict:
        if not isinstance(doc, dict):
            self.fail(key, f"must be a table, got {_tname(doc)}")
        return doc

    def keys(self, table: dict, prefix: str, allowed: tuple[str, ...]):
        for k in table:
            if k not in allowed:
                where = f"{prefix}.{k}" if prefix else k
                self.fail(where, f"unknown key; valid keys here: {', '.join(allowed)}")

    def number(self, value: Any, key: str, *, positive=False, nonneg=False,
               lo=None, hi=None, lo_open=False, hi_open=False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"must be a number, got {_tname(value)}")
        x = float(value)
        if not math.isfinite(x):
            self.fail(key, f"must be finite, got {value!r}")
        if positive and not x > 0:
            self.fail(key, f"must be > 0, got {value!r}")
        if nonneg and x < 0:
            self.fail(key, f"must be >= 0, got {value!r}")
        if lo is not None and (x <= lo if lo_open else x < lo):
            self.fail(key, f"must be {'>' if lo_open else '>='} {lo}, got {value!r}")
        if hi is not None and (x >= hi if hi_open else x > hi):
            self.fail(key, f"must be {'<' if hi_open else '<='} {hi}, got {value!r}")
        return x

    def integer(self, value: Any, key: str, *, lo: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"must be an integer, got {_tname(value)}")
        if lo is not None and value < lo:
            self.fail(key, f"must be >= {lo}, got {value!r}")
        return int(value)

    def boolean(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            self.fail(key, f"must be true or false, got {_tname(value)}")
        return value

    def string(self, value: Any, key: str, choices: tuple[str, ...] | None = None) -> str:
        if not isinstance(value, str):
            self.fail(key, f"must be a string, got {_tname(value)}")
        if choices is not None and value not in choices:
            self.fail(key, f"must be one of {', '.join(choices)}; got {value!r}")
        return value

    def vector(self, value: Any, key: str, n: int) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != n:
            self.fail(key, f"must be a list of {n} numbers, got {_short(value)}")
        return tuple(self.number(x, f"{key}[{i}]") for i, x in enumerate(value))


def _tname(v: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "a list", dict: "a table"}.get(type(v), type(v).__name__)


def _short(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 40 else s[:37] + "..."


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate one scenario file; raise ScenarioError on any problem."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(path, "file", "no such file") from None
    except IsADirectoryError:
        raise ScenarioError(path, "file", "is a directory, not a scenario file") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(path, "file", f"not UTF-8 text ({e.reason} at byte {e.start})") from None
    except OSError as e:
        raise ScenarioError(path, "file", f"cannot read: {e.strerror}") from None
    return parse_scenario(text, str(path))


def parse_scenario(text: str, file: str = "<string>") -> Scenario:
    """Validate scenario TOML text (see load_scenario)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(file, "syntax", str(e)) from None
    try:
        return scenario_from_dict(doc, file)
    except ScenarioError as e:
        if e.lineno is None and e.file == file:
            e.lineno = _locate(text, e.key)
            e.args = (e.line(),)
        raise


_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\-\s\"']+?)\s*\]\]?\s*(#.*)?$")


_ASSIGN = re.compile(r"^\s*([A-Za-z0-9_\-]+)\s*=")


def _locate(text: str, key: str) -> int | None:
    """Line number (1-based) of a dotted key such as `beacons[2].pos[1]` or `camera.rate_hz`
    in TOML text, or of the nearest enclosing key or table that is written out; None if
    none is (tomllib gives positions only for syntax errors, so this reads the text)."""
    where: dict[str, int] = {}
    table, counts = "", {}
    for n, raw in enumerate(text.splitlines(), 1):
        h = _HEADER.match(raw)
        if h:
            name = h.group(2).strip().replace('"', "").replace("'", "")
            if h.group(1) == "[[":
                counts[name] = counts.get(name, -1) + 1
                table = f"{name}[{counts[name]}]"
                where.setdefault(name, n)
            else:
                table = name
            where.setdefault(table, n)
            continue
        a = _ASSIGN.match(raw)
        if a:
            full = f"{table}.{a.group(1)}" if table else a.group(1)
            where.setdefault(full, n)
    k = key
    while k:
        if k in where:
            return where[k]
        cut = max(k.rfind("."), k.rfind("["))
        if cut <= 0:
            break
        k = k[:cut]
    return None


def scenario_from_dict(doc: dict, file: str = "<dict>") -> Scenario:
    """Validate an already-parsed TOML document."""
    c = _Checker(file)
    c.table(doc, "(top level)")
    c.keys(doc, "", ("name", "task", "duration", "seed", "laps", "robot", "camera",
                     "beacons", "stages", "motion", "estimate", "control", "faults"))
    for required in ("name", "task", "duration"):
        if required not in doc:
            c.fail(required, "missing (required)")
    name = c.string(doc["name"], "name")
    if not name.strip():
        c.fail("name", "must not be empty")
    task = c.string(doc["task"], "task", tuple(TASKS))
    entry = TASKS[task]
    duration = c.number(doc["duration"], "duration", positive=True)
    seed = c.integer(doc.get("seed", 0), "seed", lo=0)
    laps = _laps(c, doc, task, entry)
    robot = _robot(c, doc.get("robot", {}))
    camera = _camera(c, doc.get("camera", {}))
    beacons = _beacons(c, doc.get("beacons", []))
    if not beacons:
        c.fail("beacons", "at least one [[beacons]] entry is needed")
    stages = _stages(c, doc.get("stages", []), len(beacons), task)
    motion = _task_table(c, doc, task, "motion", _motion, "needs a [motion] table")
    estimate = _task_table(c, doc, task, "estimate", _estimate, None)
    control = _control(c, doc.get("control", {}))
    faults = _faults(c, doc.get("faults", {}), len(beacons), duration)
    _check_overlaps(c, beacons, robot)
    if entry.gates_checked:
        _check_gates(c, beacons, stages)
    _check_moving(c, beacons, task, entry)
    if not camera.identities and not entry.anonymous:
        c.fail("camera.identities", ANONYMOUS_ONLY())
    return Scenario(name=name, task=task, duration=duration, seed=seed, laps=laps,
                    robot=robot, camera=camera, beacons=beacons, stages=stages,
                    motion=motion, estimate=estimate, control=control, faults=faults,
                    path=file)


def ANONYMOUS_ONLY() -> str:   # noqa: N802 (a message)
    return ("identities = false is available for tasks "
            + " and ".join(_tasks_with("anonymous")) + " only")


def check_anonymous(scenario: Scenario) -> None:
    """Refuse anonymous detections for a task without support for them (for scenarios
    made in code, which bypass the loader)."""
    if not scenario.camera.identities and not TASKS[scenario.task].anonymous:
        raise ScenarioError(scenario.path, "camera.identities", ANONYMOUS_ONLY())


def _tasks_with(flag: str) -> list[str]:
    """The tasks whose registry entry sets `flag` (config.names.TaskEntry)."""
    return [t for t, e in TASKS.items() if getattr(e, flag) not in (False, "forbidden")]


def _laps(c: _Checker, doc: dict, task: str, entry) -> int | None:
    if "laps" in doc:
        if not entry.laps:
            c.fail("laps", f"only for task {' or '.join(_tasks_with('laps'))}, not {task}")
        return c.integer(doc["laps"], "laps", lo=1)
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
    moving = [i for i, b in enumerate(beacons) if b.velocity != (0.0, 0.0)]
    if entry.moving == "required" and not moving:
        c.fail("beacons", f"task {task} needs a beacon with a non-zero velocity")
    if entry.moving == "forbidden" and moving:
        c.fail(f"beacons[{moving[0]}].velocity",
               f"moving beacons only in task {' or '.join(_tasks_with('moving'))}, not {task}")


def _robot(c: _Checker, t: Any) -> RobotConfig:
    t = c.table(t, "robot")
    c.keys(t, "robot", ("start",))
    start = c.vector(t.get("start", [0.0, 0.0, 0.0]), "robot.start", 3)
    return RobotConfig(start=start)  # type: ignore[arg-type]


def _camera(c: _Checker, t: Any) -> CameraConfig:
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
    for k in ("detection_probability", "dropout_probability", "outlier_probability"):
        if k in t:
            kw[k] = c.number(t[k], f"camera.{k}", lo=0.0, hi=1.0)
    if "detection_probability" in kw and kw["detection_probability"] == 0.0:
        c.fail("camera.detection_probability", "must be > 0 (the camera would see nothing)")
    if "dropout_probability" in kw and kw["dropout_probability"] == 1.0:
        c.fail("camera.dropout_probability", "must be < 1 (every frame would be lost)")
    if "clutter_rate" in t:
        kw["clutter_rate"] = c.number(t["clutter_rate"], "camera.clutter_rate", nonneg=True, hi=100.0)
    if "offset_d" in t:
        kw["offset_d"] = c.number(t["offset_d"], "camera.offset_d", lo=-1.0, hi=1.0)
    if "latency_s" in t:
        kw["latency_s"] = c.number(t["latency_s"], "camera.latency_s", nonneg=True, hi=10.0)
    return CameraConfig(**{**d.__dict__, **kw})


def _beacons(c: _Checker, lst: Any) -> tuple[Beacon, ...]:
    if not isinstance(lst, list):
        c.fail("beacons", f"must be an array of tables ([[beacons]]), got {_tname(lst)}")
    out = []
    for i, b in enumerate(lst):
        key = f"beacons[{i}]"
        b = c.table(b, key)
        c.keys(b, key, ("pos", "velocity"))
        if "pos" not in b:
            c.fail(f"{key}.pos", "missing (required)")
        pos = c.vector(b["pos"], f"{key}.pos", 2)
        if max(abs(pos[0]), abs(pos[1])) > 1000.0:
            c.fail(f"{key}.pos", "must lie within 1000 m of the origin")
        vel = c.vector(b.get("velocity", [0.0, 0.0]), f"{key}.velocity", 2)
        if math.hypot(*vel) > 10.0:
            c.fail(f"{key}.velocity", "speed must be <= 10 m/s")
        out.append(Beacon(pos=pos, velocity=vel))  # type: ignore[arg-type]
    return tuple(out)


def _stages(c: _Checker, lst: Any, n_beacons: int, task: str) -> tuple[Stage, ...]:
    if not isinstance(lst, list):
        c.fail("stages", f"must be an array of tables ([[stages]]), got {_tname(lst)}")
    out = []
    for i, s in enumerate(lst):
        key = f"stages[{i}]"
        s = c.table(s, key)
        c.keys(s, key, ("beacons",))
        if "beacons" not in s:
            c.fail(f"{key}.beacons", "missing (required)")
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
        gate = c.number(gate, "estimate.gate_nis", positive=True)
    return EstimateConfig(
        filters=names,
        prior_sigma_range=c.number(t.get("prior_sigma_range", d.prior_sigma_range),
                                   "estimate.prior_sigma_range", positive=True),
        prior_sigma_bearing_deg=c.number(t.get("prior_sigma_bearing_deg", d.prior_sigma_bearing_deg),
                                         "estimate.prior_sigma_bearing_deg", positive=True, hi=90.0),
        prior_range=c.number(t.get("prior_range", d.prior_range), "estimate.prior_range", positive=True),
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


def _faults(c: _Checker, t: Any, n_beacons: int, duration: float) -> FaultsConfig:
    t = c.table(t, "faults")
    c.keys(t, "faults", ("drop_bursts", "drop_burst_rate", "drop_burst_s", "beacon_off",
                         "slip_patches", "saturation", "stuck_wheel"))

    def entries(key: str, fields: tuple[str, ...]) -> list[tuple[str, dict]]:
        lst = t.get(key, [])
        if not isinstance(lst, list):
            c.fail(f"faults.{key}", f"must be a list of tables, e.g. [{{{fields[0]} = ...}}], "
                                    f"got {_tname(lst)}")
        out = []
        for i, e in enumerate(lst):
            k = f"faults.{key}[{i}]"
            e = c.table(e, k)
            c.keys(e, k, fields)
            for f in fields:
                if f not in e:
                    c.fail(f"{k}.{f}", "missing (required)")
            out.append((k, e))
        return out

    def time(v, key):
        return c.number(v, key, nonneg=True, hi=duration)

    kw: dict[str, Any] = {}
    bursts = []
    for k, e in entries("drop_bursts", ("t", "duration")):
        bursts.append((time(e["t"], f"{k}.t"),
                       c.number(e["duration"], f"{k}.duration", positive=True, hi=duration)))
    kw["drop_bursts"] = tuple(bursts)
    if "drop_burst_rate" in t:
        kw["drop_burst_rate"] = c.number(t["drop_burst_rate"], "faults.drop_burst_rate",
                                         nonneg=True, hi=10.0)
    if "drop_burst_s" in t:
        kw["drop_burst_s"] = c.number(t["drop_burst_s"], "faults.drop_burst_s", positive=True,
                                      hi=60.0)
    off = []
    for k, e in entries("beacon_off", ("beacon", "t")):
        i = c.integer(e["beacon"], f"{k}.beacon", lo=0)
        if i >= n_beacons:
            c.fail(f"{k}.beacon", f"index {i} out of range: there are {n_beacons} beacons "
                                  f"(0..{n_beacons - 1})")
        if any(j == i for j, _ in off):
            c.fail(f"{k}.beacon", f"beacon {i} is switched off twice")
        off.append((i, time(e["t"], f"{k}.t")))
    kw["beacon_off"] = tuple(off)
    patches = []
    for k, e in entries("slip_patches", ("min", "max", "friction")):
        lo = c.vector(e["min"], f"{k}.min", 2)
        hi = c.vector(e["max"], f"{k}.max", 2)
        for a in range(2):
            if not lo[a] < hi[a]:
                c.fail(f"{k}.max", f"must be > min in x and y, got min {list(lo)} max {list(hi)}")
            if hi[a] - lo[a] > FIELD_SIZE or max(abs(lo[a]), abs(hi[a])) > 1000.0:
                c.fail(f"{k}.max", f"the patch must fit in the field (sides <= {FIELD_SIZE:g} m)")
        mu = c.number(e["friction"], f"{k}.friction", lo=0.0, lo_open=True, hi=2.0)
        patches.append(SlipPatch(lo[0], lo[1], hi[0], hi[1], mu))
    kw["slip_patches"] = tuple(patches)
    if "saturation" in t:
        s = c.table(t["saturation"], "faults.saturation")
        c.keys(s, "faults.saturation", ("u_max", "t"))
        if "u_max" not in s:
            c.fail("faults.saturation.u_max", "missing (required)")
        kw["u_max"] = c.number(s["u_max"], "faults.saturation.u_max", lo=0.0, lo_open=True,
                               hi=24.0)
        kw["u_max_t"] = time(s.get("t", 0.0), "faults.saturation.t")
    if "stuck_wheel" in t:
        s = c.table(t["stuck_wheel"], "faults.stuck_wheel")
        c.keys(s, "faults.stuck_wheel", ("wheel", "t"))
        if "wheel" not in s:
            c.fail("faults.stuck_wheel.wheel", "missing (required)")
        kw["stuck_wheel"] = c.string(s["wheel"], "faults.stuck_wheel.wheel", WHEELS)
        kw["stuck_t"] = time(s.get("t", 0.0), "faults.stuck_wheel.t")
    return FaultsConfig(**kw)
