"""The scenario file reference (docs/scenario.md), written from the loader itself.

Every key's type and range come from the checks the loader makes: a `_Checker` that
records each call (`_Recording`) validates example documents that use every key, and
the tables' accepted keys come from the same checker's `keys` calls. Units and meanings
are the only hand-written part (`DOCS`); defaults come from the schema's dataclasses. A
test regenerates the page and compares it with the committed one, and fails on a key the
loader accepts that DOCS does not describe (or the reverse), so the page cannot drift.

    python -m beaconbot.config.reference --write     # rewrite docs/scenario.md
"""

from __future__ import annotations

import dataclasses
import re
import sys
from pathlib import Path

from beaconbot.config.checker import _Checker
from beaconbot.config.schema import (
    CameraConfig,
    ControlConfig,
    EstimateConfig,
    MotionConfig,
    RobotConfig,
)

PAGE = Path(__file__).resolve().parents[2] / "docs" / "scenario.md"

#: key -> (unit, meaning); "[i]" stands for an entry of an array of tables
DOCS = {
    "name": ("", "the scenario's name (in summary.json and the recording)"),
    "task": ("", "the event: what the robot must do and how it is judged"),
    "duration": ("s", "simulated time limit of the episode"),
    "seed": ("", "seed of the camera's noise and the faults' draws (`run --seed` overrides)"),
    "laps": ("", "laps of the figure eight (task figure_eight only, required there)"),
    "robot": ("", "the robot's start"),
    "robot.start": ("m, m, rad", "start pose [x, y, heading] of the axle midpoint, world "
                    "frame; within 1000 m of the origin, the heading within +-2 pi"),
    "robot.start_deg": ("m, m, deg", "the same with the heading in degrees, within +-360 "
                        "(not with start)"),
    "camera": ("", "the onboard camera as a bearing sensor"),
    "camera.rate_hz": ("Hz", "frames per second"),
    "camera.noise_deg": ("deg", "standard deviation of the bearing noise (0: noise-free; the "
                         "filters then assume 0.01 deg)"),
    "camera.fov_deg": ("deg", "full horizontal field of view"),
    "camera.mode": ("", "geometric: bearings from the geometry with line of sight through "
                    "the physics; pixels: rendered images and blob centroids (needs OpenGL)"),
    "camera.identities": ("", "false: anonymous bearings (which beacon is unknown) for the "
                          "tasks that take them"),
    "camera.detection_probability": ("", "chance that a beacon in view is detected in a frame"),
    "camera.clutter_rate": ("1/frame", "mean number of false bearings per frame (Poisson)"),
    "camera.offset_d": ("m", "camera at x' = -offset_d on the body axis, for the kinematic "
                        "estimator (montecarlo); MuJoCo runs take it from the model"),
    "camera.latency_s": ("s", "delay between a frame and its bearings reaching the robot"),
    "camera.dropout_probability": ("", "chance that a whole frame is lost"),
    "camera.outlier_probability": ("", "chance that a bearing is replaced by a uniform one in view"),
    "beacons": ("", "the beacons, in index order (at least one)"),
    "beacons[i].pos": ("m", "[x, y] in the world frame, within 1000 m of the origin"),
    "beacons[i].velocity": ("m/s", "[vx, vy], constant (task moving_beacon only), at most 10 m/s"),
    "stages": ("", "the course card: the beacons to touch (one index) or gates to pass (two)"),
    "stages[i].beacons": ("", "one or two beacon indices"),
    "motion": ("", "the prescribed motion of task estimate"),
    "motion.mode": ("", "spin: v and omega = amplitude cos(frequency t) (the paper's Fig. 6); "
                    "active: chosen online for fastest convergence"),
    "motion.v": ("m/s", "forward speed"),
    "motion.omega_amplitude": ("rad/s", "amplitude of the turn rate"),
    "motion.omega_frequency": ("rad/s", "angular frequency of the turn rate"),
    "estimate": ("", "the estimators of task estimate and their prior"),
    "estimate.filters": ("", "filters to run side by side, each once (names or module:Class)"),
    "estimate.prior_sigma_range": ("m", "prior standard deviation along the first line of sight"),
    "estimate.prior_sigma_bearing_deg": ("deg", "prior standard deviation across it"),
    "estimate.prior_range": ("m", "nominal range of the prior taken from the first bearing"),
    "estimate.gate_nis": ("", "reject a bearing whose innovation squared over its variance "
                          "exceeds this (none: keep all)"),
    "estimate.substep_s": ("s", "integration step of the kinematic estimator"),
    "control": ("", "the loop's settings (overrides of the defaults below)"),
    "control.rate_hz": ("Hz", "control rate; its period must be a whole number of the "
                        "model's 1 ms timesteps"),
    "control.v_max": ("m/s", "cruise speed"),
    "control.omega_max": ("rad/s", "turn-rate limit"),
    "control.k_psi": ("1/s", "steering gain k of the paper's law omega = k psi (36)"),
    "control.accel_max": ("m/s^2", "forward acceleration limit"),
    "control.active_weight": ("nats/m", "active blend: weight of progress toward the target"),
    "control.filter": ("", "the estimator that drives the robot (name or module:Class)"),
    "control.active": ("", "active sensing in the loop: off, look or blend"),
    "control.autopilot": ("", "the robot's computer (name or module:Class)"),
    "control.associator": ("", "anonymous bearings: the tracker's data association (name or "
                           "module:Class)"),
    "faults": ("", "faults injected into the run (docs/robustness.md)"),
    "faults.drop_bursts": ("", "camera blackouts at given times"),
    "faults.drop_bursts[i].t": ("s", "start of the blackout"),
    "faults.drop_bursts[i].duration": ("s", "its length"),
    "faults.drop_burst_rate": ("1/s", "random blackouts per second (Poisson, seeded)"),
    "faults.drop_burst_s": ("s", "length of each random blackout"),
    "faults.beacon_off": ("", "lamps that die during the run"),
    "faults.beacon_off[i].beacon": ("", "the beacon's index"),
    "faults.beacon_off[i].t": ("s", "when its lamp goes dark"),
    "faults.slip_patches": ("", "floor rectangles of lower tyre friction"),
    "faults.slip_patches[i].min": ("m", "[x, y] corner, world frame"),
    "faults.slip_patches[i].max": ("m", "the opposite corner (> min in x and y)"),
    "faults.slip_patches[i].friction": ("", "tyre friction coefficient inside"),
    "faults.saturation": ("", "a sagging supply"),
    "faults.saturation.u_max": ("V", "the motors' voltage limit"),
    "faults.saturation.t": ("s", "from this time on (default 0)"),
    "faults.stuck_wheel": ("", "a wheel that seizes"),
    "faults.stuck_wheel.wheel": ("", "left or right"),
    "faults.stuck_wheel.t": ("s", "from this time on (default 0)"),
}

