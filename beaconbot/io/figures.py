"""Still pictures of a finished run (matplotlib, imported when a figure is drawn): what
`beaconbot plot RUN_DIR --out DIR` writes.

- `map.png` (`map_figure`): top-down, world frame (m), x right, y up, equal axes: the true
  path of the axle midpoint O' (coloured by time), the hull footprint every
  `hull_every` s, the beacons (red: lit at some time, green: touched, grey: never lit;
  numbered), the judges' events (pins with their text), each filter's last estimate of
  each beacon in the world frame with its 95 % ellipse clipped to the arena ("unbounded"
  where it reaches beyond). The axes span the arena and the path, never an ellipse.
- `signals.png` (`signals_figure`): v and omega, the motor voltages and currents against
  time, the events marked.
- `estimation.png` (`estimation_figure`): each filter's estimation error |estimate -
  truth| (m) per beacon against time, with the posterior CRLB (log scale).
- `frame.png` (`frame_from_video`): one frame of the run's episode.mp4, if it has one.

Every figure is drawn from a `beaconbot.io.run_files.RunData` (read from the folder, or
made from a record); `frame_png` renders a frame from a record (for the documentation).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from beaconbot.io import drawing
from beaconbot.io.story import event_line

FILTER_COLORS = {"paper": "#e6a014", "ekf": "#2878e6", "ukf": "#28b45a", "mpekf": "#aa3cc8"}
EXTRA_COLORS = ["#c85050", "#50c8c8", "#969628"]
SIZE = (10.0, 6.6)       # inches at DPI: 1000 x 660 px, legible in a README


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _color(name: str, names: list) -> str:
    return FILTER_COLORS.get(name, EXTRA_COLORS[names.index(name) % len(EXTRA_COLORS)])


def _save(fig, path, dpi) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    _plt().close(fig)
    return path


def map_limits(run, margin: float = 0.2):
    """((x0, x1), (y0, y1)) of the map: the arena box and the path, plus margin (m)."""
    (bx0, by0), (bx1, by1) = run.box()
    xy = run.traj[:, 1:3] if len(run.traj) else np.zeros((0, 2))
    xy = xy[np.isfinite(xy).all(axis=1)]
    lo = np.minimum([bx0, by0], xy.min(0) if len(xy) else [bx0, by0]) - margin
    hi = np.maximum([bx1, by1], xy.max(0) if len(xy) else [bx1, by1]) + margin
    return (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1]))


def map_figure(run, path, *, hull_every: float = 1.0, dpi: int = 100) -> Path:
    """Write the top-down map PNG of the run to `path`; returns the path."""
    plt = _plt()
    traj = run.traj
    fig, ax = plt.subplots(figsize=SIZE, dpi=dpi)
    sc = ax.scatter(traj[:, 1], traj[:, 2], c=traj[:, 0], s=1.5, cmap="viridis", zorder=2)
    ax.plot(traj[:, 1], traj[:, 2], color="k", lw=0.6, alpha=0.5, label="true path of O'")
    fig.colorbar(sc, ax=ax, fraction=0.035, pad=0.01).set_label("t (s)")
    if run.hull is not None and len(traj) > 1:
        dt = float(np.median(np.diff(traj[:, 0])))
        step = max(1, int(round(hull_every / dt)))
        for k in list(range(0, len(traj), step)) + [len(traj) - 1]:
            c, s = math.cos(traj[k, 3]), math.sin(traj[k, 3])
            p = traj[k, 1:3] + run.hull @ np.array([[c, s], [-s, c]])
            ax.plot(p[:, 0], p[:, 1], color="#1e5ac8", lw=0.7, alpha=0.5)
        ax.plot([], [], color="#1e5ac8", lw=0.7, label=f"hull every {hull_every:g} s")
    _draw_beacons(ax, run)
    _draw_estimates(ax, run)
    (x0, x1), (y0, y1) = map_limits(run)
    _draw_events(ax, run, x0 + 0.7 * (x1 - x0))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    s = run.summary
    result = "task achieved" if s.get("success") else f"not achieved ({s.get('failure')})"
    ax.set_title(f"{run.name} (seed {run.seed}): {traj[-1, 0]:.1f} s, {result}", fontsize=11)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.12, 1.0), framealpha=0.85)
    fig.tight_layout()
    return _save(fig, path, dpi)


def _draw_beacons(ax, run) -> None:
    if not len(run.beacons):
        return
    if run.beacon_paths is not None:
        for b in range(run.beacon_paths.shape[1]):
            ax.plot(run.beacon_paths[:, b, 0], run.beacon_paths[:, b, 1], ":", color="grey")
    colors = ["#28aa50" if t else "#ff1408" if lit else "#6e6e76"
              for lit, t in zip(run.lit_ever, run.touched)]
    ax.scatter(run.beacons[:, 0], run.beacons[:, 1], s=80, c=colors, edgecolors="k", zorder=5)
    for i, (x, y) in enumerate(run.beacons):
        ax.annotate(str(i), (x, y), xytext=(6, 6), textcoords="offset points", fontsize=10,
                    weight="bold")
    for label, c in (("beacon lit at some time", "#ff1408"), ("beacon touched", "#28aa50"),
                     ("beacon never lit", "#6e6e76")):
        ax.scatter([], [], s=60, c=c, edgecolors="k", label=label)


def _draw_estimates(ax, run) -> None:
    """Each filter's last estimate of each beacon, its ellipse clipped to the arena."""
    last = {}
    for e in run.estimates:
        last[(e[2], int(e[1]))] = e
    names = list(dict.fromkeys(e[2] for e in run.estimates))
    box = run.box()
    shown = set()
    for (name, _b), e in sorted(last.items()):
        t, _b, _n, x, y, p11, p12, p22 = e[:8]
        k = drawing.row_at(run.traj[:, 0], t)
        mean, cov = drawing.body_to_world(run.traj[k, 1:4], (x, y), [[p11, p12], [p12, p22]])
        poly, beyond = drawing.clip_to_box(drawing.ellipse_polygons([mean], [cov]), box)
        pt, off = drawing.clip_to_box(np.array([[mean]]), box)
        color = _color(name, names)
        ax.plot(poly[0][:, 0], poly[0][:, 1], color=color, lw=1.0,
                ls="--" if beyond[0] else "-",
                label=None if name in shown else f"{name}: last estimate, 95 % ellipse")
        ax.plot(*pt[0, 0], "+", color=color, ms=8, mew=1.5)
        if beyond[0] or off[0]:
            ax.annotate("unbounded", pt[0, 0], xytext=(4, -10), textcoords="offset points",
                        fontsize=7, color=color)
        shown.add(name)


