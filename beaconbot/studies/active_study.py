"""Evidence for docs/active-sensing.md: time to 5%-of-range accuracy with the planned motion
against the paper's spin and against driving straight at the beacon.

All motions share the Fig. 6 setting (sigma 0.3 deg, d 0.2 m, 5 Hz, beacon 1.30 m from the
axle, 16.5 deg left, prior 0.3 m / 3 deg), the same limits (control.ControlConfig:
0.7 m/s, 4 rad/s, 1.5 m/s^2, 12 rad/s^2), the same seeds and the same filter (`mpekf`, the
one that drives the robot). Motions:

- spin: the paper's omega = cos 3.5 t, v = 0 (scenarios/fig6-spin.toml);
- straight at the beacon: start heading turned to face the beacon, accelerate at the limit
  to v_max, brake at the limit to stop `safe_distance` (0.3 m) from it;
- straight ahead: the paper's start heading, omega = 0, same speed profile over the same
  distance (the beacon drifts across the view: some parallax);
- active: the planner (scenarios/fig6-active.toml).

Convergence of one run: the first frame time after which its position error stays below
5% of the TRUE camera-to-beacon range at that time (the robot moves, so the range does);
never within the duration counts as infinite. Medians over the runs; the RMSE rule of
docs/estimation.md (RMSE over runs below 5% of the mean range) and a fixed threshold (5%
of the initial range, 7.5 cm) are reported too.

Run: python -m beaconbot.active_study --out docs [--runs 200]
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from beaconbot.io.files import atomic_write_text, strict_json
from beaconbot.config.load import load_scenario
from beaconbot.config.paths import ROOT as PROJECT_ROOT
from beaconbot.geometry import CameraGeometry
from beaconbot.onboard.active.planner import ActiveConfig, Limits
from beaconbot.studies.montecarlo import KinematicMotion, run_montecarlo

ROOT = PROJECT_ROOT
FILTER = "mpekf"


def straight_motion(sc, lim: Limits, distance: float) -> KinematicMotion:
    """Drive straight (omega = 0) from sc.robot.start: accelerate at accel_max to v_max,
    brake at accel_max so as to stop after `distance` m; v per substep on the scenario grid."""
    period = 1.0 / sc.camera.rate_hz
    K = int(math.floor(sc.duration * sc.camera.rate_hz + 1e-9)) + 1
    n_sub = max(1, int(math.ceil(period / sc.estimate.substep_s - 1e-9)))
    dt = period / n_sub
    S = (K - 1) * n_sub
    v = np.zeros(S)
    x, vel = 0.0, 0.0
    for j in range(S):
        rest = max(0.0, distance - x)
        # the fastest speed from which braking at accel_max still stops within `rest`
        # (over one more substep): v dt + v^2 / (2a) <= rest
        a = lim.accel_max
        v_brake = max(0.0, -a * dt + math.sqrt((a * dt) ** 2 + 2.0 * a * rest))
        vel = min(vel + a * dt, lim.v_max, v_brake)
        v[j] = vel
        x += vel * dt
    t = np.arange(S + 1) * dt
    x0, y0, h = sc.robot.start
    s = np.concatenate([[0.0], np.cumsum(v * dt)])
    pose = np.stack([x0 + s * math.cos(h), y0 + s * math.sin(h), np.full_like(s, h)], -1)
    return KinematicMotion(t=t, v=v, omega=np.zeros(S), dt=np.full(S, dt), pose=pose,
                           frame_idx=np.arange(K) * n_sub)


def per_run_convergence(times, rel_err, frac=0.05) -> np.ndarray:
    """rel_err (N, K) -> (N,) first time after which rel_err < frac to the end; inf never."""
    above = ~(rel_err < frac)
    K = rel_err.shape[1]
    last = np.where(above.any(1), K - 1 - np.argmax(above[:, ::-1], 1), -1)
    out = np.full(len(rel_err), np.inf)
    ok = last < K - 1
    out[ok] = np.asarray(times)[last[ok] + 1]
    return out


def analyse(res, name=FILTER) -> dict:
    cam = CameraGeometry(res.scenario.camera.offset_d, res.scenario.camera.fov_deg)
    truth = np.broadcast_to(res.truth_n, res.means[name].shape)[:, :, 0]  # (N, K, 2)
    err = np.linalg.norm(res.means[name][:, :, 0] - truth, axis=-1)  # (N, K)
    rng = cam.camera_range(truth)  # (N, K)
    rel = err / rng
    bound = np.sqrt(np.trace(res.crlb_cov[:, :, 0], axis1=-2, axis2=-1)) / rng
    t = res.times
    conv = per_run_convergence(t, rel)
    conv_fixed = per_run_convergence(t, err / rng[:, :1])
    conv_crlb = per_run_convergence(t, bound)
    rmse_rel = np.sqrt(np.mean(err ** 2, 0)) / np.mean(rng, 0)
    above = np.nonzero(~(rmse_rel < 0.05))[0]
    t_rmse = (float(t[0]) if len(above) == 0 else
              None if above[-1] == len(t) - 1 else float(t[above[-1] + 1]))

    def med(x):
        with np.errstate(invalid="ignore"):
            m = float(np.median(x))
        return None if not np.isfinite(m) else m

    return dict(
        median_s=med(conv), q25_s=_pct(conv, 25), q75_s=_pct(conv, 75),
        converged_fraction=float(np.mean(np.isfinite(conv))),
        median_fixed_threshold_s=med(conv_fixed), median_crlb_s=med(conv_crlb),
        rmse_rule_s=t_rmse,
        final_rel_err_median=float(np.median(rel[:, -1])),
        final_range_median_m=float(np.median(rng[:, -1])),
        path_length_median_m=None,
        _rel=rel, _conv=conv,
    )


def _pct(x, q):
    """Percentile that treats inf (never converged) as larger than everything."""
    x = np.sort(x)
    v = x[min(len(x) - 1, int(math.ceil(q / 100.0 * len(x))) - 1)]
    return None if not np.isfinite(v) else float(v)


def path_length(res) -> np.ndarray:
    pose = res.motion.pose
    p = pose if pose.ndim == 3 else pose[None]
    return np.sum(np.hypot(np.diff(p[..., 0], axis=-1), np.diff(p[..., 1], axis=-1)), -1)


def run_study(runs: int = 200, seed: int = 1, duration: float = 8.0, config: ActiveConfig | None = None):
    spin = load_scenario(ROOT / "scenarios" / "fig6-spin.toml")
    spin = replace(spin, duration=duration, estimate=replace(spin.estimate, filters=(FILTER,)))
    active = load_scenario(ROOT / "scenarios" / "fig6-active.toml")
    active = replace(active, duration=duration, estimate=replace(active.estimate, filters=(FILTER,)))
    cfg = config or ActiveConfig()
    lim = Limits.from_control(spin.control)
    bx, by = spin.beacons[0].pos
    dist = math.hypot(bx, by) - cfg.safe_distance
    at = replace(spin, robot=replace(spin.robot, start=(0.0, 0.0, math.atan2(by, bx))))
    results, timing = {}, {}
    cases = [
        ("spin (paper, omega = cos 3.5t)", spin, None),
        ("straight at the beacon", at, straight_motion(at, lim, dist)),
        ("straight ahead (omega = 0)", spin, straight_motion(spin, lim, dist)),
        ("active (D-optimal planner)", active, None),
    ]
    for label, sc, motion in cases:
        t0 = time.perf_counter()
        res = run_montecarlo(sc, runs, seed=seed, motion=motion, active=cfg)
        timing[label] = time.perf_counter() - t0
        results[label] = (res, analyse(res))
        results[label][1]["path_length_median_m"] = float(np.median(path_length(res)))
    return results, timing


def horizon_sweep(runs: int = 200, seed: int = 1, duration: float = 8.0,
                  horizons=(0.4, 0.6, 1.0, 1.6, 2.0)) -> list[dict]:
    """The planner's median convergence time against its horizon (other settings default)."""
    sc = load_scenario(ROOT / "scenarios" / "fig6-active.toml")
    sc = replace(sc, duration=duration, estimate=replace(sc.estimate, filters=(FILTER,)))
    rows = []
    for h in horizons:
        t0 = time.perf_counter()
        res = run_montecarlo(sc, runs, seed=seed, active=ActiveConfig(horizon_s=h))
        a = analyse(res)
        rows.append(dict(horizon_s=h, median_s=a["median_s"], q25_s=a["q25_s"], q75_s=a["q75_s"],
                         converged_fraction=a["converged_fraction"], rmse_rule_s=a["rmse_rule_s"],
                         path_length_median_m=float(np.median(path_length(res))),
                         elapsed_s=time.perf_counter() - t0))
    return rows


