"""The batch closed loop: N episodes of task `beacon` stepped together in
`mujoco.batch.Batch`, with the robot's whole loop vectorised in numpy across episodes.

Task `beacon` (scenarios/beacon.toml): drive to the lit beacon and touch it; it goes dark
and the next stage's beacon lights up. Per episode its own seed (camera generator), beacon
layout (world positions, m) and start pose (x m, y m, heading rad) -- `EpisodeSpec`.

Every control step does what `runner.run_episode` does for this task, in the same order
(the runner function each part mirrors is named in its comment):

    encoders -> odometry increment            estimation.core.odometry_steps (encoder_step
                                              and compose_step for N episodes)
    camera   -> bearings of the lit beacons   camera.BearingSensor, one per episode, with
                (occlusion by mj_ray)          line of sight from Batch.ray (runner._RayOccluder)
    filter   -> the scenario's control filter (ControlConfig.filter, default mpekf), one
                (N,)-row bank per beacon, predicted by the accumulated odometry in the
                episodes that got a bearing, updated, or started from prior_from_bearing
    planner  -> tasks.Planner._step for task beacon: back-up after a believed touch,
                _sync_stage, search, heading error psi = atan2(y', x') to the estimate and
                the speed scale of Planner._touch, "believed touched" = Planner._lost
                (called as it is, per episode, on the few episodes where it can fire)
    steering -> control.Steering: omega = k psi (36) with limits, speed schedule, rates
    wheels   -> control.WheelSpeedController (PI + back-EMF feed-forward) -> ctrl (V)
    robot    -> the runner's stuck-wheel watch on the encoders
    physics  -> Batch.step(nstep = control period / timestep) of the active episodes
    referee  -> tasks.Referee.update for task beacon: hull-footprint touch / collision
                events, stage advance (lamps), min_clearance

Finished episodes (completed, a wheel declared stuck, physics unstable) are FROZEN: they
are no longer controlled or stepped (Batch.step(ids=active)), their record ends where
run_episode's would, and the batch goes on with the others; the loop ends when none is
left or at the scenario's duration.

Exactness. `run_batch_loop(sc, specs)` reproduces, episode by episode,
`run_episode(episode_scenario(sc, spec), seed=spec.seed)` -- tests/test_batch_loop.py
checks outcome, events, touch times and the whole trajectory (t, x, y, heading, v, omega,
voltages, currents) for equality. Physics are bit-identical (Batch runs the same mj_step
on the same state; the beacons are mocap bodies without collision, so one compiled model
serves every layout through per-episode mocap_pos). The control arithmetic is the same
sequence of IEEE operations: where the runner calls `math.atan2`/`math.hypot` (heading
from the quaternion, psi, distance), this module calls them too, element by element,
because numpy's vectorised arctan2/hypot round differently in the last bit; each
episode's camera offset d is measured on its own start pose as the runner does (it
differs in the last bit with the pose), so the filters get one d per row.
Two places where equality is by argument, not by construction: the referee's fast path
(`Referee._all_far`) is skipped -- the full footprint test gives the same events and
min_clearance whenever the fast path would have skipped it; and the occlusion rays are
cast by Batch.ray, which puts the robot's own geoms (wheels, caster; the chassis is
excluded) at the current state, whereas the runner's mj_ray sees them one physics
substep earlier -- this matters only for a ray grazing a wheel, and none does (the lamps
are at camera height). Differences seen: none -- bit-identical trajectories on every
tested episode (random layouts, collisions, time-outs, dropped frames, missed detections;
filters mpekf, ekf, paper), and all 256 episodes of `beaconbot bench` agree in outcome,
events and every control step's voltages. The UKF is the exception: its sums over the
sigma points (a matmul) round differently for N rows than for one, so with
`[control] filter = "ukf"` the trajectories agree to ~1e-9 (same events), and it needs one
camera offset for all episodes (the same start heading).

Scope: task beacon, geometric camera with identities; noise, field of view, detection
probability and dropped frames are supported; latency, outliers and clutter (NIS gating
and track re-acquisition), [faults], active sensing, pixels mode and moving beacons are
refused with a one-line error (run them with run_episode).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from beaconbot.batch import EpisodeSpec, _schedule
from beaconbot.config.arena import BEACON_RADIUS
from beaconbot.config.load import ScenarioError
from beaconbot.config.schema import Beacon, ControlConfig, RobotConfig, Scenario
from beaconbot.errors import BeaconbotError
from beaconbot.geometry import CameraGeometry, world_to_body
from beaconbot.onboard.belief import Estimates
from beaconbot.onboard.control.wheels import WheelSpeedController
from beaconbot.onboard.estimation.core import odometry_steps, polar_cov
from beaconbot.onboard.estimation.filters import make_batch_filter
from beaconbot.episode.record import TRAJECTORY_COLUMNS
from beaconbot.onboard.control.watchdog import STUCK_AFTER, STUCK_FRACTION, STUCK_MIN_REF
from beaconbot.sim.physics import control_substeps
from beaconbot.sensors.camera import BearingSensor
from beaconbot.sim.extract import extract_params
from beaconbot.sim.model import check_model
from beaconbot.sim.robot import Robot
from beaconbot.sim.world import build_world
from beaconbot.config.arena import CONTACT_DISTANCE
from beaconbot.onboard.planning.stages import StagePlanner as Planner

__all__ = ["EpisodeSpec", "LoopResult", "beacon_specs", "episode_scenario", "run_batch_loop",
           "bare_batch_replay", "benchmark"]

#: prior of a newly seen beacon (runner.run_episode's defaults when the scenario has no
#: [estimate] table, which task beacon never has)
PRIOR_RANGE, PRIOR_SIGMA_RANGE, PRIOR_SIGMA_BEARING = 2.0, 1.5, math.radians(3.0)
#: random layouts: beacons in an annulus round the start, this far apart (m)
LAYOUT_RANGE = (0.8, 3.0)
LAYOUT_SPACING = 0.8
LAYOUT_START_JITTER = 0.5     # m, start position uniform in +- this round the scenario's


# --------------------------------------------------------------------------- episodes
def beacon_specs(sc: Scenario, n: int, *, seed: int | None = None,
                 random_layout: bool = True) -> list[EpisodeSpec]:
    """n episodes of `sc`: episode i has seed `seed + i` (default the scenario's), and
    with random_layout the layout of `tasks.beacon.BeaconRules.random_episode` for it
    (else the scenario's beacons and start)."""
    from beaconbot.tasks import rules_for
    seed0 = sc.seed if seed is None else int(seed)
    rules = rules_for(sc)
    out = []
    for i in range(n):
        e = rules.random_episode(seed0 + i) if random_layout else sc
        out.append(EpisodeSpec(seed=seed0 + i, beacons=tuple(tuple(map(float, b.pos))
                                                            for b in e.beacons),
                               start=tuple(map(float, e.robot.start))))
    return out


def episode_scenario(sc: Scenario, spec: EpisodeSpec) -> Scenario:
    """The scenario of one episode: `sc` with the episode's beacons, start and seed -- what
    `run_episode` runs to reproduce the batch's episode."""
    if len(spec.beacons) != len(sc.beacons):
        raise BeaconbotError(f"{sc.path}: beacons: the episode has {len(spec.beacons)} "
                             f"beacons, the scenario {len(sc.beacons)}")
    return dataclasses.replace(sc, seed=int(spec.seed),
                               beacons=tuple(Beacon(pos=(float(x), float(y)))
                                             for x, y in spec.beacons),
                               robot=RobotConfig(start=tuple(map(float, spec.start))))


# --------------------------------------------------------------------------- result
@dataclass
class LoopResult:
    """What N batch episodes produced. Per episode (arrays of length N): success, time
    (s, NaN if not completed), stop_reason, steps (control steps run), collisions,
    min_clearance (m), final pose (N, 3) world (x m, y m, heading rad), events (list of
    (t, kind, beacon)). traj (N, K+1, 10) TRAJECTORY_COLUMNS, NaN after an episode's end,
    when recorded (record_trajectory=True)."""

    scenario: Scenario
    specs: list[EpisodeSpec]
    dt: float
    n_steps: int
    success: np.ndarray
    time: np.ndarray
    stop_reason: list
    steps: np.ndarray
    collisions: np.ndarray
    min_clearance: np.ndarray
    final_pose: np.ndarray
    events: list
    stage: np.ndarray               # the referee's stage at the end
    traj: np.ndarray | None = None
    ctrl: np.ndarray | None = None  # (N, K, 2) V written each control step (record_ctrl)
    stepped: np.ndarray | None = None   # (N,) control steps of physics each episode ran
    wall_s: float = 0.0
    physics_steps: int = 0          # mj_step calls, all episodes
    active_steps: np.ndarray | None = None   # (K,) episodes stepped at each control step
    camera_d: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.specs)

    def episode(self, i: int) -> dict:
        """Episode i in the terms of EpisodeRecord.summary (the keys both have)."""
        t = self.time[i]
        mc = self.min_clearance[i]
        return {"seed": int(self.specs[i].seed), "success": bool(self.success[i]),
                "time": None if not math.isfinite(t) else round(float(t), 6),
                "events": [{"t": round(et, 6), "kind": kind, "beacons": [b]}
                           for et, kind, b in self.events[i]],
                "min_clearance": None if not math.isfinite(mc) else round(float(mc), 6),
                "collisions": int(self.collisions[i]), "stop_reason": self.stop_reason[i],
                "simulated_time": round(float(self.steps[i] * self.dt), 6)}


# --------------------------------------------------------------------------- set-up
def _check(sc: Scenario, cfg: ControlConfig) -> None:
    def no(key, why):
        raise ScenarioError(sc.path, key, f"the batch closed loop {why}; run it with "
                                          "`beaconbot run` (run_episode)")
    if sc.task != "beacon":
        no("task", f"runs task \"beacon\", not {sc.task!r}")
    cam = sc.camera
    if cam.mode != "geometric":
        no("camera.mode", "needs the geometric camera")
    if not cam.identities:
        no("camera.identities", "needs bearings with identities")
    if cam.latency_s > 0:
        no("camera.latency_s", "has no latency")
    if cam.outlier_probability > 0 or cam.clutter_rate > 0:
        no("camera.outlier_probability" if cam.outlier_probability > 0 else "camera.clutter_rate",
           "has no outliers or clutter (no NIS gating)")
    if sc.faults.any:
        no("faults", "injects no faults")
    if cfg.active != "off":
        no("control.active", "has no active sensing")
    if not sc.stages:
        no("stages", "needs stages")


@dataclass
class _Setup:
    sc: Scenario
    cfg: ControlConfig
    world: object
    model: mujoco.MjModel
    nsub: int
    dt: float
    n_steps: int
    capture: np.ndarray
    params: object


def _setup(sc: Scenario, duration: float | None) -> _Setup:
    cfg = ControlConfig(**sc.control)
    _check(sc, cfg)
    world = build_world(sc)
    model = world.model
    nsub, dt = control_substeps(sc, cfg, model)
    dur = sc.duration if duration is None else min(float(duration), sc.duration)
    n_steps = int(math.floor(dur / dt + 1e-9))
    capture, _ = _schedule(n_steps, dt, sc.camera.rate_hz, 0.0)
    return _Setup(sc, cfg, world, model, nsub, dt, n_steps, capture,
                  extract_params(model, source=world.source))


def _start_batch(s: _Setup, specs: list[EpisodeSpec], nthread: int):
    """A Batch of the episodes at their start poses (as Robot.set_pose: reset, free joint
    placed, mj_forward) with their layouts (the beacons' mocap_pos)."""
    model, world = s.model, s.world
    ids = check_model(model)
    sim = mujoco.batch.Batch(model, len(specs), nthread)
    qpos, mocap = sim.bind("qpos"), sim.bind("mocap_pos")
    sim.bind("cam_xpos")        # an output: bound before the calls that fill it
    sim.reset()
    a = ids.root_qadr
    for e, sp in enumerate(specs):
        x, y, phi = sp.start
        qpos[e, a:a + 2] = (x, y)
        qpos[e, a + 3:a + 7] = (math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2))
    mocap[:, world.beacon_mocap, :2] = np.array([sp.beacons for sp in specs], float)
    sim.forward()
    return sim


