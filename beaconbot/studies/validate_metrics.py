"""The validation suite's comparison and physics checks: what a MuJoCo run is measured by.

Owns the traction budget along the no-slip reference (`traction_budget`, `Traction`), the
energy balance of a MuJoCo run (`energy_balance`), the normalisers of the fractional
errors (`_scales`), the errors of a reference against MuJoCo on a common grid
(`compare`) and the tolerance check (`_check`). `beaconbot.studies.validate` runs the
cases and calls these; units SI.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beaconbot import sim
from beaconbot.params import RobotParams
from beaconbot.reference import body_accelerations, wheel_speeds, wheel_torque
from beaconbot.studies.validate_cases import Tolerance


@dataclass(frozen=True)
class Traction:
    """Traction budget along a no-slip trajectory (arrays (2, N): left, right).

    force_long, force_lat: friction force each tyre must supply (N, body frame);
    normal: normal force (N); use: |F| / (mu N) (> 1: outside the no-slip model).
    """

    force_long: np.ndarray
    force_lat: np.ndarray
    normal: np.ndarray
    use: np.ndarray

    @property
    def max_use(self) -> float:
        """The largest use of either tyre over the run."""
        return float(np.max(self.use))

    @property
    def exceeded(self) -> bool:
        """Whether the no-slip motion needs more friction than mu N somewhere."""
        return self.max_use > 1.0


def traction_budget(v, omega, current, p: RobotParams, s: sim.Support) -> Traction:
    """Friction each wheel needs to follow the no-slip trajectory, against mu N.

    Along the extended reference (v, omega (N,), currents (2, N)) with (12):
      wheel torque tau_i = gear k_t I_i (14, errata 1); wheel spin w_i from (16);
      longitudinal ground force F_i = (tau_i - j_w w_i' - c_w w_i) / rho;
      so F_l + F_r = m (v' + b omega^2), the centre of mass's forward acceleration;
      lateral force F_l,y + F_r,y = m (v omega - b omega'), shared in proportion to the
      normal forces (the rigid model leaves the split undetermined; tyres creep alike).
    Normal forces, quasi-static with the centre of mass at height h, caster at x' = -a:
      N_caster = m (b g + h a_x) / a,  a_x = v' + b omega^2   (pitch moment about the axle)
      N_l + N_r = m g - N_caster,   N_l - N_r = -2 h m a_y / l,  a_y = v omega - b omega'
    A wheel whose normal force vanishes has use = inf.
    """
    tau = wheel_torque(np.asarray(current), p)
    dv, dw = body_accelerations(v, omega, tau[0], tau[1], p)
    wl, wr = wheel_speeds(v, omega, p)
    dwl, dwr = wheel_speeds(dv, dw, p)
    f_long = np.vstack([(tau[0] - p.j_w * dwl - p.c_w * wl) / p.rho,
                        (tau[1] - p.j_w * dwr - p.c_w * wr) / p.rho])
    ax = dv + p.b * omega**2
    ay = v * omega - p.b * dw
    a = -s.caster_x
    n_c = p.m * (p.b * s.g + s.h * ax) / a
    n_sum = p.m * s.g - n_c
    n_diff = -2.0 * s.h * p.m * ay / p.l
    normal = np.vstack([0.5 * (n_sum + n_diff), 0.5 * (n_sum - n_diff)])
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where(n_sum > 0, normal / n_sum, 0.5)
        f_lat = p.m * ay * share
        use = np.where(normal > 0, np.hypot(f_long, f_lat) / (s.mu * normal), np.inf)
    return Traction(force_long=f_long, force_lat=f_lat, normal=normal, use=use)


def _integral(y, t):
    """Integral of y over t by the trapezoidal rule."""
    return float(np.trapezoid(y, t))


def energy_balance(tr: sim.Trajectory, p: RobotParams) -> dict:
    """Energy accounts of a MuJoCo run (J), integrals by the trapezoidal rule.

    Electrical side, per motor (13):  integral U I = integral R I^2 + [L I^2 / 2]
                                                    + integral k_e gear w I   (converted)
    Mechanical side: converted = delta(kinetic + potential) + integral c_w w^2
                                 + contact dissipation,
    with contact dissipation = -integral qfrc_constraint . qvel (tyre creep and slip,
    normal-direction damping). `residual` = input - Joule - magnetic - delta KE - delta PE
    - damping - contact: the integration error (MuJoCo integrates the current exactly
    over a step with the back-EMF frozen). Fractions are of the input energy.
    """
    t, i, u, w = tr.t, tr.current, tr.voltage, tr.wheel_speed
    e_in = _integral(np.sum(u * i, axis=0), t)
    joule = _integral(np.sum(p.R * i**2, axis=0), t)
    magnetic = float(0.5 * p.L * np.sum(i[:, -1] ** 2 - i[:, 0] ** 2))
    converted = _integral(np.sum(p.k_e * p.gear * w * i, axis=0), t)
    damping = _integral(np.sum(p.c_w * w**2, axis=0), t)
    contact = -_integral(tr.constraint_power, t)
    d_kin = float(tr.energy[1, -1] - tr.energy[1, 0])
    d_pot = float(tr.energy[0, -1] - tr.energy[0, 0])
    residual = e_in - joule - magnetic - d_kin - d_pot - damping - contact
    scale = max(abs(e_in), 1e-12)
    return dict(input=e_in, joule=joule, magnetic=magnetic, converted=converted,
                kinetic=d_kin, potential=d_pot, damping=damping, contact=contact,
                residual=residual, residual_frac=residual / scale,
                contact_frac=contact / scale,
                electrical_residual_frac=(e_in - joule - magnetic - converted) / scale,
                mechanical_residual_frac=(converted - d_kin - d_pot - damping - contact) / scale)


def _scales(tr: sim.Trajectory, p: RobotParams) -> dict:
    """Normalisers for the fractional errors (documented in the report).

    v: peak |v|, but at least 10% of the peak |omega| l/2 (a spin in place has no v);
    omega: peak |omega|, but at least 10% of 2 peak |v| / l (a straight run has no omega);
    current: peak |I|, but at least 5% of the stall current u_max / R.
    """
    pv, pw = float(np.max(np.abs(tr.v))), float(np.max(np.abs(tr.omega)))
    pi = float(np.max(np.abs(tr.current)))
    path = _integral(0.5 * p.rho * np.sum(np.abs(tr.wheel_speed), axis=0), tr.t)
    return dict(v=max(pv, 0.1 * pw * p.l / 2), omega=max(pw, 0.1 * 2 * pv / p.l),
                current=max(pi, 0.05 * p.u_max / p.R), path=max(path, 1e-9),
                peak_v=pv, peak_omega=pw, peak_current=pi)


def compare(tr: sim.Trajectory, pose, v, omega, current, scales: dict) -> dict:
    """Errors of a reference (pose (3, N), v, omega (N,), current (2, N) or None) against
    the MuJoCo run on the same time grid."""
    ep = np.hypot(pose[0] - tr.pose[0], pose[1] - tr.pose[1])
    eh = np.degrees(np.abs(pose[2] - tr.pose[2]))
    ev, ew = np.abs(v - tr.v), np.abs(omega - tr.omega)
    out = dict(position_max=float(ep.max()), position_rms=float(np.sqrt(np.mean(ep**2))),
               position_frac=float(ep.max() / scales["path"]),
               position_final=float(ep[-1]),
               heading_max_deg=float(eh.max()), heading_rms_deg=float(np.sqrt(np.mean(eh**2))),
               v_max=float(ev.max()), v_rms=float(np.sqrt(np.mean(ev**2))),
               v_frac=float(ev.max() / scales["v"]),
               omega_max=float(ew.max()), omega_rms=float(np.sqrt(np.mean(ew**2))),
               omega_frac=float(ew.max() / scales["omega"]))
    if current is not None:
        ei = np.abs(np.asarray(current) - tr.current)
        out.update(current_max=float(ei.max()), current_rms=float(np.sqrt(np.mean(ei**2))),
                   current_frac=float(ei.max() / scales["current"]))
    return out


_CHECKS = (("position_frac", "position_frac"), ("heading_deg", "heading_max_deg"),
           ("v_frac", "v_frac"), ("omega_frac", "omega_frac"), ("current_frac", "current_frac"))


def _check(errors: dict, tol: Tolerance, label: str) -> list[str]:
    """One line per error of `errors` beyond its limit in `tol` (unset limits pass)."""
    misses = []
    for tname, ename in _CHECKS:
        lim = getattr(tol, tname)
        if lim is not None and ename in errors and not errors[ename] <= lim:
            misses.append(f"{label} {ename} {errors[ename]:.4g} > {lim:.4g}")
    return misses