def plot(results, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for label, (res, a) in results.items():
        rel = a["_rel"]
        t = res.times
        line, = ax[0].semilogy(t, np.median(rel, 0), label=label)
        ax[0].fill_between(t, np.percentile(rel, 25, 0), np.percentile(rel, 75, 0),
                           color=line.get_color(), alpha=0.15)
        c = np.sort(a["_conv"])
        ax[1].step(c, np.arange(1, len(c) + 1) / len(c), where="post", label=label)
    ax[0].axhline(0.05, color="k", ls="--", lw=0.8)
    ax[0].set_xlabel("t (s)")
    ax[0].set_ylabel("error / true range (median, IQR)")
    ax[0].legend(fontsize=7)
    ax[1].set_xlabel("convergence time to 5% of range (s)")
    ax[1].set_ylabel("fraction of runs")
    for x in ax:
        x.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "active-convergence.png", dpi=70)
    plt.close(fig)
    names.append("active-convergence.png")

    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    for label, (res, a) in results.items():
        pose = res.motion.pose
        if pose.ndim == 2:
            ax.plot(pose[:, 0], pose[:, 1], lw=2, label=label)
        else:
            for i in range(min(8, len(pose))):
                ax.plot(pose[i, :, 0], pose[i, :, 1], lw=0.8, color="C3",
                        label=label if i == 0 else None)
    sc = next(iter(results.values()))[0].scenario
    for b in sc.beacons:
        ax.plot(*b.pos, "k*", ms=12)
    ax.plot(0, 0, "ko", ms=5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=7, loc="lower left")
    ax.grid(alpha=0.3)
    ax.set_title("axle paths (active: 8 runs)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "active-paths.png", dpi=70)
    plt.close(fig)
    names.append("active-paths.png")
    return names


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs")
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--duration", type=float, default=8.0)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results, timing = run_study(args.runs, duration=args.duration)
    plot(results, out)
    table = {label: {k: v for k, v in a.items() if not k.startswith("_")}
             for label, (_, a) in results.items()}
    doc = dict(runs=args.runs, duration_s=args.duration, filter=FILTER,
               seeds="run i uses seed 1 + i (same seeds for every motion)",
               rule="per run: first time after which |error| < 5% of the true camera range",
               results=table, elapsed_s=timing)
    doc["horizon_sweep"] = horizon_sweep(args.runs, duration=args.duration)
    atomic_write_text(out / "active-sensing.json", strict_json(doc, indent=2))
    for label, a in table.items():
        print(f"{label:34s} median {a['median_s']}  IQR {a['q25_s']}-{a['q75_s']}  "
              f"conv {a['converged_fraction']:.2f}  rmse-rule {a['rmse_rule_s']}  "
              f"fixed {a['median_fixed_threshold_s']}  crlb {a['median_crlb_s']}  "
              f"path {a['path_length_median_m']:.2f} m  ({timing[label]:.1f} s)")
    for r in doc["horizon_sweep"]:
        print(r)


if __name__ == "__main__":
    main()