class _GivenSight:
    """Occluder for one episode's BearingSensor: the line of sight to each beacon, cast for
    all episodes at once by Batch.ray before the frame (see runner._RayOccluder)."""

    def __init__(self):
        self.vis: np.ndarray | None = None

    def visible(self, ids):
        if self.vis is None:
            raise RuntimeError("batch_loop: a frame was taken on a step without rays")
        return self.vis[list(ids)]


def _math_map(f, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """f (math.atan2 or math.hypot) element by element: the runner's scalar rounding."""
    return np.fromiter(map(f, a.tolist(), b.tolist()), float, count=a.size).reshape(a.shape)


def _planar(qpos, qvel, a: int, b: int, with_velocity: bool):
    """Robot.planar for every episode: (x, y, phi) and, with_velocity, (v, omega) of O'
    (m, rad, m/s, rad/s) from the free joint (qpos address a, dof address b)."""
    w, qx, qy, qz = qpos[:, a + 3], qpos[:, a + 4], qpos[:, a + 5], qpos[:, a + 6]
    fx, fy = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + w * qz)
    pose = np.stack([qpos[:, a], qpos[:, a + 1], _math_map(math.atan2, fy, fx)], -1)
    if not with_velocity:
        return pose, None
    n = _math_map(math.hypot, fx, fy)
    v = (qvel[:, b] * fx + qvel[:, b + 1] * fy) / n
    rz0, rz1, rz2 = 2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy)
    om = rz0 * qvel[:, b + 3] + rz1 * qvel[:, b + 4] + rz2 * qvel[:, b + 5]
    return pose, np.stack([v, om], -1)