#: documents that together use every key (all valid)
_BEACON = [{"pos": [1.5, 0.0]}, {"pos": [2.0, 1.0]}, {"pos": [2.0, 1.5]}]
EXAMPLES = [
    {"name": "estimate", "task": "estimate", "duration": 6.0, "seed": 1,
     "robot": {"start": [0.0, 0.0, 0.0]},
     "camera": {"rate_hz": 5.0, "noise_deg": 0.3, "fov_deg": 90.0, "mode": "geometric",
                "identities": True, "detection_probability": 0.9, "clutter_rate": 0.1,
                "offset_d": 0.2, "latency_s": 0.05, "dropout_probability": 0.1,
                "outlier_probability": 0.05},
     "beacons": _BEACON[:1],
     "motion": {"mode": "spin", "v": 0.0, "omega_amplitude": 1.0, "omega_frequency": 3.5},
     "estimate": {"filters": ["paper", "ekf"], "prior_sigma_range": 0.3,
                  "prior_sigma_bearing_deg": 3.0, "prior_range": 1.5, "gate_nis": 9.0,
                  "substep_s": 0.01},
     "control": {"rate_hz": 100.0, "v_max": 0.7, "omega_max": 4.0, "k_psi": 3.0,
                 "accel_max": 1.5, "active_weight": 10.0, "filter": "mpekf",
                 "active": "look", "autopilot": "paper", "associator": "gnn"},
     "faults": {"drop_bursts": [{"t": 1.0, "duration": 0.5}], "drop_burst_rate": 0.1,
                "drop_burst_s": 0.5, "beacon_off": [{"beacon": 0, "t": 3.0}],
                "slip_patches": [{"min": [0.5, -0.5], "max": [1.0, 0.5], "friction": 0.1}],
                "saturation": {"u_max": 8.0, "t": 1.0},
                "stuck_wheel": {"wheel": "left", "t": 5.0}}},
    {"name": "eight", "task": "figure_eight", "duration": 60.0, "laps": 2,
     "robot": {"start_deg": [0.0, 0.0, 90.0]}, "beacons": _BEACON[1:],
     "stages": [{"beacons": [0, 1]}]},
    {"name": "moving", "task": "moving_beacon", "duration": 20.0,
     "beacons": [{"pos": [2.0, 0.0], "velocity": [0.0, 0.1]}]},
]

