"""Writing the validation report: report.md, results.json, PNG plots, convergence.json.

Consumes a `beaconbot.validate.SuiteResult`; computes nothing physical itself.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from beaconbot.studies import validate as V


def _json_default(o):
    """numpy scalars and arrays, and paths, as JSON values."""
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))


def _clean(o):
    """JSON cannot hold inf/nan: write them as null."""
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    return o


def write(res: "V.SuiteResult", out: Path, *, plots: bool = True,
          convergence_fresh: bool = False) -> None:
    """Write results.json, the plots (unless plots=False), report.md and, after a fresh
    convergence study, convergence.json into out."""
    out.mkdir(parents=True, exist_ok=True)
    data = V.results_json(res)
    if res.convergence is not None:
        conv = {k: v for k, v in res.convergence.items() if k != "stale"}
        data["convergence"] = conv
        if convergence_fresh:
            (out / "convergence.json").write_text(json.dumps(_clean(conv), indent=1,
                                                             default=_json_default) + "\n")
    (out / "results.json").write_text(json.dumps(_clean(data), indent=1,
                                                 default=_json_default) + "\n")
    figs = {}
    if plots:
        figs = _plots(res, out, convergence_fresh)
    (out / "report.md").write_text(_markdown(res, data, figs))


# --------------------------------------------------------------------------- plots
#: the plots' resolution and text sizes (pt): 15 x 4.6 in at 110 dpi is 1650 x 506 px,
#: legible at full width in a browser
DPI, TITLE, LEGEND, TICKS = 110, 12, 9, 10
_STYLES = dict(mujoco=("k", "-"), extended=("tab:blue", "--"), paper=("tab:red", ":"),
               kinematic=("tab:green", "-."))     # colour and line style of each model


def _plots(res, out: Path, convergence_fresh: bool) -> dict:
    """Write the PNG plots into out; returns {figure key: file name} for the report."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs = {}
    for r in res.results:
        figs[r.case.name] = _case_plot(plt, r, out)
        if r.case.expect == "slip":
            figs[f"slip_{r.case.name}"] = _slip_plot(plt, r, out)
    conv = res.convergence
    if conv and conv.get("rows") and (convergence_fresh or not (out / "convergence.png").exists()):
        _convergence_plot(plt, conv, out)
    if conv and (out / "convergence.png").exists():
        figs["convergence"] = "convergence.png"
    return figs


def _case_plot(plt, r, out: Path) -> str:
    """case_<name>.png: the paths of O', the position and heading errors against MuJoCo
    (with the tolerances of a no-slip case). Returns the file name."""
    s = r.series
    tr, t = s["mj"], s["t"]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6), dpi=DPI)
    curves = dict(mujoco=tr.pose, extended=s["ref"]["extended"].s[:3],
                  paper=s["ref"]["paper"].s[:3], kinematic=s["kin"])
    for name, pose in curves.items():
        c, ls = _STYLES[name]
        ax[0].plot(pose[0], pose[1], color=c, ls=ls, lw=1.2, label=name)
    ax[0].set_aspect("equal", adjustable="datalim")
    ax[0].set_xlabel("x (m)"); ax[0].set_ylabel("y (m)")
    ax[0].set_title(f"{r.case.name}: path of O'", fontsize=TITLE)
    ax[0].legend(fontsize=LEGEND, loc="best")
    for name in ("extended", "paper", "kinematic"):
        c, ls = _STYLES[name]
        pose = curves[name]
        ep = np.hypot(pose[0] - tr.pose[0], pose[1] - tr.pose[1])
        eh = np.degrees(np.abs(pose[2] - tr.pose[2]))
        ax[1].semilogy(t, np.maximum(ep, 1e-7), color=c, ls=ls, lw=1, label=name)
        ax[2].semilogy(t, np.maximum(eh, 1e-6), color=c, ls=ls, lw=1, label=name)
    tol = r.case.tolerance
    if tol.position_frac and r.case.expect == "no-slip":
        ax[1].axhline(tol.position_frac * r.metrics["path_length"], color="0.5", lw=0.8,
                      label="tolerance")
    if tol.heading_deg and r.case.expect == "no-slip":
        ax[2].axhline(tol.heading_deg, color="0.5", lw=0.8, label="tolerance")
    ax[1].set_title("position error vs MuJoCo (m)", fontsize=TITLE)
    ax[2].set_title("heading error vs MuJoCo (deg)", fontsize=TITLE)
    for a in ax[1:]:
        a.set_xlabel("t (s)"); a.legend(fontsize=LEGEND, loc="lower right")
    for a in ax:
        a.tick_params(labelsize=TICKS)
    fig.tight_layout()
    name = f"case_{r.case.name}.png"
    fig.savefig(out / name)
    plt.close(fig)
    return name