# --------------------------------------------------------------------------- the loop
def run_batch_loop(sc: Scenario, specs: list[EpisodeSpec], *, duration: float | None = None,
                   nthread: int = 0, record_trajectory: bool = False,
                   record_ctrl: bool = False, progress=None,
                   _setup_cache: _Setup | None = None) -> LoopResult:
    """All episodes of `specs` at once (see the module doc).

    duration: s, at most the scenario's (default: the scenario's).
    nthread: Batch threads (0: all CPUs). record_trajectory: keep (N, K+1, 10) rows;
    record_ctrl: keep the voltages (N, K, 2) (for bare_batch_replay).
    progress: optional callable(t_sim, n_active), called about once per simulated second.
    """
    wall0 = time.perf_counter()
    s = _setup_cache or _setup(sc, duration)
    cfg, model, p, dt, world = s.cfg, s.model, s.params, s.dt, s.world
    N = len(specs)
    if N < 1:
        raise BeaconbotError("the batch needs at least one episode")
    B = len(sc.beacons)
    S = len(sc.stages)
    for sp in specs:
        if len(sp.beacons) != B:
            raise BeaconbotError(f"{sc.path}: beacons: an episode has {len(sp.beacons)} "
                                 f"beacons, the scenario {B}")
    ids = check_model(model)
    probe = Robot(model)
    if not probe._fast:
        raise BeaconbotError("the batch closed loop needs the chassis frame at the axle "
                             "midpoint (Robot.planar's fast path)")
    hull = world.hull
    bw = np.array([sp.beacons for sp in specs], float).reshape(N, B, 2)
    # per episode, on its own start pose and layout as run_episode sees them: the camera
    # offset d (runner.camera_offset) and the lamp centres the sight rays aim at
    # (geom_xpos, runner._RayOccluder)
    d = np.empty(N)
    lamp = np.empty((N, B, 3))
    for e, sp in enumerate(specs):
        probe.set_pose(*sp.start)
        d[e] = probe.camera_offset()
        probe.data.mocap_pos[world.beacon_mocap, :2] = bw[e]
        mujoco.mj_kinematics(model, probe.data)
        lamp[e] = probe.data.geom_xpos[world.lamp_geoms]
    planner = Planner(sc, hull, CameraGeometry(0.0, sc.camera.fov_deg).half_fov,
                      v_cruise=cfg.v_max, camera_d=float(d[0]))
    reach = planner.reach
    sigma = sc.camera.sigma

    # ---- the batch: start poses (Robot.set_pose) and layouts (mocap bodies)
    sim = _start_batch(s, specs, nthread)
    qpos, qvel, ctrl, act = sim.bind("qpos"), sim.bind("qvel"), sim.bind("ctrl"), sim.bind("act")
    cam_xpos = sim.bind("cam_xpos")
    a, b_ = ids.root_qadr, int(model.jnt_dofadr[model.body_jntadr[ids.chassis]])
    groups = np.array([1, 1, 0, 0, 0, 0], np.uint8)          # runner._RayOccluder
    wq, wd, mot = list(ids.wheel_qadr), list(ids.wheel_dofadr), list(ids.motors)
    m_act = list(ids.motor_actadr)
    lim = model.actuator_ctrllimited[mot].astype(bool)
    u_lo = np.where(lim, model.actuator_ctrlrange[mot, 0], -np.inf)
    u_hi = np.where(lim, model.actuator_ctrlrange[mot, 1], np.inf)

    # ---- per-episode camera (own generator), control filter bank, planner and referee
    sights = [_GivenSight() for _ in range(N)]
    sensors = [BearingSensor(dataclasses.replace(sc.camera, offset_d=float(d[e])),
                             np.random.default_rng(sp.seed), occluder=sights[e])
               for e, sp in enumerate(specs)]
    if np.ptp(d) == 0:          # one offset for all rows
        geom = CameraGeometry(float(d[0]), sc.camera.fov_deg)
    elif cfg.filter == "ukf":
        raise BeaconbotError("control.filter: the batch closed loop runs ukf only when every "
                             "episode's camera offset is the same (same start heading)")
    else:                       # one offset per row (estimation.batch supports it)
        geom = CameraGeometry(d, sc.camera.fov_deg)
    placeholder = np.stack([PRIOR_RANGE * np.ones(N) - d, np.zeros(N)], -1)
    bank = [make_batch_filter(cfg.filter, placeholder,
                              np.broadcast_to(polar_cov(0.0, PRIOR_RANGE, PRIOR_SIGMA_RANGE,
                                                        PRIOR_SIGMA_BEARING), (N, 2, 2)), geom)
            for _ in range(B)]
    state_names = [n_ for n_ in ("x", "P", "q", "Q") if isinstance(getattr(bank[0], n_, None),
                                                                   np.ndarray)]
    known = np.zeros((N, B), bool)
    drv_means = np.zeros((N, B, 2))
    last_seen = np.full((N, B), -np.inf)
    missed = np.zeros((N, B), int)
    acc_th, acc_u = np.zeros(N), np.zeros((N, 2))
    # planner (tasks.Planner, task beacon)
    stage_beacon = np.array([st.beacons[0] for st in sc.stages], int)
    in_stage = np.zeros((S, B), bool)
    in_stage[np.arange(S), stage_beacon] = True
    p_stage = np.zeros(N, int)
    back_until = np.full(N, -1.0)
    # steering (control.Steering) and wheel-speed controller state
    ref = WheelSpeedController(p, cfg.bandwidth, dt)
    kp, ki, ff, u_max = ref.kp, ref.ki, ref.ff, p.u_max
    steer_v, steer_om = np.zeros(N), np.zeros(N)
    integral = np.zeros((N, 2))
    tip = math.radians(cfg.turn_in_place_deg)
    dv, dw = cfg.accel_max * dt, cfg.alpha_max * dt
    stuck_since = np.full((N, 2), np.nan)
    # referee (tasks.Referee, task beacon)
    r_stage = np.zeros(N, int)
    lit = np.zeros((N, B), bool)
    lit[:, stage_beacon[0]] = True
    touched = np.zeros((N, B), bool)
    in_contact = np.zeros((N, B), bool)
    legit = np.zeros((N, B), bool)
    min_clear = np.full(N, np.inf)
    finished_at = np.full(N, np.nan)
    collisions = np.zeros(N, int)
    events: list[list] = [[] for _ in range(N)]
    stop_reason = ["duration"] * N
    # the record
    active = np.ones(N, bool)
    k_last = np.zeros(N, int)
    traj = None
    pose, vel = _planar(qpos, qvel, a, b_, record_trajectory)
    final_pose = pose.copy()
    if record_trajectory:
        traj = np.full((N, s.n_steps + 1, len(TRAJECTORY_COLUMNS)), np.nan)

    def record(k, rows, t, pose, vel):
        traj[rows, k, 0] = t
        traj[rows, k, 1:4] = pose[rows]
        traj[rows, k, 4:6] = vel[rows]
        traj[rows, k, 6:8] = np.minimum(np.maximum(ctrl[rows][:, mot], u_lo), u_hi)
        traj[rows, k, 8:10] = act[rows][:, m_act]

    if record_trajectory:
        record(0, slice(None), 0.0, pose, vel)
    q_prev = qpos[:, wq].copy()
    active_steps = np.zeros(s.n_steps, int)
    stepped = np.zeros(N, int)
    ctrl_hist = np.full((N, s.n_steps, 2), np.nan) if record_ctrl else None
    physics_steps = 0
    next_progress = 1.0
    for k in range(1, s.n_steps + 1):
        if not active.any():
            break
        t_now = (k - 1) * dt
        t = k * dt
        A = active.copy()
        # --- sense: encoders -> odometry (estimation.core.encoder_step, compose_step)
        q = qpos[:, wq].copy()
        ds_l, ds_r = p.rho * (q[:, 0] - q_prev[:, 0]), p.rho * (q[:, 1] - q_prev[:, 1])
        q_prev = q
        th, acc_u = odometry_steps(ds_l, ds_r, p.l, acc_u)
        acc_th = acc_th + th
        # --- camera: line of sight by Batch.ray, then each episode's own sensor
        has = np.zeros(N, bool)
        got: dict[int, list] = {}
        if s.capture[k]:
            rows = np.flatnonzero(A)
            o = cam_xpos[rows, ids.camera]
            vec = lamp[rows] - o[:, None, :]
            dist, gid = sim.ray(np.repeat(o[:, None, :], B, 1), vec, groups, True,
                                ids.chassis, ids=A)
            vis = (dist < 0) | (gid == world.lamp_geoms[None]) | (dist >= 1.0 - 1e-6)
            for r_, e in enumerate(rows.tolist()):
                sen = sensors[e]
                lit_ids = np.flatnonzero(lit[e])
                sights[e].vis = vis[r_]
                f0, d0 = sen.frames, sen.dropped_frames
                meas = sen.step(t_now, world_to_body(bw[e, lit_ids], pose[e]), lit_ids.tolist())
                sights[e].vis = None
                missed[e] += (sen.frames - f0) - (sen.dropped_frames - d0)
                if meas:
                    has[e] = True
                    got[e] = meas
        # --- filter: predict by the pending odometry, update / start (run_episode)
        if has.any():
            c, sn = np.cos(acc_th), np.sin(acc_th)
            Phi = np.stack([np.stack([c, sn], -1), np.stack([-sn, c], -1)], -2)
            for bi in range(B):
                sel = has & known[:, bi]
                if sel.any():
                    f = bank[bi]
                    old = {n_: getattr(f, n_).copy() for n_ in state_names}
                    f.predict_transition(Phi, acc_u)
                    for n_ in state_names:
                        w_ = sel.reshape((N,) + (1,) * (old[n_].ndim - 1))
                        setattr(f, n_, np.where(w_, getattr(f, n_), old[n_]))
            acc_th = np.where(has, 0.0, acc_th)
            acc_u = np.where(has[:, None], 0.0, acc_u)
            # measurements in each episode's order (rank r), one beacon bank at a time
            depth = max(len(m_) for m_ in got.values())
            for r_ in range(depth):
                al = np.full((N, B), np.nan)
                for e, ms in got.items():
                    if r_ < len(ms) and ms[r_].beacon >= 0:
                        al[e, ms[r_].beacon] = ms[r_].bearing
                here = np.isfinite(al)
                for bi in range(B):
                    new = here[:, bi] & ~known[:, bi]
                    upd = here[:, bi] & known[:, bi]
                    ok = np.zeros(N, bool)
                    f = bank[bi]
                    if upd.any():
                        ok = f.update(np.where(upd, al[:, bi], 0.0), sigma, upd)
                    rows_new = np.flatnonzero(new)
                    if len(rows_new):
                        a0 = al[rows_new, bi]
                        dn = d[rows_new]
                        m0 = np.stack([PRIOR_RANGE * np.cos(a0) - dn, PRIOR_RANGE * np.sin(a0)], -1)
                        gn = CameraGeometry(dn if np.ndim(geom.offset_d) else geom.offset_d,
                                            sc.camera.fov_deg)
                        g_ = make_batch_filter(cfg.filter, m0, polar_cov(a0, PRIOR_RANGE,
                                                                         PRIOR_SIGMA_RANGE,
                                                                         PRIOR_SIGMA_BEARING), gn)
                        for n_ in state_names:
                            getattr(f, n_)[rows_new] = getattr(g_, n_)
                        known[rows_new, bi] = True
                        ok = ok | new
                    last_seen[ok, bi] = t_now
                    missed[ok, bi] = 0
            for bi in range(B):
                sel = has & known[:, bi]
                if sel.any():
                    drv_means[sel, bi] = bank[bi].mean[sel]
        # --- plan (tasks.Planner._step, task beacon): estimates moved by pending odometry
        c, sn = np.cos(acc_th)[:, None], np.sin(acc_th)[:, None]
        means = np.empty((N, B, 2))
        means[..., 0] = c * drv_means[..., 0] + sn * drv_means[..., 1] + acc_u[:, None, 0]
        means[..., 1] = -sn * drv_means[..., 0] + c * drv_means[..., 1] + acc_u[:, None, 1]
        means[~known] = 0.0
        back = t_now < back_until
        # Planner._sync_stage: the lit beacon seen recently belongs to another stage
        seen = (t_now - last_seen) < planner.SEEN_RECENTLY
        rows = np.flatnonzero(A & ~back & seen.any(1))
        if len(rows):
            fits = ~(seen[rows, None, :] & ~in_stage[None]).any(-1)          # (n, S)
            st = p_stage[rows]
            cur = (st < S) & fits[np.arange(len(rows)), np.minimum(st, S - 1)]
            j = np.arange(S)
            cost = np.where(fits, np.abs(j[None] - st[:, None]) * (S + 1) + j[None], np.inf)
            best = np.argmin(cost, 1)
            move = ~cur & fits.any(1)
            p_stage[rows[move]] = best[move]
        done_p = p_stage >= S
        tgt = stage_beacon[np.minimum(p_stage, S - 1)]
        tk = known[np.arange(N), tgt]
        pt = means[np.arange(N), tgt]
        search = ~back & (done_p | ~tk)
        chase = ~back & ~done_p & tk
        stop = np.zeros(N, bool)
        # "believed touched" (Planner._lost): only where it can fire (missed >= LOST_FRAMES)
        maybe = np.flatnonzero(A & chase & (missed[np.arange(N), tgt] >= planner.LOST_FRAMES))
        for e in maybe.tolist():
            planner.camera_d = float(d[e])
            est = Estimates(means[e], known[e], last_seen[e], missed=missed[e])
            if planner._lost(int(tgt[e]), est, t_now):
                p_stage[e] += 1
                back_until[e] = t_now + planner.BACK_UP_S
                chase[e] = False
                if p_stage[e] >= S:
                    stop[e] = True
                else:
                    back[e] = True
        psi = np.zeros(N)
        vs = np.zeros(N)
        # Planner._touch: psi to the estimate, slower within half a metre of the touch
        psi_t = _math_map(math.atan2, pt[:, 1], pt[:, 0])
        dist = _math_map(math.hypot, pt[:, 0], pt[:, 1])
        slow = np.minimum(1.0, np.maximum(0.35, (dist - reach) / 0.5))
        psi = np.where(chase, psi_t, psi)
        vs = np.where(chase, slow, vs)
        psi = np.where(search, planner.SEARCH_PSI, psi)
        vs = np.where(search, 0.0, vs)
        psi = np.where(back, 0.0, psi)
        vs = np.where(back, -0.4, vs)
        # --- steering (control.Steering): omega = k psi (36), speed schedule, rate limits
        rev = ~stop & (vs < 0)
        om_t = np.maximum(-cfg.omega_max, np.minimum(cfg.omega_max, cfg.k_psi * psi))
        ra = np.abs(psi) / tip
        v_t = cfg.v_max * np.maximum(0.0, 1.0 - ra * ra) * np.maximum(0.0, np.minimum(1.0, vs))
        v_t = np.where(rev, cfg.v_max * np.maximum(-1.0, vs), v_t)
        om_t = np.where(rev, 0.0, om_t)
        v_t = np.where(stop, 0.0, v_t)
        om_t = np.where(stop, 0.0, om_t)
        steer_v = np.where(A, steer_v + np.maximum(-dv, np.minimum(dv, v_t - steer_v)), steer_v)
        steer_om = np.where(A, steer_om + np.maximum(-dw, np.minimum(dw, om_t - steer_om)),
                            steer_om)
        half = 0.5 * steer_om * p.l
        w_ref = np.stack([(steer_v - half) / p.rho, (steer_v + half) / p.rho], -1)
        # --- wheel speeds (control.WheelSpeedController), vectorised
        w = qvel[:, wd]
        err = w_ref - w
        u = ff * w_ref + kp * err + ki * integral
        free = ((-u_max < u) & (u < u_max)) | ((u >= u_max) & (err < 0)) | \
            ((u <= -u_max) & (err > 0))
        integral = np.where(free & A[:, None], integral + err * dt, integral)
        u = np.minimum(np.maximum(u, -u_max), u_max)
        # --- the robot watches its encoders (run_episode's stuck-wheel check)
        quiet = (np.abs(w_ref) >= STUCK_MIN_REF) & (np.abs(w) < STUCK_FRACTION * np.abs(w_ref))
        stuck_since = np.where(quiet, np.where(np.isnan(stuck_since), t_now, stuck_since),
                               np.nan)
        late = A[:, None] & ~np.isnan(stuck_since) & (t_now - stuck_since >= STUCK_AFTER)
        for e in np.flatnonzero(late.any(1)).tolist():
            j_ = int(np.argmax(late[e]))
            stop_reason[e] = (f"{('left', 'right')[j_]} wheel stuck: its encoder shows no "
                              f"motion under drive since t = {stuck_since[e, j_]:.2f} s")
            active[e] = False
        A = active.copy()
        if not A.any():
            break
        rows = np.flatnonzero(A)
        ctrl[rows[:, None], np.array(mot)[None, :]] = u[rows]
        if ctrl_hist is not None:
            ctrl_hist[rows, k - 1] = u[rows]
        # --- physics: the active episodes only (finished ones are frozen)
        n_act = int(A.sum())
        sim.step(None if n_act == N else A, nstep=s.nsub)
        active_steps[k - 1] = n_act
        stepped[A] += 1
        physics_steps += n_act * s.nsub
        pose_new, vel_new = _planar(qpos, qvel, a, b_, record_trajectory)
        pose = np.where(A[:, None], pose_new, pose)
        if vel_new is not None:
            vel = np.where(A[:, None], vel_new, vel)
        # Robot.instability: a MuJoCo warning or a non-finite state
        bad = A & ((sim.warning[:, :, 1] != 0).any(1)
                   | ~np.isfinite(qpos[:, a]) | ~np.isfinite(qvel[:, b_]))
        for e in np.flatnonzero(bad).tolist():
            ws = [mujoco.mjtWarning(i).name for i, n_ in enumerate(sim.warning[e, :, 1]) if n_]
            what = ", ".join(ws) if ws else "non-finite state"
            stop_reason[e] = (f"unstable: the physics failed between t = {t_now:.3f} s and "
                              f"{t:.3f} s ({what}); the record stops at the last good state")
            active[e] = False
        A = active.copy()
        # --- referee (tasks.Referee.update, task beacon), on ground truth
        ch, sh = np.cos(pose[:, 2])[:, None], np.sin(pose[:, 2])[:, None]
        rel = bw - pose[:, None, :2]
        body = np.stack([ch * rel[..., 0] + sh * rel[..., 1],
                         -sh * rel[..., 0] + ch * rel[..., 1]], -1)
        clearance = hull.distance(body) - BEACON_RADIUS
        contact = clearance <= CONTACT_DISTANCE
        new = A[:, None] & contact & ~in_contact
        # leave contact only with some margin, so one graze is one event
        keep = in_contact & (clearance <= 2 * CONTACT_DISTANCE)
        in_contact = np.where(A[:, None], contact | keep, in_contact)
        legit &= in_contact
        goal = np.zeros((N, B), bool)
        gr = r_stage < S
        goal[np.flatnonzero(gr), stage_beacon[r_stage[gr]]] = True
        others = A[:, None] & ~goal & ~legit & ~touched
        cmin = np.where(others, clearance, np.inf).min(1)
        min_clear = np.minimum(min_clear, cmin)
        for e in np.flatnonzero(new.any(1)).tolist():
            for i in np.flatnonzero(new[e]).tolist():
                if goal[e, i]:
                    events[e].append((t, "touch", i))
                    touched[e, i] = True
                    legit[e, i] = True
                    r_stage[e] += 1                       # Referee._next_stage
                    if r_stage[e] >= S:
                        finished_at[e] = t
                    lit[e] = False                        # Referee._light_stage
                    if r_stage[e] < S:
                        lit[e, stage_beacon[r_stage[e]]] = True
                elif not touched[e, i]:
                    events[e].append((t, "collision", i))
                    collisions[e] += 1
        # --- record; completed episodes stop here
        k_last[A] = k
        final_pose[A] = pose[A]
        if record_trajectory:
            record(k, np.flatnonzero(A), t, pose, vel)
        done = A & np.isfinite(finished_at)
        for e in np.flatnonzero(done).tolist():
            stop_reason[e] = "completed"
        active &= ~done
        if progress is not None and t >= next_progress:
            progress(t, int(active.sum()))
            next_progress += 1.0
    success = np.isfinite(finished_at) & (collisions == 0) & np.array(
        [r in ("completed", "duration") for r in stop_reason])
    return LoopResult(sc, list(specs), dt, s.n_steps, success, finished_at, stop_reason,
                      k_last, collisions, min_clear, final_pose, events, r_stage, traj,
                      ctrl_hist, stepped, time.perf_counter() - wall0, physics_steps,
                      active_steps, d)


