"""The validation suite: MuJoCo against the reference models, case by case.

For every case of `validation/cases.toml` (an open-loop voltage profile u(t) = (u_left,
u_right) in volts) the suite

1. simulates the MJCF robot in MuJoCo (`beaconbot.sim.rollout`, the shipped timestep and
   contact settings unless the convergence study overrides them);
2. integrates, with parameters extracted from the same compiled model
   (`beaconbot.sim.extract_params`):
     (a) "extended":  the Appell platform (12) with wheel spin inertia and joint damping,
                      closed with the motors (13)-(15), errata 1-2 applied;
     (b) "paper":     the paper's (12)+(15) as published in spirit: no wheel inertia, no
                      damping (`RobotParams.paper()`);
     (c) "kinematic": the kinematic model (6) fed with MuJoCo's own wheel speeds;
3. compares, on a common time grid (`sample_dt`):
     position of O' (max, RMS, max as a fraction of the path length rolled by the wheels
     s = integral of rho (|w_l| + |w_r|) / 2 dt), heading (deg), v and omega (max as a
     fraction of their peak), motor current (fraction of its peak);
4. measures MuJoCo's slip: lateral speed of O' (the nonholonomic constraint's violation)
   and the longitudinal slip rho w - (v -+ omega l/2) of each wheel;
5. checks the traction budget along the extended reference (`traction_budget`): the
   friction force each wheel must supply for the no-slip motion against mu N; a case whose
   demand exceeds the budget lies outside the no-slip model's validity and is flagged;
6. balances MuJoCo's energy (`energy_balance`): electrical input integral U I dt against
   Joule heat, magnetic energy, kinetic + potential energy, joint damping, and the
   residual (contact creep/slip dissipation and integration error);
7. applies the case's tolerances. A case with expect = "slip" must be flagged by the
   traction budget instead.

`run_suite` writes `report.md`, `results.json` and PNG plots; the command exits non-zero
when any case fails. Units SI; angles in the report in degrees.
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np

from beaconbot import sim
from beaconbot.config.paths import ROOT as PROJECT_ROOT
from beaconbot.errors import BeaconbotError
from beaconbot.params import RobotParams
from beaconbot.reference import (
    body_accelerations,
    simulate,
    simulate_kinematic,
    wheel_speeds,
    wheel_torque,
)
from beaconbot.reference import body_velocity as kin_body_velocity

ROOT = PROJECT_ROOT
DEFAULT_CASES = ROOT / "validation" / "cases.toml"
DEFAULT_OUT = ROOT / "validation" / "report"
MODELS = ("extended", "paper", "kinematic")


class CaseError(BeaconbotError):
    """A validation case file is missing or wrong (names the file, the key and why)."""

    def __init__(self, source: object, key: str, reason: str):
        self.source, self.key, self.reason = str(source), key, reason
        where = self.source if key == "file" else f"{self.source}: {key}"
        super().__init__(f"cases file {where}: {reason}")


# --------------------------------------------------------------------------- cases
@dataclass(frozen=True)
class Tolerance:
    """Largest admissible errors (see cases.toml). None = not checked."""

    position_frac: float | None = None
    heading_deg: float | None = None
    v_frac: float | None = None
    omega_frac: float | None = None
    current_frac: float | None = None
    energy_residual_frac: float | None = None


_PROFILE_KEYS = {
    "ramp": {"left": float, "right": float, "ramp": float},
    "sine": {"mean": list, "amp": list, "freq": float, "phase": list, "ramp": float},
    "chirp": {"mean": float, "amp": float, "f0": float, "f1": float, "ramp": float},
    "random": {"seed": int, "modes": int, "f_lo": float, "f_hi": float, "mean": float,
               "common": float, "differential": float, "ramp": float},
}
_CASE_KEYS = {"name", "description", "profile", "duration", "expect", "tolerance",
              "tolerance_kinematic"}


@dataclass(frozen=True)
class Case:
    name: str
    description: str
    profile: str
    params: dict
    duration: float
    expect: str                     # "no-slip" or "slip"
    tolerance: Tolerance
    tolerance_kinematic: Tolerance

    def voltage(self) -> Callable[[float], np.ndarray]:
        return voltage_profile(self.profile, self.params, self.duration)


@dataclass(frozen=True)
class Suite:
    source: str
    cases: tuple[Case, ...]
    sample_dt: float
    convergence: dict = field(default_factory=dict)

    def select(self, names) -> "Suite":
        if not names:
            return self
        known = {c.name for c in self.cases}
        for n in names:
            if n not in known:
                raise CaseError(self.source, f"case {n!r}", f"unknown case (have {sorted(known)})")
        return dataclasses.replace(self, cases=tuple(c for c in self.cases if c.name in names))


def _number(src, key, v, kind):
    if kind is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise CaseError(src, key, f"must be an integer, got {v!r}")
        return v
    if kind is float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise CaseError(src, key, f"must be a finite number, got {v!r}")
        return float(v)
    if kind is list:
        if (not isinstance(v, list) or len(v) != 2
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
            raise CaseError(src, key, f"must be a [left, right] pair of numbers, got {v!r}")
        return [float(x) for x in v]
    raise AssertionError(kind)


def _tolerance(src, where, table, base: Tolerance) -> Tolerance:
    if table is None:
        return base
    if not isinstance(table, dict):
        raise CaseError(src, where, "must be a table")
    names = {f.name for f in dataclasses.fields(Tolerance)}
    out = {}
    for k, v in table.items():
        if k not in names:
            raise CaseError(src, f"{where}.{k}", f"unknown tolerance (known: {sorted(names)})")
        v = _number(src, f"{where}.{k}", v, float)
        if v <= 0:
            raise CaseError(src, f"{where}.{k}", f"must be > 0, got {v!r}")
        out[k] = v
    return dataclasses.replace(base, **out)


def load_cases(path: str | Path | None = None) -> Suite:
    """Read and check a cases file (TOML). Raises CaseError naming the file and key."""
    path = Path(DEFAULT_CASES if path is None else path)
    if not path.is_file():
        raise CaseError(path, "file", "not found")
    try:
        doc = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(path, "file", f"not valid TOML ({exc})") from None
    src = str(path)
    top = {"duration", "sample_dt", "tolerance", "tolerance_kinematic", "case", "convergence"}
    for k in doc:
        if k not in top:
            raise CaseError(src, k, f"unknown key (known: {sorted(top)})")
    duration = _number(src, "duration", doc.get("duration", 8.0), float)
    sample_dt = _number(src, "sample_dt", doc.get("sample_dt", 1e-3), float)
    if not (0 < sample_dt <= 0.1):
        raise CaseError(src, "sample_dt", f"must be in (0, 0.1] s, got {sample_dt}")
    tol = _tolerance(src, "tolerance", doc.get("tolerance"), Tolerance())
    tol_k = _tolerance(src, "tolerance_kinematic", doc.get("tolerance_kinematic"), Tolerance())
    cases = []
    raw = doc.get("case", [])
    if not isinstance(raw, list) or not raw:
        raise CaseError(src, "case", "needs at least one [[case]] table")
    for n, c in enumerate(raw):
        where = f"case[{n}]"
        name = c.get("name")
        if not isinstance(name, str) or not name:
            raise CaseError(src, f"{where}.name", "missing or not a string")
        where = f"case {name!r}"
        prof = c.get("profile")
        if prof not in _PROFILE_KEYS:
            raise CaseError(src, f"{where}.profile", f"unknown profile {prof!r} "
                                                     f"(known: {sorted(_PROFILE_KEYS)})")
        keys = _PROFILE_KEYS[prof]
        params = {}
        for k, v in c.items():
            if k in _CASE_KEYS:
                continue
            if k not in keys:
                raise CaseError(src, f"{where}.{k}", f"unknown key for profile {prof!r} "
                                                     f"(known: {sorted(keys)})")
            params[k] = _number(src, f"{where}.{k}", v, keys[k])
        params.setdefault("ramp", 0.0 if prof == "ramp" else 1.0)
        missing = set(keys) - set(params) - {"phase"}
        if missing:
            raise CaseError(src, f"{where}", f"missing keys {sorted(missing)}")
        params.setdefault("phase", [0.0, 0.0]) if prof == "sine" else None
        if params["ramp"] < 0:
            raise CaseError(src, f"{where}.ramp", "must be >= 0")
        if prof == "random" and not (0 < params["f_lo"] <= params["f_hi"]) or \
                prof == "random" and params["modes"] < 1:
            raise CaseError(src, where, "random profile needs modes >= 1 and 0 < f_lo <= f_hi")
        dur = _number(src, f"{where}.duration", c.get("duration", duration), float)
        if not (0 < dur <= 60):
            raise CaseError(src, f"{where}.duration", f"must be in (0, 60] s, got {dur}")
        expect = c.get("expect", "no-slip")
        if expect not in ("no-slip", "slip"):
            raise CaseError(src, f"{where}.expect", f"must be 'no-slip' or 'slip', got {expect!r}")
        cases.append(Case(name=name, description=str(c.get("description", "")), profile=prof,
                          params=params, duration=dur, expect=expect,
                          tolerance=_tolerance(src, f"{where}.tolerance", c.get("tolerance"), tol),
                          tolerance_kinematic=_tolerance(src, f"{where}.tolerance_kinematic",
                                                         c.get("tolerance_kinematic"), tol_k)))
    names = [c.name for c in cases]
    if len(set(names)) != len(names):
        raise CaseError(src, "case", "case names must be unique")
    conv = doc.get("convergence", {})
    if conv:
        for k in conv:
            if k not in ("cases", "timesteps", "timeconsts"):
                raise CaseError(src, f"convergence.{k}", "unknown key")
        for n in conv.get("cases", []):
            if n not in names:
                raise CaseError(src, "convergence.cases", f"unknown case {n!r}")
    return Suite(source=src, cases=tuple(cases), sample_dt=sample_dt, convergence=dict(conv))


def voltage_profile(profile: str, q: dict, duration: float) -> Callable[[float], np.ndarray]:
    """u(t) -> array (u_left, u_right) in V for one profile (formulas in cases.toml)."""
    ramp = q["ramp"]

    def env(t):
        return 1.0 if ramp <= 0 else min(max(t / ramp, 0.0), 1.0)

    if profile == "ramp":
        side = np.array([q["left"], q["right"]])
        return lambda t: env(t) * side
    if profile == "sine":
        mean, amp, ph = np.array(q["mean"]), np.array(q["amp"]), np.array(q["phase"])
        w = 2 * math.pi * q["freq"]
        return lambda t: env(t) * (mean + amp * np.sin(w * t + ph))
    if profile == "chirp":
        f0, f1, mean, amp = q["f0"], q["f1"], q["mean"], q["amp"]

        def u(t):
            s = amp * math.sin(2 * math.pi * (f0 * t + (f1 - f0) * t * t / (2 * duration)))
            return env(t) * np.array([mean - s, mean + s])
        return u
    if profile == "random":
        rng = np.random.default_rng(q["seed"])
        comps = []
        for amp in (q["common"], q["differential"]):
            f = rng.uniform(q["f_lo"], q["f_hi"], q["modes"])
            a = rng.uniform(0.5, 1.0, q["modes"])
            ph = rng.uniform(0, 2 * math.pi, q["modes"])
            comps.append((2 * math.pi * f, amp * a / a.sum(), ph))

        def u(t):
            c, d = (float(np.sum(a * np.sin(w * t + p))) for w, a, p in comps)
            return env(t) * np.array([q["mean"] + c - d, q["mean"] + c + d])
        return u
    raise CaseError("<profile>", "profile", f"unknown profile {profile!r}")


# --------------------------------------------------------------------------- physics checks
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
        return float(np.max(self.use))

    @property
    def exceeded(self) -> bool:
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
    misses = []
    for tname, ename in _CHECKS:
        lim = getattr(tol, tname)
        if lim is not None and ename in errors and not errors[ename] <= lim:
            misses.append(f"{label} {ename} {errors[ename]:.4g} > {lim:.4g}")
    return misses


# --------------------------------------------------------------------------- one case
@dataclass
class CaseResult:
    case: Case
    metrics: dict
    passed: bool
    misses: list[str]
    series: dict            # time series for the plots (not written to JSON)
    runtime_s: float


def run_case(case: Case, model: mujoco.MjModel, p: RobotParams, support: sim.Support, *,
             sample_dt: float = 1e-3, refs: dict | None = None) -> CaseResult:
    """Simulate one case in MuJoCo and the three references; metrics and verdict.

    `refs` may hold precomputed reference results keyed by model name (the convergence
    study reuses them across MuJoCo settings); the grid must match.
    """
    t0 = time.perf_counter()
    u = case.voltage()
    dt = float(model.opt.timestep)
    sdt = max(sample_dt, dt)
    tr = sim.rollout(model, u, case.duration, sample_dt=sdt)
    refs = dict(refs or {})
    for name in ("extended", "paper"):
        if name not in refs or refs[name].t.shape != tr.t.shape:
            refs[name] = simulate(p, u, case.duration, t_eval=tr.t, model=name)
    kin = simulate_kinematic(p, tr.t, tr.wheel_speed[0], tr.wheel_speed[1])
    kv, kw = kin_body_velocity(tr.wheel_speed[0], tr.wheel_speed[1], p)
    sc = _scales(tr, p)
    errs = {name: compare(tr, refs[name].s[:3], refs[name].v, refs[name].omega,
                          refs[name].current, sc) for name in ("extended", "paper")}
    errs["kinematic"] = compare(tr, kin, kv, kw, None, sc)
    ext = refs["extended"]
    trac = traction_budget(ext.v, ext.omega, ext.current, p, support)
    long_slip = np.vstack([p.rho * tr.wheel_speed[0] - (tr.v - tr.omega * p.l / 2),
                           p.rho * tr.wheel_speed[1] - (tr.v + tr.omega * p.l / 2)])
    energy = energy_balance(tr, p)
    fu = tr.friction_use[np.isfinite(tr.friction_use)]
    metrics = dict(
        path_length=sc["path"], peak_v=sc["peak_v"], peak_omega=sc["peak_omega"],
        peak_current=sc["peak_current"], scale_v=sc["v"], scale_omega=sc["omega"],
        scale_current=sc["current"],
        errors=errs,
        paper_over_extended=dict(
            position=errs["paper"]["position_max"] / max(errs["extended"]["position_max"], 1e-15),
            heading=errs["paper"]["heading_max_deg"] / max(errs["extended"]["heading_max_deg"], 1e-15)),
        slip=dict(lateral_max=float(np.max(np.abs(tr.v_lat))),
                  lateral_rms=float(np.sqrt(np.mean(tr.v_lat**2))),
                  longitudinal_max=float(np.max(np.abs(long_slip))),
                  longitudinal_rms=float(np.sqrt(np.mean(long_slip**2)))),
        traction=dict(max_use=trac.max_use, exceeded=trac.exceeded,
                      time_exceeded=float(np.sum(np.any(trac.use > 1, axis=0)) * sdt),
                      first_exceeded=(float(tr.t[np.argmax(np.any(trac.use > 1, axis=0))])
                                      if trac.exceeded else None),
                      mujoco_max_friction_use=float(fu.max()) if fu.size else None,
                      mujoco_time_sliding=float(np.sum(np.any(tr.friction_use > 0.999, axis=0))
                                                * sdt)),
        energy=energy,
        timestep=dt, sample_dt=sdt,
    )
    misses = []
    if case.expect == "slip":
        if not trac.exceeded:
            misses.append(f"expected to exceed the traction budget, max use {trac.max_use:.3g} <= 1")
    else:
        if trac.exceeded:
            misses.append(f"traction budget exceeded (max use {trac.max_use:.3g} at "
                          f"t = {metrics['traction']['first_exceeded']:.3f} s): outside the "
                          "no-slip model's validity")
        misses += _check(errs["extended"], case.tolerance, "extended")
        misses += _check(errs["kinematic"], case.tolerance_kinematic, "kinematic")
        lim = case.tolerance.energy_residual_frac
        if lim is not None and not abs(energy["residual_frac"]) <= lim:
            misses.append(f"energy residual {energy['residual_frac']:.3g} beyond +-{lim:.3g}")
    series = dict(t=tr.t, mj=tr, ref=refs, kin=kin, traction=trac, long_slip=long_slip)
    return CaseResult(case=case, metrics=metrics, passed=not misses, misses=misses,
                      series=series, runtime_s=time.perf_counter() - t0)


# --------------------------------------------------------------------------- convergence
def convergence_study(suite: Suite, model_path, p: RobotParams, support: sim.Support,
                      shipped: tuple[float, float]) -> dict:
    """The convergence cases at every (timestep, contact time constant) with tc >= 2 dt.

    The references are integrated once per case on the 1/sample_dt grid; MuJoCo runs at
    coarser timesteps are compared on their own (coarser) grid. Returns rows of metrics.
    """
    conv = suite.convergence
    names = conv.get("cases") or [c.name for c in suite.cases if c.expect == "no-slip"][:3]
    dts = conv.get("timesteps", [0.002, 0.001, 0.0005])
    tcs = conv.get("timeconsts", [0.02, 0.008, 0.004, 0.002])
    rows = []
    for case in suite.select(names).cases:
        u = case.voltage()
        tt = np.arange(int(round(case.duration / suite.sample_dt)) + 1) * suite.sample_dt
        base = {m: simulate(p, u, case.duration, t_eval=tt, model=m) for m in ("extended", "paper")}
        for dt in dts:
            for tc in tcs:
                if tc < 2 * dt - 1e-12:
                    continue
                model = sim.load_model(model_path)
                model.opt.timestep = dt
                sim.set_contact_timeconst(model, tc)
                stride = max(1, int(round(dt / suite.sample_dt)))
                refs = {m: _subsample(r, stride) for m, r in base.items()}
                t0 = time.perf_counter()
                res = run_case(case, model, p, support, sample_dt=suite.sample_dt, refs=refs)
                e = res.metrics["errors"]["extended"]
                rows.append(dict(case=case.name, timestep=dt, timeconst=tc,
                                 shipped=(abs(dt - shipped[0]) < 1e-12 and abs(tc - shipped[1]) < 1e-12),
                                 position_frac=e["position_frac"],
                                 heading_max_deg=e["heading_max_deg"],
                                 v_frac=e["v_frac"], omega_frac=e["omega_frac"],
                                 current_frac=e["current_frac"],
                                 lateral_slip_max=res.metrics["slip"]["lateral_max"],
                                 kinematic_position_frac=res.metrics["errors"]["kinematic"]["position_frac"],
                                 energy_residual_frac=res.metrics["energy"]["residual_frac"],
                                 runtime_s=time.perf_counter() - t0, passed=res.passed))
    return dict(cases=names, timesteps=dts, timeconsts=tcs, shipped=dict(timestep=shipped[0],
                timeconst=shipped[1]), rows=rows)


def _subsample(r, stride):
    if stride == 1:
        return r
    return dataclasses.replace(r, t=r.t[::stride], s=r.s[:, ::stride], u=r.u[:, ::stride])


# --------------------------------------------------------------------------- the suite
@dataclass
class SuiteResult:
    results: list[CaseResult]
    params: RobotParams
    support: sim.Support
    settings: dict
    convergence: dict | None
    runtime_s: float
    out_dir: Path | None

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.results)


def _shipped_settings(model: mujoco.MjModel) -> dict:
    ids = sim.check_model(model)
    tyre = sim.wheel_geom(model, ids.wheel_bodies[0], "left_wheel", "<model>")
    return dict(timestep=float(model.opt.timestep),
                integrator=mujoco.mjtIntegrator(model.opt.integrator).name,
                cone=mujoco.mjtCone(model.opt.cone).name,
                tyre_solref=[float(x) for x in model.geom_solref[tyre]],
                tyre_solimp=[float(x) for x in model.geom_solimp[tyre][:3]])


def run_suite(*, cases: str | Path | None = None, model_path: str | Path | None = None,
              out_dir: str | Path | None = None, only=None, convergence: bool = False,
              plots: bool = True, progress: Callable[[str], None] | None = None) -> SuiteResult:
    """Run the suite; write report.md, results.json, plots (and convergence.json) to out_dir
    (None: write nothing). Returns the SuiteResult; `.passed` is the verdict."""
    t0 = time.perf_counter()
    say = progress or (lambda s: None)
    suite = load_cases(cases).select(only)
    model_path = sim.DEFAULT_SCENE if model_path is None else Path(model_path)
    model = sim.load_model(model_path)
    p = sim.extract_params(model, source=model_path)
    support = sim.extract_support(model, source=model_path)
    settings = _shipped_settings(model)
    settings.update(model=str(model_path), cases=suite.source, sample_dt=suite.sample_dt,
                    mujoco=mujoco.__version__, numpy=np.__version__,
                    python=platform.python_version(), machine=platform.machine(),
                    cpu_count=__import__("os").cpu_count())
    results = []
    for case in suite.cases:
        r = run_case(case, model, p, support, sample_dt=suite.sample_dt)
        say(f"{case.name:10s} {'pass' if r.passed else 'FAIL'}  {r.runtime_s:5.1f} s"
            + ("" if r.passed else "  " + "; ".join(r.misses)))
        results.append(r)
    conv = None
    out = None if out_dir is None else Path(out_dir)
    if convergence:
        say("convergence study ...")
        tc0 = time.perf_counter()
        conv = convergence_study(suite, model_path, p, support,
                                 (settings["timestep"], settings["tyre_solref"][0]))
        conv["runtime_s"] = time.perf_counter() - tc0
        conv["date"] = time.strftime("%Y-%m-%d %H:%M")
    elif out is not None and (out / "convergence.json").is_file():
        try:
            conv = json.loads((out / "convergence.json").read_text())
            conv["stale"] = True
        except (OSError, json.JSONDecodeError):
            conv = None
    res = SuiteResult(results=results, params=p, support=support, settings=settings,
                      convergence=conv, runtime_s=time.perf_counter() - t0, out_dir=out)
    if out is not None:
        from beaconbot.studies import validate_report
        validate_report.write(res, out, plots=plots, convergence_fresh=convergence)
    res.runtime_s = time.perf_counter() - t0
    return res


def results_json(res: SuiteResult) -> dict:
    """The machine-readable results (what results.json holds)."""
    def case_json(r: CaseResult):
        c = r.case
        return dict(name=c.name, description=c.description, profile=c.profile,
                    params=c.params, duration=c.duration, expect=c.expect,
                    tolerance=dataclasses.asdict(c.tolerance),
                    tolerance_kinematic=dataclasses.asdict(c.tolerance_kinematic),
                    passed=r.passed, misses=r.misses, runtime_s=r.runtime_s, **r.metrics)
    return dict(passed=res.passed, runtime_s=res.runtime_s, settings=res.settings,
                params=dataclasses.asdict(res.params), support=dataclasses.asdict(res.support),
                cases=[case_json(r) for r in res.results],
                summary=summary(res))


def summary(res: SuiteResult) -> dict:
    """Worst errors over the no-slip cases, per model."""
    ok = [r for r in res.results if r.case.expect == "no-slip"]
    out = {}
    for m in MODELS:
        out[m] = {k: max((r.metrics["errors"][m].get(k, 0.0) for r in ok), default=None)
                  for k in ("position_frac", "position_max", "heading_max_deg", "v_frac",
                            "omega_frac", "current_frac")}
    out["lateral_slip_max"] = max((r.metrics["slip"]["lateral_max"] for r in ok), default=None)
    out["energy_residual_frac_max"] = max((abs(r.metrics["energy"]["residual_frac"]) for r in ok),
                                          default=None)
    out["traction_max_use"] = max((r.metrics["traction"]["max_use"] for r in ok), default=None)
    out["failed"] = [r.case.name for r in res.results if not r.passed]
    return out
