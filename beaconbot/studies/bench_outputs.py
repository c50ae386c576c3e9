"""Bench section "outputs": `beaconbot run` as a user runs it, with every default output
(summary.json, the CSVs, episode.rrd), against bare `mj_step` of the same model measured in
the same process.

- Speed: `beaconbot run` (in-process: the command line's entry, handed down by `beaconbot bench`) of the estimate scenario for a
  long and a short duration; the long run minus the short one (start-up, imports and the
  model's compile cancel) is simulated seconds per wall second of the outputs-included
  loop. The reference is bare mj_step replaying the long run's recorded voltages (from its
  trajectory.csv) from the same start: the physics limit. Beside it, the same pairs with
  the recording switched off (`EpisodeWriter.RECORDING = False`, this process only) and
  the closed loop alone (`run_episode`, no files, the extra filters where `beaconbot run`
  runs them), and every output written in the run's own process (no trajectory.csv or
  recording worker: what they gain on this machine). Each round runs them all, interleaved;
  ratios are taken within a round, medians over `rounds`; by wall time and by the
  process's CPU time (all threads, and the record's filter worker that a long run starts:
  steadier while other jobs share the cores, and the whole work of the run).
- The recording's share of the run: 1 - (without it) / (with it), long minus short;
  the outputs' share: 1 - (loop alone) / (with every output). Beside them the main
  thread's own time inside the recording (rerun encodes and writes on its own threads,
  which the differences count and this does not).
- Memory: peak resident memory of `beaconbot run` of the one-hour soak scenario against
  the same scenario cut to one minute, each in a fresh process: of the run's process tree
  (it and its workers, sampled; the figure) and of the run's process alone (VmHWM).
"""

from __future__ import annotations

import contextlib
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from beaconbot.config.paths import SCENARIOS_DIR

SCENARIO = SCENARIOS_DIR / "fig6-spin.toml"
SOAK = SCENARIOS_DIR / "soak-1h.toml"


def _with_duration(src: Path, dst: Path, duration: float) -> Path:
    """A copy of a scenario file with another duration (the file's own line replaced)."""
    lines = src.read_text().splitlines()
    out = [f"duration = {duration!r}" if ln.split("=")[0].strip() == "duration" else ln
           for ln in lines]
    dst.write_text("\n".join(out) + "\n")
    return dst


def _cpu() -> float:
    """CPU s of this process (every thread) and of its ended child processes (the
    record's filter worker of a long `beaconbot run`, `onboard.estimation.aside`)."""
    import os
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _run(command, scenario: Path, out: Path) -> tuple[float, float]:
    """(wall s, CPU s of this process, every thread, and of its worker) of `beaconbot -q
    run scenario --out out` in this process (`command`: the command line's entry, argv -> exit status)."""
    import contextlib
    import io

    with contextlib.redirect_stderr(io.StringIO()):     # "not achieved" lines of short runs
        t0, c0 = time.perf_counter(), _cpu()
        rc = command(["-q", "run", str(scenario), "--out", str(out)])
        wall, cpu = time.perf_counter() - t0, _cpu() - c0
    if rc not in (0, 1):
        raise RuntimeError(f"beaconbot run {scenario} exited {rc}")
    return wall, cpu


def _loop(scenario: Path) -> tuple[float, float]:
    """(wall s, CPU s) of the closed loop alone (`run_episode`, no files, the extra filters where `beaconbot run`
  runs them), same process."""
    from beaconbot.config.load import load_scenario
    from beaconbot.episode.loop import filters_aside, recorded_filters, run_episode

    sc = load_scenario(scenario)
    names = recorded_filters(sc)
    t0, c0 = time.perf_counter(), _cpu()
    run_episode(sc, filters=names, filters_aside=filters_aside(sc, names))
    return time.perf_counter() - t0, _cpu() - c0


def _reference(scenario: Path, traj_csv: Path) -> tuple[float, float]:
    """(sim s per wall s, sim s per CPU s) of bare mj_step replaying the run's voltages
    (its trajectory.csv) from its start: the physics limit."""
    from beaconbot.config.load import load_scenario
    from beaconbot.sim.world import build_world
    from beaconbot.studies.bench import replay_physics

    sc = load_scenario(scenario)
    model = build_world(sc).model
    traj = np.loadtxt(traj_csv, delimiter=",", skiprows=1)
    nsub = int(round((traj[1, 0] - traj[0, 0]) / model.opt.timestep))
    c0 = time.process_time()
    ref = replay_physics(model, sc.robot.start, traj[1:, 6:8], nsub, 0)
    cpu = time.process_time() - c0
    sim = ref["steps"] * ref["timestep_s"]
    return sim / ref["wall_s"], sim / cpu


