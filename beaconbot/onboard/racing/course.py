"""Each task's goals for the racer, and what the robot believes of them.

A `RaceCourse` knows the course card (which beacons make each stage; never where they
are) and, each control step, from the robot's estimates in the odometry frame
(`Seen`: means, known, last bearing time, uncertainty), keeps its beliefs: which beacons
are touched, which goals are done, the stage. `goals()` is what is left to do, in order
(`Goal`: a touch, a gate to pass, a loop round a post); `avoid(k)` the beacons the hull
must keep clear of on the way to the k-th of them. The racer plans through the first few
goals whose beacons it knows.

Beliefs, from the robot's own evidence:
- a touch is believed done when the hull's front has reached the target's estimate
  (within its uncertainty), and undone when the beacon is seen lit again later (the
  judges put out a touched beacon): the robot never waits for the lamp to go dark --
  but for a beacon whose touch the lamp refuted so once (`refuted`: its estimate was
  short, a range that driving straight at it does not correct), whose touch is then
  believed only when its lamp goes dark in view, or the next stage's beacons show;
- a gate or a loop is passed when O' crosses its segment (the gate's posts, or the ray
  outside a post), by odometry;
- where only the current stage is lit (beacon, gates), a lit beacon seen tells the
  stage: seeing the next stage's beacons confirms a touch, seeing the old one lit again
  takes the stage back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from beaconbot.geometry import ranked_orders
from beaconbot.onboard.planning.base import lit_stage
from beaconbot.raceline.legs import front_reach

#: s a bearing stays "recent" (a lamp seen this recently is lit)
RECENT = 0.45
#: a target estimated within this much of its uncertainty is believed reached only if
#: its estimate is this sure (m); else the robot waits for its lamp to go dark
SURE = 0.04
#: frames without a bearing of a beacon in view (within DARK_RANGE m) that mean its
#: lamp went dark
DARK_FRAMES, DARK_RANGE = 2, 0.9


class Seen(NamedTuple):
    """The robot's estimates in the odometry frame: pos (B, 2) m, known (B,) bool,
    last_seen (B,) s, sigma (B,) m (the larger standard deviation of each estimate),
    missed (B,) camera frames arrived since each one's last bearing, in_view (B,) bool
    (its estimate is well inside the camera's field of view, within DARK_RANGE),
    sigma_range (B,) m (the standard deviation along the line of sight from O')."""

    pos: np.ndarray
    known: np.ndarray
    last_seen: np.ndarray
    sigma: np.ndarray
    missed: np.ndarray
    in_view: np.ndarray
    sigma_range: np.ndarray


@dataclass(frozen=True)
class Goal:
    """kind: "touch" (beacons = (i,)), "gate" ((a, b)) or "loop" ((post, other): round
    post, crossing the ray from it away from other against the gate's sense)."""

    kind: str
    beacons: tuple


class RaceCourse:
    """The course card's stages in order (beacon, gates, snake): a one-beacon stage is a
    touch, a two-beacon stage a gate. only_stage_lit: only the current stage's beacons
    are lit (beacon, gates). hull: the footprint; n: beacons on the card."""

    only_stage_lit = True

    def __init__(self, scenario, hull):
        self.sc, self.hull = scenario, hull
        self.n = len(scenario.beacons)
        self.stage = 0
        self.touched: set = set()
        self.touched_at: dict = {}
        #: beacons whose believed touch their lamp, seen lit after it, refuted
        self.refuted: set = set()
        self.gate_sense: dict = {}            # goal index -> sense it is crossed in
        self._side = None                     # side of the next segment O' was on
        self.changed = False                  # a goal was done (or undone) this step

    # ---- what is left
    def goals(self) -> list[Goal]:
        out = []
        for st in self.sc.stages[self.stage:]:
            b = tuple(st.beacons)
            out.append(Goal("touch" if len(b) == 1 else "gate", b))
        return out

    def finished(self) -> bool:
        return not self.goals()

    def avoid(self, k: int) -> tuple[int, ...]:
        """Beacons to keep clear of on the way to goal k: every beacon not touched,
        except a touch goal's own."""
        g = self.goals()[k]
        own = set(g.beacons) if g.kind == "touch" else set()
        return tuple(i for i in range(self.n) if i not in self.touched and i not in own)

    # ---- beliefs
    def update(self, t: float, seen: Seen, pose) -> None:
        """One step of evidence: seen (odometry frame), pose (x, y, heading) of O'."""
        self.changed = False
        self._untouch(t, seen)
        if self.only_stage_lit:
            self._sync_stage(t, seen)
        goals = self.goals()
        if not goals:
            return
        g = goals[0]
        if not seen.known[list(g.beacons)].all():
            self._side = None
            return
        if g.kind == "touch":
            i = g.beacons[0]
            if ((i not in self.refuted and self.reached(i, seen, pose))
                    or (seen.in_view[i] and seen.missed[i] >= DARK_FRAMES)):
                self._done_touch(t, i)
        elif self._crossed(pose, *self._segment(g, seen)):
            self._done_pass()

    def reached(self, i: int, seen: Seen, pose, sure: float = SURE) -> bool:
        """The hull's front has reached beacon i's estimate (within twice its
        uncertainty), and the estimate is within `sure` m."""
        d = math.hypot(seen.pos[i, 0] - pose[0], seen.pos[i, 1] - pose[1])
        return seen.sigma[i] < sure and d <= front_reach(self.hull, 0.0) + 2.0 * seen.sigma[i] + 0.02

    def _done_touch(self, t: float, i: int) -> None:
        self.touched.add(i)
        self.touched_at[i] = t
        self._advance()

    def _done_pass(self) -> None:
        self._advance()

    def _advance(self) -> None:
        self.stage += 1
        self._side = None
        self.changed = True

    def _untouch(self, t: float, seen: Seen) -> None:
        """A beacon believed touched but seen lit well after: not touched after all."""
        for i in list(self.touched):
            if seen.last_seen[i] > self.touched_at[i] + RECENT:
                self.touched.discard(i)
                self.refuted.add(i)
                self.changed = True
                self._undo(i)

    def _undo(self, i: int) -> None:
        """Beacon i was not touched: back to its stage."""
        for j, st in enumerate(self.sc.stages):
            if i in st.beacons:
                self.stage = min(self.stage, j)
        self._side = None

    def _sync_stage(self, t: float, seen: Seen) -> None:
        """Only the current stage is lit: the lit beacons seen recently (and not believed
        touched since) tell the stage."""
        lit = {i for i in range(self.n) if t - seen.last_seen[i] < RECENT
               and not (i in self.touched and seen.last_seen[i] <= self.touched_at[i] + RECENT)}
        j = lit_stage(lit, self.sc.stages, self.stage)
        if j is None or j == self.stage:
            return
        stages = self.sc.stages
        for k in range(self.stage, j):       # stages skipped: done
            for i in stages[k].beacons:
                if len(stages[k].beacons) == 1 and i not in self.touched:
                    # touched now, as far as the robot knows (a time kept from a touch
                    # refuted earlier would undo this one at once, and the stage would
                    # flip back and forth each step)
                    self.touched.add(i)
                    self.touched_at[i] = t
        self.stage = j
        self._side = None
        self.changed = True

    def _segment(self, g: Goal, seen: Seen):
        """(a, b, sense or None) of the segment goal g crosses, odometry frame."""
        a, b = seen.pos[g.beacons[0]], seen.pos[g.beacons[1]]
        return a, b, None

    def _crossed(self, pose, a, b, sense) -> bool:
        """O' went from one side of segment a-b to the other (in `sense`, if given:
        the crossing direction's angle), between its ends."""
        ux, uy = b[0] - a[0], b[1] - a[1]
        side = ux * (pose[1] - a[1]) - uy * (pose[0] - a[0])
        prev, self._side = self._side, side
        if prev is None or prev * side > 0 or side == prev:
            return False
        f = ((pose[0] - a[0]) * ux + (pose[1] - a[1]) * uy) / max(ux * ux + uy * uy, 1e-12)
        if not -0.05 <= f <= 1.05:
            return False
        if sense is not None:
            nx, ny = math.cos(sense), math.sin(sense)
            if (-uy * nx + ux * ny) * (side - prev) < 0:
                return False
        return True


class SnakeCourse(RaceCourse):
    """The snake: every gate lit from the start, passed in order."""

    only_stage_lit = False


class HeapCourse(RaceCourse):
    """The heap: every beacon lit; touch each once, in the order that is quickest from
    here (`geometry.ranked_orders` over the beacons known and not touched, kept while it
    stays within 10 % of the best: estimates wander, and a flip-flop costs more)."""

    only_stage_lit = False
    KEEP = 1.1

    def __init__(self, scenario, hull):
        super().__init__(scenario, hull)
        self.order: list[int] = []
        self._pose = (0.0, 0.0, 0.0)

    def goals(self) -> list[Goal]:
        return [Goal("touch", (i,)) for i in self.order]

    def finished(self) -> bool:
        return len(self.touched) >= self.n

    def avoid(self, k: int) -> tuple[int, ...]:
        return ()

    def update(self, t, seen, pose) -> None:
        self._reorder(seen, pose)
        super().update(t, seen, pose)

    def _advance(self) -> None:
        self.order = [i for i in self.order if i not in self.touched]
        self.changed = True

    def _undo(self, i: int) -> None:
        pass

    def _reorder(self, seen: Seen, pose) -> None:
        left = [i for i in range(self.n) if i not in self.touched and seen.known[i]]
        if not left:
            self.order = []
            return
        pts = seen.pos[left]
        best = [left[k] for k in ranked_orders(pose, pts, 1)[0]]
        cur = [i for i in self.order if i in left] + [i for i in left if i not in self.order]
        if cur != best and _tour(pose, seen.pos, cur) > self.KEEP * _tour(pose, seen.pos, best):
            cur = best
        if cur != self.order:
            self.changed = True
        self.order = cur


def _tour(pose, pos, order) -> float:
    """m: path length of the order from pose, plus 0.3 m a radian of heading change."""
    x, y, h, cost = pose[0], pose[1], pose[2], 0.0
    for i in order:
        dx, dy = pos[i, 0] - x, pos[i, 1] - y
        a = math.atan2(dy, dx)
        cost += math.hypot(dx, dy) + 0.3 * abs(math.remainder(a - h, 2 * math.pi))
        x, y, h = pos[i, 0], pos[i, 1], a
    return cost


class FigureEightCourse(RaceCourse):
    """The figure eight: through the gate, round one post and back through, round the
    other and back, `laps` times (2 laps + 1 passes, 2 laps loops). The post looped
    first is the one on the side the robot comes from (`first`: chosen at the first
    plan by the racer, as the faster)."""

    only_stage_lit = False

    def __init__(self, scenario, hull):
        super().__init__(scenario, hull)
        self.laps = scenario.laps or 1
        self.first = 0
        self.sense: float | None = None        # the gate's sense of crossing (rad)

    def goals(self) -> list[Goal]:
        a, b = self.sc.stages[0].beacons
        seq = [Goal("gate", (a, b))]
        posts = ((a, b), (b, a)) if self.first == 0 else ((b, a), (a, b))
        for k in range(2 * self.laps):
            seq += [Goal("loop", posts[k % 2]), Goal("gate", (a, b))]
        return seq[self.stage:]

    def avoid(self, k: int) -> tuple[int, ...]:
        return tuple(range(self.n))

    def _segment(self, g: Goal, seen: Seen):
        if g.kind == "gate":
            a, b = seen.pos[g.beacons[0]], seen.pos[g.beacons[1]]
            return a, b, self.sense
        p, o = seen.pos[g.beacons[0]], seen.pos[g.beacons[1]]
        u = (p - o) / max(float(np.hypot(*(p - o))), 1e-9)
        rev = None if self.sense is None else self.sense + math.pi
        return p, p + 3.0 * u, rev


__all__ = ["RaceCourse", "SnakeCourse", "HeapCourse", "FigureEightCourse", "Goal", "Seen",
           "RECENT"]
