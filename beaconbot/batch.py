"""The batch engine: N closed-loop `estimate` episodes stepped together in
`mujoco.batch.Batch`, with odometry, the wheel-speed controller and the beacon filters
vectorised in numpy across episodes. (Task `beacon`, steered on the estimates with the
planner and judged by the referee, is `beaconbot.batch_loop`, which equals run_episode.)

Scope (what is exact): task `estimate` with `[motion] mode = "spin"` and the geometric
camera, as `runner.run_episode` runs it -- wheel encoders -> odometry (exact arc per
control step), the scenario's open-loop (v, omega(t)) -> wheel-speed references -> the PI
+ back-EMF wheel-speed controller (control.WheelSpeedController) -> motor voltages ->
`mj_step` x (control period / timestep); bearings from a `camera.BearingSensor` per
episode (its own seeded generator: noise, fov, detection probability, dropouts, outliers,
latency); per beacon the filters of `estimation.batch` (every filter of the scenario's
`[estimate] filters`), started from `prior_from_bearing` on their first bearing.

Per episode: seed, beacon layout (world positions) and start pose (`EpisodeSpec`). The
model is shared (one compiled world: the beacons are mocap bodies without collision, so
their layout does not touch the physics).

One difference from run_episode, on purpose: the filters are propagated by the
accumulated odometry at every camera *arrival* time (the same instants for every episode),
not only when that episode's frame produced a bearing. That keeps all rows of a filter on
the same schedule (a row's propagation never depends on another row), and it is the same
estimate: the propagation is exact and composes (up to rounding). Occlusion (mj_ray) is
not evaluated: in an estimate scenario nothing stands between the camera and the lamps.

`run_reference(sc, spec)` is the same algorithm for ONE episode, written the way the
runner is: a plain MjData, `mj_step`, the `Robot` accessors, Python scalars and the
control.WheelSpeedController class, one single-row filter per beacon created on its first
bearing. `run_batch(sc, specs)` must reproduce it episode by episode (tests/test_batch.py).
Physics are bit-identical (Batch runs the same mj_step on the same state); the control and
filter arithmetic is the same sequence of IEEE operations, except where numpy's
vectorised transcendental functions (sin, cos, atan2, hypot on arrays) may round the last
bit differently from `math`'s scalar ones -- so the equality is checked to 1e-12 and the
largest difference seen is reported.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import mujoco
import mujoco.batch
import numpy as np

from beaconbot.config.schema import ControlConfig, Scenario
from beaconbot.errors import BeaconbotError
from beaconbot.geometry import CameraGeometry
from beaconbot.onboard.control.wheels import WheelSpeedController
from beaconbot.onboard.estimation.core import (
    compose_step,
    encoder_step,
    odometry_steps,
    polar_cov,
    prior_from_bearing,
)
from beaconbot.onboard.estimation.filters import make_batch_filter
from beaconbot.sim.physics import control_substeps
from beaconbot.sensors.camera import BearingSensor
from beaconbot.sim.extract import extract_params
from beaconbot.sim.model import check_model
from beaconbot.sim.robot import Robot
from beaconbot.sim.world import build_world


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode's own inputs: seed of its camera generator, beacon layout (B, 2) world
    (m) and start pose (x m, y m, heading rad)."""

    seed: int
    beacons: tuple[tuple[float, float], ...]
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)


