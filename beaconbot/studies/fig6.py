"""Fig. 6 of the paper reproduced, and how its convergence time depends on sigma, d, range.

    python -m beaconbot.fig6 [SCENARIO] --out docs/

writes fig6.png (one run: estimated x', y' of every filter against the truth, and the
500-run RMSE against the CRLB), fig6-sweep.png and fig6-sweep.json (convergence time of
the modified-polar EKF's Monte Carlo RMSE, of the paper filter's, and of the CRLB, against
bearing noise sigma, camera offset d and beacon range; one parameter varied at a time).
Convergence: the first time after which the RMSE stays below 5% of the true range.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from beaconbot.config.load import load_scenario
from beaconbot.config.schema import Scenario
from beaconbot.geometry import CameraGeometry
from beaconbot.studies.kinematic import run_estimate_scenario
from beaconbot.studies.montecarlo import headline, run_montecarlo, statistics

SWEEP = {
    "noise_deg": [0.1, 0.2, 0.3, 0.5, 0.75, 1.0],
    "offset_d": [0.05, 0.1, 0.15, 0.2, 0.3, 0.4],
    "range_m": [0.6, 0.9, 1.3, 1.8, 2.4, 3.0],
}


def _with(sc: Scenario, key: str, value: float) -> Scenario:
    if key == "noise_deg":
        return replace(sc, camera=replace(sc.camera, noise_deg=value))
    if key == "offset_d":
        return replace(sc, camera=replace(sc.camera, offset_d=value))
    if key == "range_m":  # along the same line from the axle midpoint
        b = sc.beacons[0]
        r0 = math.hypot(*b.pos)
        pos = (b.pos[0] * value / r0, b.pos[1] * value / r0)
        return replace(sc, beacons=(replace(b, pos=pos),) + sc.beacons[1:])
    raise KeyError(key)


def convergence_sweep(sc: Scenario, runs: int = 200, duration: float = 10.0) -> dict:
    """{parameter: [{value, mpekf_s, paper_s, crlb_s, ...}]} with times in s (None: not
    converged within `duration`)."""
    base = replace(sc, duration=duration)
    out = {}
    for key, values in SWEEP.items():
        rows = []
        for v in values:
            s = _with(base, key, v)
            res = run_montecarlo(s, runs, filters=("paper", "mpekf"))
            h = headline(res, statistics(res))
            rows.append(dict(value=v, mpekf_s=h["mpekf"]["convergence_time_s"],
                             paper_s=h["paper"]["convergence_time_s"],
                             crlb_s=h["_crlb"]["convergence_time_s"],
                             mpekf_rmse_over_crlb=h["mpekf"]["final_rmse_over_crlb"],
                             paper_range_bias_m=h["paper"]["final_range_bias_m"]))
        out[key] = rows
    return out


def plot_fig6(sc: Scenario, path: Path, runs: int = 500, seed: int | None = None) -> dict:
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with tempfile.TemporaryDirectory() as tmp:
        summary = run_estimate_scenario(sc, tmp, seed)
        with open(Path(tmp) / "estimates.csv") as fh:
            rows = list(csv.DictReader(fh))
    res = run_montecarlo(sc, runs)
    stats = statistics(res)
    fig, ax = plt.subplots(3, 1, figsize=(6.4, 7.2), sharex=True)
    for name in sc.estimate.filters:
        r = [x for x in rows if x["filter"] == name]
        t = [float(x["t"]) for x in r]
        ax[0].plot(t, [float(x["x"]) for x in r], label=name)
        ax[1].plot(t, [float(x["y"]) for x in r], label=name)
        s = [x for x in stats if x["filter"] == name]
        ax[2].semilogy([x["t"] for x in s], [x["rmse"] for x in s], label=name)
    t = [float(x["t"]) for x in rows if x["filter"] == sc.estimate.filters[0]]
    xt = [float(x["x_true"]) for x in rows if x["filter"] == sc.estimate.filters[0]]
    yt = [float(x["y_true"]) for x in rows if x["filter"] == sc.estimate.filters[0]]
    ax[0].plot(t, xt, "k--", label="truth")
    ax[1].plot(t, yt, "k--", label="truth")
    s = [x for x in stats if x["filter"] == sc.estimate.filters[0]]
    ax[2].semilogy([x["t"] for x in s], [x["crlb"] for x in s], "k--", label="CRLB")
    rng = float(CameraGeometry(sc.camera.offset_d).camera_range(res.truth[-1, 0]))
    ax[2].axhline(0.05 * rng, color="0.5", lw=0.8, ls=":", label="5% of range")
    ax[0].set_ylabel("x' (m)")
    ax[1].set_ylabel("y' (m)")
    ax[2].set_ylabel(f"RMSE, {runs} runs (m)")
    ax[2].set_xlabel("t (s)")
    b = sc.beacons[0].pos
    ax[0].set_title(f"Fig. 6: omega=cos 3.5t, 5 Hz, sigma={sc.camera.noise_deg} deg, "
                    f"d={sc.camera.offset_d} m, beacon ({b[0]}, {b[1]})", fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)
    return dict(episode=summary, montecarlo=headline(res, stats))


def plot_sweep(sweep: dict, base: Scenario, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = {"noise_deg": "bearing noise sigma (deg)", "offset_d": "camera offset d (m)",
              "range_m": "beacon range from the axle (m)"}
    base_val = {"noise_deg": base.camera.noise_deg, "offset_d": base.camera.offset_d,
                "range_m": math.hypot(*base.beacons[0].pos)}
    fig, ax = plt.subplots(1, 3, figsize=(9.6, 3.2), sharey=True)
    for a, (key, rows) in zip(ax, sweep.items()):
        x = [r["value"] for r in rows]
        for col, style, lab in (("crlb_s", "k--", "CRLB"), ("mpekf_s", "o-", "mpekf"),
                                ("paper_s", "s-", "paper")):
            y = [np.nan if r[col] is None else r[col] for r in rows]
            a.plot(x, y, style, label=lab, ms=4)
        a.axvline(base_val[key], color="0.6", lw=0.8, ls=":")
        a.axhspan(3.5, 4.0, color="0.9")
        a.set_xlabel(labels[key], fontsize=8)
        a.grid(alpha=0.3)
    ax[0].set_ylabel("convergence time (s)\n(RMSE < 5% of range)", fontsize=8)
    ax[0].legend(fontsize=7)
    fig.suptitle("Fig. 6 spin: convergence time (missing points: not within 10 s)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m beaconbot.fig6", description=__doc__)
    p.add_argument("scenario", nargs="?", default="scenarios/fig6-spin.toml")
    p.add_argument("--out", default="docs")
    p.add_argument("--runs", type=int, default=500)
    args = p.parse_args(argv)
    sc = load_scenario(args.scenario)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig6 = plot_fig6(sc, out / "fig6.png", runs=args.runs)
    sweep = convergence_sweep(sc, runs=min(args.runs, 200))
    plot_sweep(sweep, sc, out / "fig6-sweep.png")
    (out / "fig6-sweep.json").write_text(json.dumps(dict(fig6=fig6["montecarlo"], sweep=sweep),
                                                    indent=1) + "\n")
    print(json.dumps(sweep, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
