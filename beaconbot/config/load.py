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

This module reads the file and puts the checks together (`load_scenario`,
`parse_scenario`, `scenario_from_dict`); `ScenarioError`, the typed checks and the line
lookup are `beaconbot.config.checker`'s, the tables' parsers `beaconbot.config.tables`'s
and `beaconbot.config.faults_table`'s. `ScenarioError` and `CONTROL_KEYS` are importable
from here as before.
"""

from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path

from beaconbot.config.checker import ScenarioError, _Checker, _locate
from beaconbot.config.faults_table import _faults
from beaconbot.config.names import TASKS
from beaconbot.config.schema import Scenario
from beaconbot.config.tables import (  # noqa: F401  (CONTROL_KEYS re-exported)
    CONTROL_KEYS,
    _beacons,
    _camera,
    _check_gates,
    _check_moving,
    _check_overlaps,
    _control,
    _estimate,
    _laps,
    _motion,
    _robot,
    _stages,
    _task_table,
    _tasks_with,
)


#: bytes: the largest scenario file read (the biggest shipped one is under 3 KB; a
#: 1000-beacon arena is about 40 KB)
MAX_FILE_BYTES = 4 * 2**20
#: nesting of arrays and tables the TOML parser is given (a scenario needs 4)
MAX_NESTING = 32


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate one scenario file; raise ScenarioError on any problem.

    Only a regular file of at most MAX_FILE_BYTES is read (a FIFO, a device such as
    /dev/zero or a huge file is refused before reading), through a size-limited read."""
    return parse_scenario(read_text_file(path), str(path))


def read_text_file(path: str | Path, limit: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of a regular file of at most `limit` bytes (scenario and sweep
    files); anything else is a ScenarioError(path, "file", why), raised before reading."""
    path = Path(path)
    try:
        with open(path, "rb", opener=_open_nonblocking) as f:
            st = os.fstat(f.fileno())
            if stat.S_ISDIR(st.st_mode):
                raise IsADirectoryError
            if not stat.S_ISREG(st.st_mode):
                raise ScenarioError(path, "file", "is not a regular file (a pipe, a device "
                                    "or a socket)")
            if st.st_size > limit:
                raise ScenarioError(path, "file", f"is {st.st_size:,} bytes; at most "
                                    f"{limit:,} are read")
            data = f.read(limit + 1)
        if len(data) > limit:
            raise ScenarioError(path, "file", f"is larger than {limit:,} bytes")
        return data.decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(path, "file", "no such file") from None
    except IsADirectoryError:
        raise ScenarioError(path, "file", "is a directory, not a file") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(path, "file", f"not UTF-8 text ({e.reason} at byte {e.start})") from None
    except OSError as e:
        raise ScenarioError(path, "file", f"cannot read: {e.strerror}") from None


def parse_toml(text: str, file: str) -> dict:
    """tomllib.loads with the nesting bounded first (ScenarioError on a syntax error)."""
    deep = _nesting_beyond(text, MAX_NESTING)
    if deep is not None:
        raise ScenarioError(file, "syntax", f"arrays or tables nested more than {MAX_NESTING} "
                            "deep", deep)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(file, "syntax", str(e)) from None
    except RecursionError:      # a nesting the count missed: still one line
        raise ScenarioError(file, "syntax", "nested too deeply") from None


def _open_nonblocking(path, flags):
    """open(2) that does not wait for a FIFO's writer (the file type is checked next)."""
    return os.open(path, flags | getattr(os, "O_NONBLOCK", 0))


def parse_scenario(text: str, file: str = "<string>") -> Scenario:
    """Validate scenario TOML text (see load_scenario)."""
    doc = parse_toml(text, file)
    try:
        return scenario_from_dict(doc, file)
    except ScenarioError as e:
        if e.lineno is None and e.file == file:
            e.lineno = _locate(text, e.key)
            e.args = (e.line(),)
        raise


def _nesting_beyond(text: str, limit: int) -> int | None:
    """The line where brackets or braces outside strings and comments nest deeper than
    `limit`, or None: a linear scan, so a hostile file cannot make the parser recurse."""
    if text.count("[") + text.count("{") <= limit:
        return None
    depth, line, quote, i, n = 0, 1, "", 0, len(text)
    while i < n:
        ch = text[i]
        if ch == "\n":
            line += 1
        if quote:
            if ch == "\\" and quote[0] == '"':
                i += 1
                line += text.startswith("\n", i)
            elif text.startswith(quote, i):
                i += len(quote) - 1
                quote = ""
        elif ch == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j - 1
        elif ch in "\"'":
            quote = ch * 3 if text.startswith(ch * 3, i) else ch
            i += len(quote) - 1
        elif ch in "[{":
            depth += 1
            if depth > limit:
                return line
        elif ch in "]}":
            depth = max(0, depth - 1)
        i += 1
    return None


def scenario_from_dict(doc: dict, file: str = "<dict>", *, checker=None) -> Scenario:
    """Validate an already-parsed TOML document. checker: the `_Checker` to check it with
    (default a plain one; `beaconbot.config.reference` passes one that records every
    check, which is how the scenario reference is written from the loader itself)."""
    c = checker or _Checker(file)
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
    ignored = ((("stages", f"task {task} does not use stages; they are ignored"),)
               if stages and entry.stages == "ignored" else ())
    return Scenario(name=name, task=task, duration=duration, seed=seed, laps=laps,
                    robot=robot, camera=camera, beacons=beacons, stages=stages,
                    motion=motion, estimate=estimate, control=control, faults=faults,
                    path=file, ignored=ignored)


def ANONYMOUS_ONLY() -> str:   # noqa: N802 (a message)
    """The reason given where a task does not take anonymous detections."""
    names = _tasks_with("anonymous")
    listed = ", ".join(names[:-1]) + (" and " if len(names) > 1 else "") + names[-1]
    return f"identities = false is available for tasks {listed} only"


def check_anonymous(scenario: Scenario) -> None:
    """Refuse anonymous detections for a task without support for them (for scenarios
    made in code, which bypass the loader)."""
    if not scenario.camera.identities and not TASKS[scenario.task].anonymous:
        raise ScenarioError(scenario.path, "camera.identities", ANONYMOUS_ONLY())

