"""`beaconbot bench`: the performance benchmark, every figure a ratio of a reference
measured in the same run.

Sections (each runs in its own fresh interpreter, `multiprocessing` "spawn", so that its
peak resident memory is its own and one section's caches do not speed up the next):

- physics:   bare `mj_step` of the scenario's stepped model (`World.dynamics`: the
             shipped scene; the beacons are in the camera's arena only, `sim.sight`),
             in chunks of the control period, with constant voltages: steps/s. The limit.
- geometric: the closed loop (`episode.loop.run_episode`) on a scenario with the geometric
             camera: simulated s per wall s, and that as a fraction of the bare-physics
             limit at the same timestep (steps/s x timestep), measured just before it in
             the same process. After a warm-up episode, seven (episode, replay) pairs,
             interleaved: the fastest episode against the fastest replay (interference
             on a shared machine only slows a run), each pair's ratio and their median
             kept beside. A cProfile pass follows (not timed) and its top entries land
             in bench.json.
- pixels:    the same with `[camera] mode = "pixels"` (160 x 120 render at the scenario's
             rate), against real time and against the bare-physics limit.
- montecarlo: `montecarlo.run_montecarlo` of the Fig. 6 scenario (estimator only, no
             physics): runs/s, against the target (10,000 runs in 30 s) and against
             the closed-loop physics episode of the same scenario run one by one.
- batch:     `studies.batch_bench`: N = 256 closed-loop episodes of task `beacon`
             (random layouts, own seeds) stepped together by `episode.batch.BatchEpisode`
             on `mujoco.batch.Batch` with the beacon twins (odometry, filter, planner,
             steering, wheel-speed control and referee vectorised in numpy across
             episodes); against the same episodes one by one through `run_episode` (which
             they equal; the section counts how many agree), against bare `Batch.step` of
             the same model replaying the same voltages (finished episodes frozen alike),
             and against bare single mj_step.
- batch_estimate: the same for N open-loop `estimate` episodes (the spin, wheel-speed PI
             and every filter) on the per-lane engine (each lane's own scalar parts).
- beacons:   `studies.bench_scale`: heap arenas of 5 to 1000 beacons, the per-step cost
             and its growth with the arena, against bare mj_step of the same model.
- startup:   `studies.bench_scale`: `beaconbot run` from the command to its first
             simulated step, against a bare interpreter start; heavy imports by then.
- outputs:   `studies.bench_outputs`: `beaconbot run` with every default output (CSVs,
             summary, episode.rrd), a long run minus a short one, against bare mj_step
             replaying the same voltages in the same process; the recording's share of
             the run's wall time (the same runs without it); the peak memory of the
             one-hour soak against the same scenario cut to one minute.

Peak memory: `resource.getrusage(RUSAGE_SELF).ru_maxrss` of each section's process
(whole-process peak RSS, interpreter and libraries included), with the reference the
same process's RSS after the common imports (mujoco, numpy, beaconbot's episode loop and
Monte Carlo), before the section's work.

This module measures (the sections, each run in its own process, and `run_bench`, which
writes bench.json); turning the numbers into figures and the printed table is
`beaconbot.studies.bench_figures`'s (`figures` and `table` are importable from here).
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import platform
import resource
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from beaconbot.io.files import atomic_write_text
from beaconbot.config.paths import SCENARIOS_DIR as SCENARIOS  # noqa: E402
from beaconbot.studies.bench_figures import figures, table  # noqa: F401  (table re-exported)

GEOMETRIC_SCENARIO = SCENARIOS / "figure_eight.toml"
ESTIMATE_SCENARIO = SCENARIOS / "fig6-spin.toml"
BATCH_SCENARIO = SCENARIOS / "beacon.toml"


@dataclass(frozen=True)
class BenchConfig:
    """Sizes of each section. `quick` is for tests and development (a few seconds)."""

    physics_steps: int = 100_000
    geometric_duration: float | None = None     # s of simulated time (None: the scenario's)
    geometric_rounds: int = 7       # (episode, replay) pairs after a warm-up; best of each
    pixels_duration: float = 20.0
    mc_runs: int = 10_000
    mc_reference_episodes: int = 2
    batch_n: int = 256
    batch_one_by_one: int = 256     # how many of the N episodes are also run one by one
    batch_duration: float | None = 8.0     # s of each beacon episode (most still running)
    batch_rounds: int = 2
    threads: int = 0                # Batch threads (0: all CPUs)
    batch_estimate_duration: float | None = 2.0     # s of each estimate episode (fig6-spin: 6 s)
    batch_estimate_one_by_one: int = 256
    batch_loop_rounds: int = 5      # batch + bare pairs (the one-by-one run once)
    beacon_sizes: tuple = (5, 50, 200, 1000)    # beacons in the heap arenas of "beacons"
    beacon_sim_s: float = 10.0      # s simulated per arena
    startup_rounds: int = 3
    layouts_n: int = 20             # layouts per task (gates, snake, heap) of "layouts"
    outputs_long_s: float = 600.0   # s simulated: beaconbot run, long minus short
    outputs_short_s: float = 60.0
    outputs_rounds: int = 5
    soak_s: float = 3600.0          # s simulated: the memory of a long run ...
    soak_short_s: float = 60.0      # ... against a short one
    #: the `beaconbot` command line's entry (argv -> exit status) for section outputs,
    #: handed down by `beaconbot bench` (the studies do not import the command line)
    command: Callable[[list[str]], int] | None = None

    @classmethod
    def quick(cls) -> "BenchConfig":
        """Sizes for tests and development (a few seconds a section)."""
        return cls(physics_steps=10_000, geometric_duration=5.0, pixels_duration=2.0,
                   mc_runs=500, mc_reference_episodes=1, batch_n=16, batch_one_by_one=4,
                   batch_duration=1.0, batch_rounds=1, batch_estimate_duration=1.0,
                   batch_estimate_one_by_one=4, batch_loop_rounds=1, outputs_long_s=12.0,
                   outputs_short_s=3.0, outputs_rounds=1, soak_s=30.0, soak_short_s=3.0,
                   beacon_sizes=(5, 50), beacon_sim_s=1.0, startup_rounds=1, layouts_n=2,
                   geometric_rounds=1)


# --------------------------------------------------------------------------- helpers
def _peak_rss_mib() -> float:
    """Peak resident set size of this process (MiB); Linux reports KiB."""
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / 1024.0 if sys.platform != "darwin" else r / 2**20


def machine() -> dict:
    """CPU model, core counts, load and library versions."""
    import mujoco
    import numpy as np

    model = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return dict(cpu_model=model, cores=os.cpu_count(), cores_usable=usable,
                load_average_1_5_15=load, platform=platform.platform(),
                python=platform.python_version(), mujoco=mujoco.__version__,
                numpy=np.__version__)


def bare_physics(model, steps: int, nsub: int = 10) -> dict:
    """mj_step of `model` for `steps` steps in chunks of nsub, robot driven in a circle
    (constant voltages, so it moves and keeps its contacts busy): steps/s."""
    import mujoco

    from beaconbot.sim.robot import Robot

    robot = Robot(model)
    robot.set_pose(0.0, 0.0, 0.0)
    robot.set_voltage(4.0, 3.0)
    d = robot.data
    mujoco.mj_step(model, d, nstep=nsub)          # warm-up
    chunks = max(1, steps // nsub)
    t0 = time.perf_counter()
    for _ in range(chunks):
        mujoco.mj_step(model, d, nstep=nsub)
    wall = time.perf_counter() - t0
    n = chunks * nsub
    return dict(steps=n, wall_s=wall, steps_per_s=n / wall, timestep_s=float(model.opt.timestep))


def replay_physics(model, start, voltages, nsub: int, min_steps: int = 0) -> dict:
    """Bare mj_step of the same trajectory: the recorded voltages (K, 2) applied open loop
    from the same start, nsub steps each (repeated until min_steps): steps/s. The
    reference of a closed loop -- the same physics work without sensing and control."""
    import mujoco

    from beaconbot.sim.robot import Robot

    robot = Robot(model)
    d = robot.data
    u = [tuple(map(float, r)) for r in voltages]
    n, wall = 0, 0.0
    while n == 0 or n < min_steps:
        robot.set_pose(*start)
        t0 = time.perf_counter()
        for ul, ur in u:
            robot.set_voltage(ul, ur)
            mujoco.mj_step(model, d, nstep=nsub)
        wall += time.perf_counter() - t0
        n += len(u) * nsub
    return dict(steps=n, wall_s=wall, steps_per_s=n / wall, timestep_s=float(model.opt.timestep))


# --------------------------------------------------------------------------- sections
def _section_physics(cfg: BenchConfig) -> dict:
    """Section "physics": bare mj_step of the figure_eight world."""
    from beaconbot.config.load import load_scenario
    from beaconbot.sim.world import build_world

    sc = load_scenario(GEOMETRIC_SCENARIO)
    world = build_world(sc)
    return bare_physics(world.dynamics, cfg.physics_steps)     # the model that is stepped


def _closed_loop(sc, cfg_steps: int, *, profile: bool = False, rounds: int = 1) -> dict:
    """run_episode of sc timed, against bare mj_step replaying its voltages in the same
    process (and with constant voltages); the loop alone from the progress ticks.

    rounds > 1: a first episode warms the process (imports, first-use caches: the start-up
    section measures those), then `rounds` pairs of (episode, replay) interleaved. The
    figures are the best round of each -- the fastest episode against the fastest replay,
    timeit's practice: on a shared machine interference only ever slows a run, so the
    best is the run's own cost -- with every round's pair ratio kept
    (fractions_of_physics) and their median (median_fraction_of_physics). The cold first
    episode's wall time is kept (cold_wall_s)."""
    from beaconbot.episode.loop import run_episode
    from beaconbot.sim.world import build_world

    model = build_world(sc).dynamics          # the model that is stepped
    cold = None
    if rounds > 1:
        t0 = time.perf_counter()
        run_episode(sc)
        cold = time.perf_counter() - t0
    outs = [_closed_loop_round(sc, model, cfg_steps) for _ in range(max(1, rounds))]
    fractions = sorted(o["fraction_of_physics"] for o in outs)
    out = dict(min(outs, key=lambda o: o["wall_s"]))            # the fastest episode
    ref = max((o["reference"] for o in outs), key=lambda r: r["steps_per_s"])
    limit = ref["steps_per_s"] * ref["timestep_s"]
    out.update(reference=ref, physics_limit_sim_per_wall=limit,
               fraction_of_physics=out["sim_per_wall"] / limit, rounds=len(outs),
               fractions_of_physics=fractions,
               median_fraction_of_physics=fractions[len(fractions) // 2])
    loops = [o["loop_sim_per_wall"] for o in outs if "loop_sim_per_wall" in o]
    if loops:
        out["loop_sim_per_wall"] = max(loops)
    if cold is not None:
        out["cold_wall_s"] = cold
    out["constant_voltage_physics"] = bare_physics(model, cfg_steps, out["nsub"])
    if profile:
        out["profile"] = profile_episode(sc)
    return out


def _closed_loop_round(sc, model, cfg_steps: int) -> dict:
    """One timed run_episode of sc and the bare mj_step replay of its voltages."""
    from beaconbot.episode.loop import run_episode

    ticks = []          # (sim s, wall s) about once per simulated second: the loop alone
    t0 = time.perf_counter()
    rec = run_episode(sc, progress=lambda t: ticks.append((t, time.perf_counter())))
    wall = time.perf_counter() - t0
    sim = float(rec.traj[-1, 0])
    nsub = int(round((rec.traj[1, 0] - rec.traj[0, 0]) / model.opt.timestep))
    ref = replay_physics(model, sc.robot.start, rec.traj[1:, 6:8], nsub, cfg_steps)
    limit = ref["steps_per_s"] * ref["timestep_s"]          # simulated s per wall s
    out = dict(reference=ref, sim_s=sim, wall_s=wall, sim_per_wall=sim / wall,
               physics_limit_sim_per_wall=limit, fraction_of_physics=(sim / wall) / limit,
               stop_reason=rec.stop_reason, success=rec.summary()["success"],
               control_steps=len(rec.traj) - 1, nsub=nsub)
    if len(ticks) >= 2:     # without the set-up (world compile, parameters, renderer)
        (s0, w0), (s1, w1) = ticks[0], ticks[-1]
        out["loop_sim_per_wall"] = (s1 - s0) / (w1 - w0)
        out["setup_wall_s"] = ticks[0][1] - t0 - ticks[0][0] / out["loop_sim_per_wall"]
    return out


def profile_episode(sc, top: int = 15) -> list[dict]:
    """cProfile of one run_episode: the top entries by own time."""
    import cProfile
    import pstats

    from beaconbot.episode.loop import run_episode

    pr = cProfile.Profile()
    pr.enable()
    run_episode(sc)
    pr.disable()
    st = pstats.Stats(pr)
    total = st.total_tt
    rows = []
    for (file, line, fn), (cc, nc, tt, ct, _) in st.stats.items():
        rows.append(dict(function=f"{Path(file).name}:{line}({fn})", calls=nc,
                         own_s=round(tt, 4), cumulative_s=round(ct, 4),
                         own_fraction=round(tt / total, 4) if total else 0.0))
    rows.sort(key=lambda r: -r["own_s"])
    return rows[:top]


def _section_geometric(cfg: BenchConfig) -> dict:
    """Section "geometric": the closed loop with the geometric camera, then a profile."""
    from beaconbot.config.load import load_scenario

    sc = load_scenario(GEOMETRIC_SCENARIO)
    if cfg.geometric_duration is not None:
        sc = replace(sc, duration=min(sc.duration, cfg.geometric_duration))
    out = _closed_loop(sc, cfg.physics_steps, profile=True, rounds=cfg.geometric_rounds)
    out["scenario"] = sc.name
    return out


def _section_pixels(cfg: BenchConfig) -> dict:
    """Section "pixels": the closed loop rendering 160 x 120 frames (skipped without GL)."""
    from beaconbot.config.load import load_scenario
    from beaconbot.sim.render import gl_available

    if not gl_available():
        return dict(skipped="no offscreen OpenGL context (MUJOCO_GL=egl needs libegl1, "
                            "libegl-mesa0, libgl1-mesa-dri)")
    sc = load_scenario(GEOMETRIC_SCENARIO)
    sc = replace(sc, duration=min(sc.duration, cfg.pixels_duration),
                 camera=replace(sc.camera, mode="pixels"))
    out = _closed_loop(sc, cfg.physics_steps)
    out.update(scenario=sc.name, rate_hz=sc.camera.rate_hz, width=160, height=120)
    return out


def _section_montecarlo(cfg: BenchConfig) -> dict:
    """Section "montecarlo": the estimator Monte Carlo against closed-loop episodes."""
    from beaconbot.config.load import load_scenario
    from beaconbot.episode.loop import run_episode
    from beaconbot.studies.montecarlo import run_montecarlo

    sc = load_scenario(ESTIMATE_SCENARIO)
    t0 = time.perf_counter()
    for i in range(cfg.mc_reference_episodes):
        run_episode(sc, seed=sc.seed + i)
    ep_wall = (time.perf_counter() - t0) / cfg.mc_reference_episodes
    t0 = time.perf_counter()
    res = run_montecarlo(sc, cfg.mc_runs)
    wall = time.perf_counter() - t0
    return dict(scenario=sc.name, runs=cfg.mc_runs, wall_s=wall, runs_per_s=cfg.mc_runs / wall,
                filters=list(res.means), target_runs_per_s=10_000 / 30.0,
                closed_loop_episode_wall_s=ep_wall, closed_loop_runs_per_s=1.0 / ep_wall,
                projected_10000_s=10_000 / (cfg.mc_runs / wall))


def _section_batch(cfg: BenchConfig) -> dict:
    """Section "batch": closed-loop beacon episodes on the batch engine."""
    from beaconbot.studies.batch_bench import benchmark

    return benchmark(BATCH_SCENARIO, n=cfg.batch_n, one_by_one=cfg.batch_one_by_one,
                     duration=cfg.batch_duration, nthread=cfg.threads,
                     rounds=cfg.batch_loop_rounds, one_by_one_rounds=1)


def _section_batch_estimate(cfg: BenchConfig) -> dict:
    """Section "batch_estimate": open-loop estimate episodes on the per-lane engine."""
    from beaconbot.studies.batch_bench import benchmark

    return benchmark(ESTIMATE_SCENARIO, n=cfg.batch_n, one_by_one=cfg.batch_estimate_one_by_one,
                     duration=cfg.batch_estimate_duration, nthread=cfg.threads,
                     rounds=cfg.batch_rounds, engine="lanes")


def _section_beacons(cfg: BenchConfig) -> dict:
    """Section "beacons": the per-step cost of heap arenas of 5 to 1000 beacons."""
    from beaconbot.studies.bench_scale import beacons

    return beacons(cfg.beacon_sizes, cfg.beacon_sim_s, cfg.physics_steps // 5)


def _section_startup(cfg: BenchConfig) -> dict:
    """Section "startup": beaconbot run from the command to its first simulated step."""
    from beaconbot.studies.bench_scale import startup

    return startup(GEOMETRIC_SCENARIO, cfg.startup_rounds)


def _section_layouts(cfg: BenchConfig) -> dict:
    """Section "layouts": beaconbot layouts in batches against one episode at a time."""
    from beaconbot.studies.bench_scale import layouts

    return layouts(cfg.layouts_n)


def _section_outputs(cfg: BenchConfig) -> dict:
    """Section "outputs": beaconbot run with every default output against bare physics."""
    from beaconbot.studies.bench_outputs import benchmark

    if cfg.command is None:
        raise RuntimeError("section outputs times the command line: run_bench(command=...)")
    return benchmark(long_s=cfg.outputs_long_s, short_s=cfg.outputs_short_s,
                     rounds=cfg.outputs_rounds, soak_s=cfg.soak_s,
                     soak_short_s=cfg.soak_short_s, command=cfg.command)


SECTIONS = {"physics": _section_physics,
            "geometric": _section_geometric, "pixels": _section_pixels,
            "montecarlo": _section_montecarlo, "batch": _section_batch,
            "batch_estimate": _section_batch_estimate,
            "outputs": _section_outputs, "beacons": _section_beacons,
            "startup": _section_startup, "layouts": _section_layouts}


def _rss_mib() -> float:
    """Current resident set size of this process (MiB), from /proc (0 where absent)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def _import_common() -> float:
    """Import what every section imports; return the RSS after it (MiB), the reference of
    the section's peak memory."""
    import mujoco  # noqa: F401
    import numpy  # noqa: F401

    import beaconbot.episode.loop  # noqa: F401
    import beaconbot.studies.montecarlo  # noqa: F401
    return _rss_mib()


def _child(name: str, cfg: BenchConfig, conn) -> None:
    """The body of a section's process: its result (or error) sent back through conn."""
    try:
        base = _import_common()
        out = SECTIONS[name](cfg)
        out["peak_rss_mib"] = _peak_rss_mib()
        out["baseline_rss_mib"] = base
        conn.send(("ok", out))
    except BaseException as err:  # report, never hang the parent
        import traceback
        conn.send(("error", f"{type(err).__name__}: {err}\n{traceback.format_exc()}"))
    finally:
        conn.close()


def run_section(name: str, cfg: BenchConfig, *, isolate: bool = True) -> dict:
    """Run one section, in a fresh process by default; returns its dict (with
    peak_rss_mib) or {"error": ...}."""
    if not isolate:
        base = _import_common()
        out = SECTIONS[name](cfg)
        out["peak_rss_mib"] = _peak_rss_mib()
        out["baseline_rss_mib"] = base
        return out
    ctx = mp.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    # not a daemon: section outputs measures peak memory in a process of its own
    p = ctx.Process(target=_child, args=(name, cfg, send))
    p.start()
    send.close()
    try:
        status, out = recv.recv()
    except EOFError:
        status, out = "error", f"the {name} process died (exit code {p.exitcode})"
    p.join()
    return out if status == "ok" else {"error": out}


def run_bench(out_dir: str | Path | None = None, *, quick: bool = False,
              sections: list[str] | None = None, isolate: bool = True,
              log=None, command: Callable[[list[str]], int] | None = None) -> dict:
    """Run the sections, write bench.json into out_dir (if given), return its content.
    command: the `beaconbot` command line's entry, which section outputs times."""
    cfg = BenchConfig.quick() if quick else BenchConfig()
    cfg = replace(cfg, command=command)
    names = list(sections or SECTIONS)
    t0 = time.perf_counter()
    sec = {}
    for name in names:
        if log:
            log(f"bench: {name} ...")
        s0 = time.perf_counter()
        sec[name] = run_section(name, cfg, isolate=isolate)
        sec[name]["section_wall_s"] = time.perf_counter() - s0
    doc = dict(machine=machine(), quick=quick, config={k: v for k, v in cfg.__dict__.items() if k != "command"},
               figures=figures(sec), sections=sec,
               total_wall_s=time.perf_counter() - t0,
               created=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
    doc["versions"] = dict(mujoco=doc["machine"]["mujoco"], numpy=doc["machine"]["numpy"],
                           python=doc["machine"]["python"])
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "bench.json",
                          json.dumps(doc, indent=2, default=_json_default) + "\n")
    return doc


def _json_default(o):
    """numpy scalars as numbers, non-finite floats as null, anything else as its str."""
    try:
        import numpy as np
        if isinstance(o, np.generic):
            return o.item()
    except ImportError:
        pass
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return str(o)