#: keys that take a registry name or a user's "module:Class"
PLUGIN_KEYS = ("estimate.filters", "control.filter", "control.autopilot", "control.associator")
LISTS_OF_TABLES = ("faults.drop_bursts", "faults.beacon_off", "faults.slip_patches")
_TABLE_OF = {"robot": RobotConfig, "camera": CameraConfig, "motion": MotionConfig,
             "estimate": EstimateConfig, "control": ControlConfig}


def _norm(key: str) -> str:
    return re.sub(r"\[\d+\]", "[i]", key)


class _Recording(_Checker):
    """A _Checker that records the kind, bounds and choices of every check, and every
    table's accepted keys."""

    def __init__(self, file: str):
        super().__init__(file)
        self.seen: dict[str, dict] = {}
        self.accepted: dict[str, tuple[str, ...]] = {}
        self._in_vector = False
        self.duration: float | None = None     # the example's, to name bounds by it

    def _log(self, key: str, **info) -> None:
        if not self._in_vector:
            self.seen.setdefault(_norm(key), {}).update(info)

    def keys(self, table, prefix, allowed):
        self.accepted[_norm(prefix)] = tuple(allowed)
        return super().keys(table, prefix, allowed)

    def table(self, doc, key):
        self._log(key, kind="table")
        return super().table(doc, key)

    def number(self, value, key, **kw):
        shown = dict(kw)
        if self.duration is not None and kw.get("hi") == self.duration:
            shown["hi"] = "duration"      # a time within the episode
        self._log(key, kind="number", **shown)
        return super().number(value, key, **kw)

    def integer(self, value, key, *, lo=None, hi=2**63 - 1):
        self._log(key, kind="integer", lo=lo, hi=None if hi == 2**63 - 1 else hi)
        return super().integer(value, key, lo=lo, hi=hi)

    def boolean(self, value, key):
        self._log(key, kind="boolean")
        return super().boolean(value, key)

    def string(self, value, key, choices=None):
        self._log(key, kind="string", choices=choices)
        return super().string(value, key, choices)

    def vector(self, value, key, n):
        self._log(key, kind=f"list of {n} numbers")
        self._in_vector = True
        try:
            return super().vector(value, key, n)
        finally:
            self._in_vector = False


def record() -> _Recording:
    """The loader's checks of every example document, recorded."""
    from beaconbot.config.load import scenario_from_dict
    rec = _Recording("<reference>")
    for doc in EXAMPLES:
        rec.duration = doc["duration"]
        scenario_from_dict(doc, "<reference>", checker=rec)
    return rec


def accepted_keys(rec: _Recording) -> set[str]:
    """Every dotted key the loader accepts (tables included), "[i]" for entries."""
    out = set()
    for prefix, names in rec.accepted.items():
        for n in names:
            base = f"{prefix}.{n}" if prefix else n
            out.add(base)
    return out


def _bound(x) -> str:
    return x if isinstance(x, str) else f"{x:g}"


def _range(info: dict) -> str:
    if info.get("choices"):
        return "one of " + ", ".join(f"`{c}`" for c in info["choices"])
    lo, hi = info.get("lo"), info.get("hi")
    parts = []
    if info.get("positive") and not (lo is not None and lo > 0):
        parts.append("> 0")
    if info.get("nonneg") and lo is None:
        parts.append(">= 0")
    if lo is not None and not (info.get("positive") and lo == 0):
        parts.append(f"{'>' if info.get('lo_open') else '>='} {_bound(lo)}")
    if hi is not None:
        parts.append(f"{'<' if info.get('hi_open') else '<='} {_bound(hi)}")
    return ", ".join(parts)


def _toml(v) -> str:
    """A default as it would be written in the file."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return repr(v)


def _default(key: str) -> str:
    table, _, name = key.partition(".")
    cls = _TABLE_OF.get(table)
    if cls is None or not name:
        return ""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if name not in fields:
        return ""
    f = fields[name]
    v = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    return "none" if v is None else f"`{_toml(v)}`"


RULES = """\
## Rules across tables

- Units are metres, seconds and radians, except keys ending in `_deg` (degrees); frames
  are the world frame (z up, headings counter-clockwise from x) unless a key says body.
- No beacon within 0.25 m (beacon radius 0.05 m + the robot's 0.20 m start radius) of
  the start, no two beacons closer than 0.10 m between centres.
- A gate's two beacons are at least 0.34 m apart (the robot's 0.24 m width plus two beacon
  radii) and at most 20 m (the largest field).