@contextlib.contextmanager
def _writer(**settings):
    """`io.outputs.EpisodeWriter`'s class settings changed for the runs inside (this
    process only), and put back: RECORDING=False (no episode.rrd), TRAJECTORY_ASIDE and
    RECORDING_ASIDE False (every output written in the run's own process: what the
    workers gain)."""
    from beaconbot.io.outputs import EpisodeWriter as W
    was = {k: getattr(W, k) for k in settings}
    for k, v in settings.items():
        setattr(W, k, v)
    try:
        yield
    finally:
        for k, v in was.items():
            setattr(W, k, v)


def speed(long_s: float, short_s: float, rounds: int, tmp: Path, command) -> dict:
    """Per round, interleaved: the physics reference, then long and short runs of
    `beaconbot run` with every output, without the recording, and the loop alone (no
    files). Ratios are taken within a round (the same load), then the median over
    rounds; by wall time and by the process's CPU time (steadier on a shared machine)."""
    from beaconbot.io import outputs

    long_f = _with_duration(SCENARIO, tmp / "long.toml", long_s)
    short_f = _with_duration(SCENARIO, tmp / "short.toml", short_s)
    _run(command, _with_duration(SCENARIO, tmp / "warm.toml", 1.0), tmp / "warm")   # imports
    _run(command, long_f, tmp / "l")
    dsim = long_s - short_s
    rows = []

    def pair(a: str, b: str):
        """(wall s, CPU s) of the long run less the short one, into out folders a, b."""
        return np.subtract(_run(command, long_f, tmp / a), _run(command, short_f, tmp / b))

    for _ in range(rounds):
        ref_w, ref_c = _reference(long_f, tmp / "l" / "trajectory.csv")
        full = pair("l", "s")
        rec_s = outputs.EpisodeWriter.last_recording_s
        with _writer(RECORDING=False):
            norec = pair("n", "m")
        with _writer(TRAJECTORY_ASIDE=False, RECORDING_ASIDE=False):
            one = pair("o", "p")
        loop = np.subtract(_loop(long_f), _loop(short_f))
        rows.append(dict(ref_sim_per_wall=ref_w, ref_sim_per_cpu=ref_c,
                         full_wall=full[0], full_cpu=full[1], norec_wall=norec[0],
                         norec_cpu=norec[1], one_wall=one[0], one_cpu=one[1],
                         loop_wall=loop[0], loop_cpu=loop[1],
                         recording_main_thread_s=rec_s))
    med = lambda f: statistics.median(f(r) for r in rows)          # noqa: E731
    return dict(
        scenario=SCENARIO.stem, long_s=long_s, short_s=short_s, rounds=rounds, per_round=rows,
        sim_per_wall=dsim / med(lambda r: r["full_wall"]),
        sim_per_wall_without_recording=dsim / med(lambda r: r["norec_wall"]),
        loop_sim_per_wall=dsim / med(lambda r: r["loop_wall"]),
        sim_per_wall_in_one_process=dsim / med(lambda r: r["one_wall"]),
        fraction_of_physics_in_one_process=med(
            lambda r: dsim / r["one_wall"] / r["ref_sim_per_wall"]),
        physics_limit_sim_per_wall=med(lambda r: r["ref_sim_per_wall"]),
        fraction_of_physics=med(lambda r: dsim / r["full_wall"] / r["ref_sim_per_wall"]),
        fraction_of_physics_without_recording=med(
            lambda r: dsim / r["norec_wall"] / r["ref_sim_per_wall"]),
        loop_fraction_of_physics=med(lambda r: dsim / r["loop_wall"] / r["ref_sim_per_wall"]),
        fraction_of_physics_cpu=med(lambda r: dsim / r["full_cpu"] / r["ref_sim_per_cpu"]),
        loop_fraction_of_physics_cpu=med(lambda r: dsim / r["loop_cpu"] / r["ref_sim_per_cpu"]),
        recording_share=med(lambda r: 1.0 - r["norec_wall"] / r["full_wall"]),
        recording_share_cpu=med(lambda r: 1.0 - r["norec_cpu"] / r["full_cpu"]),
        outputs_share=med(lambda r: 1.0 - r["loop_wall"] / r["full_wall"]),
        outputs_share_cpu=med(lambda r: 1.0 - r["loop_cpu"] / r["full_cpu"]),
        recording_main_thread_share=med(lambda r: r["recording_main_thread_s"] /
                                        (r["full_wall"] * long_s / dsim)))