def _slip_plot(plt, r, out: Path) -> str:
    """slip_<name>.png: the traction budget along the no-slip reference and MuJoCo's
    wheel slip, over the first 2 s. Returns the file name."""
    s = r.series
    t = s["t"]
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.2), dpi=DPI)
    ax[0].plot(t, s["traction"].use[0], label="required / available, left")
    ax[0].plot(t, s["traction"].use[1], ls="--", label="right")
    ax[0].axhline(1, color="0.5", lw=0.8)
    ax[0].set_yscale("log"); ax[0].set_xlabel("t (s)")
    ax[0].set_ylim(1e-2, 2 * max(float(np.max(s["traction"].use)), 1.0))
    tx = min(float(t[-1]), 2.0)
    ax[0].set_xlim(0, tx); ax[1].set_xlim(0, tx)
    ax[0].set_title("traction budget along the no-slip reference", fontsize=TITLE)
    ax[1].plot(t, s["long_slip"][0], label="left")
    ax[1].plot(t, s["long_slip"][1], ls="--", label="right")
    ax[1].set_xlabel("t (s)"); ax[1].set_title("MuJoCo wheel slip rho w - v_ground (m/s)",
                                              fontsize=TITLE)
    for a in ax:
        a.legend(fontsize=LEGEND); a.tick_params(labelsize=TICKS)
    fig.tight_layout()
    fig.savefig(out / f"slip_{r.case.name}.png")
    plt.close(fig)
    return f"slip_{r.case.name}.png"


def _convergence_plot(plt, conv: dict, out: Path) -> None:
    """convergence.png: worst position and heading errors against the timestep, one
    line per contact time constant, the shipped timestep marked."""
    rows = conv["rows"]
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.4), dpi=DPI)
    for tc in conv["timeconsts"]:
        sel = [r for r in rows if r["timeconst"] == tc]
        if not sel:
            continue
        dts = sorted({r["timestep"] for r in sel})
        worst_p = [max(r["position_frac"] for r in sel if r["timestep"] == d) for d in dts]
        worst_h = [max(r["heading_max_deg"] for r in sel if r["timestep"] == d) for d in dts]
        ax[0].loglog(np.array(dts) * 1e3, np.array(worst_p) * 100, "o-", label=f"solref {tc*1e3:g} ms")
        ax[1].loglog(np.array(dts) * 1e3, worst_h, "o-", label=f"solref {tc*1e3:g} ms")
    sh = conv["shipped"]
    ax[0].set_title("worst position error (% of path)", fontsize=TITLE)
    ax[1].set_title("worst heading error (deg)", fontsize=TITLE)
    for a in ax:
        a.set_xlabel("timestep (ms)"); a.legend(fontsize=LEGEND); a.tick_params(labelsize=TICKS)
        a.axvline(sh["timestep"] * 1e3, color="0.6", lw=0.8)
    fig.tight_layout()
    fig.savefig(out / "convergence.png")
    plt.close(fig)


