"""Golden digests: the bytes every shipped scenario, fault case and engine produces.

A refactor proves itself by leaving these unchanged. `python tests/golden/capture.py
--write` records them into `tests/golden/digests.json` (with the Python, numpy, scipy and
MuJoCo versions they were taken on: bit-identity is a property of one build of the
libraries, with numpy's and OpenBLAS's kernels pinned to one level by `beaconbot.kernels`
on any x86-64 CPU); `tests/test_golden.py` runs the same cases and compares. Every case goes
through the command line in-process (`beaconbot.cli.main`), as a user runs it, so the
digests cover loading, the closed loop and the writers together.

Groups (`--groups`, default all but "layouts"):
- episodes: every `scenarios/*.toml` but the one-hour soak, at its own seed and seeds
  1, 2, 7 (`beaconbot run`): summary.json, trajectory.csv, measurements.csv,
  estimates.csv, map.csv, and the recording's content for the scenario's own seed;
- paths: code paths without a shipped scenario: each fault of the robustness suite,
  every fault at once, active sensing (look, blend), a short pixels-mode run (needs EGL);
- batch: `beaconbot montecarlo --engine batch` (episodes.csv, summary.json less its wall
  times);
- estimator: `beaconbot montecarlo` of the Fig. 6 spin (montecarlo.csv);
- layouts: the layout studies of docs/ regenerated and compared with the committed CSVs
  (slow: about 15 minutes on two cores).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import os
import platform
import sys
import tempfile
from pathlib import Path

import beaconbot  # noqa: F401  (before numpy: it pins numpy's kernels, beaconbot.kernels)

ROOT = Path(__file__).resolve().parents[2]
DIGESTS = Path(__file__).with_name("digests.json")
EPISODE_FILES = ("summary.json", "trajectory.csv", "measurements.csv", "estimates.csv",
                 "map.csv")
SEEDS = (1, 2, 7)
GATES = (ROOT / "scenarios" / "gates.toml").read_text()


def _sub(old: str, new: str, text: str = GATES) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def _faults(body: str, text: str = GATES) -> str:
    return text + "\n[faults]\n" + body + "\n"


#: scenario texts of the code paths no shipped scenario takes (the robustness suite's)
PATHS = {
    "dropout-outliers": _sub("fov_deg = 90.0", "fov_deg = 90.0\ndropout_probability = 0.3\n"
                             "outlier_probability = 0.05"),
    "outliers": _sub("fov_deg = 90.0", "fov_deg = 90.0\noutlier_probability = 0.05"),
    "blackouts": _faults("drop_bursts = [{t = 2.0, duration = 1.5}]\ndrop_burst_rate = 0.1\n"
                         "drop_burst_s = 0.5"),
    "beacon-off": _faults("beacon_off = [{beacon = 3, t = 0.5}]"),
    "latency": _sub("fov_deg = 90.0", "fov_deg = 90.0\nlatency_s = 0.15"),
    "slip-patch": _faults("slip_patches = [{min = [0.6, -0.6], max = [1.4, 0.9], "
                          "friction = 0.02}]"),
    "saturation": _faults("saturation = {u_max = 3.0, t = 1.0}"),
    "stuck-wheel": _faults('stuck_wheel = {wheel = "left", t = 2.0}'),
    "all-faults": _faults(
        "drop_bursts = [{t = 3.0, duration = 1.0}]\ndrop_burst_rate = 0.2\n"
        "beacon_off = [{beacon = 5, t = 40.0}]\n"
        "slip_patches = [{min = [0.5, -0.5], max = [1.2, 0.8], friction = 0.1}]\n"
        "saturation = {u_max = 8.0, t = 5.0}",
        _sub("fov_deg = 90.0", "fov_deg = 90.0\ndropout_probability = 0.2\n"
             "outlier_probability = 0.05\nlatency_s = 0.1\nclutter_rate = 0.2")),
    "active-look": GATES + '\n[control]\nactive = "look"\n',
    "active-blend": GATES + '\n[control]\nactive = "blend"\n',
    "filter-ekf": GATES + '\n[control]\nfilter = "ekf"\n',
    "filter-ukf": GATES + '\n[control]\nfilter = "ukf"\n',
    "clutter-heap": (ROOT / "scenarios" / "heap.toml").read_text().replace(
        "[camera]", "[camera]\nclutter_rate = 0.5", 1),
}
PIXELS = _sub('mode = "geometric"', 'mode = "pixels"', _sub("duration = 60.0", "duration = 5.0"))


def versions() -> dict:
    import mujoco
    import numpy
    import scipy
    return {"python": platform.python_version(), "numpy": numpy.__version__,
            "scipy": scipy.__version__, "mujoco": mujoco.__version__}


def _cli(argv: list[str]) -> int:
    from beaconbot.cli import main
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return main(["-q", *argv])


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def recording_digest(path: Path, skip: tuple[str, ...] = ()) -> str:
    """The content of a rerun recording, independent of how rerun chunked it: every
    (entity, time, column, value) of every chunk, sorted, hashed. Row and chunk ids,
    which rerun draws at random, are left out (and entities starting with `skip`)."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    def values(col):
        if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
            col = col.cast(pa.int64())
        return col.to_pylist()

    rows = []
    for chunk in RrdReader(path).stream():
        if skip and chunk.entity_path.startswith(skip):
            continue
        rb = chunk.to_record_batch()
        names = [n for n in rb.schema.names if "RowId" not in n and "row_id" not in n
                 and not n.startswith("RecordingInfo")]   # its start time is the wall clock
        times = [n for n in names if "sim_time" in n]
        cols = {n: values(rb.column(n)) for n in names}
        for r in range(rb.num_rows):
            t = tuple(cols[n][r] for n in times)
            for n in names:
                if n not in times and cols[n][r] is not None:
                    rows.append(repr((chunk.entity_path, t, n, cols[n][r])))
    rows.sort()
    return hashlib.sha256("\n".join(rows).encode()).hexdigest()


