"""`beaconbot run SCENARIO --out DIR [--video] [--video-view VIEW] [--seed N] [--live [web]]
[--autopilot NAME]`: one closed-loop episode on MuJoCo, driven by the scenario's autopilot
or by NAME (the flag wins over `[control] autopilot`). Writes summary.json,
trajectory.csv, measurements.csv, estimates.csv, episode.rrd (and map.csv for task map,
episode.mp4 with --video) into DIR; trajectory.csv and episode.rrd are written while the
episode runs, and with --live the recording is also streamed to a rerun viewer as it runs
(in real time).

Exit status: 0 the task was achieved; 1 it ran but was not achieved (the reason is in
summary.json and on stderr); 2 bad input (nothing simulated, nothing written); 130
interrupted. DIR is checked and claimed before anything is simulated: a file in the way,
a dangling link or a folder that cannot be written is refused, a second run into the same
folder at the same time is refused, and an earlier run's outputs are removed, so the
folder holds this run's outputs only.

Ctrl-C (SIGINT) or SIGTERM, from the first instruction on, stops the simulation at the
next control step; what was simulated is written as usual (summary.json with
"stop_reason": "interrupted", a partial trajectory.csv, episode.rrd) and the exit status
is 130. A signal while the outputs are written lets them be finished first. Every file
is written to a temporary name and renamed into place, so a second interruption or a
crash while writing never leaves a half-written file. Only fixed file names are written,
inside --out; nothing from the scenario file is used as a path."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from beaconbot.errors import BeaconbotError


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("run", help="run one episode of a scenario", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example: beaconbot run scenarios/gates.toml --out out/gates --video")
    p.add_argument("scenario", type=Path, help="scenario TOML file")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.add_argument("--video", action="store_true", help="also render episode.mp4")
    p.add_argument("--video-view", choices=("tracking", "overhead", "onboard"), default=None,
                   help="the video's main view: a camera following the robot (tracking, the "
                        "default), the whole arena from above (overhead), or the robot's own "
                        "camera (onboard); implies --video")
    p.add_argument("--live", nargs="?", const="spawn", choices=("spawn", "web"), default=None,
                   help="stream to a rerun viewer while the episode runs, in real time: a "
                        "viewer started here (--live), or the web viewer served for a machine "
                        "without a display (--live web; its address is printed)")
    p.add_argument("--model", type=Path, default=None, help="MJCF scene (default models/scene.xml)")
    p.add_argument("--autopilot", default=None, metavar="NAME",
                   help="the robot's computer, overriding the scenario's [control] autopilot: "
                   "paper (the paper's steering law, the default), racer (the racing "
                   "autopilot) or a plug-in module:Class")
    return p


def with_autopilot(sc, name: str | None):
    """The scenario `sc` driven by the autopilot `name` (None: its own); a name that is
    neither registered nor an importable "module:Class" is one line and exit 2."""
    if name is None:
        return sc
    from dataclasses import replace

    from beaconbot.config.names import AUTOPILOTS, check_plugin, is_plugin
    if is_plugin(name):
        why = check_plugin(name)
        if why is not None:
            raise BeaconbotError(f"--autopilot: {why}")
    elif name not in AUTOPILOTS:
        raise BeaconbotError(f"--autopilot: unknown autopilot {name!r}; choose from "
                             f"{', '.join(AUTOPILOTS)} or give a module:Class")
    return replace(sc, control={**sc.control, "autopilot": name})


def run(args) -> int:
    caught: list[str] = []

    def on_signal(signum, _frame):
        caught.append(signal.Signals(signum).name)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run(args, caught)
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _run(args, caught: list[str]) -> int:
    from beaconbot.config.cost import check_affordable
    from beaconbot.config.load import load_scenario
    from beaconbot.episode.loop import Episode, filters_aside, recorded_filters
    from beaconbot.io.files import OutputFolder
    from beaconbot.io.outputs import EPISODE_OUTPUTS, EpisodeWriter
    from beaconbot.io.rerun_stream import announce_stderr

    if args.seed is not None and args.seed < 0:
        raise BeaconbotError(f"--seed: must be >= 0, got {args.seed}")
    sc = with_autopilot(load_scenario(args.scenario), getattr(args, "autopilot", None))
    folder = OutputFolder(args.out, EPISODE_OUTPUTS).check()
    cost = check_affordable(sc, args.out, filters=len(recorded_filters(sc)))
    # the whole set-up (model, timing, parts) before anything is written: bad input in it
    # is one line and exit 2 with the folder untouched
    filters = recorded_filters(sc)
    episode = Episode(sc, seed=args.seed, scene=args.model, filters=filters,
                      filters_aside=filters_aside(sc, filters))
    if caught:
        episode.task.close()
        return _interrupted(caught, None, args)
    with folder:
        _warn_ignored(sc, episode)       # after the last refusal: a refusal stays one line
        feedback, bar = _feedback(args, sc, caught, cost)
        # the files are written while the episode runs (and streamed to --live's viewer);
        # a video replays the whole record, so then every row is kept for it
        video = bool(args.video or getattr(args, "video_view", None))
        with EpisodeWriter(args.out, episode, world=episode.physics.world,
                           live=getattr(args, "live", None),
                           announce=announce_stderr, keep_rows=video) as writer:
            flag = feedback["stop_flag"]
            feedback["stop_flag"] = lambda: (writer.poll(), flag())[1]
            rec = episode.run(**feedback)
            if bar is not None:
                bar.close()
            extra = {"interrupted_by": caught[0]} if rec.stop_reason == "interrupted" else None
            summary = writer.finish(rec, extra_summary=extra)
        media = [("recording", args.out / "episode.rrd")] + _write_media(rec, sc, args, summary)
    if caught:
        return _interrupted(caught, summary, args)
    if not args.quiet:
        ok = "succeeded" if summary["success"] else "did NOT succeed"
        t = summary["time"]
        print(f"{sc.name}: {ok}" + (f" in {t:.2f} s" if t is not None else "")
              + f" ({summary['stop_reason']}; {len(summary['events'])} events, "
              f"{summary['collisions']} collisions; {rec.wall_time:.1f} s wall)")
        print(f"outputs: {args.out}/summary.json, trajectory.csv, measurements.csv, estimates.csv")
        for label, path in media:
            print(f"{label}: {path}")
        for line in _estimation_lines(rec):
            print(line)
    if not summary["success"]:
        print(f"beaconbot: {sc.name}: the task was not achieved: {summary['failure']}",
              file=sys.stderr)
        return 1
    return 0


def _estimation_lines(rec) -> list[str]:
    """For a task that locates beacons (its rules have `located`: task estimate), each
    recorded filter's final error per beacon in % of the beacon's true range."""
    located = getattr(rec.rules, "located", None)
    if located is None or not len(rec.estimates):
        return []
    lines = ["final estimate error per beacon (% of its true range):"]
    for name in dict.fromkeys(row[2] for row in rec.estimates):
        errs = [f"{i}: " + ("never estimated" if e is None else f"{100 * e / r:.2f} %")
                for i, e, r in located(rec, name)]
        drives = " (drives)" if name == rec.control.filter else ""
        lines.append(f"  {name}{drives}: " + ", ".join(errs))
    return lines


def _warn_ignored(sc, episode) -> None:
    """A warning line for each key the file gives that this run does not use."""
    from beaconbot.cli import printable
    notes = list(sc.ignored)
    d = episode.task.camera_d
    if sc.camera.offset_d != 0.0 and abs(sc.camera.offset_d - d) > 1e-9:
        notes.append(("camera.offset_d", f"ignored in MuJoCo runs: the camera sits where "
                      f"the model puts it, {d:g} m behind the axle (the kinematic "
                      "estimator of `beaconbot montecarlo` uses the key)"))
    for key, why in notes:
        print(f"beaconbot: warning: {printable(f'{sc.path}: {key}: {why}')}", file=sys.stderr)


def _feedback(args, sc, caught: list[str], cost):
    """(progress and stop_flag (the signals) for Episode.run, the bar or None): a bar on
    a terminal; elsewhere a line every PROGRESS_S of wall time, so that a long run
    never looks hung."""
    progress = bar = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=round(sc.duration), unit="sim s", leave=False)
        progress = lambda t: bar.update(1)  # noqa: E731
    elif not args.quiet:
        progress = _progress_lines(sc)
    announced: list[bool] = []

    def stop_flag() -> bool:
        if not announced:      # once, after the first step: the set-up went through
            announced.append(True)
            if not args.quiet:
                from beaconbot.config.cost import describe
                print(f"beaconbot: running {sc.name} ({sc.duration:g} s simulated: "
                      f"{describe(cost)}; Ctrl-C stops it and keeps what was simulated)",
                      file=sys.stderr, flush=True)
        return bool(caught)
    return dict(progress=progress, stop_flag=stop_flag), bar


#: s of wall time between progress lines when stderr is not a terminal
PROGRESS_S = 30.0


def _progress_lines(sc):
    """A progress callback printing `t of T s simulated, N s wall, about M s left`."""
    import time
    start = time.monotonic()
    last = [start]

    def progress(t: float) -> None:
        now = time.monotonic()
        if now - last[0] < PROGRESS_S:
            return
        last[0] = now
        left = (now - start) * (sc.duration - t) / max(t, 1e-9)
        print(f"beaconbot: {sc.name}: t = {t:.0f} of {sc.duration:g} s simulated, "
              f"{now - start:.0f} s wall, about {left:.0f} s left", file=sys.stderr, flush=True)
    return progress


def _interrupted(caught: list[str], summary, args) -> int:
    if summary is None:
        print(f"beaconbot: interrupted ({caught[0]}) before the run started; nothing written",
              file=sys.stderr)
    elif summary["stop_reason"] == "interrupted":
        print(f"beaconbot: interrupted ({caught[0]}) at t = {summary['simulated_time']:g} s; "
              f"partial outputs in {args.out}", file=sys.stderr)
    else:
        print(f"beaconbot: interrupted ({caught[0]}) while writing the outputs; they are "
              f"complete, in {args.out}", file=sys.stderr)
    return 130


def _write_media(rec, sc, args, summary) -> list[tuple[str, Path]]:
    """episode.mp4 with --video or --video-view (a replay of the record's poses)."""
    view = getattr(args, "video_view", None)
    if not (args.video or view):
        return []
    from beaconbot.io.video import render_video
    from beaconbot.sim.world import build_world

    world = build_world(sc, args.model)
    bar = progress = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(unit="frame", leave=False, desc="video")

        def progress(i, n):
            bar.total = n
            bar.update(1)
    try:
        path = render_video(rec, world, args.out / "episode.mp4", progress=progress,
                            view=view or "tracking", summary=summary)
    finally:
        if bar is not None:
            bar.close()
    return [("video", path)]
