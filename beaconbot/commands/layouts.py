"""`beaconbot layouts`: success rate of the closed loop over seeded random layouts.

For each task (gates, snake, heap) runs N random layouts (`beaconbot.layouts`, seed = the
layout's name) and writes `layouts.csv` (one row per episode) and `layouts.md` (rates,
median time over the lower bound, and every failure with its seed, so it can be re-run
with `beaconbot layouts --tasks TASK --seeds SEED`). Exit status 0 when every episode
achieved its task, 1 when one did not (the failures are listed), 2 on bad input."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from beaconbot.errors import BeaconbotError
from beaconbot.io.files import OutputFolder
from beaconbot.studies.batched import LANES
from beaconbot.studies.layouts import TASKS

COLUMNS = ("task", "seed", "success", "time", "lower_bound_time", "time_over_lower_bound",
           "collisions", "stop_reason", "min_clearance", "n_beacons", "n_stages")


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("layouts", help="success rate over seeded random layouts",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example: beaconbot layouts --n 100 --out out/layouts")
    p.add_argument("--tasks", default="gates,snake,heap",
                   help="comma-separated, of " + ", ".join(TASKS) + " (default gates,snake,heap)")
    p.add_argument("--n", type=int, default=100, help="layouts per task (seeds 0..n-1)")
    p.add_argument("--seeds", default=None, help="explicit comma-separated seeds instead of --n")
    p.add_argument("--out", type=Path, default=Path("out/layouts"))
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="worker processes (default: one per CPU)")
    p.add_argument("--lanes", type=int, default=LANES,
                   help=f"episodes stepped together in one process (default {LANES}; 1: one "
                   "at a time); every episode's result is the same")
    p.add_argument("--camera", default=None,
                   help='JSON of [camera] overrides, e.g. \'{"dropout_probability": 0.3}\'')
    return p


def lane_row(_tag, result) -> dict:
    """A batch lane's row of layouts.csv (`studies.batched.run_batched`)."""
    return layout_row(result.scenario, result.seed, result.summary)


def layout_row(sc, seed: int, s: dict) -> dict:
    """The row of layouts.csv of layout `sc` (drawn from `seed`) from its summary."""
    return {"task": sc.task, "seed": seed, "success": s["success"], "time": s["time"],
            "lower_bound_time": s["lower_bound_time"],
            "time_over_lower_bound": s["time_over_lower_bound"], "collisions": s["collisions"],
            "stop_reason": s["stop_reason"], "min_clearance": s["min_clearance"],
            "n_beacons": len(sc.beacons), "n_stages": len(sc.stages)}


def choose(text: str, allowed, flag: str, what: str) -> list[str]:
    """The comma-separated names of `text`, each one of `allowed` (else one line)."""
    names = [t for t in text.split(",") if t]
    for t in names:
        if t not in allowed:
            raise BeaconbotError(f"{flag}: unknown {what} {t!r}; choose from {', '.join(allowed)}")
    return names


def seed_list(args) -> list[int]:
    """--seeds (comma-separated, each >= 0) or 0..--n-1."""
    if args.n < 1:
        raise BeaconbotError(f"--n: must be >= 1, got {args.n}")
    try:
        seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else list(range(args.n))
    except ValueError as err:
        raise BeaconbotError(f"--seeds: {err}") from None
    bad = [s for s in seeds if not 0 <= s < 2**63]
    if bad:
        raise BeaconbotError(f"--seeds: must be >= 0, got {bad[0]}")
    return seeds


def run(args) -> int:
    tasks = choose(args.tasks, TASKS, "--tasks", "task")
    seeds, camera = _seeds_and_camera(args, tasks)
    folder = OutputFolder(args.out, ("layouts.csv", "layouts.md")).check()
    with folder:
        rows = _run_all(args, [(t, s) for t in tasks for s in seeds], camera)
        _write(args, tasks, rows)
    failed = sum(not r["success"] for r in rows)
    if failed:        # exit 1, as for `run`: episodes ran but some did not achieve the task
        print(f"beaconbot layouts: {failed} of {len(rows)} episodes did not achieve their "
              f"task (seeds in {args.out / 'layouts.md'})", file=sys.stderr)
        return 1
    return 0


