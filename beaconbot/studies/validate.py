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

The suite is split by what each part owns: the case file and the voltage profiles are
`validate_cases`'s, the comparison and the physics checks (traction budget, energy
balance, error metrics) are `validate_metrics`'s, and the report is `validate_report`'s;
this module runs the cases, the convergence study and the suite, and re-exports the
public names of the other two (`from beaconbot.studies import validate` reaches them all).
"""

from __future__ import annotations

import dataclasses
import json
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np

from beaconbot import sim
from beaconbot.config.paths import ROOT as PROJECT_ROOT
from beaconbot.params import RobotParams
from beaconbot.reference import simulate, simulate_kinematic
from beaconbot.reference import body_velocity as kin_body_velocity
from beaconbot.studies.validate_cases import (  # noqa: F401  (re-exported)
    DEFAULT_CASES,
    Case,
    CaseError,
    Suite,
    Tolerance,
    load_cases,
    voltage_profile,
)
from beaconbot.studies.validate_metrics import (  # noqa: F401  (re-exported)
    Traction,
    _check,
    _scales,
    compare,
    energy_balance,
    traction_budget,
)

ROOT = PROJECT_ROOT
#: the committed report (`beaconbot validate --update-report`)
COMMITTED_REPORT = ROOT / "validation" / "report"
DEFAULT_OUT = COMMITTED_REPORT         # run_suite's default, for code that calls it
MODELS = ("extended", "paper", "kinematic")


# --------------------------------------------------------------------------- one case
@dataclass
class CaseResult:
    """One case's metrics (what results.json holds), verdict, misses and plot series."""

    case: Case
    metrics: dict
    passed: bool
    misses: list[str]
    series: dict            # time series for the plots (not written to JSON)
    runtime_s: float

    @property
    def verdict(self) -> str:
        """"pass", "FAIL", or "reported" for a case outside the no-slip model by design
        (`expect = "slip"`): its errors are shown, not checked; only the slip is."""
        if not self.passed:
            return "FAIL"
        return "reported" if self.case.expect == "slip" else "pass"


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
    metrics = _case_metrics(tr, sc, errs, trac, long_slip, energy, dt, sdt)
    misses = _misses(case, errs, trac, energy, metrics)
    series = dict(t=tr.t, mj=tr, ref=refs, kin=kin, traction=trac, long_slip=long_slip)
    return CaseResult(case=case, metrics=metrics, passed=not misses, misses=misses,
                      series=series, runtime_s=time.perf_counter() - t0)


def _case_metrics(tr: sim.Trajectory, sc: dict, errs: dict, trac: Traction, long_slip,
                  energy: dict, dt: float, sdt: float) -> dict:
    """A case's metrics (results.json's keys, in their order): scales, the errors of each
    reference, MuJoCo's slip, the traction budget, the energy balance, the steps (s)."""
    fu = tr.friction_use[np.isfinite(tr.friction_use)]
    return dict(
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


def _misses(case: Case, errs: dict, trac: Traction, energy: dict, metrics: dict) -> list[str]:
    """Why the case fails (empty: it passes). A "slip" case must exceed the traction
    budget; a "no-slip" case must stay within it and within its tolerances."""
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
    return misses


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
    """Every stride-th sample of a reference result (the grid of a coarser timestep)."""
    if stride == 1:
        return r
    return dataclasses.replace(r, t=r.t[::stride], s=r.s[:, ::stride], u=r.u[:, ::stride])


# --------------------------------------------------------------------------- the suite
@dataclass
class SuiteResult:
    """Every case's result, the model's parameters and settings, the convergence study."""
    results: list[CaseResult]
    params: RobotParams
    support: sim.Support
    settings: dict
    convergence: dict | None
    runtime_s: float
    out_dir: Path | None

    @property
    def passed(self) -> bool:
        """The verdict: every case passed."""
        return all(r.passed for r in self.results)


def _shipped_settings(model: mujoco.MjModel) -> dict:
    """The model's timestep, integrator, friction cone and tyre contact parameters."""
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
        say(f"{case.name:10s} {r.verdict:8s}  {r.runtime_s:5.1f} s"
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
        """One case's entry of results.json: the case, its verdict and its metrics."""
        c = r.case
        return dict(name=c.name, description=c.description, profile=c.profile,
                    params=c.params, duration=c.duration, expect=c.expect,
                    tolerance=dataclasses.asdict(c.tolerance),
                    tolerance_kinematic=dataclasses.asdict(c.tolerance_kinematic),
                    passed=r.passed, verdict=r.verdict, misses=r.misses,
                    runtime_s=r.runtime_s, **r.metrics)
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
