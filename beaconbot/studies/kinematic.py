"""One `estimate` episode, kinematic (no physics), and the writer of its CSV files.

`write_estimate_outputs(out_dir, records)` writes measurements.csv and estimates.csv in
the format of interfaces.md from a list of records; the closed-loop (MuJoCo) runner reuses
it. `run_estimate_scenario(scenario, out_dir, seed)` runs task `estimate` kinematically:
the robot's motion from montecarlo.kinematic_motion (mode spin) or from the
information-seeking planner (mode active, active.simulate_active), bearings from camera.BearingSensor,
the single-run filters of estimation.filters (filterpy for ekf / ukf) predicting at every
substep and updating at every frame -- the same loop a closed-loop runner performs.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from beaconbot.io.files import atomic_open, atomic_write_text, strict_json
from beaconbot.config.arena import BEACON_RADIUS, ROBOT_START_RADIUS
from beaconbot.config.schema import Scenario
from beaconbot.geometry import CameraGeometry
from beaconbot.io.estimate_csv import (
    EstimateRecord,
    MeasurementRecord,
    write_estimate_outputs,
)
from beaconbot.onboard.estimation.single import BeaconFilter, make_filter
from beaconbot.studies.montecarlo import (
    convergence_time,
    draw_run,
    kinematic_motion,
    prior_cov,
    truth_body,
)


def run_estimate_scenario(sc: Scenario, out_dir: str | Path, seed: int | None = None) -> dict:
    """Run one kinematic `estimate` episode; write summary.json, trajectory.csv,
    measurements.csv, estimates.csv into out_dir; return the summary.

    trajectory.csv has the interfaces.md columns; the motor columns (u_*, i_*) are NaN
    because there are no motors in a kinematic run. Latency is honoured exactly: a filter
    runs `latency_s` behind and each estimate row is that filter predicted to the
    measurement's arrival time (no process noise, so the result is exact).
    success: the first listed filter ends within 5% of the true range for every beacon;
    time: when that filter's error last entered the 5% band (its convergence time).
    """
    seed = sc.seed if seed is None else seed
    motion, truth, meas, m0, P0 = _inputs(sc, seed)
    cam = CameraGeometry(sc.camera.offset_d, sc.camera.fov_deg)
    B = truth.shape[1]
    names = sc.estimate.filters
    filt = {(b, n): make_filter(n, m0[b], P0[b], cam, gate_nis=sc.estimate.gate_nis)
            for b in range(B) for n in names}
    records = _run_filters(sc, motion, truth, meas, filt, cam)
    write_estimate_outputs(out_dir, records)
    _write_trajectory(Path(out_dir), motion)
    summary = _summary(sc, seed, motion, truth, filt, records, cam)
    out = Path(out_dir)
    atomic_write_text(out / "summary.json", strict_json(summary, indent=2))
    return summary


def _inputs(sc: Scenario, seed: int):
    """The run's motion, true body-frame beacons (K, B, 2) at the frames, bearings (K, B)
    and prior (means (B, 2), covariances (B, 2, 2))."""
    if sc.motion is not None and sc.motion.mode == "active":
        # the planner drives from its own filter's estimate (active.simulate_active, one
        # run): the same motion, bearings and prior as run 0 of a Monte Carlo with this seed
        from beaconbot.studies.active_sim import simulate_active

        sim = simulate_active(sc, [seed])
        return sim.motion.run(0), sim.truth[0], sim.meas[0], sim.m0[0], sim.P0
    motion = kinematic_motion(sc)
    truth = truth_body(sc, motion)  # (K, B, 2)
    meas, m0 = draw_run(sc, seed, truth)
    P0 = prior_cov(sc, truth[0])
    return motion, truth, meas, m0, P0


def _run_filters(sc: Scenario, motion, truth, meas, filt: dict, cam) -> list:
    """Every filter through the frames: predict at every substep, update at every frame;
    the records of each measurement and of each estimate at its arrival time."""
    sigma = sc.camera.filter_sigma      # a noise-free camera: the estimators' floor
    K, B = truth.shape[:2]
    names = sc.estimate.filters
    lat = sc.camera.latency_s
    fr = motion.frame_idx
    records: list = []
    for k in range(K):
        if k:
            for j in range(fr[k - 1], fr[k]):
                for f in filt.values():
                    f.predict(motion.v[j], motion.omega[j], motion.dt[j])
        tk = float(motion.t[fr[k]])
        for b in range(B):
            a = meas[k, b]
            if not np.isfinite(a):
                continue
            records.append(MeasurementRecord(tk, b, float(a), float(cam.bearing(truth[k, b]))))
            for n in names:
                filt[(b, n)].update(float(a), sigma)
        # the estimate at arrival time tk + latency: predict a copy forward
        ta = tk + lat
        for b in range(B):
            for n in names:
                f = filt[(b, n)]
                if lat > 0:
                    f = f.copy()
                    _predict_span(f, motion, fr[k], ta)
                tr = truth[k, b] if lat == 0 else _truth_at(sc, motion, ta, b)
                records.append(EstimateRecord.of(ta, b, f, tr))
    return records


def _summary(sc: Scenario, seed: int, motion, truth, filt: dict, records: list, cam) -> dict:
    """summary.json: success and time from the first filter's convergence (5 % of the
    final range), the start clearance of a spin in place, each filter's final estimates."""
    B = truth.shape[1]
    names = sc.estimate.filters
    lat = sc.camera.latency_s
    first = names[0]
    conv, ok = [], True
    for b in range(B):
        rows = [r for r in records if isinstance(r, EstimateRecord) and r.beacon == b and r.filter == first]
        err = np.array([math.hypot(r.x - r.x_true, r.y - r.y_true) for r in rows])
        rng = float(cam.camera_range(truth[-1, b]))
        ct = convergence_time(np.array([r.t for r in rows]), err, 0.05 * rng)
        conv.append(ct)
        ok &= ct is not None
    start = np.array(sc.robot.start[:2])
    # spinning in place keeps the hull's bounding circle where it started
    spin_only = not np.any(motion.v)
    clear = (min(float(np.linalg.norm(np.array(b.pos) - start)) for b in sc.beacons)
             - BEACON_RADIUS - ROBOT_START_RADIUS) if spin_only else None
    final = {}
    for (b, n), f in filt.items():
        final.setdefault(n, []).append(dict(
            beacon=b, x=float(f.x[0]), y=float(f.x[1]),
            error_m=float(np.linalg.norm(f.x - truth[-1, b])) if lat == 0 else None,
            rejected=f.rejected, accepted=f.accepted))
    return dict(scenario=sc.name, task=sc.task, seed=seed, success=bool(ok),
                time=(max(conv) if ok else None), events=[], min_clearance=clear,
                kinematic=True, filters=list(names), convergence_filter=first,
                convergence_time_s=conv, final=final)


