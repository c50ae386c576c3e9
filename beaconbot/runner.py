"""The closed loop: the one place where the parts are composed.

Every control step (rate `ControlConfig.rate_hz`; physics at the MJCF timestep):

    encoders -> odometry increment (exact transition of (25) for the step)
    camera   -> bearings of lit, visible beacons (rate `[camera] rate_hz`)
    filters  -> predicted by the accumulated odometry, updated with the bearings
    planner  -> heading error psi from the estimates (guidance (36)-(40))
    steering -> wheel-speed references -> wheel-speed PI -> motor voltages (ctrl)
    physics  -> mj_step x (control period / timestep)
    referee  -> events from ground truth; record appended

The robot acts only on its sensors (bearings and wheel encoders). Ground truth is read
only by the referee and for the record. The record (`EpisodeRecord`) is what every output
(CSV, JSON, rerun, video) consumes.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from beaconbot.camera import BearingSensor, CameraGeometry
from beaconbot.control import ControlConfig, Steering, WheelSpeedController
from beaconbot.errors import BeaconbotError
from beaconbot.estimation import make_batch_filter, prior_from_bearing
from beaconbot.estimation.moving import MovingBeaconEKF
from beaconbot.mj import Robot, extract_params
from beaconbot.scenario import Scenario, ScenarioError
from beaconbot.tasks import Estimates, Planner, Referee, lower_bound_time
from beaconbot.world import World, build_world

TRAJECTORY_COLUMNS = ("t", "x", "y", "heading", "v", "omega", "u_left", "u_right",
                      "i_left", "i_right")


class SimulationError(RuntimeError):
    """The physics went unstable (NaN state or a MuJoCo warning)."""


@dataclass
class EpisodeRecord:
    scenario: Scenario
    seed: int
    control: ControlConfig
    traj: np.ndarray                              # (K, len(TRAJECTORY_COLUMNS))
    measurements: list = field(default_factory=list)   # (t, beacon, bearing, bearing_true)
    estimates: list = field(default_factory=list)      # (t, beacon, filter, x, y, p11, p12, p22, xt, yt)
    lit: np.ndarray | None = None                 # (K, B) bool
    beacons_world: np.ndarray | None = None       # (K, B, 2) for moving beacons, else (1, B, 2)
    referee: Referee | None = None
    psi: np.ndarray | None = None                 # (K,) heading error used (NaN = stop)
    stop_reason: str = "completed"
    wall_time: float = 0.0
    camera_d: float = 0.0
    rejected: dict = field(default_factory=dict)
    lower_bound: float | None = None              # s, see tasks.lower_bound_time

    def summary(self) -> dict:
        r = self.referee
        success = bool(r is not None and (r.done or self.scenario.task == "estimate")
                       and r.collisions == 0 and self.stop_reason in ("completed", "duration"))
        t_end = float(self.traj[-1, 0]) if len(self.traj) else 0.0
        time = r.finished_at if (r is not None and r.done) else (
            t_end if self.scenario.task == "estimate" else None)
        return {
            "scenario": self.scenario.name, "task": self.scenario.task, "seed": self.seed,
            "success": success, "time": None if time is None else round(float(time), 6),
            "events": [e.as_dict() for e in (r.events if r else [])],
            "min_clearance": (None if r is None or not math.isfinite(r.min_clearance)
                              else round(r.min_clearance, 6)),
            "collisions": r.collisions if r else 0,
            "stop_reason": self.stop_reason,
            "simulated_time": round(t_end, 6),
            "measurements": len(self.measurements),
            "rejected_measurements": self.rejected,
            "camera_offset_d": self.camera_d,
            "lower_bound_time": None if self.lower_bound is None else round(self.lower_bound, 6),
            "time_over_lower_bound": (None if (time is None or not self.lower_bound)
                                      or self.scenario.task == "estimate"
                                      else round(float(time) / self.lower_bound, 4)),
        }


class _RayOccluder:
    """Line of sight from the camera to each beacon's lamp with mj_ray (the robot's own
    body excluded): visible if the first thing the ray hits is that lamp."""

    def __init__(self, world: World, robot: Robot):
        self.w, self.r = world, robot
        self._geomid = np.zeros(1, np.int32)
        self._groups = np.array([1, 1, 0, 0, 0, 0], np.uint8)   # beacons are in group 1

    def visible(self, ids):
        m, d = self.w.model, self.r.data
        cam = d.cam_xpos[self.r.ids.camera]
        out = []
        for i in ids:
            g = self.w.lamp_geoms[i]
            vec = d.geom_xpos[g] - cam
            dist = mujoco.mj_ray(m, d, cam, vec, self._groups, 1, self.r.ids.chassis,
                                 self._geomid)
            out.append(dist < 0 or self._geomid[0] == g or dist >= 1.0 - 1e-6)
        return np.array(out, bool)


def camera_offset(robot: Robot) -> float:
    """d (m): the camera's distance behind the axle midpoint along X' (errata 4), from the
    compiled model at the robot's current pose."""
    o, ex, _ = robot.axle()
    pos, _ = robot.camera_pose()
    return float(-(pos - o) @ ex)


