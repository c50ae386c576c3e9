"""Kinematic `estimate` episodes with the active-sensing planner in the loop, vectorised
over runs (`simulate_active`): the study behind docs/active-sensing.md, and the `[motion]
mode = "active"` runs of the kinematic estimator (`beaconbot.studies.kinematic`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beaconbot.errors import BeaconbotError
from beaconbot.geometry import CameraGeometry
from beaconbot.onboard.active.planner import ActiveConfig, ActivePlanner, Limits
from beaconbot.onboard.estimation.core import transition
from beaconbot.onboard.estimation.filters import make_batch_filter


@dataclass(frozen=True)
class ActiveMotion:
    """Per-run motion on the common substep grid: t (S+1,), dt (S,), v, omega (N, S),
    pose (N, S+1, 3) world, frame_idx (K,), target (N, K-1, 2) the planner's chosen target
    per frame, logdet (N, K-1, H+1) its predicted information along the plan."""

    t: np.ndarray
    dt: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    pose: np.ndarray
    frame_idx: np.ndarray
    target: np.ndarray
    logdet: np.ndarray

    @property
    def frame_times(self) -> np.ndarray:
        return self.t[self.frame_idx]

    def run(self, i: int):
        """Run i's motion as a montecarlo.KinematicMotion."""
        from beaconbot.studies.montecarlo import KinematicMotion

        return KinematicMotion(t=self.t, v=self.v[i], omega=self.omega[i], dt=self.dt,
                               pose=self.pose[i], frame_idx=self.frame_idx)


@dataclass
class ActiveSimulation:
    motion: ActiveMotion
    truth: np.ndarray  # (N, K, B, 2) true body-frame beacons at the frames
    meas: np.ndarray  # (N, K, B) bearings, NaN none
    m0: np.ndarray  # (N, B, 2) prior means
    P0: np.ndarray  # (B, 2, 2) prior covariance


def _world_to_body(world, pose):
    """world (B, 2), pose (N, 3) -> (N, B, 2)."""
    dx = world[None, :, 0] - pose[:, None, 0]
    dy = world[None, :, 1] - pose[:, None, 1]
    c, s = np.cos(pose[:, 2])[:, None], np.sin(pose[:, 2])[:, None]
    return np.stack([c * dx + s * dy, -s * dx + c * dy], -1)


def simulate_active(sc, seeds, *, config: ActiveConfig | None = None,
                    limits: Limits | None = None, goal=None) -> ActiveSimulation:
    """Kinematic `estimate` episodes with the planner in the loop, vectorised over runs.

    Each frame: the camera of every run measures (its own stream), the driving filter
    (config.drive_filter, vectorised) updates, the planner picks a manoeuvre from that
    filter's estimate, and the first frame interval of it is executed substep by substep
    (exact arcs), the filter predicting with the same (v, omega) (odometry). Run i uses the
    random streams of montecarlo.draw_run(sc, seeds[i]) -- its motion depends only on its
    own seed, so it is reproducible and equals a one-run simulation with that seed.
    goal: world-frame point (2,) for the progress term, or None.
    """
    if sc.camera.latency_s > 0:
        raise BeaconbotError(f"{sc.path}: motion.mode \"active\" needs camera.latency_s = 0 "
                             "in the kinematic runner (the planner would plan on stale frames)")
    cfg = config or ActiveConfig()
    lim = limits or Limits.from_control(getattr(sc, "control", None))
    cam = CameraGeometry(sc.camera.offset_d, sc.camera.fov_deg)
    planner = ActivePlanner(cam, sc.camera.filter_sigma, sc.camera.rate_hz, limits=lim, config=cfg,
                            substep_s=sc.estimate.substep_s)
    seeds = list(seeds)
    N = len(seeds)
    n_sub, dt = planner.n_sub, planner.dt
    K = int(math.floor(sc.duration * sc.camera.rate_hz + 1e-9)) + 1
    S = (K - 1) * n_sub
    t = np.arange(S + 1) * dt
    world = np.array([b.pos for b in sc.beacons], float)
    B = len(world)
    pose = np.tile(np.asarray(sc.robot.start, float), (N, 1))
    sensors, m0, P0, filt = _start(sc, seeds, cam, cfg, world, pose)
    V = np.zeros((N, S))
    W = np.zeros((N, S))
    poses = np.empty((N, S + 1, 3))
    poses[:, 0] = pose
    truth = np.empty((N, K, B, 2))
    meas = np.full((N, K, B), np.nan)
    targets = np.zeros((N, max(K - 1, 0), 2))
    lds = np.zeros((N, max(K - 1, 0), planner.H + 1))
    v_now, w_now = np.zeros(N), np.zeros(N)
    goal_w = None if goal is None else np.asarray(goal, float)
    for k in range(K):
        s_true = _world_to_body(world, pose)
        truth[:, k] = s_true
        _measure_and_update(sensors, filt, s_true, meas[:, k], sc.camera.filter_sigma)
        if k == K - 1:
            break
        means = np.stack([f.mean for f in filt], 1)
        covs = np.stack([f.cov for f in filt], 1)
        g = None if goal_w is None else _world_to_body(goal_w[None], pose)[:, 0]
        plan = planner.plan(v_now, w_now, means, covs, goal=g)
        targets[:, k], lds[:, k] = plan.target, plan.logdet
        pose = _drive(plan, filt, pose, k * n_sub, n_sub, dt, V, W, poses)
        v_now, w_now = V[:, (k + 1) * n_sub - 1], W[:, (k + 1) * n_sub - 1]
    motion = ActiveMotion(t=t, dt=np.diff(t), v=V, omega=W, pose=poses,
                          frame_idx=np.arange(K) * n_sub, target=targets, logdet=lds)
    return ActiveSimulation(motion=motion, truth=truth, meas=meas, m0=m0, P0=P0)