def run_case(scenario: Path, out: Path, *, seed: int | None = None,
             recording: bool = False) -> dict:
    argv = ["run", str(scenario), "--out", str(out)]
    if seed is not None:
        argv += ["--seed", str(seed)]
    rc = _cli(argv)
    got = {"exit": rc}
    for f in EPISODE_FILES:
        if (out / f).exists():
            got[f] = _sha(out / f)
    if recording and (out / "episode.rrd").exists():
        got["episode.rrd"] = recording_digest(out / "episode.rrd")
    return got


def episodes(tmp: Path) -> dict:
    out = {}
    for path in sorted((ROOT / "scenarios").glob("*.toml")):
        if path.stem.startswith("soak"):
            continue
        own = int(__import__("tomllib").loads(path.read_text()).get("seed", 0))
        for seed in dict.fromkeys((own, *SEEDS)):
            key = f"{path.stem}@{seed}"
            out[key] = run_case(path, tmp / key, seed=seed, recording=seed == own)
            print(key, out[key]["exit"], file=sys.stderr, flush=True)
    return out


def _gl_available() -> bool:
    try:
        from beaconbot.sim.render import gl_available
    except ImportError:                       # the layout before the redesign
        from beaconbot.sim.render import gl_available
    return gl_available()


def paths(tmp: Path) -> dict:
    out = {}
    texts = dict(PATHS)
    if _gl_available():
        texts["pixels"] = PIXELS
    for name, text in texts.items():
        f = tmp / f"{name}.toml"
        f.write_text(text)
        out[name] = run_case(f, tmp / name)
        print(name, out[name]["exit"], file=sys.stderr, flush=True)
    return out


BATCH_SUMMARY_KEYS = ("engine", "scenario", "task", "runs", "seeds", "duration_s", "success",
                      "success_rate", "success_rate_95", "completed", "with_collisions",
                      "time_s_completed", "time_over_lower_bound_successful", "stop_reasons",
                      "failures", "failures_listed", "physics_steps")


def batch(tmp: Path) -> dict:
    out = {}
    for name, scen, runs in (("beacon", "beacon.toml", 32),):
        d = tmp / f"batch-{name}"
        rc = _cli(["montecarlo", str(ROOT / "scenarios" / scen), "--engine", "batch",
                   "--runs", str(runs), "--out", str(d)])
        s = json.loads((d / "summary.json").read_text())
        s = {k: s.get(k) for k in BATCH_SUMMARY_KEYS}     # not wall times, paths or prose
        out[name] = {"exit": rc, "episodes.csv": _sha(d / "episodes.csv"),
                     "summary": hashlib.sha256(json.dumps(s, sort_keys=True).encode()
                                               ).hexdigest()}
    return out


def estimator(tmp: Path) -> dict:
    d = tmp / "mc"
    rc = _cli(["montecarlo", str(ROOT / "scenarios" / "fig6-spin.toml"), "--runs", "200",
               "--out", str(d), "--no-plots"])
    return {"fig6-spin": {"exit": rc, "montecarlo.csv": _sha(d / "montecarlo.csv")}}


#: the layout studies: (folder under docs/, CLI arguments)
LAYOUT_STUDIES = {
    "layouts": ["--tasks", "gates,snake,heap", "--n", "100"],
    "layouts-anonymous": ["--tasks", "heap,snake", "--n", "100", "--camera",
                          '{"identities": false, "fov_deg": 60.0, '
                          '"detection_probability": 0.9, "clutter_rate": 1.0}'],
    "layouts-map": ["--tasks", "map", "--n", "100"],
    "robustness-layouts": ["--tasks", "gates", "--n", "100", "--camera",
                           '{"dropout_probability": 0.3, "outlier_probability": 0.05}'],
}


def layouts(tmp: Path) -> dict:
    out = {}
    for name, args in LAYOUT_STUDIES.items():
        d = tmp / name
        rc = _cli(["layouts", *args, "--out", str(d)])
        out[name] = {"exit": rc, "layouts.csv": _sha(d / "layouts.csv"),
                     "committed": _sha(ROOT / "docs" / name / "layouts.csv")}
        print(name, out[name], file=sys.stderr, flush=True)
    return out


GROUPS = {"episodes": episodes, "paths": paths, "batch": batch, "estimator": estimator,
          "layouts": layouts}
DEFAULT_GROUPS = ("episodes", "paths", "batch", "estimator")


def capture(groups=DEFAULT_GROUPS) -> dict:
    os.environ.setdefault("MUJOCO_GL", "egl")
    with tempfile.TemporaryDirectory() as t:
        return {g: GROUPS[g](Path(t)) for g in groups}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--groups", default=",".join(DEFAULT_GROUPS))
    ap.add_argument("--write", action="store_true", help="write tests/golden/digests.json")
    ap.add_argument("--json", type=Path, default=None, help="write what was captured here")
    a = ap.parse_args()
    got = capture(tuple(g for g in a.groups.split(",") if g))
    doc = {"versions": versions(), "groups": got}
    if a.write:
        old = json.loads(DIGESTS.read_text()) if DIGESTS.exists() else {"groups": {}}
        old["versions"] = doc["versions"]
        old["groups"].update(got)
        DIGESTS.write_text(json.dumps(old, indent=1, sort_keys=True) + "\n")
    if a.json:
        a.json.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    if not (a.write or a.json):
        print(json.dumps(doc, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