def run_episode(scenario: Scenario, *, seed: int | None = None, control: ControlConfig | None = None,
                scene=None, filters: tuple[str, ...] | None = None, progress=None,
                stop_flag=None) -> EpisodeRecord:
    """Run one closed-loop episode on MuJoCo and return its record.

    filters: estimators to run and record (the driving one, `control.filter`, always runs).
    progress: optional callable(t_sim) called about once per simulated second.
    stop_flag: optional callable() -> bool; True stops the run early ("interrupted").
    """
    import time as _time
    wall0 = _time.perf_counter()
    cfg = control or ControlConfig(**scenario.control)
    seed = scenario.seed if seed is None else int(seed)
    rng = np.random.default_rng(seed)
    world = build_world(scenario, scene)
    model = world.model
    robot = Robot(model)
    p = extract_params(model, source=world.source)
    robot.set_pose(*scenario.robot.start)
    d = camera_offset(robot)
    cam_cfg = dataclasses.replace(scenario.camera, offset_d=d)
    geom = CameraGeometry(d, cam_cfg.fov_deg)
    detector = None
    if cam_cfg.mode == "pixels":
        from beaconbot.pixels import PixelCamera     # needs an OpenGL context (EGL)
        detector = PixelCamera(world, robot, fov_deg=cam_cfg.fov_deg,
                               identities=cam_cfg.identities)
    sensor = BearingSensor(cam_cfg, rng, occluder=_RayOccluder(world, robot), detector=detector)

    dt_phys = float(model.opt.timestep)
    nsub = max(1, int(round(1.0 / (cfg.rate_hz * dt_phys))))
    if abs(nsub * dt_phys * cfg.rate_hz - 1.0) > 1e-9:
        raise ScenarioError(scenario.path, "control.rate_hz",
                            f"the control period 1/{cfg.rate_hz:g} s must be a whole multiple "
                            f"of the physics timestep {dt_phys:g} s (e.g. 50, 100, 200, 250 Hz)")
    dt = nsub * dt_phys
    n_steps = int(math.floor(scenario.duration / dt + 1e-9))

    open_loop = scenario.motion if scenario.task == "estimate" else None
    if open_loop is not None and open_loop.mode != "spin":
        raise BeaconbotError(f"{scenario.path}: motion.mode: {open_loop.mode!r} is not "
                             "available in closed-loop runs yet; use \"spin\"")
    wheel_ctl = WheelSpeedController(p, cfg.bandwidth, dt)
    steer = Steering(p, cfg, dt)
    referee = Referee(scenario, world.hull)
    planner = Planner(scenario, world.hull, geom.half_fov, v_cruise=cfg.v_max, camera_d=d)

    B = len(scenario.beacons)
    base = np.array([b.pos for b in scenario.beacons], float).reshape(B, 2)
    vel = np.array([b.velocity for b in scenario.beacons], float).reshape(B, 2)
    moving = bool(np.any(vel != 0))

    names = tuple(dict.fromkeys((cfg.filter,) + tuple(filters or ())))
    est_cfg = scenario.estimate
    prior_range = est_cfg.prior_range if est_cfg else 2.0
    prior_sr = est_cfg.prior_sigma_range if est_cfg else 1.5
    prior_sb = est_cfg.prior_sigma_bearing if est_cfg else math.radians(3.0)
    bank: dict[str, list] = {n: [None] * B for n in names}   # filter name -> per beacon
    last_seen = np.full(B, -np.inf)
    # odometry accumulated since the filters were last propagated: s <- R(-th) s + u
    acc_th, acc_u = 0.0, np.zeros(2)
    # the robot's own dead-reckoned pose (odometry frame = start pose), for moving beacons
    odo = np.zeros(3)
    track_moving = scenario.task == "moving_beacon"
    moving_filters: dict[int, MovingBeaconEKF] = {}

    traj = np.zeros((n_steps + 1, len(TRAJECTORY_COLUMNS)))
    lit_hist = np.zeros((n_steps + 1, B), bool)
    psi_hist = np.full(n_steps + 1, np.nan)
    bw_hist = np.zeros((n_steps + 1 if moving else 1, B, 2))
    rec = EpisodeRecord(scenario, seed, cfg, traj, referee=referee, camera_d=d,
                        lower_bound=lower_bound_time(scenario, reach=planner.reach,
                                                     v_max=cfg.v_max, omega_max=cfg.omega_max))
    rejected: dict[str, int] = {}

    q_prev = robot.wheel_angles()
    pose = robot.pose()
    prev_pose = pose.copy()
    k_last = 0
    stop_reason = "duration"
    next_progress = 1.0

    def record(k, t):
        v, om, _ = robot.body_velocity()
        u = robot.voltages()
        i = robot.currents()
        traj[k] = (t, pose[0], pose[1], pose[2], v, om, u[0], u[1], i[0], i[1])
        lit_hist[k] = referee.lit
        if moving:
            bw_hist[k] = bw

    def body_of(points_world):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        rel = points_world - pose[:2]
        return np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], -1)

    bw = base.copy()
    if not moving:
        bw_hist[0] = bw
    world.set_lit(referee.lit)
    record(0, 0.0)
    for k in range(1, n_steps + 1):
        t_now = (k - 1) * dt      # time of the state the robot senses and acts on
        t = k * dt                # time after this control step's physics
        # --- sense: encoders -> odometry over the last step (exact arc for the step)
        q = robot.wheel_angles()
        ds_l, ds_r = p.rho * (q[0] - q_prev[0]), p.rho * (q[1] - q_prev[1])
        q_prev = q
        th = (ds_r - ds_l) / p.l
        ds = 0.5 * (ds_r + ds_l)
        # body-frame point transition for this step: s <- R(-th) s + u_step
        sinc = math.sin(th) / th if abs(th) > 1e-9 else 1.0
        cosc = (1 - math.cos(th)) / th if abs(th) > 1e-9 else 0.5 * th
        u_step = np.array([-ds * sinc, ds * cosc])
        c, s = math.cos(th), math.sin(th)
        acc_u = np.array([c * acc_u[0] + s * acc_u[1], -s * acc_u[0] + c * acc_u[1]]) + u_step
        acc_th += th
        odo += (ds * math.cos(odo[2] + 0.5 * th), ds * math.sin(odo[2] + 0.5 * th), th)
        # --- camera
        lit_ids = np.flatnonzero(referee.lit)
        meas = sensor.step(t_now, body_of(bw[lit_ids]), lit_ids.tolist())
        if meas:
            c, s = math.cos(acc_th), math.sin(acc_th)
            Phi = np.array([[c, s], [-s, c]])
            for fl in bank.values():
                for f in fl:
                    if f is not None:
                        f.predict_transition(Phi, acc_u)
            acc_th, acc_u = 0.0, np.zeros(2)
            truth = body_of(bw)
            for m in meas:
                rec.measurements.append((m.t, m.beacon, m.bearing, m.bearing_true))
                i = m.beacon
                if i < 0:
                    continue
                if track_moving:
                    if i not in moving_filters:
                        moving_filters[i] = MovingBeaconEKF(m.bearing, odo.copy(), d,
                                                            range0=prior_range,
                                                            sigma_range=prior_sr,
                                                            sigma_bearing=prior_sb)
                        moving_filters[i].t = t_now
                    else:
                        moving_filters[i].update(t_now, m.bearing, cam_cfg.sigma, odo.copy())
                for name, fl in bank.items():
                    f = fl[i]
                    if f is None:
                        mean, cov = prior_from_bearing(m.bearing, geom, prior_range, prior_sr,
                                                       prior_sb)
                        fl[i] = make_batch_filter(name, mean, cov, geom)
                        ok = True
                    else:
                        ok = bool(f.update(m.bearing, cam_cfg.sigma)[0])
                    if name == cfg.filter and ok:
                        last_seen[i] = t_now
                for name, fl in bank.items():
                    f = fl[i]
                    mu, P = f.mean[0], f.cov[0]
                    rec.estimates.append((t_now, i, name, mu[0], mu[1], P[0, 0], P[0, 1], P[1, 1],
                                          truth[i, 0], truth[i, 1]))
        # --- plan: current estimates = filters' means moved by the pending odometry
        drv = bank[cfg.filter]
        known = np.array([f is not None for f in drv], bool)
        means = np.zeros((B, 2))
        if known.any():
            c, s = math.cos(acc_th), math.sin(acc_th)
            for i in np.flatnonzero(known):
                mu = drv[i].mean[0]
                means[i] = (c * mu[0] + s * mu[1] + acc_u[0], -s * mu[0] + c * mu[1] + acc_u[1])
        velocity = None
        if track_moving:
            velocity = np.zeros((B, 2))
            for i, mf in moving_filters.items():
                means[i], velocity[i] = mf.body_state(t_now, odo)
        psi, v_scale = planner.step(t_now, Estimates(means, known, last_seen, velocity))
        psi_hist[k] = np.nan if psi is None else psi
        # --- control
        if open_loop is not None:          # task "estimate": the scenario's own motion
            v_c, om_c = open_loop.v, float(open_loop.omega(t_now))
            w_ref = ((v_c - 0.5 * om_c * p.l) / p.rho, (v_c + 0.5 * om_c * p.l) / p.rho)
        else:
            w_ref = steer(psi, v_scale)
        w = robot.wheel_speeds()
        u = wheel_ctl(w_ref, w)
        robot.set_voltage(*u)
        # --- physics
        mujoco.mj_step(model, robot.data, nstep=nsub)
        prev_pose = pose
        pose = robot.pose()
        if not np.all(np.isfinite(robot.data.qpos)) or robot.data.warning[0].number or \
                robot.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            stop_reason = "unstable: NaN or bad acceleration in the physics"
            k_last = k
            record(k, t)
            break
        # --- beacons move (mocap), referee judges the new state
        if moving:
            bw = base + vel * t
            robot.data.mocap_pos[world.beacon_mocap, :2] = bw
        referee.update(t, bw, pose, prev_pose)
        world.set_lit(referee.lit)
        record(k, t)
        k_last = k
        if referee.done and scenario.task != "estimate":
            stop_reason = "completed"
            break
        if progress is not None and t >= next_progress:
            progress(t)
            next_progress += 1.0
        if stop_flag is not None and stop_flag():
            stop_reason = "interrupted"
            break
    for fl in bank.values():
        for f in fl:
            if f is not None:
                for r, n in f.rejected.items():
                    rejected[r] = rejected.get(r, 0) + n
    rec.traj = traj[:k_last + 1]
    rec.lit = lit_hist[:k_last + 1]
    rec.psi = psi_hist[:k_last + 1]
    rec.beacons_world = bw_hist[:k_last + 1] if moving else bw_hist
    rec.stop_reason = stop_reason
    rec.rejected = rejected
    rec.wall_time = _time.perf_counter() - wall0
    if detector is not None:
        detector.close()
    return rec