def _peak_child(command, argv: list[str], conn) -> None:
    """The body of `_peak_mib`'s process: run argv, send (exit status, VmHWM MiB)."""
    import contextlib
    import io
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            rc = command(argv)
        conn.send((rc, peak_of_this_process_mib()))
    finally:
        conn.close()


def _peak_mib(command, scenario: Path, out: Path) -> tuple[float, float, float]:
    """(peak resident memory MiB of the run's process, peak of its process tree MiB, wall
    s) of `beaconbot -q run` in a fresh interpreter (multiprocessing "spawn"): its VmHWM,
    read by the process itself as it ends (a child's rusage would count the memory of the
    parent it was forked from); and the largest sum of the resident memory of it and its
    worker processes (the record's filters, trajectory.csv's and the recording's
    writers), sampled every 20 ms from /proc while it runs."""
    import multiprocessing as mp
    import threading
    ctx = mp.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    t0 = time.perf_counter()
    p = ctx.Process(target=_peak_child, args=(command, ["-q", "run", str(scenario), "--out",
                                                        str(out)], send), daemon=True)
    p.start()
    send.close()
    tree, done = [0.0], threading.Event()

    def sample() -> None:
        while not done.wait(0.02):
            tree[0] = max(tree[0], tree_rss_mib(p.pid))
    th = threading.Thread(target=sample, daemon=True)
    th.start()
    try:
        rc, peak = recv.recv()
    except EOFError:
        rc, peak = None, None
    done.set()
    th.join()
    p.join()
    wall = time.perf_counter() - t0
    if rc not in (0, 1):
        raise RuntimeError(f"beaconbot run {scenario}: exit {rc} (process {p.exitcode})")
    return peak, max(tree[0], peak), wall


def tree_rss_mib(pid: int) -> float:
    """MiB: the resident memory (VmRSS) of process pid and all its descendants now, from
    /proc (0 where it cannot be read)."""
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d.name))
    total, todo = 0.0, [pid]
    while todo:
        q = todo.pop()
        todo += kids.get(q, [])
        try:
            for line in Path(f"/proc/{q}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1]) / 1024.0
        except OSError:
            pass
    return total


def peak_of_this_process_mib() -> float:
    """VmHWM of this process (MiB): its peak resident memory since it started (exec)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def memory(long_s: float, short_s: float, tmp: Path, command) -> dict:
    """Peak memory of the soak scenario for long_s against short_s simulated seconds."""
    lf = _with_duration(SOAK, tmp / "soak-long.toml", long_s)
    sf = _with_duration(SOAK, tmp / "soak-short.toml", short_s)
    m_short, t_short, w_short = _peak_mib(command, sf, tmp / "ms")
    m_long, t_long, w_long = _peak_mib(command, lf, tmp / "ml")
    # the figure is the process tree's: the run's workers hold part of its memory
    return dict(scenario=SOAK.stem, long_s=long_s, short_s=short_s, peak_long_mib=t_long,
                peak_short_mib=t_short, ratio=t_long / t_short, wall_long_s=w_long,
                wall_short_s=w_short, run_process_peak_long_mib=m_long,
                run_process_peak_short_mib=m_short, run_process_ratio=m_long / m_short)


def benchmark(*, long_s: float, short_s: float, rounds: int, soak_s: float,
              soak_short_s: float, command) -> dict:
    """The section's numbers (see the module docstring). command: the `beaconbot`
    command line's entry (argv -> exit status; `beaconbot bench` hands down its own, as
    the studies do not import the command line)."""
    with tempfile.TemporaryDirectory(prefix="bench-outputs-") as d:
        tmp = Path(d)
        out = speed(long_s, short_s, rounds, tmp, command)
        out["memory"] = memory(soak_s, soak_short_s, tmp, command)
    return out


__all__ = ["benchmark", "speed", "memory"]

