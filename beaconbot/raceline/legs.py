"""The legs of the festival's tasks, from posts and the hull (`course.Leg`).

- a touch: the hull's front meets the post, O' `front_reach` behind its centre with the
  centre within the front's half-width of the heading line, at no more than the touch
  speed `touch_speed`;
- a gate: O' crosses the segment between the posts shrunk at each end by the hull's
  half-width, the post's radius and a margin (so the hull passes clear when square to
  the gate; the clearance test on the swept hull judges the rest), in the sense away
  from where the robot comes from;
- a loop round a post (figure eight): O' crosses the ray from the post away from the
  other post, in the sense opposite to the gate's, at least the hull's half-width, the
  post's radius and a margin out.
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.config.arena import BEACON_RADIUS, CONTACT_DISTANCE
from beaconbot.geometry import Footprint
from beaconbot.params import DriveLimits
from beaconbot.raceline.course import Cross, Leg, Touch

#: m: how far out from a post the ray a figure-eight loop crosses reaches
LOOP_RAY = 0.6


def touch_speed(lim: DriveLimits) -> float:
    """m/s: the fastest touch: from this speed the robot, braking at its traction limit,
    stops within the CONTACT_DISTANCE gap at which the judges count the touch, so a touch
    never has to be a ram (sqrt(2 a_brk CONTACT_DISTANCE); 0.57 m/s for the shipped
    robot)."""
    return math.sqrt(2.0 * lim.a_brk * CONTACT_DISTANCE)


def front_reach(hull: Footprint, gap: float = CONTACT_DISTANCE) -> float:
    """m: from O' to the centre of a post the hull's front is `gap` from."""
    return hull.x_max + BEACON_RADIUS + gap


def touch_leg(at, hull: Footprint, lim: DriveLimits, avoid=(), *, gap: float = CONTACT_DISTANCE,
              offset: float | None = None) -> Leg:
    """Touch the post at `at` with the front, the front `gap` (m) from it."""
    return Leg(Touch((float(at[0]), float(at[1])), front_reach(hull, gap),
                     hull.half_width if offset is None else offset, touch_speed(lim)),
               tuple(avoid))


def _unit(d) -> np.ndarray:
    d = np.asarray(d, float)
    return d / max(float(np.hypot(*d)), 1e-12)


def gate_leg(a, b, hull: Footprint, came_from, avoid=(), *, margin: float = CONTACT_DISTANCE,
             max_angle: float = 1.2, sense: float | None = None) -> Leg:
    """Cross the gate a-b (post centres) away from the point came_from (or in the sense
    `sense`, rad), O' at least hull half-width + post radius + margin from each post."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    u = _unit(b - a)
    w = float(np.hypot(*(b - a)))
    inset = min(hull.half_width + BEACON_RADIUS + margin, 0.5 * w)
    n = np.array([-u[1], u[0]])
    if sense is None:
        mid = 0.5 * (a + b)
        if float(n @ (mid - np.asarray(came_from, float))) < 0:
            n = -n
        sense = math.atan2(n[1], n[0])
    p, q = a + inset * u, b - inset * u
    return Leg(Cross(tuple(p.tolist()), tuple(q.tolist()), float(sense), max_angle), tuple(avoid))


def loop_leg(post, other, hull: Footprint, gate_sense: float, avoid=(), *,
             margin: float = CONTACT_DISTANCE, max_angle: float = 1.2) -> Leg:
    """Round `post` (figure eight): cross the ray from it away from `other`, against the
    gate's sense of crossing."""
    post = np.asarray(post, float)
    u = _unit(post - np.asarray(other, float))
    inset = hull.half_width + BEACON_RADIUS + margin
    p, q = post + inset * u, post + (inset + LOOP_RAY) * u
    return Leg(Cross(tuple(p.tolist()), tuple(q.tolist()),
                     math.remainder(gate_sense + math.pi, 2 * math.pi), max_angle), tuple(avoid))


def figure_eight_legs(a, b, laps: int, hull: Footprint, came_from, avoid=(), *,
                      first: int = 0, margin: float = CONTACT_DISTANCE) -> list[Leg]:
    """Through the gate a-b, then round one post and back through it, round the other
    and back, `laps` times (2 laps + 1 passes); first: 0 round a first, 1 round b. The
    search starts from loops of 0.3 m round the posts, each pass through the gate
    turned 0.6 rad towards the post it loops round next, or away from it."""
    g = gate_leg(a, b, hull, came_from, avoid, margin=margin)
    sense = g.goal.normal
    posts = (np.asarray(a, float), np.asarray(b, float))
    left = np.array([-math.sin(sense), math.cos(sense)])
    mid = 0.5 * (posts[0] + posts[1])

    def tilt(i: int) -> tuple:     # h of a pass turned towards post i, and away from it
        h = math.copysign(0.6, float(left @ (posts[i] - mid))) / g.goal.max_angle
        return h, -h

    legs = [Leg(g.goal, tuple(avoid), hint=tuple((0.0, h, 0.8, 0.8) for h in tilt(first)))]
    for k in range(2 * laps):
        i = (first + k) % 2
        # from the second lap on, each leg repeats the one a lap (four legs) before
        tie = len(legs) - 4 if k >= 2 else -1
        legs.append(Leg(loop_leg(posts[i], posts[1 - i], hull, sense, margin=margin).goal,
                        tuple(avoid), tie, hint=((-0.6, 0.0, 0.3, 0.3),) * 2))
        legs.append(Leg(g.goal, tuple(avoid), -1 if k < 2 else len(legs) - 4,
                        hint=tuple((0.0, h, 0.3, 0.3) for h in tilt(1 - i))))
    return legs


__all__ = ["touch_speed", "front_reach", "touch_leg", "gate_leg", "loop_leg",
           "figure_eight_legs", "LOOP_RAY"]
