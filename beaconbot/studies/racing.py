"""The racing results: the paper's autopilot and the racer over seeded random layouts.

For each case (a task, with the camera's identities on or off) and each autopilot, runs
the same layouts (`studies.layouts.random_layout`, seed = the layout's name, the camera
at 5 Hz and 0.5 deg as the paper's) and reports, per case and autopilot, the median task
time over the minimum-time bound (summary.json's `time_over_lower_bound`, successful
runs), the success rate and the collisions; and per case the racer's speed-up (the
paper's median time over the racer's, on the layouts both completed)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

#: (task, identities) of the results table, in its order
CASES = (("beacon", True), ("gates", True), ("figure_eight", True), ("snake", True),
         ("heap", True), ("snake", False), ("heap", False))
AUTOPILOTS = ("paper", "racer")
COLUMNS = ("task", "identities", "autopilot", "seed", "success", "time", "lower_bound_time",
           "time_over_lower_bound", "collisions", "stop_reason", "min_clearance", "wall_s")


def case_name(task: str, identities: bool) -> str:
    return task if identities else f"{task} (anonymous)"


def race_scenario(task: str, identities: bool, autopilot: str, seed: int):
    """The scenario of one episode of the study: the layout `seed` of `task`, the camera's
    identities on or off, driven by `autopilot`."""
    from beaconbot.studies.layouts import random_layout
    sc = random_layout(task, seed, camera=None if identities else {"identities": False})
    return replace(sc, control={**sc.control, "autopilot": autopilot})


def run_one(task: str, identities: bool, autopilot: str, seed: int) -> dict:
    """One episode: the layout `seed` of `task`, driven by `autopilot`."""
    from beaconbot.episode.loop import run_episode
    rec = run_episode(race_scenario(task, identities, autopilot, seed), filters=())
    s = rec.summary()
    return {"task": task, "identities": identities, "autopilot": autopilot, "seed": seed,
            "success": s["success"], "time": s["time"],
            "lower_bound_time": s["lower_bound_time"],
            "time_over_lower_bound": s["time_over_lower_bound"],
            "collisions": s["collisions"], "stop_reason": s["stop_reason"],
            "min_clearance": s["min_clearance"], "wall_s": round(rec.wall_time, 1)}


def _median(xs) -> float:
    return float(np.median(xs)) if len(xs) else float("nan")


def table(rows: list[dict]) -> list[dict]:
    """Per case: layouts, and for each autopilot the median time over the bound, the
    success rate, the collisions and the failures; the racer's speed-up."""
    out = []
    for task, ident in CASES:
        rs = [r for r in rows if r["task"] == task and r["identities"] == ident]
        if not rs:
            continue
        row = {"case": case_name(task, ident)}
        by = {}
        for ap in AUTOPILOTS:
            mine = [r for r in rs if r["autopilot"] == ap]
            ok = [r for r in mine if r["success"]]
            by[ap] = {r["seed"]: r["time"] for r in ok}
            row[ap] = {"layouts": len(mine),
                       "ratio": _median([r["time_over_lower_bound"] for r in ok]),
                       "success": len(ok) / len(mine) if mine else float("nan"),
                       "collisions": sum(int(r["collisions"]) for r in mine),
                       "failures": [f"{r['seed']}: {r['stop_reason']}" for r in mine
                                    if not r["success"]]}
        both = sorted(set(by["paper"]) & set(by["racer"]))
        row["speedup"] = (_median([by["paper"][s] for s in both])
                          / _median([by["racer"][s] for s in both]) if both else float("nan"))
        out.append(row)
    return out


def markdown(tab: list[dict], command: str) -> str:
    """The results table (markdown), with the command that made it."""
    lines = [f"`{command}`", "",
             "| task | layouts | paper: median time / bound | paper: success | paper: "
             "collisions | racer: median time / bound | racer: success | racer: collisions "
             "| racer speed-up (median) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in tab:
        p, q = r["paper"], r["racer"]
        lines.append(f"| {r['case']} | {q['layouts']} | {p['ratio']:.2f} | {p['success']:.0%} "
                     f"| {p['collisions']} | {q['ratio']:.2f} | {q['success']:.0%} | "
                     f"{q['collisions']} | {r['speedup']:.2f}x |")
    fails = [f"- {r['case']}, {ap}: " + ", ".join(r[ap]["failures"])
             for r in tab for ap in AUTOPILOTS if r[ap]["failures"]]
    if fails:
        lines += ["", "Failures (seed: stop reason):", ""] + fails
    return "\n".join(lines) + "\n"


__all__ = ["CASES", "AUTOPILOTS", "COLUMNS", "race_scenario", "run_one", "table", "markdown",
           "case_name"]
