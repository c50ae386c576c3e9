"""From the planner's heading error to wheel-speed references: the robot's motion.

`wheel_refs(v, omega)` is (16): the wheel speeds of a body velocity, w_L,R = (v -+ omega
l / 2) / rho. `OpenLoopMotion` is the estimate task's `[motion] mode = "spin"`: v and
omega(t) = amplitude cos(frequency t) as the scenario gives them. Otherwise the steering
law drives (`steering.Steering`), unless active sensing (`onboard.active.driver`) takes
the step.
"""

from __future__ import annotations


def wheel_refs(v: float, omega: float, track: float, rho: float) -> tuple[float, float]:
    """(w_left, w_right) rad/s of the body velocity (v m/s, omega rad/s), (16)."""
    half = 0.5 * omega * track
    return (v - half) / rho, (v + half) / rho


class OpenLoopMotion:
    """The scenario's [motion] (schema.MotionConfig): (v, omega(t)) whatever the robot
    sees. Returns (w_ref, (v, omega))."""

    def __init__(self, motion, track: float, rho: float):
        self.motion, self.track, self.rho = motion, track, rho

    def __call__(self, t: float):
        v_c, om_c = self.motion.v, float(self.motion.omega(t))
        return wheel_refs(v_c, om_c, self.track, self.rho), (v_c, om_c)


__all__ = ["wheel_refs", "OpenLoopMotion"]