def _seeds_and_camera(args, tasks: list[str]) -> tuple[list[int], dict | None]:
    """The seeds and the [camera] overrides, checked in this process before any work:
    a bad value is one line naming the flag (not a worker's traceback)."""
    from beaconbot.config.checker import ScenarioError
    from beaconbot.studies.layouts import random_layout

    if args.jobs < 1:
        raise BeaconbotError(f"--jobs: must be >= 1, got {args.jobs}")
    if args.lanes < 1:
        raise BeaconbotError(f"--lanes: must be >= 1, got {args.lanes}")
    seeds = seed_list(args)
    camera = None
    if args.camera:
        try:
            camera = json.loads(args.camera)
        except ValueError as err:
            raise BeaconbotError(f"--camera: not JSON: {err}") from None
        if not isinstance(camera, dict):
            raise BeaconbotError("--camera: must be a JSON object of [camera] keys, e.g. "
                                 '\'{"noise_deg": 1.0}\'')
    for t in tasks:              # every task's layout with these overrides must load
        try:
            random_layout(t, seeds[0], camera=camera)
        except ScenarioError as err:
            raise BeaconbotError(f"--camera: {err.key}: {err.reason}") from None
    return seeds, camera


def _run_all(args, jobs: list[tuple[str, int]], camera) -> list[dict]:
    """Every (task, seed) episode, in batches of --lanes lanes over --jobs processes
    (`studies.batched`), in job order; a bar on a terminal."""
    from beaconbot.studies.batched import run_batched
    from beaconbot.studies.layouts import random_layout

    bar = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=len(jobs), unit="episode")
    episodes = [(random_layout(t, s, camera=camera), s, None) for t, s in jobs]
    try:
        out = run_batched(episodes, lane_row, lanes=args.lanes, workers=args.jobs,
                          progress=None if bar is None else bar.update)
    finally:
        if bar is not None:
            bar.close()
    return [r for r, _wall in out]


def _write(args, tasks: list[str], rows: list[dict]) -> None:
    """layouts.csv and layouts.md (and the table on stdout)."""
    seeds = args.seeds
    quiet = args.quiet
    from beaconbot.io.outputs import atomic_write_text
    lines = [",".join(COLUMNS)] + [",".join("" if r[c] is None else str(r[c]) for c in COLUMNS)
                                   for r in rows]
    atomic_write_text(args.out / "layouts.csv", "\n".join(lines) + "\n")
    md = ["# Closed loop over seeded random layouts\n",
          f"`beaconbot layouts --tasks {','.join(tasks)} "
          + (f"--seeds {seeds}" if seeds else f"--n {args.n}")
          + (f" --camera '{args.camera}'" if args.camera else "") + "`\n",
          "| task | layouts | succeeded | rate | median time / lower bound | failures (seed: reason) |",
          "|---|---|---|---|---|---|"]
    for t in tasks:
        rs = [r for r in rows if r["task"] == t]
        ok = [r for r in rs if r["success"]]
        ratio = [r["time_over_lower_bound"] for r in ok if r["time_over_lower_bound"]]
        fails = ", ".join(f"{r['seed']}: {r['stop_reason']}"
                          + (f", {r['collisions']} collision(s)" if r["collisions"] else "")
                          for r in rs if not r["success"]) or "none"
        rate = len(ok) / len(rs)
        md.append(f"| {t} | {len(rs)} | {len(ok)} | {rate:.0%} | "
                  f"{np.median(ratio) if ratio else float('nan'):.2f} | {fails} |")
        if not quiet:
            print(f"{t:6s} {len(ok)}/{len(rs)} succeeded ({rate:.0%}); failures: {fails}")
    atomic_write_text(args.out / "layouts.md", "\n".join(md) + "\n")
    if not quiet:
        print(f"report: {args.out / 'layouts.md'}, {args.out / 'layouts.csv'}")
