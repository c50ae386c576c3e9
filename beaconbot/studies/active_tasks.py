"""Task time with active sensing in the closed loop (`[control] active`).

Runs the seeded random layouts of `beaconbot.layouts` (seeds 0..n-1) on MuJoCo with
`[control] active` = off / look / blend (blend at one or more goal weights) and writes
`active-tasks.json` (every episode) plus a markdown table on stdout.

    python -m beaconbot.active_tasks --tasks heap,gates --n 50 --out docs

Median task time counts a failed run as not finished (infinite), as the convergence study
does; the paired columns compare each layout with itself under `off`.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from beaconbot.io.files import atomic_write_text, strict_json


def run_one(task: str, seed: int, mode: str, weight: float | None = None) -> dict:
    from beaconbot.episode.loop import run_episode
    from beaconbot.studies.layouts import random_layout

    sc = random_layout(task, seed)
    if mode != "off":
        ctl = {**sc.control, "active": mode}
        if weight is not None:
            ctl["active_weight"] = float(weight)
        sc = dataclasses.replace(sc, control=ctl)
    w0 = time.perf_counter()
    rec = run_episode(sc, filters=())
    s = rec.summary()
    a = rec.active or {}
    return {"task": task, "seed": seed, "mode": mode,
            "weight": None if mode != "blend" else a.get("weight"),
            "success": s["success"], "time": s["time"], "failure": s["failure"],
            "collisions": s["collisions"], "lower_bound_time": s["lower_bound_time"],
            "active_driven_s": a.get("driven_s", 0.0), "plans": a.get("plans", 0),
            "handovers": len(a.get("handovers", [])), "n_beacons": len(sc.beacons),
            "wall_s": round(time.perf_counter() - w0, 3)}


def label(mode: str, weight) -> str:
    return mode if mode != "blend" else f"blend (w = {weight:g})"


def summarise(rows: list[dict]) -> list[dict]:
    """Per (task, mode, weight): success rate, medians, paired comparison with off."""
    out = []
    keys = list(dict.fromkeys((r["task"], r["mode"], r["weight"]) for r in rows))
    base = {(r["task"], r["seed"]): r for r in rows if r["mode"] == "off"}
    for task, mode, w in keys:
        rs = [r for r in rows if (r["task"], r["mode"], r["weight"]) == (task, mode, w)]
        t_all = [r["time"] if r["success"] else math.inf for r in rs]
        ok = [r["time"] for r in rs if r["success"]]
        pair = [(r["time"], base[(task, r["seed"])]["time"]) for r in rs
                if r["success"] and (task, r["seed"]) in base and base[(task, r["seed"])]["success"]]
        diff = [a - b for a, b in pair]
        out.append({
            "task": task, "mode": mode, "weight": w, "label": label(mode, w), "runs": len(rs),
            "succeeded": len(ok), "success_rate": len(ok) / len(rs),
            "median_time": float(np.median(t_all)),
            "median_time_succeeded": float(np.median(ok)) if ok else None,
            "iqr_time": [float(np.percentile(t_all, 25)), float(np.percentile(t_all, 75))],
            "paired_runs": len(pair),
            "median_paired_difference": float(np.median(diff)) if diff else None,
            "faster_than_off": int(sum(d < 0 for d in diff)),
            "median_active_driven_s": float(np.median([r["active_driven_s"] for r in rs])),
            "failures": [f"{r['seed']}: {r['failure']}" for r in rs if not r["success"]],
        })
    return out


def table(summary: list[dict]) -> str:
    fmt = lambda x: "∞" if x is None or not math.isfinite(x) else f"{x:.2f}"
    lines = ["| task | mode | success | median time (s) | IQR (s) | median time of successes (s) "
             "| paired Δ vs off, median (s) | faster than off | planner drove, median (s) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        d = s["median_paired_difference"]
        lines.append(
            f"| {s['task']} | {s['label']} | {s['succeeded']}/{s['runs']} ({s['success_rate']:.0%}) "
            f"| **{fmt(s['median_time'])}** | {fmt(s['iqr_time'][0])}–{fmt(s['iqr_time'][1])} "
            f"| {fmt(s['median_time_succeeded'])} "
            f"| {'–' if d is None else f'{d:+.2f}'} "
            f"| {s['faster_than_off'] if s['mode'] != 'off' else '–'}"
            f"{'/' + str(s['paired_runs']) if s['mode'] != 'off' else ''} "
            f"| {s['median_active_driven_s']:.2f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", default="heap")
    ap.add_argument("--n", type=int, default=50, help="layouts per task (seeds 0..n-1)")
    ap.add_argument("--modes", default="off,look,blend")
    ap.add_argument("--weights", default="10", help="blend goal weights (nats/m), comma-separated")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--out", type=Path, default=Path("out/active-tasks"))
    argv = sys.argv[1:] if argv is None else list(argv)
    a = ap.parse_args(argv)
    weights = [float(w) for w in a.weights.split(",") if w]
    jobs = []
    for task in [t for t in a.tasks.split(",") if t]:
        for mode in [m for m in a.modes.split(",") if m]:
            for w in (weights if mode == "blend" else [None]):
                jobs += [(task, s, mode, w) for s in range(a.n)]
    w0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, a.jobs)) as pool:
        rows = list(pool.map(run_one, *zip(*jobs), chunksize=4))
    summ = summarise(rows)
    a.out.mkdir(parents=True, exist_ok=True)
    doc = {"command": "python -m beaconbot.active_tasks " + " ".join(argv),
           "layouts": a.n, "summary": summ, "runs": rows,
           "wall_s": round(time.perf_counter() - w0, 1)}
    atomic_write_text(a.out / "active-tasks.json", strict_json(doc, indent=1))
    print(table(summ))
    print(f"\n{len(rows)} episodes in {doc['wall_s']} s; {a.out / 'active-tasks.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