def episode_specs(sc: Scenario, n: int, *, seed: int | None = None,
                  random_layout: bool = True, range_m=(1.0, 3.0),
                  bearing_deg: float = 30.0) -> list[EpisodeSpec]:
    """n episodes: episode i has seed `seed + i` (default the scenario's). With
    random_layout every beacon is placed at a uniform range in `range_m` from the start
    and a uniform bearing within +-bearing_deg of the start heading, drawn from
    SeedSequence(seed + i, spawn_key=(1,)) -- a stream apart from the camera's."""
    seed0 = sc.seed if seed is None else int(seed)
    x0, y0, h0 = sc.robot.start
    out = []
    for i in range(n):
        s = seed0 + i
        if random_layout:
            g = np.random.default_rng(np.random.SeedSequence(s, spawn_key=(1,)))
            r = g.uniform(*range_m, len(sc.beacons))
            a = h0 + np.radians(g.uniform(-bearing_deg, bearing_deg, len(sc.beacons)))
            b = tuple((float(x0 + ri * math.cos(ai)), float(y0 + ri * math.sin(ai)))
                      for ri, ai in zip(r, a))
        else:
            b = tuple(tuple(map(float, bc.pos)) for bc in sc.beacons)
        out.append(EpisodeSpec(seed=s, beacons=b, start=tuple(map(float, sc.robot.start))))
    return out


@dataclass
class BatchResult:
    """Everything the episodes produced. N episodes, K control steps, T camera ticks,
    B beacons. times (T,) s; pose (N, K+1, 3); ctrl (N, K, 2) V; means[filter] (N, T, B, 2)
    and covs[filter] (N, T, B, 2, 2) body frame (NaN before a beacon's first bearing);
    truth (N, T, B, 2); bearing (N, T, B) as reported (NaN: none)."""

    scenario: Scenario
    specs: list[EpisodeSpec]
    filters: tuple[str, ...]
    times: np.ndarray
    pose: np.ndarray
    ctrl: np.ndarray
    means: dict = field(default_factory=dict)
    covs: dict = field(default_factory=dict)
    truth: np.ndarray | None = None
    bearing: np.ndarray | None = None
    camera_d: float = 0.0
    wall_s: float = 0.0
    physics_steps: int = 0          # mj_step calls, all episodes

    def final_errors(self, name: str) -> np.ndarray:
        """(N, B) distance (m) of the final estimate from the truth."""
        return np.linalg.norm(self.means[name][:, -1] - self.truth[:, -1], axis=-1)


# --------------------------------------------------------------------------- set-up
@dataclass(frozen=True)
class _Setup:
    sc: Scenario
    cfg: ControlConfig
    model: mujoco.MjModel
    nsub: int
    dt: float
    n_steps: int
    arrive: np.ndarray      # (n_steps + 1,) bool: a camera frame arrives at step k (t_now)
    capture: np.ndarray     # (n_steps + 1,) bool: a frame is taken at step k
    d: float
    geom: CameraGeometry
    cam: object
    filters: tuple[str, ...]


def _schedule(n_steps: int, dt: float, rate_hz: float, latency: float):
    """Control steps k = 1..n_steps (sensing at t_now = (k-1) dt) at which the camera takes
    a frame and at which one arrives, with BearingSensor.step's arithmetic."""
    period = 1.0 / rate_hz
    capture = np.zeros(n_steps + 1, bool)
    arrive = np.zeros(n_steps + 1, bool)
    nxt, frame, pending = 0.0, 0, []
    for k in range(1, n_steps + 1):
        t = (k - 1) * dt
        eps = 1e-9 * max(1.0, abs(t))
        while t + eps >= nxt:
            capture[k] = True
            pending.append(nxt + latency)
            frame += 1
            nxt = frame * period
        while pending and pending[0] <= t + eps:
            arrive[k] = True
            pending.pop(0)
    return capture, arrive