def _draw_events(ax, run, x_turn: float) -> None:
    """Event pins with their lines; right of x_turn the line runs leftwards (so it stays
    inside the axes)."""
    traj = run.traj
    for ev in run.events:
        k = drawing.row_at(traj[:, 0], ev["t"])
        ax.plot(traj[k, 1], traj[k, 2], "v", color="#d02090", ms=7, zorder=6)
        left = traj[k, 1] > x_turn
        ax.annotate(f"{ev['t']:.1f} s {event_line(ev).text}", (traj[k, 1], traj[k, 2]),
                    xytext=(-5 if left else 5, -12), textcoords="offset points",
                    ha="right" if left else "left", fontsize=7, color="#a01070")
    ax.plot([], [], "v", color="#d02090", ms=7, label="events (touch, gate, ...)")


def _event_lines(ax, run) -> None:
    for ev in run.events:
        ax.axvline(ev["t"], color="#d02090", lw=0.8, alpha=0.6,
                   ls="--" if ev["kind"] == "collision" else ":")


def signals_figure(run, path, *, dpi: int = 100) -> Path:
    """Write v, omega, the voltages and the currents against time to `path`."""
    plt = _plt()
    t, tr = run.traj[:, 0], run.traj
    fig, axes = plt.subplots(3, 1, figsize=SIZE, dpi=dpi, sharex=True)
    axes[0].plot(t, tr[:, 4], label="v (m/s)")
    axes[0].plot(t, tr[:, 5], label="omega (rad/s)")
    for j, (side, c) in enumerate((("left", "#2878e6"), ("right", "#e63c3c"))):
        axes[1].plot(t, tr[:, 6 + j], color=c, label=f"u {side} (V)")
        axes[2].plot(t, tr[:, 8 + j], color=c, label=f"i {side} (A)")
    for ax, label in zip(axes, ("speed", "voltage (V)", "current (A)")):
        _event_lines(ax, run)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(f"{run.name} (seed {run.seed}): signals; dotted lines: events", fontsize=11)
    fig.tight_layout()
    return _save(fig, path, dpi)