def _predict_span(f: BeaconFilter, motion, i0: int, t_end: float) -> None:
    """Predict f from grid point i0 to time t_end along the kinematic motion (beyond the
    grid's end, the last substep's v and omega are held, as in _truth_at)."""
    t, S = motion.t, len(motion.dt)
    i, now = i0, float(motion.t[i0])
    while now < t_end - 1e-12:
        j = min(i, S - 1)
        stop = t_end if i >= S else min(float(t[i + 1]), t_end)
        f.predict(motion.v[j], motion.omega[j], stop - now)
        now, i = stop, i + 1


def _truth_at(sc: Scenario, motion, t: float, b: int):
    """True body-frame position of beacon b at time t (interpolating the grid pose exactly
    for the piecewise-constant motion)."""
    from beaconbot.geometry import world_to_body
    from beaconbot.onboard.estimation.core import transition

    i = min(int(np.searchsorted(motion.t, t, side="right")) - 1, len(motion.dt) - 1)
    s = world_to_body(np.array(sc.beacons[b].pos), motion.pose[i])
    phi, u = transition(motion.v[i], motion.omega[i], t - motion.t[i])
    return phi @ s + u


def _write_trajectory(out: Path, motion) -> None:
    """trajectory.csv of the kinematic motion: the last substep's v, omega held at the
    end; the motor columns NaN (there are no motors)."""
    cols = ("t", "x", "y", "heading", "v", "omega", "u_left", "u_right", "i_left", "i_right")
    v = np.append(motion.v, motion.v[-1] if len(motion.v) else 0.0)
    w = np.append(motion.omega, motion.omega[-1] if len(motion.omega) else 0.0)
    with atomic_open(out / "trajectory.csv") as fh:
        fh.write(",".join(cols) + "\n")
        for i, t in enumerate(motion.t):
            x, y, h = motion.pose[i]
            fh.write(",".join([repr(float(t)), repr(float(x)), repr(float(y)), repr(float(h)),
                               repr(float(v[i])), repr(float(w[i])), "nan", "nan", "nan", "nan"]) + "\n")