def _setup(sc: Scenario, duration: float | None, filters) -> _Setup:
    if sc.task != "estimate" or sc.motion is None or sc.motion.mode != "spin":
        raise BeaconbotError(f"{sc.path}: task: the batch engine runs task \"estimate\" with "
                             f"motion.mode \"spin\", got task {sc.task!r}")
    if sc.camera.mode != "geometric":
        raise BeaconbotError(f"{sc.path}: camera.mode: the batch engine needs \"geometric\"")
    if any(b.velocity != (0.0, 0.0) for b in sc.beacons):
        raise BeaconbotError(f"{sc.path}: beacons: the batch engine needs fixed beacons")
    cfg = ControlConfig(**sc.control)
    world = build_world(sc)
    model = world.model
    nsub, dt = control_substeps(sc, cfg, model)
    dur = sc.duration if duration is None else min(float(duration), sc.duration)
    n_steps = int(math.floor(dur / dt + 1e-9))
    robot = Robot(model)
    robot.set_pose(0.0, 0.0, 0.0)
    d = robot.camera_offset()
    cam = _replace_camera(sc.camera, d)
    capture, arrive = _schedule(n_steps, dt, cam.rate_hz, cam.latency_s)
    names = tuple(dict.fromkeys((cfg.filter,) + tuple(filters or sc.estimate.filters)))
    return _Setup(sc, cfg, model, nsub, dt, n_steps, arrive, capture, d,
                  CameraGeometry(d, cam.fov_deg), cam, names)


def _replace_camera(cam, d):
    import dataclasses
    return dataclasses.replace(cam, offset_d=d)


def _prior(s: _Setup):
    e = s.sc.estimate
    return e.prior_range, e.prior_sigma_range, e.prior_sigma_bearing


def _body(beacons: np.ndarray, x: float, y: float, h: float) -> np.ndarray:
    c, sn = math.cos(h), math.sin(h)
    rel = beacons - (x, y)
    return np.stack([c * rel[:, 0] + sn * rel[:, 1], -sn * rel[:, 0] + c * rel[:, 1]], -1)


# --------------------------------------------------------------------------- reference
def run_reference(sc: Scenario, spec: EpisodeSpec, *, duration: float | None = None,
                  filters=None, _setup_cache: _Setup | None = None) -> BatchResult:
    """One episode of the batch engine's algorithm, the plain way (see the module doc)."""
    wall0 = time.perf_counter()
    s = _setup_cache or _setup(sc, duration, filters)
    model = s.model
    robot = Robot(model)
    p = extract_params(model)
    robot.set_pose(*spec.start)
    rng = np.random.default_rng(spec.seed)
    sensor = BearingSensor(s.cam, rng)
    ctl = WheelSpeedController(p, s.cfg.bandwidth, s.dt)
    mot = sc.motion
    beacons = np.array(spec.beacons, float).reshape(-1, 2)
    B = len(beacons)
    T = int(s.arrive.sum())
    pr, psr, psb = _prior(s)
    bank = {n: [None] * B for n in s.filters}
    means = {n: np.full((1, T, B, 2), np.nan) for n in s.filters}
    covs = {n: np.full((1, T, B, 2, 2), np.nan) for n in s.filters}
    truth = np.zeros((1, T, B, 2))
    bearing = np.full((1, T, B), np.nan)
    times = np.zeros(T)
    pose_hist = np.zeros((1, s.n_steps + 1, 3))
    ctrl_hist = np.zeros((1, s.n_steps, 2))
    acc_th, acc_u = 0.0, np.zeros(2)
    q_prev = robot.wheel_angles()
    pose = robot.pose()
    pose_hist[0, 0] = pose
    j = 0
    ids = list(range(B))
    for k in range(1, s.n_steps + 1):
        t_now = (k - 1) * s.dt
        q = robot.wheel_angles()
        th, ds, ux, uy = encoder_step(p.rho * (q[0] - q_prev[0]), p.rho * (q[1] - q_prev[1]), p.l)
        q_prev = q
        acc_u = np.array(compose_step(float(acc_u[0]), float(acc_u[1]), th, ux, uy))
        acc_th += th
        meas = sensor.step(t_now, _body(beacons, *pose), ids)
        if s.arrive[k]:
            c, sn = math.cos(acc_th), math.sin(acc_th)
            Phi = np.array([[c, sn], [-sn, c]])
            for fl in bank.values():
                for f in fl:
                    if f is not None:
                        f.predict_transition(Phi, acc_u)
            acc_th, acc_u = 0.0, np.zeros(2)
            truth[0, j] = _body(beacons, *pose)
            times[j] = t_now
            for m in meas:
                i = m.beacon
                if i < 0:
                    continue
                bearing[0, j, i] = m.bearing
                for name, fl in bank.items():
                    if fl[i] is None:
                        mean, cov = prior_from_bearing(m.bearing, s.geom, pr, psr, psb)
                        fl[i] = make_batch_filter(name, mean, cov, s.geom)
                    else:
                        fl[i].update(m.bearing, s.cam.sigma)
            for name, fl in bank.items():
                for i, f in enumerate(fl):
                    if f is not None:
                        means[name][0, j, i] = f.mean[0]
                        covs[name][0, j, i] = f.cov[0]
            j += 1
        v_c, om_c = mot.v, float(mot.omega(t_now))
        w_ref = ((v_c - 0.5 * om_c * p.l) / p.rho, (v_c + 0.5 * om_c * p.l) / p.rho)
        u = ctl(w_ref, robot.wheel_speeds())
        robot.set_voltage(*u)
        ctrl_hist[0, k - 1] = u
        mujoco.mj_step(model, robot.data, nstep=s.nsub)
        pose = robot.pose()
        pose_hist[0, k] = pose
    return BatchResult(sc, [spec], s.filters, times, pose_hist, ctrl_hist, means, covs, truth,
                       bearing, s.d, time.perf_counter() - wall0, s.n_steps * s.nsub)


