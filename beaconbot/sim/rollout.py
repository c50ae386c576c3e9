"""Open-loop MuJoCo runs of the robot for the validation suite.

`rollout(model, u_of_t, t_end)` drives the robot with terminal voltages and samples
pose, body velocity, wheel speeds, currents, energy and contact forces (`Trajectory`);
`set_contact_timeconst` sets the contact time constant of the robot's priority geoms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from beaconbot.sim.model import WHEEL_BODIES, check_model, wheel_geom
from beaconbot.sim.robot import Robot


# --------------------------------------------------------------------------- rollouts
@dataclass(frozen=True)
class Trajectory:
    """A MuJoCo run sampled every `sample_dt` (arrays with N samples, SI units).

    t (N,) s; pose (3, N): x, y of O' (m) and heading phi (rad, unwrapped);
    v, omega, v_lat (N,): body-frame forward speed (m/s), yaw rate (rad/s) and lateral
    slip speed of O' (m/s); wheel_speed, current, voltage (2, N): (left, right) in rad/s,
    A and V (voltage = the clamped ctrl applied over the step that starts at t);
    energy (2, N): potential and kinetic energy (J, MuJoCo's mj_energyPos/Vel, armature
    included); friction_use (2, N): |tangential| / (mu * normal) of each tyre's contact
    force (NaN without contact; > 1 impossible, = 1 sliding); normal_force (2, N) N;
    constraint_power (N,): qfrc_constraint . qvel (W), the power of all contact forces
    (negative: the contacts dissipate energy by creep and slip).
    """

    t: np.ndarray
    pose: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    v_lat: np.ndarray
    wheel_speed: np.ndarray
    current: np.ndarray
    voltage: np.ndarray
    energy: np.ndarray
    friction_use: np.ndarray
    normal_force: np.ndarray
    constraint_power: np.ndarray
    timestep: float


def set_contact_timeconst(model: mujoco.MjModel, timeconst: float, dampratio: float = 1.0) -> None:
    """Set solref = (timeconst, dampratio) on the robot's priority contact geoms (tyres and
    caster), whose contact parameters win over the floor's. Mutates `model`."""
    ids = check_model(model)
    for g in range(model.ngeom):
        root = model.body_rootid[model.geom_bodyid[g]]
        if root == model.body_rootid[ids.chassis] and model.geom_priority[g] > 0:
            model.geom_solref[g] = (timeconst, dampratio)


def rollout(model: mujoco.MjModel, u_of_t, t_end: float, *, sample_dt: float | None = None,
            data: mujoco.MjData | None = None, hold: str = "midpoint") -> Trajectory:
    """Drive the robot open-loop with terminal voltages u_of_t(t) -> (u_left, u_right) V.

    Starts from `data` (default: a fresh reset, robot at rest in its model pose). Steps
    with the model's own timestep and integrator; records every sample_dt (default every
    step; must be an integer multiple of the timestep). hold="midpoint" applies u at the
    middle of each step (a second-order sample-and-hold, so comparisons against
    continuous-time references are not biased by half a step); "start" applies u(t_k),
    as a digital controller would.
    """
    dt = float(model.opt.timestep)
    every = 1 if sample_dt is None else int(round(sample_dt / dt))
    if every < 1 or abs(every * dt - (sample_dt or dt)) > 1e-9 * dt:
        raise ValueError(f"sample_dt {sample_dt} must be an integer multiple of the timestep {dt}")
    if hold not in ("midpoint", "start"):
        raise ValueError(f"hold must be 'midpoint' or 'start', got {hold!r}")
    n = int(round(t_end / dt))
    ns = n // every + 1
    flags = model.opt.enableflags
    model.opt.enableflags = flags | mujoco.mjtEnableBit.mjENBL_ENERGY
    try:
        robot = Robot(model, data)
        d = robot.data
        if data is None:
            mujoco.mj_resetData(model, d)
        tyres = {int(wheel_geom(model, b, nm, "<model>")): k
                 for k, (nm, b) in enumerate(zip(WHEEL_BODIES, robot.ids.wheel_bodies))}
        out = {k: np.full((ns,) + s, np.nan) for k, s in
               dict(t=(), pose=(3,), vel=(3,), w=(2,), i=(2,), u=(2,), e=(2,), fu=(2,),
                    fn=(2,), pc=()).items()}
        f6 = np.zeros(6)
        off = 0.5 * dt if hold == "midpoint" else 0.0
        t0 = d.time
        for k in range(n + 1):
            mujoco.mj_step1(model, d)                 # positions, velocities, energy at t_k
            rec = k % every == 0
            if rec:
                j = k // every
                out["t"][j] = k * dt
                out["pose"][j] = robot.pose()
                out["vel"][j] = robot.body_velocity()
                out["w"][j] = robot.wheel_speeds()
                out["i"][j] = robot.currents()
                out["e"][j] = d.energy
            if k == n:
                break
            robot.set_voltage(*u_of_t(d.time - t0 + off))
            mujoco.mj_step2(model, d)                 # actuation, contact forces, integrate
            if rec:
                out["u"][j] = robot.voltages()
                out["pc"][j] = float(d.qfrc_constraint @ d.qvel)
                for c in range(d.ncon):
                    con = d.contact[c]
                    w = tyres.get(int(con.geom1), tyres.get(int(con.geom2)))
                    if w is None:
                        continue
                    mujoco.mj_contactForce(model, d, c, f6)
                    out["fn"][j, w] = f6[0]
                    if f6[0] > 0:
                        out["fu"][j, w] = math.hypot(f6[1], f6[2]) / (con.friction[0] * f6[0])
        out["u"][-1] = out["u"][-2] if ns > 1 else 0.0
        out["pc"][-1] = out["pc"][-2] if ns > 1 else 0.0
        pose = out["pose"].T.copy()
        pose[2] = np.unwrap(pose[2])
        return Trajectory(t=out["t"], pose=pose, v=out["vel"][:, 0].copy(),
                          omega=out["vel"][:, 1].copy(), v_lat=out["vel"][:, 2].copy(),
                          wheel_speed=out["w"].T.copy(), current=out["i"].T.copy(),
                          voltage=out["u"].T.copy(), energy=out["e"].T.copy(),
                          friction_use=out["fu"].T.copy(), normal_force=out["fn"].T.copy(),
                          constraint_power=out["pc"].copy(), timestep=dt)
    finally:
        model.opt.enableflags = flags
