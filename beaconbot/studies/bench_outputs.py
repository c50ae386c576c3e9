"""Bench section "outputs": `beaconbot run` as a user runs it, with every default output
(summary.json, the CSVs, episode.rrd), against bare `mj_step` of the same model measured in
the same process.

- Speed: `beaconbot run` (in-process, `beaconbot.cli.main`) of the estimate scenario for a
  long and a short duration; the long run minus the short one (start-up, imports and the
  model's compile cancel) is simulated seconds per wall second of the outputs-included
  loop. The reference is bare mj_step replaying the long run's recorded voltages (from its
  trajectory.csv) from the same start, measured between the runs: the physics limit.
  Each pair is repeated `rounds` times, interleaved with the reference; medians.
- The recording's share: the same pairs with the recording switched off
  (`EpisodeWriter.RECORDING = False`, this process only); share = 1 - (wall without) /
  (wall with), long minus short both. Beside it the main thread's own time inside the
  recording's sends (rerun encodes and writes on its own threads, which the difference
  counts and this does not).
- Memory: peak resident memory (the child's rusage) of `beaconbot run` of the one-hour
  soak scenario against the same scenario cut to one minute, each in a fresh process.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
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


def _run(scenario: Path, out: Path) -> float:
    """Wall seconds of `beaconbot -q run scenario --out out` in this process."""
    from beaconbot.cli import main
    t0 = time.perf_counter()
    rc = main(["-q", "run", str(scenario), "--out", str(out)])
    wall = time.perf_counter() - t0
    if rc not in (0, 1):
        raise RuntimeError(f"beaconbot run {scenario} exited {rc}")
    return wall


def _reference(scenario: Path, traj_csv: Path, min_steps: int) -> dict:
    """Bare mj_step replaying the run's voltages (trajectory.csv) from its start."""
    from beaconbot.config.load import load_scenario
    from beaconbot.sim.world import build_world
    from beaconbot.studies.bench import replay_physics

    sc = load_scenario(scenario)
    model = build_world(sc).model
    traj = np.loadtxt(traj_csv, delimiter=",", skiprows=1)
    nsub = int(round((traj[1, 0] - traj[0, 0]) / model.opt.timestep))
    return replay_physics(model, sc.robot.start, traj[1:, 6:8], nsub, min_steps)


def speed(long_s: float, short_s: float, rounds: int, tmp: Path) -> dict:
    """The long-minus-short pairs with and without the recording, and the reference."""
    from beaconbot.io import outputs

    long_f = _with_duration(SCENARIO, tmp / "long.toml", long_s)
    short_f = _with_duration(SCENARIO, tmp / "short.toml", short_s)
    _run(_with_duration(SCENARIO, tmp / "warm.toml", 1.0), tmp / "warm")   # imports
    full, longs, norec, refs, rec_s = [], [], [], [], []
    for _ in range(rounds):
        outputs.EpisodeWriter.RECORDING = True
        ws = _run(short_f, tmp / "s")
        wl = _run(long_f, tmp / "l")
        full.append(wl - ws)
        longs.append(wl)
        rec_s.append(outputs.EpisodeWriter.last_recording_s)
        ref = _reference(long_f, tmp / "l" / "trajectory.csv", 0)
        refs.append(ref["steps_per_s"] * ref["timestep_s"])
        outputs.EpisodeWriter.RECORDING = False
        norec.append(_run(long_f, tmp / "n") - _run(short_f, tmp / "m"))
    outputs.EpisodeWriter.RECORDING = True
    dsim = long_s - short_s
    w_full, w_norec = statistics.median(full), statistics.median(norec)
    limit = statistics.median(refs)
    return dict(scenario=SCENARIO.stem, long_s=long_s, short_s=short_s, rounds=rounds,
                wall_long_minus_short_s=full, wall_without_recording_s=norec,
                sim_per_wall=dsim / w_full, sim_per_wall_without_recording=dsim / w_norec,
                physics_limit_sim_per_wall=limit, physics_limits=refs,
                fraction_of_physics=(dsim / w_full) / limit,
                recording_share=1.0 - w_norec / w_full,
                wall_long_s=longs, recording_main_thread_s_long=rec_s,
                recording_main_thread_share=statistics.median(
                    [r / w for r, w in zip(rec_s, longs)]))


def _peak_mib(scenario: Path, out: Path) -> tuple[float, float]:
    """(peak RSS MiB, wall s) of `beaconbot -q run` in a fresh process."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(__file__).resolve().parents[2])] + [p for p in
                                                      [os.environ.get("PYTHONPATH")] if p]))
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, "-m", "beaconbot.cli", "-q", "run", str(scenario),
                          "--out", str(out)], env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    if p.returncode not in (0, 1):
        raise RuntimeError(f"beaconbot run {scenario} exited {p.returncode}")
    kib = usage.ru_maxrss
    return (kib / 1024.0 if sys.platform != "darwin" else kib / 2**20), wall


def memory(long_s: float, short_s: float, tmp: Path) -> dict:
    """Peak memory of the soak scenario for long_s against short_s simulated seconds."""
    lf = _with_duration(SOAK, tmp / "soak-long.toml", long_s)
    sf = _with_duration(SOAK, tmp / "soak-short.toml", short_s)
    m_short, w_short = _peak_mib(sf, tmp / "ms")
    m_long, w_long = _peak_mib(lf, tmp / "ml")
    return dict(scenario=SOAK.stem, long_s=long_s, short_s=short_s, peak_long_mib=m_long,
                peak_short_mib=m_short, ratio=m_long / m_short, wall_long_s=w_long,
                wall_short_s=w_short)


def benchmark(*, long_s: float, short_s: float, rounds: int, soak_s: float,
              soak_short_s: float) -> dict:
    """The section's numbers (see the module docstring)."""
    with tempfile.TemporaryDirectory(prefix="bench-outputs-") as d:
        tmp = Path(d)
        out = speed(long_s, short_s, rounds, tmp)
        out["memory"] = memory(soak_s, soak_short_s, tmp)
    return out


__all__ = ["benchmark", "speed", "memory"]