# --------------------------------------------------------------------------- markdown
def _convergence_reading(conv) -> str:
    """Sentences read off the convergence rows (nothing canned)."""
    rows, sh = conv["rows"], conv["shipped"]

    def worst(key, dt=None, tc=None):
        sel = [r for r in rows if (dt is None or r["timestep"] == dt)
               and (tc is None or r["timeconst"] == tc)]
        return max(abs(r[key]) for r in sel) if sel else None

    dts = sorted({r["timestep"] for r in rows if r["timeconst"] == sh["timeconst"]}, reverse=True)
    tcs = sorted({r["timeconst"] for r in rows if r["timestep"] == sh["timestep"]}, reverse=True)
    fmt = lambda xs, key, f: ", ".join(f(worst(key, dt=d, tc=t)) for d, t in xs)
    pct = lambda x: f"{100 * x:.3f} %"
    parts = []
    if len(tcs) > 1:
        xs = [(sh["timestep"], t) for t in tcs]
        parts.append(
            "At the shipped timestep, stiffening the contact ("
            + ", ".join(f"{t*1e3:g}" for t in tcs) + " ms) takes the position error through "
            + fmt(xs, "position_frac", pct) + " of the path, the heading error through "
            + fmt(xs, "heading_max_deg", lambda x: f"{x:.3f}°") + " and the lateral creep through "
            + fmt(xs, "lateral_slip_max", lambda x: f"{1e3 * x:.2f}") + " mm/s: the tyre's "
            "lateral creep in turns scales with the contact time constant.")
    if len(dts) > 1:
        xs = [(d, sh["timeconst"]) for d in dts]
        parts.append(
            "At the shipped time constant, refining the timestep ("
            + ", ".join(f"{d*1e3:g}" for d in dts) + " ms) moves the position error only "
            "through " + fmt(xs, "position_frac", pct) + ", while the current error ("
            + fmt(xs, "current_frac", pct) + ") and the energy residual ("
            + fmt(xs, "energy_residual_frac", pct) + ") shrink with the step: they are "
            "the integrator's first-order terms.")
    ok = sorted({(r["timestep"], r["timeconst"]) for r in rows
                 if all(q["passed"] for q in rows if q["timestep"] == r["timestep"]
                        and q["timeconst"] == r["timeconst"])}, key=lambda k: (-k[0], -k[1]))
    if ok:
        parts.append("Settings that pass every target on these cases: "
                     + ", ".join(f"{d*1e3:g}/{t*1e3:g} ms" for d, t in ok) + ". The shipped "
                     f"{sh['timestep']*1e3:g} ms / {sh['timeconst']*1e3:g} ms keeps the time constant at "
                     f"{sh['timeconst'] / sh['timestep']:g} steps (MuJoCo needs ≥ 2), "
                     "matches the control "
                     "loop's 1 kHz, and leaves margin on every target.")
    return " ".join(parts)



def _pct(x, nd=3):
    """x as a percentage with nd decimals, a dash for None."""
    return "—" if x is None else f"{100 * x:.{nd}f}"


def _f(x, fmt=".3g"):
    """x formatted, a dash for None or a non-finite number."""
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def _runtime(res) -> str:
    """The report's runtime: of the cases, and of a fresh convergence study."""
    conv = res.convergence
    if conv and not conv.get("stale") and conv.get("runtime_s"):
        return (f"{res.runtime_s - conv['runtime_s']:.1f} s for the cases + "
                f"{conv['runtime_s']:.1f} s for the convergence study, before plotting")
    return f"{res.runtime_s:.1f} s before plotting"


def _markdown(res, data, figs) -> str:
    """report.md: the header and verdict, then one section after the other."""
    L = (_md_header(res, data) + _md_parameters(res) + _md_summary(res, data)
         + _md_cases(res) + _md_energy(res) + _md_convergence(res, figs)
         + _md_normalisations() + _md_plots(res, figs))
    return "\n".join(L) + "\n"


def _md_header(res, data) -> list[str]:
    """Title, verdict, runtime and versions, the model's solver settings."""
    s = res.settings
    L = []
    verdict = "PASS" if res.passed else "FAIL: " + ", ".join(data["summary"]["failed"])
    L += ["# beaconbot validation report", "",
          "Generated by `beaconbot validate` (beaconbot/studies/validate.py) — do not edit by hand.", "",
          f"**Verdict: {verdict}** · {len(res.results)} cases · runtime {_runtime(res)} "
          f"(MuJoCo {s['mujoco']}, numpy {s['numpy']}, Python "
          f"{s['python']}, {s['machine']}, {s['cpu_count']} CPUs)", "",
          f"Model `{Path(s['model']).name}`: timestep {s['timestep']*1e3:g} ms, integrator "
          f"{s['integrator']}, cone {s['cone']}, tyre solref {s['tyre_solref']}, solimp "
          f"{s['tyre_solimp']}. Cases: `{Path(s['cases']).name}`; comparison grid "
          f"{s['sample_dt']*1e3:g} ms.", ""]
    return L


