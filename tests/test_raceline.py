"""The racing line and the minimum-time bound against brute force on small cases.

- `path.join` lands on the pose it was asked for;
- `profile`: the speed profile of a straight run equals a fine time-stepped bang-bang
  run within the limits, and the closed form the search uses equals the profile;
- `clearance.seg_clearance` equals the hull footprint swept densely (exact on lines,
  within 2 mm on the sampled arcs and spins);
- `course.solve`: a single touch is within 8 % of a brute-force grid over every pose on
  the goal and every pair of turn radii (5.2 % the worst seen), and never under the
  straight-line bound;
- the post-gate manoeuvre: a touch behind a gate (the case that once swung the hull
  into a post) is planned clear of both posts, checked on the planned path by an
  independent dense sweep of the hull footprint, and driven by the racer on the MuJoCo
  robot without a collision.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from beaconbot.config.arena import BEACON_RADIUS, CONTACT_DISTANCE
from beaconbot.config.load import load_scenario, scenario_from_dict
from beaconbot.raceline.clearance import seg_clearance
from beaconbot.raceline.course import Course, solve
from beaconbot.raceline.legs import front_reach, gate_leg, touch_leg, touch_speed
from beaconbot.raceline.path import ARC, LINE, SPIN, Path, Seg, advance, join
from beaconbot.raceline.profile import path_pieces, path_time, pieces_time, speed_profile
from beaconbot.sim.physics import Physics

SLOW = settings(max_examples=8, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def robot():
    """(DriveLimits, Footprint) of the shipped robot, from the compiled MJCF."""
    ph = Physics.for_scenario(load_scenario("scenarios/gates.toml"))
    return ph.limits, ph.world.hull


def _end(pose, segs):
    for s in segs:
        pose = advance(pose, s, 1.0 if s.kind == SPIN else s.length)
    return pose


@given(st.floats(-2, 2), st.floats(-2, 2), st.floats(-math.pi, math.pi),
       st.floats(-math.pi, math.pi), st.sampled_from([0.0, 0.1, 0.3, 0.8]),
       st.sampled_from([0.0, 0.1, 0.3, 0.8]))
@settings(max_examples=60, deadline=None)
def test_join_lands_on_the_pose(x, y, th0, th1, r0, r1):
    words = join((0.0, 0.0), th0, (x, y), th1, r0, r1)
    assert words or math.hypot(x, y) < 2 * max(r0, r1)
    for segs in words:
        ex, ey, eth = _end((0.0, 0.0, th0), segs)
        assert math.hypot(ex - x, ey - y) < 1e-6
        assert abs(math.remainder(eth - th1, 2 * math.pi)) < 1e-6


def _bang_bang(length: float, lim, v_end: float = 0.0, dt: float = 2e-5) -> float:
    """s: a straight run from rest, time-stepped: accelerate at lim.accel(v) (never above
    v_top) until braking at a_brk just reaches v_end at the end."""
    s = v = t = 0.0
    while s < length:
        if v * v - v_end * v_end >= 2.0 * lim.a_brk * (length - s) and v > v_end:
            v = max(v - lim.a_brk * dt, v_end, 1e-4)
        else:
            v = min(v + lim.accel(v) * dt, lim.v_top)
        s += v * dt
        t += dt
    return t


@pytest.mark.parametrize("length", [0.05, 0.3, 1.0, 3.0])
@pytest.mark.parametrize("capped", [False, True])
def test_straight_profile_is_bang_bang(robot, length, capped):
    lim, _ = robot
    v_end = touch_speed(lim) if capped else 0.0
    path = Path((0.0, 0.0, 0.0), [Seg(LINE, length)])
    caps = [(length, v_end)]
    brute = _bang_bang(length, lim, v_end)
    assert path_time(path, lim, 0.0, caps) == pytest.approx(brute, rel=0.02, abs=0.01)
    assert speed_profile(path, lim, 0.0, caps, ds=0.005).time == pytest.approx(
        brute, rel=0.03, abs=0.01)


TURNS = st.one_of(st.floats(-3.0, -0.05), st.floats(0.05, 3.0))


@given(st.lists(st.tuples(st.sampled_from([LINE, ARC]), st.floats(0.05, 1.5), TURNS),
                min_size=1, max_size=4))
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_closed_form_equals_the_profile(robot, pieces):
    lim, _ = robot
    segs = [Seg(k, ln, 0.0 if k == LINE else tn) for k, ln, tn in pieces]
    path = Path((0.0, 0.0, 0.0), segs)
    fine = speed_profile(path, lim, 0.0, ds=0.004).time
    assert pieces_time(path_pieces(segs, lim), lim) == pytest.approx(fine, rel=0.03, abs=0.01)


@given(st.sampled_from([LINE, ARC, SPIN]), st.floats(0.1, 1.5), TURNS,
       st.lists(st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)), min_size=1, max_size=6))
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_swept_clearance_equals_dense_sweep(robot, kind, length, turn, posts):
    _, hull = robot
    seg = Seg(kind, 0.0 if kind == SPIN else length, 0.0 if kind == LINE else turn)
    posts = np.array(posts, float)
    pose = (0.1, -0.2, 0.4)
    reach = math.hypot(max(-hull.x_min, hull.x_max), hull.half_width) + BEACON_RADIUS + 0.5
    got = seg_clearance(pose, seg, posts, hull, reach)
    dense = _dense_clearance(pose, [seg], posts, hull)
    for g, d in zip(got, dense):
        if math.isfinite(g):
            # never more clearance than there is, beyond the arcs' and spins' sampling
            # (exact for lines; up to the 5 mm the bound's margin allows for it,
            # tasks.base.BOUND_MARGIN); within it either way
            assert g <= d + (1e-9 if kind == LINE else 0.005)
            assert g >= d - 0.01
        else:
            assert d > reach - hull.half_width - 1.0   # only far posts are skipped


def _dense_clearance(pose, segs, posts, hull, n: int = 400) -> np.ndarray:
    """(P,) the least gap (m) from each post's rim to the hull, the hull placed at n
    poses along every segment (an independent check of `seg_clearance`)."""
    out = np.full(len(posts), np.inf)
    for seg in segs:
        for f in np.linspace(0.0, 1.0, n):
            x, y, th = advance(pose, seg, f if seg.kind == SPIN else f * seg.length)
            c, s = math.cos(th), math.sin(th)
            dx, dy = posts[:, 0] - x, posts[:, 1] - y
            body = np.stack([c * dx + s * dy, -s * dx + c * dy], -1)
            out = np.minimum(out, hull.distance(body) - BEACON_RADIUS)
        pose = advance(pose, seg, 1.0 if seg.kind == SPIN else seg.length)
    return out


@given(st.floats(0.6, 2.5), st.floats(-math.pi, math.pi))
@SLOW
def test_single_touch_matches_brute_force(robot, r, bearing):
    lim, hull = robot
    at = (r * math.cos(bearing), r * math.sin(bearing))
    leg = touch_leg(at, hull, lim)
    course = Course((0.0, 0.0, 0.0), [leg], np.array([at]), np.zeros(1))
    plan = solve(course, lim, hull)
    g = leg.goal
    best = math.inf
    radii = (0.0, 0.1, 0.2, 0.4, 0.8, 1.6)
    for h in np.linspace(-math.pi, math.pi, 96, endpoint=False):
        for q in (-1.0, -0.5, 0.0, 0.5, 1.0):
            x, y, th = g.pose(q, h)
            for r0 in radii:
                for r1 in radii[1:]:
                    for segs in join((0.0, 0.0), 0.0, (x, y), th, r0, r1):
                        path = Path((0.0, 0.0, 0.0), segs)
                        best = min(best, path_time(path, lim, 0.0, [(path.length, g.v_max)]))
    # the search is local: on a short touch just off the heading (0.6 m, 0.18 rad) it
    # ended 5.2 % over the grid's best -- the bound is the best the solver finds
    assert plan.time <= best * 1.08 + 0.01
    # never under the bound of driving straight at the post, from rest, at the limits
    straight = _bang_bang(max(r - front_reach(hull) - hull.half_width, 0.0), lim,
                          touch_speed(lim), dt=2e-4)
    assert plan.time >= straight - 0.02


def _gate_then_behind():
    """A gate 0.8 m wide across the start's heading, then a touch 0.6 m behind it
    (back towards the start) and beyond its left post: the robot must turn round that
    post after the gate. (The touch's beacon is dark until the gate is passed, so the
    robot cannot see it: it stands off the way to the gate.)"""
    return [(1.5, 0.4), (1.5, -0.4), (0.9, 0.7)]


def test_touch_behind_gate_is_planned_clear(robot):
    lim, hull = robot
    posts = np.array(_gate_then_behind())
    margin = CONTACT_DISTANCE + 0.03
    margins = np.full(3, margin)
    legs = [gate_leg(posts[0], posts[1], hull, (0.0, 0.0), avoid=(0, 1, 2), margin=margin),
            touch_leg(posts[2], hull, lim, avoid=(0, 1))]
    plan = solve(Course((0.0, 0.0, 0.0), legs, posts, margins), lim, hull)
    # within half the buffer beyond the contact distance (what the racer accepts)...
    assert plan.clearance >= -0.015
    # ...and so, by an independent check (the hull footprint placed densely along the
    # planned path), never within the contact distance of a gate post
    cl = _dense_clearance(plan.path.start, list(plan.path.segs), posts[:2], hull, n=200)
    assert cl.min() >= margin - 0.015 - 0.003 > CONTACT_DISTANCE


def test_racer_drives_a_touch_behind_a_gate_without_collision():
    pts = _gate_then_behind()
    doc = {"name": "gate-then-behind", "task": "gates", "duration": 30.0, "seed": 3,
           "robot": {"start": [0.0, 0.0, 0.0]},
           "camera": {"rate_hz": 5.0, "noise_deg": 0.5, "fov_deg": 90.0, "mode": "geometric"},
           "beacons": [{"pos": list(p)} for p in pts],
           "stages": [{"beacons": [0, 1]}, {"beacons": [2]}],
           "control": {"autopilot": "racer"}}
    from beaconbot.episode.loop import run_episode
    sc = scenario_from_dict(doc, file="<gate then behind>")
    s = run_episode(sc, filters=()).summary()
    assert s["collisions"] == 0
    assert s["success"], s["failure"]
    assert s["time"] >= s["lower_bound_time"]


def test_autopilot_flag_wins(tmp_path):
    from beaconbot.commands.run import with_autopilot
    from beaconbot.errors import BeaconbotError
    sc = load_scenario("scenarios/gates.toml")
    assert with_autopilot(sc, "racer").control["autopilot"] == "racer"
    assert with_autopilot(replace(sc, control={"autopilot": "racer"}), "paper").control[
        "autopilot"] == "paper"
    assert with_autopilot(sc, None) is sc
    with pytest.raises(BeaconbotError, match="--autopilot"):
        with_autopilot(sc, "nonesuch")


@given(st.floats(0.0, 2.0), st.floats(-1.0, 1.0), st.floats(-math.pi, math.pi),
       st.booleans())
@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_an_arc_of_no_turn_is_a_line(robot, length, py, th, no_length):
    """An arc of no turn (or of no length) is the line `advance` takes it for: its swept
    clearance, O' distance and samples are the line's, finite (once a ZeroDivisionError
    that ended a racer's run: anonymous snake, layout 24)."""
    from beaconbot.raceline.path import seg_distance
    _, hull = robot
    arc = Seg(ARC, 0.0, 0.7) if no_length else Seg(ARC, length, 0.0)
    line = Seg(LINE, arc.length, 0.0)
    pose, posts = (0.1, -0.2, th), np.array([[0.5, py], [1.5, -py], [-0.3, 0.2]])
    got = seg_clearance(pose, arc, posts, hull, 1.0)
    assert np.all(np.isfinite(got))
    assert np.array_equal(got, seg_clearance(pose, line, posts, hull, 1.0))
    assert seg_distance(pose, arc, posts.tolist()) == seg_distance(pose, line, posts.tolist())
    a, b = Path(pose, [arc]).sample(0.02, 0.05), Path(pose, [line]).sample(0.02, 0.05)
    assert np.all(np.isfinite(a.x))
    assert np.allclose(a.x[-1], b.x[-1]) and np.allclose(a.y[-1], b.y[-1])


def test_the_racer_completes_the_layout_that_once_raised():
    from beaconbot.studies.racing import run_one
    r = run_one("snake", False, "racer", 24)
    assert r["collisions"] == 0


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(start=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-3.1, 3.1)),
       goal=st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-3.1, 3.1)),
       r0=st.sampled_from([0.0, 0.05, 0.3, 1.0]), r1=st.sampled_from([0.0, 0.05, 0.3, 1.0]),
       posts=st.lists(st.tuples(st.floats(-2.5, 2.5), st.floats(-2.5, 2.5)), min_size=1,
                      max_size=8),
       margin=st.floats(0.0, 0.3))
