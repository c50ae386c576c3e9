"""The course as "gates" mode knows it: gate geometry, the course frame, the gates passed.

The robot knows how many gates the slalom has and the competition's gate geometry (a gate
is two posts GATE_WIDTH apart; posts of different gates are farther apart than that), not
where the posts are. This module owns what follows from that and from odometry:

- the constants shared by the binding modes (CHI2_2_99, GATE_WIDTH, PAIR_SIGMA) and the
  gate line of a course direction (`gate_line`);
- `CourseFrame`: the odometry frame (the start frame, by dead reckoning: `_odo`), the
  course direction (`_course`; the start heading, STRAIGHT_COURSE), the course axis (the
  odometry x axis), and where a point lies relative to the gate passed last (`_along`,
  `_beyond_passed`, `_within_spacing`).

Positions m: body frame O'X'Y' (X' forward, Y' left) unless named "odometry frame";
headings rad, counter-clockwise.
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.geometry import pose_compose, wrap_angle_float
from beaconbot.onboard.tracking.slots import SlotBinding

CHI2_2_99 = 9.21
#: m: the separation of a gate's two posts that "gates" mode accepts. Competition gates are
#: 0.7-1.0 m wide and posts of different gates are at least 1.3 m apart (beaconbot.layouts);
#: the window leaves room for estimate error on both sides.
GATE_WIDTH = (0.55, 1.2)
#: m: only tracks this well localised (largest standard deviation of the position) are
#: paired into a gate; a fresh track's range is anything along its line of sight
PAIR_SIGMA = 0.25


def gate_line(course: float) -> np.ndarray:
    """Unit vector (2,) along a gate's line, square to the course direction (rad), to its
    left (the gates of a slalom are square to the course)."""
    return np.array([-math.sin(course), math.cos(course)])


def well_known(P, sigma: float = PAIR_SIGMA) -> bool:
    """The position's largest standard deviation (covariance P (2, 2) m^2) is below sigma
    (m)."""
    return float(np.linalg.eigvalsh(P)[-1]) < sigma ** 2


class CourseFrame(SlotBinding):
    """The course frame and the record of gates passed ("gates" mode's base).

    State (`_init_course`): `retired` (ids of tracks of gates already passed, or left
    behind: never candidates again), `course_heading` (rad, odometry frame), `_odo` (the
    robot's odometry pose at the last `estimates` call), `_passed_at` (odometry-frame
    midpoint of the gate passed last, or None), `_passed_off` (m: that gate's centre left
    of the course axis), `_passes` (a stack of (_passed_at, _passed_off before, was a half
    gate), one per pass, popped when the planner goes back a stage).
    """

    #: m: posts of the next gate lie this far beyond the last passed gate's line at least
    PASSED_MARGIN = 0.4
    #: m: ... and this far beyond it when the gate passed last was a pair (both posts well
    #: known, so its line is): gates are farther apart than REDO_SPACING. A track just
    #: beyond a pair's line is most often a post of that gate seen again after the turn,
    #: its range wrong: taken as the next gate's half-gate anchor, the robot "passed" it
    #: at once and turned into the real post. After a half gate the margin stays
    #: PASSED_MARGIN, for the redo needs the real gate found just beyond it. Snake,
    #: identities off, layouts 0-99 / 100-199 / 200-399: 92 / 86 / 173 (of 200) with
    #: PASSED_MARGIN after every gate, 92 / 89 / 184 with this (0.9 m after every gate,
    #: half gates included: 86 / 92 / 179; the redo could no longer see the real gate).
    #: 0 switches it off
    PASSED_MARGIN_PAIR = 0.9
    #: m: the next gate's midpoint lies at most this far beyond the gate passed last, along
    #: the course (a slalom's gates are 1.3-1.8 m apart, beaconbot.layouts): a pair
    #: farther on is the gate after next, seen while the next one's posts are not yet well
    #: known. Without this rule the robot skipped that gate and drove on to the one after
    #: (0 switches it off)
    GATE_SPACING_MAX = 2.2
    #: the slalom is straight: its course is the start heading for every gate (the robot
    #: starts facing along it; odometry keeps that heading to a fraction of a degree). With
    #: False the course is the robot's own heading when each stage began, which through a
    #: gate may be 30 deg askew: the robot then explored off the slalom past the next gate
    #: (snake, layouts 0-99: 51 -> 57 of 100; 100-199: 48 -> 50)
    STRAIGHT_COURSE = True

    def _init_course(self) -> None:
        """The state of a fresh course: nothing passed, the course along the start heading."""
        self.retired: set[int] = set()     # tracks of gates already passed, or left behind
        self.course_heading = 0.0          # odometry heading of the course (rad)
        self._passed_at = None             # odometry-frame midpoint of the gate passed last
        self._passed_off = None            # m: that gate's centre left of the course axis
        self._passes: list = []            # (_passed_at, _passed_off before, was half) a pass
        self._odo = (0.0, 0.0, 0.0)

    def _course(self) -> float:
        """The course direction in the body frame now (rad), by odometry: the start heading
        (STRAIGHT_COURSE), else the heading the robot had when the current stage began."""
        return wrap_angle_float(self.course_heading - self._odo[2])

    def _to_odo(self, m) -> np.ndarray:
        """Body-frame point -> odometry frame (the start frame, by dead reckoning)."""
        return pose_compose(self._odo, (m[0], m[1], 0.0))[:2]

    def _off_axis(self, m) -> float:
        """How far (m) body-frame point m lies to the left of the course axis: the line
        from the start position along the start heading, i.e. the odometry frame's x axis
        (a straight slalom, as STRAIGHT_COURSE has it)."""
        return float(self._to_odo(m)[1])

    def _last_pass_half(self) -> bool:
        """A gate was passed, and the one passed last was a half gate."""
        return bool(self._passes) and self._passes[-1][2]

    def _along(self, m) -> float:
        """How far (m) body-frame point m lies beyond the line of the gate passed last,
        along the course heading (call only once a gate was passed)."""
        q = self._to_odo(m) - self._passed_at
        h = self.course_heading
        return float(q[0] * math.cos(h) + q[1] * math.sin(h))

    def _beyond_passed(self, m) -> bool:
        """The course only goes forward: a post of a gate to come lies at least
        PASSED_MARGIN (PASSED_MARGIN_PAIR after a pair) beyond the line of the gate passed
        last (along the course heading).
        This keeps the posts of a passed gate, seen again as new tracks after a turn, from
        being taken for the next gate."""
        if self._passed_at is None:
            return True
        margin = self.PASSED_MARGIN
        if self.PASSED_MARGIN_PAIR and not self._last_pass_half():
            margin = self.PASSED_MARGIN_PAIR
        return self._along(m) > margin

    def _within_spacing(self, m) -> bool:
        """Body-frame point m is at most GATE_SPACING_MAX beyond the gate passed last
        (always, before the first gate or with the rule switched off)."""
        return (self._passed_at is None or self.GATE_SPACING_MAX <= 0
                or self._along(m) <= self.GATE_SPACING_MAX)


__all__ = ["CHI2_2_99", "GATE_WIDTH", "PAIR_SIGMA", "gate_line", "well_known", "CourseFrame"]