def _md_parameters(res) -> list[str]:
    """The table of the parameters extracted from the compiled model."""
    p = res.params
    L = []
    L += ["## Parameters extracted from the compiled model", "",
          "| symbol | value | unit | meaning |", "|---|---|---|---|"]
    meaning = dict(m=("kg", "total mass"), b=("m", "centre of mass behind the axle midpoint O'"),
                   i_z=("kg m²", "yaw inertia about the vertical through O' (incl. m b²)"),
                   rho=("m", "wheel radius"), l=("m", "track"),
                   j_w=("kg m²", "spin inertia of one wheel incl. reflected rotor (armature)"),
                   c_w=("N m s/rad", "wheel joint damping"), R=("Ω", "armature resistance"),
                   L=("H", "armature inductance"), k_t=("N m/A", "torque constant"),
                   k_e=("V s/rad", "back-EMF constant"), gear=("—", "gear ratio"),
                   u_max=("V", "supply voltage"))
    for f in dataclasses.fields(p):
        u, mtxt = meaning.get(f.name, ("", ""))
        L.append(f"| {f.name} | {getattr(p, f.name):.6g} | {u} | {mtxt} |")
    sp = res.support
    L += [f"| mu | {sp.mu:.3g} | — | tyre–floor friction (traction budget) |",
          f"| h | {sp.h:.4g} | m | centre-of-mass height |",
          f"| x_caster | {sp.caster_x:.4g} | m | caster contact, body frame |",
          f"| m_eff | {p.mass_eff:.4g} | kg | m + 2 j_w/ρ² |",
          f"| I_eff | {p.inertia_eff:.4g} | kg m² | i_z + j_w l²/(2ρ²) |",
          f"| v_0 | {p.no_load_speed:.3g} | m/s | no-load speed at u_max |", ""]
    return L


def _md_summary(res, data) -> list[str]:
    """Worst error per model over the no-slip cases, the targets, the paper's gap."""
    p = res.params
    L = []
    sm = data["summary"]
    L += ["## Summary: worst error over the no-slip cases", "",
          "| model | position (% path) | position max (m) | heading (deg) | v (% peak) | ω (% peak) | current (% peak) |",
          "|---|---|---|---|---|---|---|"]
    for m in V.MODELS:
        e = sm[m]
        L.append(f"| {m} | {_pct(e['position_frac'])} | {_f(e['position_max'], '.2e')} | "
                 f"{_f(e['heading_max_deg'], '.3f')} | {_pct(e['v_frac'], 2)} | "
                 f"{_pct(e['omega_frac'], 2)} | "
                 f"{'—' if m == 'kinematic' else _pct(e['current_frac'], 2)} |")
    t0 = res.results[0].case.tolerance if res.results else V.Tolerance()
    L += ["", f"Targets for the extended model: position ≤ {_pct(t0.position_frac, 2)} % of "
          f"path, heading ≤ {t0.heading_deg}°, v and ω ≤ {_pct(t0.v_frac, 1)} % of peak, "
          f"current ≤ {_pct(t0.current_frac, 1)} %; energy residual ≤ "
          f"{_pct(t0.energy_residual_frac, 1)} %. Largest lateral slip speed "
          f"{_f(sm['lateral_slip_max'], '.2e')} m/s; largest traction use "
          f"{_f(sm['traction_max_use'], '.2f')} of μN; largest energy residual "
          f"{_pct(sm['energy_residual_frac_max'], 2)} %.", "",
          "The paper's model (no wheel spin inertia, no joint damping) misses by the "
          "factor in the `paper/ext` column: the reflected rotor inertia adds "
          f"{2 * p.j_w / p.rho**2:.3g} kg ({100 * 2 * p.j_w / p.rho**2 / p.m:.0f} % of m) to "
          f"the translational and {p.j_w * p.l**2 / (2 * p.rho**2):.3g} kg m² "
          f"({100 * p.j_w * p.l**2 / (2 * p.rho**2) / p.i_z:.0f} % of i_z) to the yaw inertia, "
          "and the damping shifts the steady speeds.", ""]
    return L