def _start(sc, seeds: list, cam, cfg: ActiveConfig, world, pose):
    """Each run's camera (montecarlo.run_streams of its seed) and prior mean (N, B, 2),
    the prior covariance (B, 2, 2) at the start, and the driving filter of each beacon
    (vectorised over runs)."""
    from beaconbot.studies.montecarlo import prior_cov, run_streams

    N, B = len(seeds), len(world)
    s_start = _world_to_body(world, pose[:1])[0]
    P0 = prior_cov(sc, s_start)
    L = np.linalg.cholesky(P0)
    streams = [run_streams(sc, s, s_start, L) for s in seeds]
    sensors = [st[0] for st in streams]
    m0 = np.stack([st[1] for st in streams])
    filt = [make_batch_filter(cfg.drive_filter, m0[:, b], np.broadcast_to(P0[b], (N, 2, 2)), cam,
                              gate_nis=sc.estimate.gate_nis) for b in range(B)]
    return sensors, m0, P0, filt


def _measure_and_update(sensors, filt, s_true, meas_k, sigma: float) -> None:
    """One frame: every run's camera measures its true beacons s_true (N, B, 2) into
    meas_k (N, B, NaN none), and each beacon's filter updates the runs that saw it."""
    for i in range(len(sensors)):
        meas_k[i] = sensors[i].measure_sequence(s_true[i][None])[0][0]
    for b in range(len(filt)):
        present = np.isfinite(meas_k[:, b])
        if present.any():
            filt[b].update(meas_k[:, b], sigma, present)


def _drive(plan, filt, pose, i0: int, n_sub: int, dt: float, V, W, poses):
    """Execute the plan's first frame interval, substeps i0 .. i0 + n_sub - 1: record
    (v, omega) into V, W and the poses, predict every filter with them (odometry), move
    along exact arcs. Returns the pose (N, 3) at the frame's end."""
    for j in range(n_sub):
        idx = i0 + j
        v_j, w_j = plan.v[:, j], plan.omega[:, j]
        V[:, idx], W[:, idx] = v_j, w_j
        phi, u = transition(v_j, w_j, dt)
        for f in filt:
            f.predict_transition(phi, u)
        pose = _arc(pose, v_j, w_j, dt)
        poses[:, idx + 1] = pose
    return pose


def _arc(pose, v, w, dt: float):
    """Poses (N, 3) after dt at constant v, omega: the exact circular arc (a straight
    line for omega = 0, through sinc)."""
    th = w * dt
    fx = v * dt * np.sinc(th / np.pi)
    fy = v * dt * (th / 2.0) * np.sinc(th / (2.0 * np.pi)) ** 2
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    return np.stack([pose[:, 0] + c * fx - s * fy, pose[:, 1] + s * fx + c * fy,
                     pose[:, 2] + th], -1)