# --------------------------------------------------------------------------- benchmark
def bare_batch_replay(s: _Setup, specs: list[EpisodeSpec], res: LoopResult,
                      nthread: int = 0) -> dict:
    """Bare Batch.step of the same episodes: the voltages res.ctrl (N, K, 2) applied open
    loop from the same start poses, nsub physics steps per control step, each episode for
    as many control steps as it ran in the closed loop (finished ones frozen likewise):
    steps/s. The reference of the batch closed loop -- the same physics, no robot."""
    if res.ctrl is None:
        raise ValueError("bare_batch_replay needs run_batch_loop(..., record_ctrl=True)")
    sim = _start_batch(s, specs, nthread)
    ids = check_model(s.model)
    ctrl = sim.bind("ctrl")
    mot = np.array(ids.motors)[None, :]
    N = len(specs)
    K = int(res.stepped.max())
    c0, t0 = time.process_time(), time.perf_counter()
    for k in range(K):
        A = res.stepped > k
        rows = np.flatnonzero(A)
        ctrl[rows[:, None], mot] = res.ctrl[rows, k]
        sim.step(None if len(rows) == N else A, nstep=s.nsub)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    steps = int(res.stepped.sum()) * s.nsub
    return dict(steps=steps, wall_s=wall, cpu_s=cpu, steps_per_s=steps / wall,
                nthread=sim.nthread)


