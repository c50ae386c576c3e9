"""The wheel-speed loop with the torque of the commanded acceleration fed forward.

The shipped loop (`control.wheels.WheelSpeedController`: back-EMF feed-forward and PI)
lags a speed ramp by the mechanical time constant, and its integrator winds up on the
way (on the shipped robot a ramp to 0.8 m/s at 3 m/s^2 overshoots to 0.87 m/s). At the
limits that lag is lost time and a wider path, so `RacingWheels` adds the voltage of the
torque the commanded acceleration needs, from the Appell model's (12):

    tau_R + tau_L = rho m_eff a,   tau_R - tau_L = 2 rho I_eff alpha / l
    (the centre of mass's coupling terms left out), each wheel's damping c_w w_ref
    besides, and u_ff = R tau / (K gear): the current that gives that torque,

with a, alpha the body accelerations the driver commanded this step (m/s^2, rad/s^2).
The PI then corrects only what the model leaves out.
"""

from __future__ import annotations

from beaconbot.onboard.control.wheels import WheelSpeedController
from beaconbot.params import RobotParams


class RacingWheels(WheelSpeedController):
    """`WheelSpeedController` plus the acceleration's torque (see the module docstring)."""

    def __init__(self, p: RobotParams, bandwidth: float, dt: float):
        super().__init__(p, bandwidth, dt)
        self._volt_per_torque = p.R / (p.k_t * p.gear)

    def drive(self, w_ref, w, a: float, alpha: float) -> tuple[float, float]:
        """Voltages (left, right) for wheel-speed references w_ref and speeds w (rad/s),
        with the body accelerations a (m/s^2) and alpha (rad/s^2) fed forward."""
        p = self.p
        lin = p.rho * p.mass_eff * a / 2.0
        rot = p.rho * p.inertia_eff * alpha / p.l
        ff = (self._volt_per_torque * (lin - rot + p.c_w * w_ref[0]),
              self._volt_per_torque * (lin + rot + p.c_w * w_ref[1]))
        return self(w_ref, w, ff)

    def __call__(self, w_ref, w, ff=(0.0, 0.0)):
        u_max, dt, integral = self.p.u_max, self.dt, self.integral
        out = []
        for j in (0, 1):
            e = w_ref[j] - w[j]
            u = self.ff * w_ref[j] + ff[j] + self.kp * e + self.ki * integral[j]
            if -u_max < u < u_max or (u >= u_max and e < 0) or (u <= -u_max and e > 0):
                integral[j] += e * dt
            out.append(min(max(u, -u_max), u_max))
        return out[0], out[1]


__all__ = ["RacingWheels"]