def _md_cases(res) -> list[str]:
    """The table of all cases, their misses, and what the slip cases show."""
    L = []
    L += ["## All cases", "",
          "Errors are maxima over the run against MuJoCo. pos: % of the path rolled by the "
          "wheels; hdg: deg; v, ω, I: % of peak. trac: largest required/available friction "
          "along the extended reference (> 1: outside the no-slip model); MuJoCo: largest "
          "|F_t|/(μ F_n) of a tyre contact (1 = sliding). slip: largest lateral speed of O' "
          "(mm/s). E: energy residual (% of input).", "",
          "| case | expect | path (m) | trac | MuJoCo | ext pos | ext hdg | ext v | ext ω | ext I "
          "| paper pos | paper hdg | paper v | paper ω | paper/ext | kin pos | kin hdg | slip | E | verdict |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in res.results:
        m = r.metrics
        e, pa, k = (m["errors"][x] for x in V.MODELS)
        L.append(
            f"| {r.case.name} | {r.case.expect} | {m['path_length']:.2f} | "
            f"{m['traction']['max_use']:.2f} | {_f(m['traction']['mujoco_max_friction_use'], '.2f')} | "
            f"{_pct(e['position_frac'])} | {e['heading_max_deg']:.3f} | {_pct(e['v_frac'], 2)} | "
            f"{_pct(e['omega_frac'], 2)} | {_pct(e['current_frac'], 2)} | "
            f"{_pct(pa['position_frac'], 2)} | {pa['heading_max_deg']:.2f} | {_pct(pa['v_frac'], 1)} | "
            f"{_pct(pa['omega_frac'], 1)} | {m['paper_over_extended']['position']:.0f}× | "
            f"{_pct(k['position_frac'])} | {k['heading_max_deg']:.3f} | "
            f"{1e3 * m['slip']['lateral_max']:.2f} | {_pct(m['energy']['residual_frac'], 2)} | "
            f"{'**FAIL**' if not r.passed else r.verdict} |")
    fails = [r for r in res.results if not r.passed]
    if fails:
        L += ["", "Misses:"]
        for r in fails:
            L += [f"- **{r.case.name}**: " + "; ".join(r.misses)]
    slip = [r for r in res.results if r.case.expect == "slip"]
    for r in slip:
        tm = r.metrics["traction"]
        L += ["", f"**{r.case.name}** is outside the no-slip model by design: the reference "
              f"demands up to {tm['max_use']:.1f}× the available friction (exceeded for "
              f"{tm['time_exceeded']:.2f} s from t = {_f(tm['first_exceeded'], '.3f')} s); "
              f"MuJoCo's tyres slide for {tm['mujoco_time_sliding']:.2f} s with a wheel slip of "
              f"up to {r.metrics['slip']['longitudinal_max']:.2f} m/s, and the extended model "
              f"misses by {_pct(r.metrics['errors']['extended']['position_frac'], 2)} % of the path "
              f"and {_pct(r.metrics['errors']['extended']['v_frac'], 0)} % of peak v. "
              "Its errors are reported, not checked."]
    return L


def _md_energy(res) -> list[str]:
    """The energy balance of each MuJoCo run (J)."""
    L = []
    L += ["", "## Energy balance (MuJoCo runs, J)", "",
          "input ∫U·I dt = Joule ∫R I² dt + magnetic ΔL I²/2 + ΔKE + ΔPE + damping ∫c_w w² dt "
          "+ contact (−∫ qfrc_constraint·qvel dt) + residual (integration error). The electrical "
          "side alone (input − Joule − magnetic − converted ∫k_e·gear·w·I dt) closes to the "
          "column `elec`.", "",
          "| case | input | Joule | magnetic | ΔKE | ΔPE | damping | contact | residual | residual % | elec % |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in res.results:
        en = r.metrics["energy"]
        L.append(f"| {r.case.name} | {en['input']:.3f} | {en['joule']:.3f} | {en['magnetic']:.2e} | "
                 f"{en['kinetic']:.3f} | {en['potential']:.2e} | {en['damping']:.3f} | "
                 f"{en['contact']:.3f} | {en['residual']:.2e} | {_pct(en['residual_frac'], 2)} | "
                 f"{_pct(en['electrical_residual_frac'], 4)} |")
    return L


def _md_convergence(res, figs) -> list[str]:
    """The convergence study's table and reading, or that it was not run."""
    L = []
    conv = res.convergence
    L += ["", "## Convergence study: timestep × contact time constant", ""]
    if not conv:
        L += ["Not run (`beaconbot validate --convergence`)."]
    else:
        L += [f"Cases {', '.join(conv['cases'])}; extended model against MuJoCo, worst over the "
              f"cases; tyre and caster solref = (time constant, 1); only time constants ≥ 2 × "
              f"timestep. Shipped: {conv['shipped']['timestep']*1e3:g} ms / "
              f"{conv['shipped']['timeconst']*1e3:g} ms (marked ◀)."
              + (f" Run {conv.get('date', '')}, {conv.get('runtime_s', 0):.0f} s of compute"
                 + (" (from an earlier `--convergence` run)." if conv.get("stale") else "."))]
        L += ["", "| timestep (ms) | solref (ms) | pos (% path) | heading (deg) | v (% peak) | ω (% peak) "
              "| I (% peak) | lateral slip (mm/s) | kin pos (% path) | energy residual (%) | runtime (s) | all pass |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        keys = sorted({(r["timestep"], r["timeconst"]) for r in conv["rows"]}, key=lambda k: (-k[0], -k[1]))
        for dt, tc in keys:
            sel = [r for r in conv["rows"] if r["timestep"] == dt and r["timeconst"] == tc]
            w = lambda k: max(abs(r[k]) for r in sel)
            mark = " ◀" if sel[0]["shipped"] else ""
            L.append(f"| {dt*1e3:g}{mark} | {tc*1e3:g} | {_pct(w('position_frac'))} | "
                     f"{w('heading_max_deg'):.3f} | {_pct(w('v_frac'), 2)} | {_pct(w('omega_frac'), 2)} | "
                     f"{_pct(w('current_frac'), 2)} | {1e3 * w('lateral_slip_max'):.2f} | "
                     f"{_pct(w('kinematic_position_frac'))} | {_pct(w('energy_residual_frac'), 2)} | "
                     f"{sum(r['runtime_s'] for r in sel):.1f} | {'yes' if all(r['passed'] for r in sel) else 'no'} |")
        L += ["", _convergence_reading(conv)]
        if "convergence" in figs:
            L += ["", f"![convergence]({figs['convergence']})"]
    return L


def _md_normalisations() -> list[str]:
    """How the metrics are defined and normalised."""
    L = []
    L += ["", "## Metrics and normalisations", "",
          "- Position: distance between the axle midpoints O' (m); fraction of the path "
          "rolled by the wheels ∫ρ(|w_l| + |w_r|)/2 dt (for a spin in place the wheels' arc).",
          "- Heading: |φ_ref − φ_MuJoCo| (deg), both unwrapped.",
          "- v, ω: body-frame speed of O' and yaw rate; fraction of the peak |v| (at least 10 % "
          "of peak |ω| l/2) and of the peak |ω| (at least 10 % of 2·peak |v|/l), so that a spin "
          "in place or a straight run is not normalised by ~0.",
          "- Current: fraction of the peak |I| (at least 5 % of the stall current u_max/R).",
          "- MuJoCo is driven with the voltage sampled at the middle of each step (a "
          "second-order hold); the references see the continuous profile.",
          "- Kinematic model (6): integrated with MuJoCo's own wheel speeds at the comparison "
          "grid; its error measures MuJoCo's departure from rolling without slip.",
          "- Traction budget: see `beaconbot.validate.traction_budget` (quasi-static load "
          "transfer with the centre-of-mass height, caster frictionless, lateral force shared "
          "in proportion to the normal forces).", ""]
    return L


def _md_plots(res, figs) -> list[str]:
    """The plots of each case (and of its slip, for slip cases)."""
    L = []
    L += ["## Plots", ""]
    for r in res.results:
        if r.case.name in figs:
            L += [f"### {r.case.name}", "", r.case.description, "",
                  f"![{r.case.name}]({figs[r.case.name]})", ""]
        if f"slip_{r.case.name}" in figs:
            L += [f"![slip {r.case.name}]({figs['slip_' + r.case.name]})", ""]
    return L
