"""Reference models of the robot: pure functions of state and input, no MuJoCo.

- `kinematics`: the kinematic model (4)-(6), (16).
- `dynamics`: Gibbs-Appell platform dynamics (12), extended with wheel spin inertia and
  joint damping, and the DC motors (13)-(15); the closed 7th-order system.
- `simulate`: integration with scipy's solve_ivp (tolerances documented there).
- `symbolic`: a sympy derivation of the same equations from the acceleration energy.
"""

from beaconbot.reference.dynamics import (
                                          FULL_STATE,
                                          PAPER_STATE,
                                          PLATFORM_STATE,
                                          body_accelerations,
                                          full_jacobian,
                                          full_rhs,
                                          kinetic_energy,
                                          motor_current,
                                          motor_current_rate,
                                          paper_rhs,
                                          platform_rhs,
                                          wheel_torque,
)
from beaconbot.reference.kinematics import (
                                          KINEMATIC_STATE,
                                          body_velocity,
                                          kinematic_rhs,
                                          wheel_speeds,
)
from beaconbot.reference.simulate import ReferenceResult, simulate, simulate_kinematic

__all__ = [
    "FULL_STATE", "PAPER_STATE", "PLATFORM_STATE", "KINEMATIC_STATE", "body_accelerations",
    "body_velocity", "full_jacobian", "full_rhs", "kinematic_rhs", "kinetic_energy", "motor_current",
    "motor_current_rate", "paper_rhs", "platform_rhs", "wheel_speeds", "wheel_torque",
    "ReferenceResult", "simulate", "simulate_kinematic",
]