- Stage indices name existing beacons; tasks beacon, gates, figure_eight and snake need
  stages (figure_eight exactly one gate, snake gates only); the other tasks ignore them.
- Times in `[faults]` lie within the duration; a beacon is switched off at most once.
- `[motion]` and `[estimate]` belong to task estimate, `laps` to figure_eight, moving
  beacons to moving_beacon; `identities = false` to the tasks that take anonymous
  bearings.
- A run whose record would not fit in the memory this machine has free, or whose outputs
  would not fit on the output folder's disk, is refused before it starts, naming the key
  that dominates (`beaconbot.config.cost`).
- Files: UTF-8 TOML, a regular file of at most 4 MiB, nesting at most 32 deep.
"""


SWEEPS = """\
## Sweep files (`beaconbot sweep SPEC`)

A sweep runs one base scenario over a grid or a random sample of its keys
(`scenarios/sweeps/noise.toml` is an example):

```toml
base = "../beacon.toml"          # the base scenario, relative to this file
seeds = [1, 2]                   # every point at each seed (or: replicates = 3)

[grid]                           # every combination (a Cartesian product) ...
"camera.noise_deg" = [0.1, 0.5, 2.0]
"camera.fov_deg" = [60.0, 90.0]

# [random]                       # ... or n points drawn from distributions
# n = 8
# seed = 0
# "camera.noise_deg" = { uniform = [0.1, 1.0] }
# "control.k_psi" = { loguniform = [1.0, 6.0] }
# "camera.fov_deg" = { choice = [60.0, 90.0] }
```

A parameter is any dotted key of the tables above; each point is written into the base
scenario and checked by the same loader, so a bad value is reported like a bad scenario
file. At most 100,000 runs a sweep.
"""


def reference() -> str:
    """docs/scenario.md's text."""
    rec = record()
    keys = sorted(accepted_keys(rec), key=lambda k: (k.split(".")[0] != k, k))
    lines = ["# Scenario files", "",
             "A scenario is one TOML file (examples: every file in `scenarios/`). This page",
             "is generated from the loader's own checks (`python -m beaconbot.config.reference",
             "--write`; a test keeps it current). A bad value is refused with one line naming",
             "the file, the key and the reason, and exit status 2.", ""]
    groups: dict[str, list[str]] = {}
    for k in keys:
        groups.setdefault(k.split(".")[0].split("[")[0], []).append(k)
    order = ["name", "task", "duration", "seed", "laps", "robot", "camera", "beacons",
             "stages", "motion", "estimate", "control", "faults"]
    lines += ["## Top level", "", "| key | type | unit | range | default | meaning |",
              "|---|---|---|---|---|---|"]
    for k in order[:5]:
        lines.append(_row(k, rec))
    for g in order[5:]:
        lines += ["", f"## [{g}]" if g not in ("beacons", "stages") else f"## [[{g}]]", "",
                  DOCS[g][1][0].upper() + DOCS[g][1][1:] + ".", "",
                  "| key | type | unit | range | default | meaning |", "|---|---|---|---|---|---|"]
        for k in groups.get(g, []):
            if k != g:
                lines.append(_row(k, rec))
    return "\n".join(lines) + "\n\n" + RULES + "\n" + SWEEPS


def _row(key: str, rec: _Recording) -> str:
    info = rec.seen.get(key, {})
    unit, meaning = DOCS[key]
    kind = info.get("kind", "")
    if key in ("task",):
        from beaconbot.config.names import TASKS
        info = dict(info, choices=tuple(TASKS))
    rng = _range(info)
    if key in PLUGIN_KEYS:
        kind = "list of strings" if key == "estimate.filters" else "string"
        names = rec.seen.get(key + "[i]" if key == "estimate.filters" else key, {})
        rng = " or ".join(x for x in (_range(names), "`module:Class`") if x)
    if key in LISTS_OF_TABLES:
        kind = "list of tables"
    if key == "stages[i].beacons":
        kind, rng = "list of 1 or 2 integers", "beacon indices, >= 0"
    short = key.split(".", 1)[1] if "." in key else key
    return f"| `{short}` | {kind} | {unit} | {rng} | {_default(key)} | {meaning} |"


def main(argv: list[str]) -> int:
    text = reference()
    if "--write" in argv:
        PAGE.write_text(text)
        print(f"wrote {PAGE}")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":       # pragma: no cover
    sys.exit(main(sys.argv[1:]))
