"""Physical parameters of the robot, in SI units.

`RobotParams` is what the reference equations of `beaconbot.reference` take. It is never
typed in by hand for the shipped robot: `beaconbot.sim.extract.extract_params` derives it from the
compiled MJCF, which is the single source of truth. Frames follow the paper: O' is the
midpoint of the driven-wheel axle, X' points forward, Y' to the left.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property

from beaconbot.errors import BeaconbotError


class ParameterError(BeaconbotError, ValueError):
    """A physical parameter is missing, not finite or out of its physical range."""

    def __init__(self, name: str, value: object, reason: str):
        self.name, self.value, self.reason = name, value, reason
        super().__init__(f"parameter {name}={value!r}: {reason}")

    def line(self) -> str:
        return str(self)


# (field, must be strictly positive?) -- everything else must be finite and >= 0.
_POSITIVE = {"m", "i_z", "rho", "l", "R", "k_t", "k_e", "gear"}


@dataclass(frozen=True, kw_only=True)
class RobotParams:
    """Lumped parameters of the two-wheel + caster robot (paper, section "Dynamic model").

    Attributes (SI):
      m:     kg      total mass of everything that moves with the chassis (chassis, wheels,
                     caster, rotors).
      b:     m       distance of the centre of mass BEHIND O' along -X' (paper assumption 2:
                     the centre of mass is at (-b, 0)). May be 0.
      i_z:   kg m^2  moment of inertia of the whole robot about the vertical through O'
                     (errata 6: about O', so it includes m b^2; wheel mass and the wheels'
                     diametral inertia are in it too).
      rho:   m       driven-wheel radius.
      l:     m       track: distance between the two driven wheels' contact points.
      j_w:   kg m^2  spin inertia of ONE driven wheel about its axle, including the rotor's
                     inertia reflected through the gearbox (J_rotor * gear^2). The paper
                     neglects it (assumption 1); `paper()` sets it to 0.
      c_w:   N m s/rad  viscous damping of one wheel joint (bearing and gearbox losses).
      R:     ohm     armature resistance, (13).
      L:     H       armature inductance, (13). 0 means a purely resistive motor.
      k_t:   N m/A   motor torque constant K_M, (14): motor shaft torque = k_t I.
      k_e:   V s/rad back-EMF constant K_w, (13): EMF = k_e * motor shaft speed.
      gear:  1       gear ratio i = motor shaft speed / wheel speed. The wheel gets
                     gear * k_t * I (errata 1) and the EMF sees gear * wheel speed.
      u_max: V       supply voltage (terminal voltages are clamped to +-u_max).
    """

    m: float
    b: float
    i_z: float
    rho: float
    l: float
    j_w: float = 0.0
    c_w: float = 0.0
    R: float
    L: float
    k_t: float
    k_e: float
    gear: float
    u_max: float = 12.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f.name, value, "must be a real number")
            if not math.isfinite(value):
                raise ParameterError(f.name, value, "must be finite")
            if f.name in _POSITIVE and value <= 0:
                raise ParameterError(f.name, value, "must be > 0")
            if value < 0:
                raise ParameterError(f.name, value, "must be >= 0")
        if self.i_z < self.m * self.b**2 * (1 - 1e-12):
            # The inertia about O' can never be less than the parallel-axis share m b^2.
            raise ParameterError("i_z", self.i_z, f"must be >= m*b^2 = {self.m * self.b**2:.6g} "
                                 "(i_z is about the axle midpoint, errata 6)")

    # Derived quantities used by the reference models -------------------------------
    @property
    def mass_eff(self) -> float:
        """kg, effective translational mass m + 2 j_w / rho^2 (wheels' spin inertia)."""
        return self.m + 2.0 * self.j_w / self.rho**2

    @property
    def inertia_eff(self) -> float:
        """kg m^2, effective yaw inertia i_z + j_w l^2 / (2 rho^2)."""
        return self.i_z + self.j_w * self.l**2 / (2.0 * self.rho**2)

    @property
    def no_load_speed(self) -> float:
        """m/s, steady straight-line speed at u_max with no load: v = rho U / (k_e i)."""
        return self.rho * self.u_max / (self.k_e * self.gear)

    def paper(self) -> "RobotParams":
        """The paper's assumptions: massless wheels (no spin inertia) and no joint damping."""
        return dataclasses.replace(self, j_w=0.0, c_w=0.0)

    def replace(self, **changes: float) -> "RobotParams":
        return dataclasses.replace(self, **changes)


def example_params() -> RobotParams:
    """A plausible 2.5 kg robot, for demos and unit tests of the pure reference models.

    The simulation itself never uses these numbers: it reads `models/*.xml` through
    `beaconbot.sim.extract.extract_params`.
    """
    return RobotParams(m=2.5, b=0.05, i_z=0.035, rho=0.04, l=0.22, j_w=2.0e-4, c_w=1.0e-3,
                       R=4.0, L=1.0e-3, k_t=0.012, k_e=0.012, gear=30.0, u_max=12.0)


@dataclass(frozen=True, kw_only=True)
class DriveLimits:
    """What the robot can do on the floor, in SI units: the limits a speed profile must
    keep (`beaconbot.sim.limits.extract_limits` computes them from the compiled MJCF;
    nothing here is typed in by hand).

    v_top:   m/s     the fastest a wheel's rim may turn: the motor's no-load speed at the
                     supply, less the wheel damping and the wheel-speed loop's headroom;
                     both wheels obey it, so v + |omega| l / 2 <= v_top.
    v_free:  m/s     where the motor's accelerating force vanishes at the supply voltage.
    a_motor: m/s^2   straight-line acceleration the motors give at standstill at the supply
                     (it falls linearly to zero at v_free).
    a_acc:   m/s^2   acceleration the driven wheels' traction allows (mu times their normal
                     load, which falls as the load moves back onto the caster).
    a_brk:   m/s^2   deceleration the traction allows (the load moves onto the wheels).
    a_lat:   m/s^2   friction budget per unit mass for turning (mu N_wheels / m): the
                     lateral acceleration v^2 kappa of O' uses it with the yaw-moment and
                     centre-of-mass terms of `v_curve`.
    track:   m       l, between the driven wheels.
    b:       m       centre of mass behind the axle.
    omega_spin: rad/s   the fastest turn in place (wheel speeds and the centre of mass's
                     centripetal force).
    alpha_spin: rad/s^2 yaw acceleration in place from the traction.
    """

    v_top: float
    v_free: float
    a_motor: float
    a_acc: float
    a_brk: float
    a_lat: float
    track: float
    b: float
    omega_spin: float
    alpha_spin: float

    def accel(self, v: float) -> float:
        """m/s^2: the forward acceleration available at speed v (m/s, >= 0): traction, or
        the motors' force, falling linearly with the back-EMF, whichever is less."""
        return max(0.0, min(self.a_acc, self.a_motor * (1.0 - v / self.v_free)))

    def v_curve(self, kappa: float) -> float:
        """m/s: the fastest O' may go on a path of curvature kappa (1/m): the outer wheel
        at v_top, v (1 + |kappa| l / 2) <= v_top, and the friction of the driven wheels,
        v^2 |kappa| sqrt(1 + (2 b / l)^2 + (b kappa)^2) <= a_lat (the lateral force at
        the axle, the wheels' force difference that balances its yaw moment about the
        centre of mass b behind it, and that centre's centripetal pull along the axis)."""
        k = abs(kappa)
        v = self.v_top / (1.0 + 0.5 * k * self.track)
        if k > 0.0:
            grip = self.a_lat / (k * math.sqrt(self._yaw_term + (self.b * k) ** 2))
            v = min(v, math.sqrt(grip))
        return v

    @cached_property
    def _yaw_term(self) -> float:
        """1 + (2 b / l)^2 of `v_curve`, worked out once (the search asks v_curve some
        hundred thousand times; the same sum, so the same numbers)."""
        return 1.0 + (2.0 * self.b / self.track) ** 2

    def spin_time(self, angle: float) -> float:
        """s to turn in place by `angle` (rad) from rest to rest: yaw accelerating at
        alpha_spin up to omega_spin, then braking."""
        a = abs(angle)
        w, al = self.omega_spin, self.alpha_spin
        if a <= w * w / al:                       # never reaches omega_spin
            return 2.0 * math.sqrt(a / al)
        return a / w + w / al
