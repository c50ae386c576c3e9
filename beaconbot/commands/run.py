"""`beaconbot run SCENARIO --out DIR [--video] [--seed N] [--autopilot NAME]`: one
closed-loop episode on MuJoCo, driven by the scenario's autopilot or by NAME (the flag
wins over `[control] autopilot`). Writes summary.json, trajectory.csv, measurements.csv, estimates.csv, episode.rrd
(and map.csv for task map, episode.mp4 with --video) into DIR.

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
    from beaconbot.config.load import load_scenario
    from beaconbot.episode.loop import Episode, recorded_filters
    from beaconbot.io.files import OutputFolder
    from beaconbot.io.outputs import EPISODE_OUTPUTS, write_episode

    if args.seed is not None and args.seed < 0:
        raise BeaconbotError(f"--seed: must be >= 0, got {args.seed}")
    sc = with_autopilot(load_scenario(args.scenario), getattr(args, "autopilot", None))
    folder = OutputFolder(args.out, EPISODE_OUTPUTS).check()
    # the whole set-up (model, timing, parts) before anything is written: bad input in it
    # is one line and exit 2 with the folder untouched
    episode = Episode(sc, seed=args.seed, scene=args.model, filters=recorded_filters(sc))
    if caught:
        return _interrupted(caught, None, args)
    with folder:
        feedback, bar = _feedback(args, sc, caught)
        rec = episode.run(**feedback)
        if bar is not None:
            bar.close()
        extra = {"interrupted_by": caught[0]} if rec.stop_reason == "interrupted" else None
        summary = write_episode(rec, args.out, extra_summary=extra)
        media = _write_media(rec, sc, args)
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
    if not summary["success"]:
        print(f"beaconbot: {sc.name}: the task was not achieved: {summary['failure']}",
              file=sys.stderr)
        return 1
    return 0


def _feedback(args, sc, caught: list[str]):
    """(progress (a bar on a terminal) and stop_flag (the signals) for run_episode, the
    bar or None)."""
    progress = bar = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=round(sc.duration), unit="sim s", leave=False)
        progress = lambda t: bar.update(1)  # noqa: E731
    announced: list[bool] = []

    def stop_flag() -> bool:
        if not announced:      # once, after the first step: the set-up went through
            announced.append(True)
            if not args.quiet:
                print(f"beaconbot: running {sc.name} ({sc.duration:g} s simulated; Ctrl-C "
                      "stops it and keeps what was simulated)", file=sys.stderr, flush=True)
        return bool(caught)
    return dict(progress=progress, stop_flag=stop_flag), bar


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


def _write_media(rec, sc, args) -> list[tuple[str, Path]]:
    """episode.rrd always; episode.mp4 with --video (a replay of the record's poses)."""
    from beaconbot.io.recording import write_recording
    from beaconbot.sim.world import build_world

    world = build_world(sc, args.model)
    out = [("recording", write_recording(rec, world, args.out / "episode.rrd"))]
    if args.video:
        from beaconbot.io.video import render_video
        bar = None
        progress = None
        if not args.quiet and sys.stderr.isatty():
            from tqdm import tqdm
            bar = tqdm(unit="frame", leave=False, desc="video")
            def progress(i, n):
                bar.total = n
                bar.update(1)
        try:
            out.append(("video", render_video(rec, world, args.out / "episode.mp4",
                                              progress=progress)))
        finally:
            if bar is not None:
                bar.close()
    return out