# --------------------------------------------------------------------------- batch
_STATE = ("x", "P", "q", "Q")


def _assign_rows(f, rows: np.ndarray, g) -> None:
    """Overwrite rows of filter f with the state of filter g (len(rows) rows)."""
    for a in _STATE:
        if hasattr(g, a) and isinstance(getattr(g, a), np.ndarray):
            getattr(f, a)[rows] = getattr(g, a)


def run_batch(sc: Scenario, specs: list[EpisodeSpec], *, duration: float | None = None,
              filters=None, nthread: int = 0, _setup_cache: _Setup | None = None) -> BatchResult:
    """All episodes of `specs` at once on mujoco.batch.Batch (see the module doc)."""
    wall0 = time.perf_counter()
    s = _setup_cache or _setup(sc, duration, filters)
    model = s.model
    N = len(specs)
    if N < 1:
        raise BeaconbotError("the batch needs at least one episode")
    ids = check_model(model)
    p = extract_params(model)
    ref = WheelSpeedController(p, s.cfg.bandwidth, s.dt)     # gains (scalars, shared)
    kp, ki, ff, u_max = ref.kp, ref.ki, ref.ff, p.u_max
    sim = mujoco.batch.Batch(model, N, nthread)
    qpos, qvel, ctrl = sim.bind("qpos"), sim.bind("qvel"), sim.bind("ctrl")
    xanchor = sim.bind("xanchor")           # an output: bind before the calls that fill it
    # start poses: as Robot.set_pose (reset, place the free joint, forward)
    sim.reset()
    a = ids.root_qadr
    st = np.array([sp.start for sp in specs], float)
    qpos[:, a:a + 2] = st[:, :2]
    qpos[:, a + 3] = np.cos(st[:, 2] / 2)
    qpos[:, a + 4:a + 6] = 0.0
    qpos[:, a + 6] = np.sin(st[:, 2] / 2)
    sim.forward()
    jl, jr = ids.wheel_joints
    wq = list(ids.wheel_qadr)
    wd = list(ids.wheel_dofadr)
    mot = list(ids.motors)

    def poses():
        pl, pr_ = xanchor[:, jl], xanchor[:, jr]
        o = 0.5 * (pl + pr_)
        dx, dy = pl[:, 0] - pr_[:, 0], pl[:, 1] - pr_[:, 1]
        n = np.hypot(dx, dy)
        # heading with math.atan2 per episode, as Robot.pose: numpy's vectorised arctan2
        # can differ from it in the last bit, and the heading feeds the bearings
        h = [math.atan2(a_, b_) for a_, b_ in zip((-dx / n).tolist(), (dy / n).tolist())]
        return np.stack([o[:, 0], o[:, 1], np.array(h)], -1)

    beacons = np.array([sp.beacons for sp in specs], float).reshape(N, -1, 2)
    B = beacons.shape[1]
    T = int(s.arrive.sum())
    sensors = [BearingSensor(s.cam, np.random.default_rng(sp.seed)) for sp in specs]
    pr, psr, psb = _prior(s)
    # every filter: one (N,) bank per beacon; rows start as a placeholder (a finite prior
    # straight ahead) and are overwritten on the episode's first bearing of that beacon
    dummy_mean, dummy_cov = prior_from_bearing(0.0, s.geom, pr, psr, psb)
    bank = {n: [make_batch_filter(n, np.broadcast_to(dummy_mean, (N, 2)),
                                  np.broadcast_to(dummy_cov, (N, 2, 2)), s.geom)
                for _ in range(B)] for n in s.filters}
    started = np.zeros((N, B), bool)
    means = {n: np.full((N, T, B, 2), np.nan) for n in s.filters}
    covs = {n: np.full((N, T, B, 2, 2), np.nan) for n in s.filters}
    truth = np.zeros((N, T, B, 2))
    bearing = np.full((N, T, B), np.nan)
    times = np.zeros(T)
    pose_hist = np.zeros((N, s.n_steps + 1, 3))
    ctrl_hist = np.zeros((N, s.n_steps, 2))
    integral = np.zeros((N, 2))
    acc_th = np.zeros(N)
    acc_u = np.zeros((N, 2))
    q_prev = qpos[:, wq].copy()
    pose = poses()
    pose_hist[:, 0] = pose
    mv = sc.motion
    j = 0
    bid = list(range(B))
    for k in range(1, s.n_steps + 1):
        t_now = (k - 1) * s.dt
        # --- odometry
        q = qpos[:, wq].copy()
        ds_l, ds_r = p.rho * (q[:, 0] - q_prev[:, 0]), p.rho * (q[:, 1] - q_prev[:, 1])
        q_prev = q
        th, acc_u = odometry_steps(ds_l, ds_r, p.l, acc_u)
        acc_th += th
        # --- camera (per-episode generators), filters
        if s.capture[k] or s.arrive[k]:
            got = [sensors[e].step(t_now, _body(beacons[e], *pose[e]), bid) for e in range(N)]
        if s.arrive[k]:
            c, sn = np.cos(acc_th), np.sin(acc_th)
            Phi = np.stack([np.stack([c, sn], -1), np.stack([-sn, c], -1)], -2)
            for fl in bank.values():
                for f in fl:
                    f.predict_transition(Phi, acc_u)
            acc_th = np.zeros(N)
            acc_u = np.zeros((N, 2))
            cp, sp_ = np.cos(pose[:, 2]), np.sin(pose[:, 2])
            rel = beacons - pose[:, None, :2]
            truth[:, j] = np.stack([cp[:, None] * rel[..., 0] + sp_[:, None] * rel[..., 1],
                                    -sp_[:, None] * rel[..., 0] + cp[:, None] * rel[..., 1]], -1)
            times[j] = t_now
            al = np.full((N, B), np.nan)
            for e, ms in enumerate(got):
                for m in ms:
                    if m.beacon >= 0:
                        al[e, m.beacon] = m.bearing
            bearing[:, j] = al
            have = np.isfinite(al)
            for b in range(B):
                new = have[:, b] & ~started[:, b]
                old = have[:, b] & started[:, b]
                rows = np.flatnonzero(new)
                for name, fl in bank.items():
                    if old.any():
                        fl[b].update(np.where(old, al[:, b], 0.0), s.cam.sigma, old)
                    if len(rows):
                        a0 = al[rows, b]
                        m0 = np.stack([pr * np.cos(a0) - s.d, pr * np.sin(a0)], -1)
                        g = make_batch_filter(name, m0, polar_cov(a0, pr, psr, psb), s.geom)
                        _assign_rows(fl[b], rows, g)
                started[:, b] |= new
            for name, fl in bank.items():
                for b in range(B):
                    st_b = started[:, b]
                    means[name][:, j, b] = np.where(st_b[:, None], fl[b].mean, np.nan)
                    covs[name][:, j, b] = np.where(st_b[:, None, None], fl[b].cov, np.nan)
            j += 1
        # --- control: the scenario's spin, wheel-speed PI (vectorised WheelSpeedController)
        v_c, om_c = mv.v, float(mv.omega(t_now))
        w_ref = np.array([(v_c - 0.5 * om_c * p.l) / p.rho, (v_c + 0.5 * om_c * p.l) / p.rho])
        w = qvel[:, wd]
        e_ = w_ref - w
        u = ff * w_ref + kp * e_ + ki * integral
        free = ((-u_max < u) & (u < u_max)) | ((u >= u_max) & (e_ < 0)) | ((u <= -u_max) & (e_ > 0))
        integral = np.where(free, integral + e_ * s.dt, integral)
        u = np.minimum(np.maximum(u, -u_max), u_max)
        ctrl[:, mot] = u
        ctrl_hist[:, k - 1] = u
        # --- physics
        sim.step(nstep=s.nsub)
        pose = poses()
        pose_hist[:, k] = pose
    return BatchResult(sc, list(specs), s.filters, times, pose_hist, ctrl_hist, means, covs,
                       truth, bearing, s.d, time.perf_counter() - wall0, N * s.n_steps * s.nsub)


