"""The racer's beliefs of its course (onboard/racing/course.py), from its own evidence.

- a touch believed from the estimate (the hull's front at it) and refuted by the lamp
  seen lit after it is not believed from the estimate again -- only when the lamp goes
  dark in view: the estimate was short, and driving straight at a beacon does not
  correct a range (layout 14 of task beacon looped on such a touch until its time ran
  out);
- the next stage's beacon seen lit marks the stage before it done, and a time kept from
  a refuted touch does not undo that at once (the stage flipped back and forth each
  control step);
- a look counts the turn the robot made, not the one it commanded.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from beaconbot.config.load import scenario_from_dict
from beaconbot.onboard.racing.course import DARK_FRAMES, RECENT, RaceCourse, Seen
from beaconbot.raceline.legs import front_reach
from beaconbot.sim.physics import Physics


@pytest.fixture(scope="module")
def course_and_hull():
    doc = {"name": "two-touches", "task": "beacon", "duration": 20.0, "seed": 1,
           "robot": {"start": [0.0, 0.0, 0.0]},
           "camera": {"rate_hz": 5.0, "noise_deg": 0.5, "fov_deg": 90.0, "mode": "geometric"},
           "beacons": [{"pos": [1.0, 0.0]}, {"pos": [0.0, 1.5]}],
           "stages": [{"beacons": [0]}, {"beacons": [1]}]}
    sc = scenario_from_dict(doc, file="<two touches>")
    hull = Physics.for_scenario(sc).world.hull
    return sc, hull


def _seen(last_seen, missed=(0, 0), in_view=(True, False)):
    pos = np.array([[1.0, 0.0], [0.0, 1.5]])
    return Seen(pos, np.array([True, True]), np.array(last_seen, float),
                np.array([0.01, 0.01]), np.array(missed), np.array(in_view),
                np.array([0.01, 0.01]))


def test_a_refuted_touch_waits_for_the_lamp(course_and_hull):
    sc, hull = course_and_hull
    c = RaceCourse(sc, hull)
    at = (1.0 - front_reach(hull, 0.0), 0.0, 0.0)      # the front at the estimate
    c.update(5.0, _seen([5.0, -np.inf]), at)
    assert c.touched == {0} and c.stage == 1
    c.update(5.0 + RECENT + 0.1, _seen([5.0 + RECENT + 0.1, -np.inf]), at)   # still lit
    assert c.touched == set() and c.stage == 0 and c.refuted == {0}
    t = 6.0
    c.update(t, _seen([t, -np.inf]), at)                # at the estimate again: not believed
    assert c.touched == set() and c.stage == 0
    c.update(t + 0.4, _seen([t, -np.inf], missed=(DARK_FRAMES, 0)), at)   # dark in view
    assert c.touched == {0} and c.stage == 1


def test_the_next_stage_seen_keeps_its_stage(course_and_hull):
    sc, hull = course_and_hull
    c = RaceCourse(sc, hull)
    far = (0.0, 0.0, 0.0)
    at = (1.0 - front_reach(hull, 0.0), 0.0, 0.0)
    c.update(2.0, _seen([2.0, -np.inf]), at)
    c.update(2.0 + RECENT + 0.1, _seen([2.0 + RECENT + 0.1, -np.inf]), far)  # refuted
    assert c.stage == 0 and c.refuted == {0}
    # later beacon 0 goes dark and beacon 1 lights: seen, the stage moves on, and stays
    for k in range(5):
        t = 9.0 + 0.01 * k
        c.update(t, _seen([4.0, 9.0], in_view=(False, True)), far)
        assert c.stage == 1 and 0 in c.touched, k


def test_layout_once_stuck_on_a_refuted_touch_completes():
    from beaconbot.studies.racing import run_one
    r = run_one("beacon", True, "racer", 14)
    assert r["success"] and r["collisions"] == 0, r["stop_reason"]


def test_a_look_counts_the_turn_the_robot_made():
    """The racer moves on for a new view after a whole turn without its goal: the turn
    it made (odometry), not the one it commanded -- a turn rising from rest, or broken
    off to back away, has not looked as far as its command says."""
    from beaconbot.episode.loop import Episode
    from beaconbot.studies.racing import race_scenario
    ep = Episode(race_scenario("beacon", True, "racer", 0), filters=())
    racer, looked, turned, head = ep.autopilot, [], 0.0, 0.0
    while ep.step() and ep.task.k * ep.task.dt < 5.0:
        th = racer.odometry.pose[2]
        d = abs(math.remainder(th - head, 2 * math.pi))
        head = th
        if racer.mode == "look":
            turned += d
            looked.append((racer._looked, turned))
        else:
            turned = 0.0
    assert looked and max(a for a, _ in looked) > 1.0          # it did look round
    # each look's count from its start is at most the turn made since
    assert all(a <= b + 1e-9 for a, b in looked)
