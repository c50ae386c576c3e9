"""`beaconbot demo`: the main job of the Quick start, in three steps.

1. The robot's parameters read from the compiled MJCF drive the reference models (the
   extended Appell + motor model and the paper's original) with a smooth voltage profile.
2. The validation suite: MuJoCo against the reference models (`beaconbot validate`).
3. One closed-loop episode (default scenarios/gates.toml) with its rerun recording and an
   offscreen MP4 (`beaconbot run ... --video`).
Everything lands in --out (default out/demo); the last lines say where.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from beaconbot.config.paths import SCENARIOS_DIR
from beaconbot.params import RobotParams


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("demo", help="run the main job (reference models on the shipped robot)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder")
    p.add_argument("--model", type=Path, default=None, help="MJCF scene (default models/scene.xml)")
    p.add_argument("--scenario", type=Path, default=None,
                   help="episode to run and render (default scenarios/gates.toml)")
    p.add_argument("--no-video", action="store_true", help="skip the MP4 (no OpenGL needed)")
    return p


def demo_voltages(t: float) -> tuple[float, float]:
    """Volts (left, right): a 1 s ramp to 8 V, a smooth left turn from 3 to 5 s."""
    base = 8.0 * min(t / 1.0, 1.0)
    turn = 2.0 * np.sin(np.pi * np.clip((t - 3.0) / 2.0, 0.0, 1.0)) ** 2
    return base - turn, base + turn


def reference_demo(p: RobotParams, t_end: float = 8.0) -> dict:
    from beaconbot.reference import simulate
    runs = {name: simulate(p, demo_voltages, t_end, model=name) for name in ("extended", "paper")}
    ext, pap = runs["extended"], runs["paper"]
    gap = np.hypot(ext.x - pap.x, ext.y - pap.y)
    return {"runs": runs, "final_gap_m": float(gap[-1]),
            "path_m": float(np.sum(np.hypot(np.diff(ext.x), np.diff(ext.y))))}


def run(args) -> int:
    from beaconbot.sim.extract import extract_params
    from beaconbot.sim.model import load_model
    model = load_model(args.model)
    p = extract_params(model, source=args.model or "models/scene.xml")
    res = reference_demo(p)
    args.out.mkdir(parents=True, exist_ok=True)
    ext, pap = res["runs"]["extended"], res["runs"]["paper"]
    if not args.quiet:
        print("robot parameters (from the compiled MJCF):")
        for k, v in vars(p).items():
            print(f"  {k:6s} = {v:.6g}")
        print(f"no-load speed at {p.u_max:g} V: {p.no_load_speed:.3f} m/s")
        print(f"{'model':10s} {'x (m)':>8s} {'y (m)':>8s} {'phi (deg)':>10s} {'v (m/s)':>8s}")
        for r in (ext, pap):
            print(f"{r.model:10s} {r.x[-1]:8.3f} {r.y[-1]:8.3f} {np.degrees(r.phi[-1]):10.2f} "
                  f"{r.v[-1]:8.3f}")
        print(f"paper's model (no wheel inertia) ends {res['final_gap_m'] * 100:.1f} cm from the "
              f"extended one after {res['path_m']:.2f} m of path")
    _plot(res, args.out / "reference.png")
    if not args.quiet:
        print(f"plot: {args.out / 'reference.png'}\n")

    # 2. validation suite
    from beaconbot.commands import validate as validate_cmd
    val_out = args.out / "validation"
    rc_val = validate_cmd.run(argparse.Namespace(
        out=val_out, cases=None, model=args.model, case=[], convergence=False,
        no_plots=False, quiet=args.quiet))

    # 3. one rendered episode
    from beaconbot.commands import run as run_cmd
    scenario = args.scenario or (SCENARIOS_DIR / "gates.toml")
    ep_out = args.out / "episode"
    if not args.quiet:
        print(f"\nepisode: {scenario}")
    rc_run = run_cmd.run(argparse.Namespace(
        scenario=scenario, out=ep_out, seed=None, video=not args.no_video, model=args.model,
        quiet=args.quiet))
    if not args.quiet:
        print("\nwhere things are:")
        print(f"  reference-model plot   {args.out / 'reference.png'}")
        print(f"  validation report      {val_out / 'report.md'} (results.json beside it)")
        print(f"  validation recording   {val_out / 'validation.rrd'}")
        print(f"  episode summary        {ep_out / 'summary.json'}")
        print(f"  rerun recording        {ep_out / 'episode.rrd'}  (beaconbot view {ep_out / 'episode.rrd'})")
        if not args.no_video:
            print(f"  video                  {ep_out / 'episode.mp4'}")
    return rc_val or rc_run


def _plot(res: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for r in res["runs"].values():
        ax[0].plot(r.x, r.y, label=r.model)
        ax[1].plot(r.t, r.v, label=f"v, {r.model}")
    ax[0].set(xlabel="x (m)", ylabel="y (m)", title="reference trajectories", aspect="equal")
    ax[1].set(xlabel="t (s)", ylabel="v (m/s)", title="forward speed")
    for a in ax:
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