def estimation_figure(run, path, *, dpi: int = 100) -> Path | None:
    """Write each filter's estimation error per beacon and the CRLB to `path` (None when
    the run recorded no estimates)."""
    if not run.estimates:
        return None
    plt = _plt()
    errs = drawing.estimation_errors(run.estimates)
    names = list(dict.fromkeys(e[2] for e in run.estimates))
    fig, ax = plt.subplots(figsize=SIZE, dpi=dpi)
    shown = set()
    for (name, b), (t, e) in sorted(errs.items()):
        ax.semilogy(t, np.maximum(e, 1e-6), color=_color(name, names), lw=0.9, alpha=0.8,
                    label=None if name in shown else name)
        shown.add(name)
    for i, (b, (t, v)) in enumerate(sorted(run.crlb.items())):
        ax.semilogy(t, v, color="k", lw=1.2, ls="--", label=None if i else "posterior CRLB")
    _event_lines(ax, run)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|estimate - truth| (m)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(f"{run.name} (seed {run.seed}): estimation error of each beacon, every "
                 "filter", fontsize=11)
    fig.tight_layout()
    return _save(fig, path, dpi)


def frame_from_video(video, path, t: float, fps: float = 30.0) -> Path:
    """Write the frame of `video` (an episode.mp4) at simulated time t (s) as PNG."""
    import imageio.v2 as imageio
    from PIL import Image

    reader = imageio.get_reader(video)
    try:
        n = reader.count_frames()
        frame = reader.get_data(int(min(max(round(t * fps), 0), n - 1)))
    finally:
        reader.close()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.asarray(frame)).save(path, optimize=True)
    return path


def plot_run(run, out, *, dpi: int = 100, video=None, frame_time: float | None = None) -> list[Path]:
    """Every figure of the run into folder `out`; returns the paths written."""
    out = Path(out)
    paths = [map_figure(run, out / "map.png", dpi=dpi), signals_figure(run, out / "signals.png",
                                                                        dpi=dpi)]
    est = estimation_figure(run, out / "estimation.png", dpi=dpi)
    if est is not None:
        paths.append(est)
    if video is not None and Path(video).is_file():
        t = run.traj[-1, 0] / 3 if frame_time is None else frame_time
        paths.append(frame_from_video(video, out / "frame.png", t))
    return paths


def frame_png(rec, world, path, t: float, *, size=(640, 480), view="tracking") -> Path:
    """Write one video frame of a record at simulated time t (s) as PNG (RGB;
    palette-quantised only if the file would exceed 300 KB); returns the path."""
    from PIL import Image

    from beaconbot.io.video import render_frame
    img = Image.fromarray(render_frame(rec, world, t, size=size, shadows=True, view=view))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path, optimize=True)
    if path.stat().st_size > 300_000:
        img.quantize(colors=256, method=Image.Quantize.FASTOCTREE).save(path, optimize=True)
    return path


__all__ = ["map_figure", "signals_figure", "estimation_figure", "frame_from_video",
           "plot_run", "frame_png", "map_limits"]