def max_difference(a: BatchResult, b: BatchResult) -> float:
    """Largest absolute difference between two results of the same episodes (NaNs must
    sit in the same places; inf if they do not)."""
    worst = 0.0
    pairs = [(a.pose, b.pose), (a.ctrl, b.ctrl), (a.truth, b.truth), (a.bearing, b.bearing),
             (a.times, b.times)]
    pairs += [(a.means[n], b.means[n]) for n in a.filters]
    pairs += [(a.covs[n], b.covs[n]) for n in a.filters]
    for x, y in pairs:
        if x.shape != y.shape or not np.array_equal(np.isnan(x), np.isnan(y)):
            return math.inf
        ok = ~np.isnan(x)
        if ok.any():
            worst = max(worst, float(np.max(np.abs(x[ok] - y[ok]))))
    return worst


def stack(results: list[BatchResult]) -> BatchResult:
    """Concatenate single-episode results along the episode axis."""
    r0 = results[0]
    cat = lambda xs: np.concatenate(xs, 0)  # noqa: E731
    return BatchResult(r0.scenario, [sp for r in results for sp in r.specs], r0.filters,
                       r0.times, cat([r.pose for r in results]), cat([r.ctrl for r in results]),
                       {n: cat([r.means[n] for r in results]) for n in r0.filters},
                       {n: cat([r.covs[n] for r in results]) for n in r0.filters},
                       cat([r.truth for r in results]), cat([r.bearing for r in results]),
                       r0.camera_d, sum(r.wall_s for r in results),
                       sum(r.physics_steps for r in results))


