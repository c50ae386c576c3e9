"""Still pictures of an episode for the documentation: a top-down map (matplotlib) and one
video frame (MuJoCo's renderer, as in `beaconbot.io.video`).

`python -m beaconbot.episode_figures [SCENARIO] [--out docs/img]` runs the episode and writes
`episode-map.png` and `episode-frame.png`.

Map: world frame (m), x right, y up, equal axes. The true path of the axle midpoint O',
the hull footprint (`World.hull`) every `hull_every` seconds, the beacons (filled red: lit
at some time, grey: never lit; numbered), touch/gate events, and each filter's last estimate of
each beacon converted to the world frame with its 95 % covariance ellipse.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from beaconbot.config.paths import ROOT as PROJECT_ROOT
from beaconbot.io.recording import (
    CHI2_2_95,
    body_to_world,
    ellipse_polygon,
    hull_polygon,
    row_at,
)

FILTER_COLORS = {"paper": "#e6a014", "ekf": "#2878e6", "ukf": "#28b45a", "mpekf": "#aa3cc8"}


def map_figure(rec, world, path, *, hull_every: float = 1.0, dpi: int = 90) -> Path:
    """Write the top-down map PNG of the record to `path`; returns the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    traj = rec.traj
    fig, ax = plt.subplots(figsize=(8.0, 5.4), dpi=dpi)
    ax.plot(traj[:, 1], traj[:, 2], color="k", lw=1.2, label="true path of O'")
    if world is not None:
        poly = hull_polygon(world.hull)
        dt = float(np.median(np.diff(traj[:, 0]))) if len(traj) > 1 else 1.0
        step = max(1, int(round(hull_every / dt)))
        for k in list(range(0, len(traj), step)) + [len(traj) - 1]:
            c, s = math.cos(traj[k, 3]), math.sin(traj[k, 3])
            p = traj[k, 1:3] + poly @ np.array([[c, s], [-s, c]])
            ax.plot(p[:, 0], p[:, 1], color="#1e5ac8", lw=0.7, alpha=0.6)
        ax.plot([], [], color="#1e5ac8", lw=0.7, label=f"hull every {hull_every:g} s")
    bw = rec.beacons_world[-1]
    lit = rec.lit.any(axis=0) if rec.lit is not None else np.zeros(len(bw), bool)
    if rec.beacons_world is not None and len(rec.beacons_world) > 1:
        for b in range(bw.shape[0]):
            ax.plot(rec.beacons_world[:, b, 0], rec.beacons_world[:, b, 1], ":", color="grey")
    ax.scatter(bw[:, 0], bw[:, 1], s=70, c=["#ff1408" if v else "#6e6e76" for v in lit],
               edgecolors="k", zorder=5, label="beacons (red: lit at some time)")
    for i, (x, y) in enumerate(bw):
        ax.annotate(str(i), (x, y), xytext=(6, 6), textcoords="offset points", fontsize=9)
    last = {}
    for e in rec.estimates:
        last[(e[2], int(e[1]))] = e
    shown = set()
    for (name, b), e in sorted(last.items()):
        t, _b, _n, x, y, p11, p12, p22, _xt, _yt = e
        k = row_at(traj[:, 0], t)
        mean, cov = body_to_world(traj[k, 1:4], (x, y), [[p11, p12], [p12, p22]])
        color = FILTER_COLORS.get(name, "#c85050")
        poly = ellipse_polygon(mean, cov, CHI2_2_95)
        ax.plot(poly[:, 0], poly[:, 1], color=color, lw=0.9,
                label=None if name in shown else f"{name}: last estimate, 95 % ellipse")
        ax.plot(*mean, "+", color=color, ms=7)
        shown.add(name)
    for ev in (rec.referee.events if rec.referee is not None else []):
        k = row_at(traj[:, 0], ev.t)
        ax.plot(traj[k, 1], traj[k, 2], "v", color="#d02090", ms=6)
    ax.plot([], [], "v", color="#d02090", ms=6, label="events (touch, gate, ...)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.set_title(f"{rec.scenario.name} (seed {rec.seed}): {traj[-1, 0]:.1f} s, "
                 f"{rec.stop_reason}", fontsize=10)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), framealpha=0.85)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def frame_png(rec, world, path, t: float, *, size=(640, 480)) -> Path:
    """Write one video frame at simulated time t (s) as PNG (RGB; palette-quantised only
    if the file would exceed 200 KB); returns the path."""
    from PIL import Image

    from beaconbot.io.video import render_frame
    img = Image.fromarray(render_frame(rec, world, t, size=size, shadows=True))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path, optimize=True)
    if path.stat().st_size > 200_000:
        img.quantize(colors=256, method=Image.Quantize.FASTOCTREE).save(path, optimize=True)
    return path


def main(argv=None) -> int:
    from beaconbot.config.load import load_scenario
    from beaconbot.episode.loop import run_episode
    from beaconbot.sim.world import build_world

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    root = PROJECT_ROOT
    ap.add_argument("scenario", nargs="?", type=Path, default=root / "scenarios" / "gates.toml")
    ap.add_argument("--out", type=Path, default=root / "docs" / "img")
    ap.add_argument("--frame-time", type=float, default=None,
                    help="simulated time (s) of the frame (default: a third of the episode)")
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario)
    rec = run_episode(sc, filters=("paper", "ekf", "ukf"))
    world = build_world(sc)
    m = map_figure(rec, world, args.out / "episode-map.png")
    t = rec.traj[-1, 0] / 3 if args.frame_time is None else args.frame_time
    f = frame_png(rec, world, args.out / "episode-frame.png", t)
    for p in (m, f):
        print(f"{p} ({p.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