def compare_with_run_episode(res: LoopResult, recs: list) -> dict:
    """Batch episodes against run_episode records of the same episodes (the first
    len(recs)): how many agree in outcome, completion time and events, and the largest
    absolute difference of the voltages (every control step) and the final pose."""
    same, worst = 0, 0.0
    for i, rec in enumerate(recs):
        s = rec.summary()
        e = res.episode(i)
        keys = ("success", "time", "events", "stop_reason", "collisions", "min_clearance")
        same += all(s[k_] == e[k_] for k_ in keys)
        K = len(rec.traj) - 1
        if res.steps[i] != K:
            worst = math.inf
            continue
        worst = max(worst, float(np.max(np.abs(res.final_pose[i] - rec.traj[-1, 1:4]))))
        if res.ctrl is not None and K:
            worst = max(worst, float(np.max(np.abs(res.ctrl[i, :K] - rec.traj[1:, 6:8]))))
    return dict(agree=same, compared=len(recs), max_abs_difference=worst)


def benchmark(scenario_path, *, n: int = 256, one_by_one: int | None = None,
              duration: float | None = None, nthread: int = 0, rounds: int = 1,
              one_by_one_rounds: int = 1) -> dict:
    """N closed-loop beacon episodes (random layouts) in the batch vs the same episodes one
    by one through run_episode (the first `one_by_one` of them) vs bare Batch stepping of
    the same model with the same voltages vs bare single mj_step; plus how far the batch
    and run_episode agree.

    On a shared machine the batch and the bare replay are measured in `rounds` adjacent
    pairs (the one-by-one run in the first `one_by_one_rounds` of them) and the best (least
    disturbed) wall time of each kept; the paired ratios and the process CPU times (all
    threads; steadier than wall time under load) are reported too."""
    from beaconbot.config.load import load_scenario
    from beaconbot.episode.loop import run_episode
    from beaconbot.studies.bench import replay_physics

    sc = load_scenario(scenario_path)
    if duration is not None:
        sc = dataclasses.replace(sc, duration=min(sc.duration, float(duration)))
    specs = beacon_specs(sc, n)
    m = n if one_by_one is None else max(1, min(n, one_by_one))
    walls = dict(batch=[], bare=[], one=[], single=[])
    cpus = dict(batch=[], bare=[], one=[])
    recs = None
    s = _setup(sc, None)
    for r in range(max(1, rounds)):
        c0, t0 = time.process_time(), time.perf_counter()
        res = run_batch_loop(sc, specs, nthread=nthread, record_ctrl=True)
        walls["batch"].append(time.perf_counter() - t0)
        cpus["batch"].append(time.process_time() - c0)
        bare = bare_batch_replay(s, specs, res, nthread)
        walls["bare"].append(bare["wall_s"])
        cpus["bare"].append(bare["cpu_s"])
        if r < max(1, one_by_one_rounds):
            c0, t0 = time.process_time(), time.perf_counter()
            recs = [run_episode(episode_scenario(sc, sp), seed=sp.seed) for sp in specs[:m]]
            walls["one"].append(time.perf_counter() - t0)
            cpus["one"].append(time.process_time() - c0)
        single = replay_physics(s.model, specs[0].start, res.ctrl[0, :res.stepped[0]], s.nsub,
                                20_000)
        walls["single"].append(single["wall_s"] / single["steps"])
    steps_n = res.physics_steps
    steps_1 = sum(len(r_.traj) - 1 for r_ in recs) * s.nsub
    wb, w1, wbare = min(walls["batch"]), min(walls["one"]), min(walls["bare"])
    cb, c1, cbare = min(cpus["batch"]), min(cpus["one"]), min(cpus["bare"])
    cmp_ = compare_with_run_episode(res, recs)
    return dict(scenario=sc.name, task=sc.task, n=n, one_by_one=m, sim_s=s.n_steps * s.dt,
                control_steps=s.n_steps, nsub=s.nsub, filter=s.cfg.filter, rounds=rounds,
                walls_s=walls, cpu_s=cpus, physics_steps=steps_n,
                batch_wall_s=wb, batch_steps_per_s=steps_n / wb, batch_episodes_per_s=n / wb,
                one_by_one_wall_s=w1, one_by_one_steps_per_s=steps_1 / w1,
                bare_batch_steps_per_s=steps_n / wbare, bare_batch_nthread=bare["nthread"],
                bare_physics_steps_per_s=1.0 / min(walls["single"]),
                paired_ratio_vs_bare=[b_ / a_ for a_, b_ in zip(walls["batch"], walls["bare"])],
                batch_steps_per_cpu_s=steps_n / cb, bare_batch_steps_per_cpu_s=steps_n / cbare,
                one_by_one_steps_per_cpu_s=steps_1 / c1,
                completed=int(np.isfinite(res.time).sum()),
                success=int(res.success.sum()),
                agree_with_run_episode=cmp_["agree"], compared=cmp_["compared"],
                max_abs_difference=cmp_["max_abs_difference"])
