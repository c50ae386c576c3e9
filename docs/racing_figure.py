"""The picture in docs/racing.md: the racer's plans against the path it drove.

Runs `scenarios/gates.toml` with the racing autopilot (`beaconbot run --autopilot
racer`), keeps every path the racer planned (in its odometry frame, which starts at the
scenario's start pose) and draws them, every fifth one, under the true path of O' and the
hull. Usage: `python docs/racing_figure.py [OUT.png]` (default docs/img/racing-plans.png).
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from beaconbot.config.load import load_scenario
    from beaconbot.episode.loop import Episode
    from beaconbot.io.recording import hull_polygon

    out = Path((argv or sys.argv[1:] or ["docs/img/racing-plans.png"])[0])
    sc = load_scenario("scenarios/gates.toml")
    sc = replace(sc, control={**sc.control, "autopilot": "racer"})
    ep = Episode(sc)
    racer, plans = ep.autopilot, []
    keep = racer.follower.set

    def record(path, profile):
        s = path.sample(0.02, 0.1)
        plans.append((s.x.copy(), s.y.copy()))
        keep(path, profile)

    racer.follower.set = record
    rec = ep.run()
    ep_summary = rec.summary()
    x0, y0, h0 = sc.robot.start
    c, s_ = math.cos(h0), math.sin(h0)
    fig, ax = plt.subplots(figsize=(7.0, 6.0), dpi=90)
    for k, (x, y) in enumerate(plans[::5]):
        ax.plot(x0 + c * x - s_ * y, y0 + s_ * x + c * y, color="#1e5ac8", lw=0.6, alpha=0.35,
                label="planned (every 5th plan)" if k == 0 else None)
    traj = rec.traj
    ax.plot(traj[:, 1], traj[:, 2], color="k", lw=1.3, label="driven (true path of O')")
    poly = hull_polygon(ep.physics.world.hull)
    for k in range(0, len(traj), 50):
        cc, ss = math.cos(traj[k, 3]), math.sin(traj[k, 3])
        p = traj[k, 1:3] + poly @ np.array([[cc, ss], [-ss, cc]])
        ax.plot(p[:, 0], p[:, 1], color="grey", lw=0.5, alpha=0.6)
    bw = np.array([b.pos for b in sc.beacons])
    ax.scatter(bw[:, 0], bw[:, 1], s=60, c="#ff1408", edgecolors="k", zorder=5, label="beacons")
    for i, (x, y) in enumerate(bw):
        ax.annotate(str(i), (x, y), xytext=(6, 6), textcoords="offset points", fontsize=9)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{sc.name}, racer: {ep_summary['time']:.2f} s = "
                 f"{ep_summary['time_over_lower_bound']:.2f} x the minimum-time bound "
                 f"({ep_summary['lower_bound_time']:.2f} s), {len(plans)} plans", fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    print(f"{out}: {ep_summary['time']} s, {ep_summary['collisions']} collisions, "
          f"{len(plans)} plans")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
