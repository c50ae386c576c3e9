"""Task `beacon`: drive to the lit beacon and touch it; it goes dark and the next stage's
beacon lights up. Stages in order, one beacon each; only the current stage's beacon is
lit."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from beaconbot.config.schema import Beacon, RobotConfig, Scenario
from beaconbot.tasks.base import Referee, TaskRules, dead_lamps

#: random layouts (the batch engine's, `random_episode`): beacons uniform in area in an
#: annulus of this range (m) round the start, this far apart (m); the start uniform in
#: +- LAYOUT_START_JITTER m round the scenario's, its heading uniform in [-pi, pi)
LAYOUT_RANGE = (0.8, 3.0)
LAYOUT_SPACING = 0.8
LAYOUT_START_JITTER = 0.5


class StageReferee(Referee):
    """Stages in order; only the current stage's beacons are lit, and a stage of one
    beacon is done by touching it (beacon, gates)."""

    relights = True

    def meant_to_touch(self) -> np.ndarray:
        m = np.zeros(self.n, bool)
        if self.stage < len(self.sc.stages):
            st = self.sc.stages[self.stage].beacons
            if len(st) == 1:
                m[st[0]] = True
        return m


class StagedRules(TaskRules):
    """Rules of the tasks with a course card of stages (beacon, gates, snake)."""

    def shortfall(self, rec) -> str:
        r, sc = rec.referee, self.sc
        why = "time limit reached"
        if r.stage < len(sc.stages):
            why += (f" at stage {r.stage} of {len(sc.stages)} "
                    f"(beacons {list(sc.stages[r.stage].beacons)})")
        return why + dead_lamps(rec)


class BeaconRules(StagedRules):
    referee_class = StageReferee
    LAYOUT_STREAM = 5

    @staticmethod
    def draw_layout(rng) -> dict:
        """3-5 beacons, one a stage, uniform (in area) in the annulus LAYOUT_RANGE m round
        the start (at the origin heading +x), LAYOUT_SPACING m apart; 20 s plus 10 s a
        stage."""
        n = int(rng.integers(3, 6))
        lo, hi = LAYOUT_RANGE
        pts: list[tuple[float, float]] = []
        while len(pts) < n:
            r = math.sqrt(rng.uniform(lo * lo, hi * hi))
            a = rng.uniform(-math.pi, math.pi)
            p = (r * math.cos(a), r * math.sin(a))
            if all(math.dist(p, q) >= LAYOUT_SPACING for q in pts):
                pts.append(p)
        return {"beacons": pts, "stages": [[i] for i in range(n)], "duration": 20.0 + 10.0 * n}

    def random_episode(self, seed: int) -> Scenario:
        """This scenario with a random start and beacons, drawn from
        `np.random.default_rng([seed, 0xBEAC])` (a stream apart from the camera's): the
        start position uniform within +-LAYOUT_START_JITTER m of the scenario's, the start
        heading uniform in [-pi, pi), and each beacon uniform (in area) in the annulus
        LAYOUT_RANGE m round the start, at least LAYOUT_SPACING m from the others -- so
        every layout passes the scenario rules (no overlaps, start clear). Stages, camera
        and the rest are the scenario's."""
        sc = self.sc
        g = np.random.default_rng([seed, 0xBEAC])
        x0 = float(sc.robot.start[0] + g.uniform(-LAYOUT_START_JITTER, LAYOUT_START_JITTER))
        y0 = float(sc.robot.start[1] + g.uniform(-LAYOUT_START_JITTER, LAYOUT_START_JITTER))
        h0 = float(g.uniform(-math.pi, math.pi))
        pts: list[tuple[float, float]] = []
        lo, hi = LAYOUT_RANGE
        while len(pts) < len(sc.beacons):
            r = math.sqrt(g.uniform(lo * lo, hi * hi))
            a = g.uniform(-math.pi, math.pi)
            p = (round(x0 + r * math.cos(a), 6), round(y0 + r * math.sin(a), 6))
            if all(math.dist(p, q) >= LAYOUT_SPACING for q in pts):
                pts.append(p)
        return replace(sc, seed=int(seed), beacons=tuple(Beacon(pos=p) for p in pts),
                       robot=RobotConfig(start=(x0, y0, h0)))

class BeaconRefereeN:
    """`StageReferee`'s twin for task beacon, N episodes at once (the batch engine).

    The same judging on the same footprint test, vectorised; the scalar referee's
    shortcut (`Referee._clearances_near`: the exact test only for posts near the hull) is
    skipped -- the full footprint test gives the same events and min_clearance."""

    def __init__(self, scenario: Scenario, hull, n: int):
        self.hull, self.N = hull, n
        B, S = len(scenario.beacons), len(scenario.stages)
        self.S = S
        self.stage_beacon = np.array([st.beacons[0] for st in scenario.stages], int)
        self.stage = np.zeros(n, int)
        self.lit = np.zeros((n, B), bool)
        self.lit[:, self.stage_beacon[0]] = True
        self.touched = np.zeros((n, B), bool)
        self.in_contact = np.zeros((n, B), bool)
        self.legit = np.zeros((n, B), bool)
        self.min_clearance = np.full(n, np.inf)
        self.finished_at = np.full(n, np.nan)
        self.collisions = np.zeros(n, int)
        self.events: list[list] = [[] for _ in range(n)]

    def update(self, t: float, beacons_world: np.ndarray, pose: np.ndarray,
               A: np.ndarray) -> None:
        """beacons_world (N, B, 2), pose (N, 3) true; A (N,) bool: the episodes judged."""
        from beaconbot.config.arena import BEACON_RADIUS, CONTACT_DISTANCE
        ch, sh = np.cos(pose[:, 2])[:, None], np.sin(pose[:, 2])[:, None]
        rel = beacons_world - pose[:, None, :2]
        body = np.stack([ch * rel[..., 0] + sh * rel[..., 1],
                         -sh * rel[..., 0] + ch * rel[..., 1]], -1)
        clearance = self.hull.distance(body) - BEACON_RADIUS
        contact = clearance <= CONTACT_DISTANCE
        new = A[:, None] & contact & ~self.in_contact
        # leave contact only with some margin, so one graze is one event
        keep = self.in_contact & (clearance <= 2 * CONTACT_DISTANCE)
        self.in_contact = np.where(A[:, None], contact | keep, self.in_contact)
        self.legit &= self.in_contact
        goal = np.zeros_like(self.lit)
        gr = self.stage < self.S
        goal[np.flatnonzero(gr), self.stage_beacon[self.stage[gr]]] = True
        others = A[:, None] & ~goal & ~self.legit & ~self.touched
        self.min_clearance = np.minimum(self.min_clearance,
                                        np.where(others, clearance, np.inf).min(1))
        for e in np.flatnonzero(new.any(1)).tolist():
            for i in np.flatnonzero(new[e]).tolist():
                self._touch(t, e, i, goal[e, i])

    def _touch(self, t: float, e: int, i: int, goal: bool) -> None:
        if goal:
            self.events[e].append((t, "touch", i))
            self.touched[e, i] = self.legit[e, i] = True
            self.stage[e] += 1                         # Referee._next_stage
            if self.stage[e] >= self.S:
                self.finished_at[e] = t
            self.lit[e] = False                        # Referee._light_stage
            if self.stage[e] < self.S:
                self.lit[e, self.stage_beacon[self.stage[e]]] = True
        elif not self.touched[e, i]:
            self.events[e].append((t, "collision", i))
            self.collisions[e] += 1


__all__ = ["BeaconRules", "BeaconRefereeN", "StageReferee", "StagedRules"]