# --------------------------------------------------------------------------- benchmark
def bare_batch(model: mujoco.MjModel, specs: list[EpisodeSpec], ctrl_hist: np.ndarray,
               nsub: int, nthread: int = 0) -> dict:
    """Bare Batch.step of the same episodes: the recorded voltages ctrl_hist (N, K, 2)
    applied open loop from the same start poses, nsub steps per control step: steps/s.
    The reference of the batch closed loop (the same physics without sensing/control)."""
    n, K = ctrl_hist.shape[:2]
    sim = mujoco.batch.Batch(model, n, nthread)
    qpos, ctrl = sim.bind("qpos"), sim.bind("ctrl")
    ids = check_model(model)
    sim.reset()
    a = ids.root_qadr
    st = np.array([sp.start for sp in specs], float)
    qpos[:, a:a + 2] = st[:, :2]
    qpos[:, a + 3] = np.cos(st[:, 2] / 2)
    qpos[:, a + 6] = np.sin(st[:, 2] / 2)
    sim.forward()
    mot = list(ids.motors)
    t0 = time.perf_counter()
    for k in range(K):
        ctrl[:, mot] = ctrl_hist[:, k]
        sim.step(nstep=nsub)
    wall = time.perf_counter() - t0
    steps = n * K * nsub
    return dict(steps=steps, wall_s=wall, steps_per_s=steps / wall, nthread=sim.nthread)