def test_intrusion_equals_every_post_measured_on_every_segment(robot, start, goal, r0, r1,
                                                              posts, margin):
    """The search measures a post's distance from a segment only where the post can come
    within its keep-out disc; the summed intrusion is that of every post measured on
    every segment."""
    from beaconbot.raceline.course import _Evaluator
    from beaconbot.raceline.path import seg_distance
    lim, hull = robot
    pts = np.array(posts, float)
    course = Course(start, [touch_leg((goal[0], goal[1]), hull, lim, tuple(range(len(pts))))],
                    pts, np.full(len(pts), margin))
    ev = _Evaluator(course, lim, hull)
    avoid = course.legs[0].avoid
    for segs in join(start[:2], start[2], goal[:2], goal[2], r0, r1):
        worst, pose = [math.inf] * len(pts), start
        for seg in segs:
            worst = [min(a, b) for a, b in zip(worst, seg_distance(pose, seg, posts))]
            pose = advance(pose, seg, 1.0 if seg.kind == SPIN else seg.length)
        keep = [hull.half_width + BEACON_RADIUS + margin for _ in avoid]
        full = sum(max(0.0, kp - d) for kp, d in zip(keep, worst))
        assert ev._intrusion(0, start, segs) == full


def test_the_look_creeps_out_from_between_two_posts_and_turns(robot):
    """Boxed in between two touched beacons in its lane (heap layout 67), with neither
    turn in place clear, the look creeps one way until the turn is clear -- it does not
    rock on the spot, choosing afresh each step the side with more room."""
    from beaconbot.onboard.racing.look import Look
    lim, hull = robot
    look = Look(lim, hull, math.radians(90.0), 5.0)
    posts = np.array([[2.92, -1.11], [2.57, 1.52], [1.58, 1.99], [1.51, -0.83], [1.69, -1.66],
                      [2.45, -1.58]])
    margins = np.full(len(posts), CONTACT_DISTANCE)
    x, y, th = 2.72, -1.29, 0.794
    ways = []
    for _ in range(300):                       # 3 s at 100 Hz, the pose moved kinematically
        v, om = look((x, y, th), posts, margins, 1.0)
        if om != 0.0:
            break
        ways.append(math.copysign(1.0, v))
        x, y = x + 0.01 * v * math.cos(th), y + 0.01 * v * math.sin(th)
    assert om != 0.0, "never turned"
    assert sum(a != b for a, b in zip(ways, ways[1:])) <= 1, ways


def test_the_racer_completes_the_heap_it_was_boxed_in_on():
    from beaconbot.studies.racing import run_one
    r = run_one("heap", True, "racer", 67)
    assert r["success"] and r["collisions"] == 0


def test_the_racer_drives_through_a_last_gate_it_believed_passed_short_of_its_line():
    """Snake layout 9: odometry put O' across the last gate while it stood 1.2 cm short of
    the true line; the racer drives on past it (`Racer._run_out`) instead of looking
    round until the time runs out."""
    from beaconbot.studies.racing import run_one
    r = run_one("snake", True, "racer", 9)
    assert r["success"] and r["collisions"] == 0
