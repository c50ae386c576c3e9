"""Closed-loop Monte Carlo on the batch engine: `beaconbot montecarlo SCENARIO --engine
batch --runs N --out DIR` runs N physics episodes of the scenario, any task, on
`mujoco.batch.Batch` (`episode.batch.BatchEpisode`: the beacon twins for task beacon,
each lane's own parts otherwise), each with its own seed and, by default, its own random
layout (its task's `random_episode`: beacon and estimate move the scenario's beacons and
start; gates, snake, heap, map and figure_eight draw a competition layout), and writes

- `episodes.csv`: one row per episode (`episode_columns`): seed, start pose (m, m, rad),
  beacon layout (world, m; empty beyond an episode's beacons), outcome, completion time
  (s, empty if not completed), stop reason, collisions, touches, closest approach to a
  beacon it was not meant to touch (m), simulated time, final pose, the lower bound on
  the task time and the ratio;
- `summary.json`: the runs, seed rule, success rate with its 95% Wilson interval, time
  statistics of the completed episodes, stop reasons, the failures (seed and reason),
  wall time and throughput.

Episode i has seed `seed + i`; `beaconbot run` reproduces it: each lane equals
`run_episode` of its scenario (`tasks.rules_for(sc).random_episode(seed)`) and seed
(tests/test_batch.py). Lanes with the same number of beacons run together, in chunks of
at most CHUNK, so memory stays bounded.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from beaconbot.io.files import strict_json
from beaconbot.config.schema import ControlConfig, Scenario
from beaconbot.episode.batch import BatchEpisode
from beaconbot.errors import BeaconbotError
from beaconbot.geometry import touch_reach
from beaconbot.io.outputs import atomic_write_text
from beaconbot.studies.batch_bench import lane_scenarios
from beaconbot.tasks import rules_for

CHUNK = 1024


def episode_columns(n_beacons: int) -> tuple[str, ...]:
    """The columns of episodes.csv for a scenario with n_beacons beacons."""
    beacons = tuple(f"beacon_{i}_{c}" for i in range(n_beacons) for c in ("x", "y"))
    return (("episode", "seed", "start_x", "start_y", "start_heading") + beacons
            + ("success", "time", "stop_reason", "collisions", "touches", "min_clearance",
               "simulated_time", "final_x", "final_y", "final_heading", "lower_bound_time",
               "time_over_lower_bound"))


def run_loop_montecarlo(sc: Scenario, runs: int, *, seed: int | None = None,
                        random_layout: bool = True, duration: float | None = None,
                        nthread: int = 0, log=None) -> dict:
    """Run the episodes; returns {"rows": [...], "wall_s", "physics_steps", ...}."""
    if runs < 1:
        raise BeaconbotError(f"--runs: must be >= 1, got {runs}")
    if duration is not None and not duration > 0:
        raise BeaconbotError(f"--duration: must be > 0 s, got {duration}")
    try:
        scs = lane_scenarios(sc, runs, seed=seed, random_layout=random_layout)
    except NotImplementedError:
        raise BeaconbotError(f"{sc.path}: task: {sc.task} has no random layouts; use "
                             "--layout scenario") from None
    if duration is not None:
        scs = [dataclasses.replace(s, duration=min(s.duration, float(duration))) for s in scs]
    cfg = ControlConfig(**sc.control)
    groups: dict[int, list[int]] = {}
    for i, s in enumerate(scs):
        groups.setdefault(len(s.beacons), []).append(i)
    results, steps, engines = [None] * runs, 0, set()
    t0 = time.perf_counter()
    for idx in groups.values():
        for c0 in range(0, len(idx), CHUNK):
            chunk = idx[c0:c0 + CHUNK]
            be = BatchEpisode([scs[i] for i in chunk], nthread=nthread)
            for i, r in zip(chunk, be.run(progress=_ticker(log, chunk, be.lanes))):
                results[i] = r
            steps += be.physics_steps
            engines.add(be.engine)
            if log:
                log(f"montecarlo: {sum(r is not None for r in results)} of {runs} episodes "
                    f"({time.perf_counter() - t0:.1f} s)")
    reach = touch_reach(be.physics.world.hull)
    rows = [_row(i, r, rules_for(r.scenario).lower_bound(reach, cfg.v_max, cfg.omega_max))
            for i, r in enumerate(results)]
    return {"rows": rows, "wall_s": time.perf_counter() - t0, "physics_steps": steps,
            "simulated_s": max(s.duration for s in scs), "random_layout": random_layout,
            "seed": scs[0].seed, "nthread": nthread, "engines": sorted(engines),
            "n_beacons": max(len(s.beacons) for s in scs)}


def _ticker(log, chunk, lanes):
    """A progress callback logging about every 10 s of simulated time, or None."""
    if not log:
        return None
    every = max(1, int(round(10.0 / lanes.dt))) if hasattr(lanes, "dt") else 1000

    def tick(k, n_active):
        if k % every == 0:
            log(f"montecarlo: episodes {chunk[0]}-{chunk[-1]}: step {k}, {n_active} still "
                "running")
    return tick


def _row(i: int, r, lb) -> dict:
    """One episodes.csv row of lane result r (episode.batch.LaneResult)."""
    sc, e = r.scenario, r.summary
    row = {"episode": i, "seed": r.seed, "start_x": sc.robot.start[0],
           "start_y": sc.robot.start[1], "start_heading": sc.robot.start[2]}
    for b, bc in enumerate(sc.beacons):
        row[f"beacon_{b}_x"], row[f"beacon_{b}_y"] = bc.pos
    fp = r.final_pose
    row.update(success=e["success"], time=e["time"], stop_reason=e["stop_reason"],
               collisions=e["collisions"],
               touches=sum(ev["kind"] == "touch" for ev in e["events"]),
               min_clearance=e["min_clearance"], simulated_time=e["simulated_time"],
               final_x=float(fp[0]), final_y=float(fp[1]), final_heading=float(fp[2]),
               lower_bound_time=lb,
               time_over_lower_bound=(None if e["time"] is None or not lb
                                      else e["time"] / lb))
    return row


def _wilson(k: int, n: int, z: float = 1.96) -> list[float]:
    """95% Wilson score interval of a proportion k/n."""
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return [round(max(0.0, mid - half), 4), round(min(1.0, mid + half), 4)]


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v).replace(",", ";")


def write_loop_outputs(sc: Scenario, out: dict, out_dir: str | Path) -> dict:
    """Write episodes.csv and summary.json into out_dir; return the summary."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    rows = out["rows"]
    cols = episode_columns(out["n_beacons"])
    lines = [",".join(cols)] + [",".join(_cell(r.get(c)) for c in cols) for r in rows]
    atomic_write_text(d / "episodes.csv", "\n".join(lines) + "\n")
    n = len(rows)
    ok = [r for r in rows if r["success"]]
    done = [r for r in rows if r["time"] is not None]
    times = np.array([r["time"] for r in done], float)
    over = np.array([r["time_over_lower_bound"] for r in ok
                     if r["time_over_lower_bound"] is not None], float)
    reasons: dict[str, int] = {}
    for r in rows:
        key = r["stop_reason"] if r["collisions"] == 0 else "collision"
        reasons[key] = reasons.get(key, 0) + 1

    def stats(a):
        if not len(a):
            return None
        return {"median": round(float(np.median(a)), 4), "mean": round(float(a.mean()), 4),
                "p10": round(float(np.percentile(a, 10)), 4),
                "p90": round(float(np.percentile(a, 90)), 4),
                "max": round(float(a.max()), 4)}

    failures = [{"seed": r["seed"],
                 "reason": ("collision" if r["collisions"] else
                            "time limit reached" if r["stop_reason"] == "duration"
                            else r["stop_reason"]),
                 "touches": r["touches"]} for r in rows if not r["success"]]
    summary = {
        "engine": "batch", "scenario": sc.name, "task": sc.task, "file": sc.path,
        "runs": n,
        "seeds": {"first": out["seed"], "last": out["seed"] + n - 1,
                  "rule": "episode i uses seed first + i"},
        "layout": (f"random: tasks.{sc.task} random_episode (seed i: episode i's layout)"
                   if out["random_layout"] else "the scenario's"),
        "batch_engine": out["engines"],
        "duration_s": out["simulated_s"],
        "success": len(ok), "success_rate": round(len(ok) / n, 4),
        "success_rate_95": _wilson(len(ok), n),
        "completed": len(done),
        "with_collisions": sum(r["collisions"] > 0 for r in rows),
        "time_s_completed": stats(times),
        "time_over_lower_bound_successful": stats(over),
        "stop_reasons": reasons,
        "failures": failures[:100], "failures_listed": min(len(failures), 100),
        "wall_s": round(out["wall_s"], 3),
        "episodes_per_s": round(n / out["wall_s"], 3) if out["wall_s"] > 0 else None,
        "physics_steps": out["physics_steps"],
        "physics_steps_per_s": (round(out["physics_steps"] / out["wall_s"], 1)
                                if out["wall_s"] > 0 else None),
        "files": ["episodes.csv", "summary.json"],
        "reproduce": "beaconbot run of the episode's scenario (its task's random_episode "
                     "for its seed) with --seed SEED gives the same episode",
    }
    atomic_write_text(d / "summary.json", strict_json(summary, indent=2))
    return summary

