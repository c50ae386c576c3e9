"""Bench sections "beacons", "startup" and "layouts": how the cost grows with the arena,
how long a command takes to its first simulated step, and how much faster a layouts study
runs in batches than one episode at a time.

beacons: heap arenas of 5 to 1000 beacons (the geometric camera, the shipped autopilot,
no outputs), each stepped through `episode.loop.Episode` for the same simulated time
after its set-up, three fresh episodes per size (this shared machine's speed moves
between runs); per size the median wall time per control step and simulated s per wall
s (the rounds' wall and CPU times are in bench.json), and bare `mj_step` of the same
stepped model replaying the same voltages in the same process (the physics limit).
Growth between successive sizes is reported as (per-step cost ratio) / (size ratio): at
most 1 is no faster than linear. The arenas are drawn once per size from a fixed seed
(posts at least 0.35 m apart on a square of side max(4, 0.6 sqrt(N)) m, none within
0.6 m of the start), so every run of the bench measures the same work.

startup: `beaconbot run` of a shipped scenario as a user starts it (a fresh interpreter,
the console entry point), from the process start to its first `Episode.step`, against
a bare interpreter start measured in the same run; which of the heavy optional libraries
(rerun, matplotlib, imageio, scipy) were imported by then.

layouts: `beaconbot layouts --tasks gates,snake,heap --n N` as a user runs it (a fresh
interpreter each), by default (batches of lanes, one process per CPU) against the same
command with `--lanes 1 --jobs 1` (one episode at a time, in one process) in the same
run; the two layouts.csv must be identical (same results).
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

#: arena sizes of section "beacons"
SIZES = (5, 50, 200, 1000)
HEAVY = ("rerun", "matplotlib", "imageio", "scipy")


def heap_arena(n: int, path: Path, *, seed: int = 0) -> Path:
    """A heap scenario file of n beacons (see the module docstring); returns its path."""
    rng = np.random.default_rng(seed + n)
    side = max(4.0, 0.6 * np.sqrt(n))
    pts = np.empty((n, 2))
    k = 0
    while k < n:
        p = rng.uniform(-side / 2, side / 2, 2)
        if np.hypot(*p) >= 0.6 and (k == 0 or np.hypot(*(pts[:k] - p).T).min() > 0.35):
            pts[k] = p
            k += 1
    lines = [f'name = "heap-{n}"', 'task = "heap"', "duration = 600.0", "seed = 1",
             "[robot]", "start = [0.0, 0.0, 0.0]", "[camera]", "rate_hz = 5.0",
             "noise_deg = 0.5", "fov_deg = 90.0", 'mode = "geometric"']
    for p in pts:
        lines += ["[[beacons]]", f"pos = [{p[0]:.3f}, {p[1]:.3f}]"]
    path.write_text("\n".join(lines) + "\n")
    return path


def _one_size(n: int, sim_s: float, folder: Path, min_steps: int, rounds: int = 3) -> dict:
    """One arena size: `rounds` fresh episodes of sim_s (wall and CPU time of each), the
    median wall time, and the physics limit (bare mj_step replaying the first round's voltages)."""
    from beaconbot.config.load import load_scenario
    from beaconbot.episode.loop import Episode
    from beaconbot.studies.bench import replay_physics

    sc = load_scenario(heap_arena(n, folder / f"heap-{n}.toml"))
    per_round, first = [], None
    for _ in range(rounds):
        t0 = time.perf_counter()
        ep = Episode(sc)
        setup = time.perf_counter() - t0
        steps = int(round(sim_s / ep.task.dt))
        t0, c0 = time.perf_counter(), time.process_time()
        done = 0
        while done < steps and ep.step():
            done += 1
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        rec = ep.finish()
        per_round.append(dict(setup_wall_s=setup, wall_s=wall, cpu_s=cpu))
        first = first or (ep, rec, done)
    ep, rec, done = first
    sim = done * ep.task.dt
    wall = statistics.median(r["wall_s"] for r in per_round)
    ref = replay_physics(ep.physics.model_raw, sc.robot.start, rec.traj[1:, 6:8],
                         ep.task.nsub, min_steps)
    limit = ref["steps_per_s"] * ref["timestep_s"]
    return dict(beacons=n, setup_wall_s=per_round[0]["setup_wall_s"], sim_s=sim, wall_s=wall,
                rounds=per_round, control_steps=done,
                step_ms=1e3 * wall / max(done, 1), sim_per_wall=sim / wall,
                physics_limit_sim_per_wall=limit,
                fraction_of_physics=(sim / wall) / limit, stop_reason=ep.reason)


def beacons(sizes=SIZES, sim_s: float = 10.0, min_steps: int = 20_000) -> dict:
    """Section "beacons" (module docstring)."""
    with tempfile.TemporaryDirectory() as tmp:
        rows = [_one_size(n, sim_s, Path(tmp), min_steps) for n in sizes]
    for a, b in zip(rows, rows[1:]):
        b["cost_ratio_vs_previous"] = b["step_ms"] / a["step_ms"]
        b["size_ratio_vs_previous"] = b["beacons"] / a["beacons"]
        b["growth_vs_previous"] = b["cost_ratio_vs_previous"] / b["size_ratio_vs_previous"]
    return dict(sizes=list(sizes), sim_s=sim_s, rows=rows)


_PROBE = r"""
import json, sys, time
import beaconbot.episode.loop as loop
_step = loop.Episode.step
def _first(self):
    loop.Episode.step = _step
    heavy = [m for m in %r if m in sys.modules]
    print("BENCH-FIRST-STEP " + json.dumps(dict(t=time.time(), heavy=heavy)), flush=True)
    return _step(self)
loop.Episode.step = _first
from beaconbot.cli import main
sys.exit(main(sys.argv[1:]))
"""


def startup(scenario: Path, rounds: int = 3) -> dict:
    """Section "startup" (module docstring): best of `rounds`."""
    code = _PROBE % (HEAVY,)
    firsts, bare, heavy = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rounds):
            t0 = time.time()
            p = subprocess.run([sys.executable, "-c", code, "-q", "run", str(scenario),
                                "--out", f"{tmp}/run{r}"], capture_output=True, text=True)
            line = next((x for x in p.stdout.splitlines() if x.startswith("BENCH-FIRST-STEP ")),
                        None)
            if line is None:
                raise RuntimeError(f"startup probe: no first step (exit {p.returncode}): "
                                   f"{p.stderr.strip()[-300:]}")
            info = json.loads(line.split(" ", 1)[1])
            firsts.append(info["t"] - t0)
            heavy = info["heavy"]
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", "pass"], check=True)
            bare.append(time.perf_counter() - t0)
    first, ref = min(firsts), min(bare)
    return dict(scenario=Path(scenario).name, first_step_s=first, interpreter_s=ref,
                ratio_vs_interpreter=first / ref, heavy_imported=heavy, rounds=rounds,
                all_first_step_s=firsts)


def layouts(n: int, tasks: str = "gates,snake,heap") -> dict:
    """Section "layouts" (module docstring): wall s of each way and their ratio."""
    walls, tables = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for way, extra in (("one_at_a_time", ["--lanes", "1", "--jobs", "1"]),
                           ("batched", [])):
            t0 = time.perf_counter()
            p = subprocess.run([sys.executable, "-m", "beaconbot.cli", "-q", "layouts",
                                "--tasks", tasks, "--n", str(n), "--out", f"{tmp}/{way}",
                                *extra], capture_output=True, text=True)
            walls[way] = time.perf_counter() - t0
            if p.returncode not in (0, 1):
                raise RuntimeError(f"layouts ({way}) exited {p.returncode}: "
                                   f"{p.stderr.strip()[-300:]}")
            tables[way] = Path(f"{tmp}/{way}/layouts.csv").read_text()
    return dict(tasks=tasks, n=n, episodes=n * len(tasks.split(",")), wall_s=walls,
                speedup=walls["one_at_a_time"] / walls["batched"],
                same_results=tables["one_at_a_time"] == tables["batched"])