def benchmark(scenario_path, *, n: int = 256, one_by_one: int | None = None,
              duration: float | None = None, nthread: int = 0, rounds: int = 1) -> dict:
    """N episodes in the batch vs the same episodes one by one (the first `one_by_one` of
    them) vs bare Batch stepping vs bare single mj_step; plus the largest difference
    between the batch and the one-by-one results. On a shared machine the three are
    measured in `rounds` interleaved rounds and the best (least disturbed) of each kept."""
    from beaconbot.config.load import load_scenario
    from beaconbot.studies.bench import replay_physics

    sc = load_scenario(scenario_path)
    s = _setup(sc, duration, None)
    specs = episode_specs(sc, n)
    m = n if one_by_one is None else max(1, min(n, one_by_one))
    walls = dict(bare=[], batch=[], one=[], single=[])
    for _ in range(max(1, rounds)):
        t0 = time.perf_counter()
        res = run_batch(sc, specs, _setup_cache=s, nthread=nthread)
        walls["batch"].append(time.perf_counter() - t0)
        bare = bare_batch(s.model, specs, res.ctrl, s.nsub, nthread)
        walls["bare"].append(bare["wall_s"])
        t0 = time.perf_counter()
        refs = [run_reference(sc, sp, _setup_cache=s) for sp in specs[:m]]
        walls["one"].append(time.perf_counter() - t0)
        single = replay_physics(s.model, specs[0].start, res.ctrl[0], s.nsub,
                                max(10_000, s.n_steps * s.nsub))
        walls["single"].append(single["wall_s"] / single["steps"])
    one = stack(refs)
    sub = BatchResult(sc, specs[:m], res.filters, res.times, res.pose[:m], res.ctrl[:m],
                      {k: v[:m] for k, v in res.means.items()},
                      {k: v[:m] for k, v in res.covs.items()}, res.truth[:m], res.bearing[:m])
    steps_n = n * s.n_steps * s.nsub
    steps_1 = m * s.n_steps * s.nsub
    wb, w1, wbare = min(walls["batch"]), min(walls["one"]), min(walls["bare"])
    return dict(scenario=sc.name, n=n, one_by_one=m, sim_s=s.n_steps * s.dt,
                control_steps=s.n_steps, nsub=s.nsub, filters=list(res.filters),
                rounds=rounds, walls_s=walls,
                batch_wall_s=wb, batch_steps_per_s=steps_n / wb, batch_episodes_per_s=n / wb,
                one_by_one_wall_s=w1, one_by_one_steps_per_s=steps_1 / w1,
                bare_batch_steps_per_s=steps_n / wbare,
                bare_batch_nthread=bare["nthread"],
                bare_physics_steps_per_s=1.0 / min(walls["single"]),
                max_abs_difference=max_difference(sub, one),
                final_rmse_m={k: float(np.sqrt(np.mean(res.final_errors(k) ** 2)))
                              for k in res.filters})
