"""What an episode leaves: `EpisodeRecord`, and the `Recorder` that fills it step by step.

The record is what every output consumes after the run (summary.json, the CSVs, the rerun
recording, the video: `beaconbot.io`). Its summary asks the task's rules
(`beaconbot.tasks`) what success and the reason for a failure are. Rows are written in
blocks (one numpy conversion a block of ROWS_BLOCK steps, not four assignments a step);
measurement and estimate rows go into `RowTable`s that grow chunk by chunk.

Units: s, m, rad, V, A; trajectory rows are ground truth from the physics (x, y of the
axle midpoint, heading; v, omega in the body frame).
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from beaconbot.config.schema import ControlConfig, Scenario
from beaconbot.sensors.observation import NO_PLAN

TRAJECTORY_COLUMNS = ("t", "x", "y", "heading", "v", "omega", "u_left", "u_right",
                      "i_left", "i_right")
#: steps of trajectory rows gathered before they are written into the record's arrays
ROWS_BLOCK = 256
#: rows of a RowTable chunk
TABLE_CHUNK = 4096


class RowTable:
    """Rows of a fixed width in chunks of `chunk` rows, allocated as the table grows, read
    back as tuples. Column `str_col` (optional) holds a name, stored as its index among
    the names seen; column `int_col` reads back as an int."""

    def __init__(self, width: int, chunk: int = TABLE_CHUNK, *, int_col: int = 1,
                 str_col: int | None = None, names: tuple[str, ...] = ()):
        self.width, self.chunk = width, max(16, int(chunk))
        self.int_col, self.str_col, self.names = int_col, str_col, list(names)
        self._index = {n: i for i, n in enumerate(self.names)}
        self._chunks = [np.full((self.chunk, width), np.nan)]
        self._n = 0

    def append(self, row) -> None:
        k, j = divmod(self._n, self.chunk)
        if k == len(self._chunks):
            self._chunks.append(np.full((self.chunk, self.width), np.nan))
        r = list(row)
        if self.str_col is not None:
            name = r[self.str_col]
            if name not in self._index:
                self._index[name] = len(self.names)
                self.names.append(name)
            r[self.str_col] = self._index[name]
        self._chunks[k][j] = r
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def _row(self, a: np.ndarray) -> tuple:
        out = [float(v) for v in a]
        out[self.int_col] = int(a[self.int_col])
        if self.str_col is not None:
            out[self.str_col] = self.names[int(a[self.str_col])]
        return tuple(out)

    def __iter__(self):
        n = self._n
        for k, c in enumerate(self._chunks):
            for j in range(min(self.chunk, n - k * self.chunk)):
                yield self._row(c[j])

    def array(self, i0: int = 0, i1: int | None = None) -> np.ndarray:
        """Rows [i0, i1) as one (n, width) float array (a copy; the name column holds
        each name's index in `names`): for writers that format whole blocks."""
        i1 = self._n if i1 is None else min(i1, self._n)
        if i1 <= i0:
            return np.zeros((0, self.width))
        out = np.empty((i1 - i0, self.width))      # one copy (a long run's table is MBs)
        for k in range(i0 // self.chunk, (i1 - 1) // self.chunk + 1):
            a, b = max(i0, k * self.chunk), min(i1, (k + 1) * self.chunk)
            out[a - i0:b - i0] = self._chunks[k][a - k * self.chunk:b - k * self.chunk]
        return out

    def __getitem__(self, i: int) -> tuple:
        if i < 0:
            i += self._n
        if not 0 <= i < self._n:
            raise IndexError(i)
        k, j = divmod(i, self.chunk)
        return self._row(self._chunks[k][j])


@dataclass
class EpisodeRecord:
    scenario: Scenario
    seed: int
    control: ControlConfig
    traj: np.ndarray                              # (K, len(TRAJECTORY_COLUMNS))
    measurements: list = field(default_factory=list)   # (t, beacon, bearing, bearing_true)
    estimates: list = field(default_factory=list)      # (t, beacon, filter, x, y, p11, p12, p22, xt, yt)
    lit: np.ndarray | None = None                 # (K, B) bool
    beacons_world: np.ndarray | None = None       # (K, B, 2) for moving beacons, else (1, B, 2)
    referee: object = None                        # the task's Referee (beaconbot.tasks)
    psi: np.ndarray | None = None                 # (K,) heading error used (NaN = stop)
    stop_reason: str = "completed"
    wall_time: float = 0.0
    camera_d: float = 0.0
    rejected: dict = field(default_factory=dict)
    # () -> s, TaskRules.lower_bound (the shortest path at the cruise speed), on first use
    # of lower_bound like `bound` (a heap of 1000 beacons plans a tour for it)
    cruise: Callable[[], float | None] | None = None
    # () -> s, TaskRules.min_time_bound for this layout. Called on the first use of
    # min_time (the summary), not at the episode's end: the bound scores the layout
    # (0.3-2.5 s of solver for a shipped scenario, memoised per layout) and is no part of
    # the closed loop, so a caller that never asks for it never pays for it.
    bound: Callable[[], float | None] | None = None
    faults: list = field(default_factory=list)    # what was injected and what it did
    reacquired: int = 0                           # driving-filter tracks restarted
    active: dict | None = None                    # [control] active: what the planner drove
    wheels: np.ndarray | None = None              # (K, 2) wheel joint speeds (rad/s), left/right
    images: list = field(default_factory=list)    # pixels mode: (t, (H, W, 3) uint8) per frame
    plan: np.ndarray | None = None                # (K, 5) guidance geometry, see Planner.step
    map_rows: list | None = None                  # task map: (beacon, x, y, p11, p12, p22) world
    map_time: float | None = None                 # task map: when the robot called it mapped
    traction: np.ndarray | None = None            # (K, 2) tyre friction use (NaN: not sampled)
    rules: object = None                          # the task's rules (beaconbot.tasks)
    first_row: int = 0                            # step of traj[0] (> 0: earlier rows streamed out)

    @cached_property
    def lower_bound(self) -> float | None:
        """s: the cruise-speed bound of the task on this layout (None: no bound)."""
        return None if self.cruise is None else self.cruise()

    @cached_property
    def min_time(self) -> float | None:
        """s: the minimum-time bound of the task on this layout (None: no bound)."""
        return None if self.bound is None else self.bound()

    def map_quality(self) -> dict | None:
        """Task map: the map scored against the truth (tasks.map.MapRules.quality)."""
        q = getattr(self.rules, "quality", None)
        return None if q is None else q(self)

    def failure(self) -> str | None:
        """Why the task was not finished (None if it was)."""
        r = self.referee
        if self.stop_reason not in ("completed", "duration"):
            return self.stop_reason
        if r is None:
            return None
        if r.collisions:
            return f"{r.collisions} collision(s) with beacons it was not meant to touch"
        if self.rules.achieved(self):
            return None
        return self.rules.shortfall(self)

    def summary(self) -> dict:
        """What `beaconbot run` writes as summary.json (interfaces.md)."""
        r = self.referee
        success = bool(r is not None and self.rules.achieved(self) and r.collisions == 0
                       and self.stop_reason in ("completed", "duration"))
        t_end = float(self.traj[-1, 0]) if len(self.traj) else 0.0
        time = None if r is None else self.rules.finish_time(self, success, t_end)
        extra = {} if self.rules is None else self.rules.summary_extra(self)
        return extra | {
            "scenario": self.scenario.name, "task": self.scenario.task, "seed": self.seed,
            "success": success, "time": None if time is None else round(float(time), 6),
            "events": [e.as_dict() for e in (r.events if r else [])],
            "min_clearance": (None if r is None or not math.isfinite(r.min_clearance)
                              else round(r.min_clearance, 6)),
            "collisions": r.collisions if r else 0,
            "stop_reason": self.stop_reason,
            "failure": None if success else self.failure(),
            "faults": self.faults,
            "tracks_reacquired": self.reacquired,
            "simulated_time": round(t_end, 6),
            "measurements": len(self.measurements),
            "rejected_measurements": self.rejected,
            "camera_offset_d": self.camera_d,
            # the minimum-time bound (the robot's limits, the layout known), and the
            # shortest path at the cruise speed it replaced, for comparison
            "lower_bound_time": None if self.min_time is None else round(self.min_time, 6),
            "time_over_lower_bound": (None if (time is None or not self.min_time)
                                      else round(float(time) / self.min_time, 4)),
            "cruise_bound_time": (None if self.lower_bound is None
                                  else round(self.lower_bound, 6)),
            "time_over_cruise_bound": (None if (time is None or not self.lower_bound)
                                       else round(float(time) / self.lower_bound, 4)),
        }


class Recorder:
    """Fills the record's step arrays: every control step's trajectory row, wheel speeds,
    psi and plan (in blocks), the tyres' friction use every 5th step, the moving beacons'
    positions, and the lamps' history (written when they change). n_steps: the most
    control steps of the run; bw0 (B, 2): the beacons' start positions (m, world);
    moving: record their positions every step; traction: callable () -> the tyres'
    friction use (left, right).

    The arrays grow with the run (doubling from GROW_FROM rows), never sized from the
    worst case up front: a long `duration` costs memory only for the steps it runs. A
    writer that streams the rows out while the episode runs (`beaconbot.io.outputs.
    EpisodeWriter`) takes them with `window` and lets go of them with `drop_before`, so
    that the arrays hold a few blocks, whatever the duration; the record then holds the
    rows from `first_row` on."""

    #: rows the step arrays start with (or n_steps + 1, if fewer)
    GROW_FROM = 4096
    _FILL = {"traj": 0.0, "lit": False, "psi": np.nan, "wheels": 0.0, "plan": np.nan,
             "traction": np.nan, "bw": 0.0}

    def __init__(self, n_steps: int, bw0: np.ndarray, *, moving: bool, traction):
        self.n_beacons = len(bw0)
        self.moving, self._traction = moving, traction
        self._cap = 0
        self.base = 0                # absolute step index of row 0 of the arrays
        self._ensure(min(n_steps + 1, self.GROW_FROM))
        self.bw[0] = bw0
        self.measurements = RowTable(4)
        self.estimates = RowTable(10, str_col=2)
        self._held: collections.deque = collections.deque()   # driving rows awaiting `merge`
        self._rows: list[tuple] = []
        self._rows_from = 0
        self._lit_from = 0           # lit[lit_from:] is still to be filled with the lamps

    def _names(self) -> list[str]:
        return ["traj", "lit", "psi", "wheels", "plan", "traction"] + (["bw"] if self.moving
                                                                        else [])

    def _ensure(self, n: int) -> None:
        """Room for steps 0..n-1 (absolute) in every step array (grown to at least double)."""
        n -= self.base
        if n <= self._cap:
            return
        cap = max(n, 2 * self._cap)
        B = self.n_beacons
        fresh = {"traj": np.full((cap, len(TRAJECTORY_COLUMNS)), 0.0),
                 "lit": np.zeros((cap, B), bool),
                 "psi": np.full(cap, np.nan),
                 "wheels": np.zeros((cap, 2)),
                 "plan": np.full((cap, 5), np.nan),   # planner.plan per step (body frame)
                 "traction": np.full((cap, 2), np.nan)}
        if self.moving or self._cap == 0:
            fresh["bw"] = np.zeros((cap if self.moving else 1, B, 2))
        for name, a in fresh.items():
            if self._cap:
                old = getattr(self, name)
                a[:len(old)] = old
            setattr(self, name, a)
        self._cap = cap

    def hold(self, rows) -> None:
        """Estimate rows (with the truth) of the driving filter whose other filters' rows
        come later, from the record's filter worker (`merge`)."""
        self._held.extend(rows)

    def merge(self, updates: list, width: int) -> None:
        """The other filters' rows of the next held updates (`aside.AsideFilters.take`:
        per update, `width` rows a bearing in the filters' order) into the table, each
        bearing's after its held driving row, with its truth: the order and numbers of
        an in-process bank."""
        for rows in updates:
            for j in range(0, len(rows), width):
                h = self._held.popleft()
                self.estimates.append(h)
                for r in rows[j:j + width]:
                    if r[0] != h[0] or r[1] != h[1]:
                        raise RuntimeError(f"record filter rows out of step: {r[:2]} "
                                           f"after {h[:2]}")
                    self.estimates.append((*r, h[8], h[9]))

    def step(self, k: int, t: float, state, bw, psi_plan=NO_PLAN) -> None:
        """Step k's state (Robot.sample) at time t; bw (B, 2) the beacons' positions."""
        self._ensure(k + 1)
        self._rows.append((t,) + state[:11] + psi_plan)
        if len(self._rows) == ROWS_BLOCK:
            self.flush()
        if k % 5 == 0:
            self.traction[k - self.base] = self._traction()
        if self.moving:
            self.bw[k - self.base] = bw

    def flush(self) -> None:
        if self._rows:
            a = np.array(self._rows)
            k0, k1 = self._rows_from, self._rows_from + len(self._rows)
            self._ensure(k1)
            r0, r1 = k0 - self.base, k1 - self.base
            self.traj[r0:r1], self.wheels[r0:r1] = a[:, :10], a[:, 10:12]
            self.psi[r0:r1], self.plan[r0:r1] = a[:, 12], a[:, 13:18]
            self._rows_from = k1
            self._rows.clear()

    @property
    def rows_done(self) -> int:
        """Steps whose trajectory rows are in the arrays (flushed): 0..rows_done-1."""
        return self._rows_from

    def lamps(self, k: int, shown: np.ndarray) -> None:
        """The lamps showed `shown` (B,) until step k (exclusive)."""
        self._ensure(k)
        self.lit[self._lit_from - self.base:k - self.base] = shown
        self._lit_from = k

    def window(self, k0: int, k1: int) -> dict:
        """Views of steps [k0, k1) of every step array (flushed, lamps filled: k1 <=
        rows_done and the lamps up to k1), keyed by array name; "bw" is (1, B, 2) when
        the beacons do not move."""
        if k0 < self.base or k1 > min(self._rows_from, self._lit_from):
            raise ValueError(f"rows [{k0}, {k1}) are not all held (held from {self.base}, "
                             f"written to {min(self._rows_from, self._lit_from)})")
        out = {n: getattr(self, n)[k0 - self.base:k1 - self.base] for n in self._names()}
        if not self.moving:
            out["bw"] = self.bw
        return out

    def drop_before(self, k: int) -> None:
        """Let go of steps before k (already written elsewhere): the arrays keep the rows
        from k on, moved to their front."""
        k = min(k, self._rows_from, self._lit_from)
        d = k - self.base
        if d <= 0:
            return
        for name in self._names():
            a = getattr(self, name)
            a[:len(a) - d] = a[d:]
            a[len(a) - d:] = self._FILL[name]
        self.base = k

    def close(self, rec: EpisodeRecord, k_last: int, shown: np.ndarray) -> None:
        """Trim everything to steps 0..k_last (or base..k_last, once rows were dropped)
        into the record (views of the grown arrays: copying would add a third of their
        size at the end of a long run)."""
        self.flush()
        n = k_last + 1 - self.base
        self._ensure(k_last + 1)
        self.lit[self._lit_from - self.base:n] = shown
        rec.traj, rec.lit, rec.psi = self.traj[:n], self.lit[:n], self.psi[:n]
        rec.wheels, rec.plan, rec.traction = self.wheels[:n], self.plan[:n], self.traction[:n]
        rec.beacons_world = self.bw[:n] if self.moving else self.bw
        rec.measurements, rec.estimates = self.measurements, self.estimates
        rec.first_row = self.base


__all__ = ["EpisodeRecord", "Recorder", "RowTable", "TRAJECTORY_COLUMNS"]
