"""What happened in an episode, as lines a person reads: the judges' events (touches,
gates, laps, collisions), the lamps changing (a stage begins, a lamp dies), the faults
injected, and the result. The recording's event log and the video's banner and result
card both read them from here (no drawing or logging library is imported).

A line is (t, level, text): t in simulated seconds, level one of rerun's text-log levels
(INFO, WARN, ERROR). A collision, a fault that strikes at a time and a task not achieved
are warnings; an unstable physics state is an error.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

INFO, WARN, ERROR = "INFO", "WARN", "ERROR"


class Line(NamedTuple):
    t: float
    level: str
    text: str


def _beacons(ids) -> str:
    ids = [int(i) for i in ids]
    if not ids:
        return "none"
    return ", ".join(str(i) for i in ids[:-1]) + (" and " if len(ids) > 1 else "") + str(ids[-1])


def event_line(event) -> Line:
    """A judges' event (`tasks.base.Event`, or its summary.json dict) as a line."""
    get = event.get if isinstance(event, dict) else lambda k: getattr(event, k)
    t, kind, ids = float(get("t")), str(get("kind")), list(get("beacons"))
    if kind == "touch":
        return Line(t, INFO, f"touch: beacon {_beacons(ids)}")
    if kind == "gate":
        return Line(t, INFO, f"gate passed: beacons {_beacons(ids)}")
    if kind == "lap":
        return Line(t, INFO, f"lap completed (beacons {_beacons(ids)})")
    if kind == "collision":
        return Line(t, WARN, f"collision with beacon {_beacons(ids)}")
    return Line(t, INFO, f"{kind}: beacons {_beacons(ids)}")


def short_text(event) -> str:
    """The banner text of an event: 'TOUCH 0', 'GATE 1-2', 'LAP', 'COLLISION 3'."""
    get = event.get if isinstance(event, dict) else lambda k: getattr(event, k)
    ids = "-".join(str(int(i)) for i in get("beacons"))
    return f"{str(get('kind')).upper()} {ids}".strip()


def lamp_lines(t: np.ndarray, lit: np.ndarray, prev=None) -> list[Line]:
    """A line at each row where the lamps change (and at the first row when prev is
    None): which are lit now. t (n,) s, lit (n, B) bool, prev (B,) the row before."""
    lit = np.asarray(lit, bool)
    if len(lit) == 0 or lit.shape[1] == 0:
        return []
    before = np.vstack([lit[:1] if prev is None else np.asarray(prev, bool)[None], lit[:-1]])
    rows = np.flatnonzero(np.any(lit != before, axis=1))
    if prev is None:
        rows = np.concatenate([[0], rows])
    out = []
    for k in rows:
        on = np.flatnonzero(lit[k])
        text = f"lamps lit: {_beacons(on)}" if len(on) else "lamps: all dark"
        out.append(Line(float(t[k]), INFO, text))
    return out


def fault_lines(faults) -> list[Line]:
    """The faults' report entries (summary.json's "faults") as lines: at their time if
    they have one (a warning), else at t = 0 (what was active from the start)."""
    out = []
    for f in faults:
        rest = ", ".join(f"{k} {v}" for k, v in f.items() if k not in ("kind", "t"))
        text = f"fault: {f['kind']}" + (f" ({rest})" if rest else "")
        if "t" in f and f["t"] is not None:
            out.append(Line(float(f["t"]), WARN, text))
        else:
            out.append(Line(0.0, INFO, text + " -- active from the start"))
    return out


def result_line(summary: dict) -> Line:
    """The end of the episode, from its summary (`EpisodeRecord.summary()`)."""
    t = float(summary.get("simulated_time") or 0.0)
    if summary.get("success"):
        when = summary.get("time")
        return Line(t, INFO, "result: task achieved" + (f" in {when:.2f} s" if when is not None
                                                        else "") + f" ({summary['stop_reason']})")
    reason = summary.get("failure") or summary.get("stop_reason")
    level = ERROR if str(summary.get("stop_reason", "")).startswith("unstable") else WARN
    return Line(t, level, f"result: task NOT achieved: {reason}")


def result_card(summary: dict) -> list[str]:
    """The video's final card: a few short lines."""
    ok = bool(summary.get("success"))
    lines = [f"{summary.get('scenario')}: {'TASK ACHIEVED' if ok else 'NOT ACHIEVED'}"]
    if ok and summary.get("time") is not None:
        lines.append(f"time {summary['time']:.2f} s"
                     + (f" ({summary['time_over_lower_bound']:.2f} x lower bound)"
                        if summary.get("time_over_lower_bound") else ""))
    elif not ok:
        lines.append(str(summary.get("failure") or summary.get("stop_reason"))[:60])
    lines.append(f"{len(summary.get('events', []))} events, {summary.get('collisions', 0)} "
                 f"collisions, {summary.get('measurements', 0)} bearings")
    return lines


__all__ = ["Line", "INFO", "WARN", "ERROR", "event_line", "short_text", "lamp_lines",
           "fault_lines", "result_line", "result_card"]
