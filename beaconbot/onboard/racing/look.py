"""What the racer does while its next target is not known: look for it, hull clear.

The next stage's beacons light up when a touch is done (beacon, gates), a gate's far post
may be out of view, a heap's beacon not yet seen: the robot turns towards where it may
be (`side`: past a gate's known post; else the way the last plan was turning) at the
rate that still shows every beacon it sweeps past in at least `frames` camera frames,
slowing to a turn in place. It turns only where its hull stays clear of the posts it
knows and must not touch: the turn in place from the current pose is swept
(`raceline.clearance.seg_clearance`) against them, and while it would come closer than
their margins -- just through a gate, the rear still between its posts -- the robot
drives on straight, slowly, until the turn is clear. That is the post-gate manoeuvre:
the hull's rear (0.19 m behind O' on the shipped robot) never swings into a post. Where
the margins forbid a turn both ways, the hull itself is checked (the contact distance);
where even that is not clear, the robot drives on or backs off, whichever way has the
more room in its lane (a beacon just touched, kept clear too, is backed off: the camera
on its mast at the rear would otherwise look out from inside its lamp).
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.config.arena import BEACON_RADIUS, CONTACT_DISTANCE
from beaconbot.geometry import Footprint
from beaconbot.params import DriveLimits
from beaconbot.raceline.clearance import seg_clearance
from beaconbot.raceline.path import SPIN, Seg

#: m/s while driving on to clear the posts before turning
CREEP = 0.35
#: rad: how far the turn in place is swept for the clearance check, each way it turns
SWEEP = math.pi
#: m: while the hull's end in the way it creeps stays this far from a post's centre in
#: its lane, it keeps creeping that way (`Look.away`)
KEEP_ROOM = BEACON_RADIUS + CONTACT_DISTANCE + 0.03


class Look:
    """The search turn (see the module docstring). fov: the camera's full field of view
    (rad); rate: frames per second; frames: frames a beacon must stay in view."""

    def __init__(self, lim: DriveLimits, hull: Footprint, fov: float, rate: float,
                 frames: float = 1.5, omega_max: float | None = None):
        self.lim, self.hull = lim, hull
        w = fov * rate / frames
        self.omega = min(w, lim.omega_spin, omega_max or math.inf)
        self.side = 1.0
        self.reach = hull.reach + 0.1
        self._creep = 0.0           # m/s of the creep under way (0: none)

    def forget(self) -> None:
        """The robot is not looking: a later look starts with no creep under way."""
        self._creep = 0.0

    def clear(self, pose, posts, margins, side: float) -> bool:
        """The turn in place towards `side` from pose keeps every post (P, 2) beyond its
        margin (P,)."""
        if not len(posts):
            return True
        cl = seg_clearance(pose, Seg(SPIN, 0.0, side * SWEEP), posts, self.hull,
                           self.reach + float(np.max(margins)))
        return bool(np.all(cl > margins))

    def __call__(self, pose, posts, margins, side: float | None = None) -> tuple[float, float]:
        """(v, omega) to look towards side (+1 left, -1 right; default `self.side`)."""
        s = self.side if side is None else side
        # the margins first; where neither way is clear with them, the hull itself
        # (the judges' contact distance and a centimetre): a turn the uncertainty
        # margins forbid may still be clear, and driving on may not be
        for m in (margins, np.minimum(margins, CONTACT_DISTANCE + 0.01)):
            for way in (s, -s):
                if self.clear(pose, posts, m, way):
                    self._creep = 0.0
                    return 0.0, way * self.omega
        return self.away(pose, posts), 0.0

    def room(self, pose, posts) -> tuple[float, float]:
        """(on, back) m: from the hull's front (rear) to the centre of the nearest post
        (P, 2) ahead (behind) in the hull's lane; inf where there is none."""
        posts = np.asarray(posts, float).reshape(-1, 2)
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        bx = c * (posts[:, 0] - x) + s * (posts[:, 1] - y)
        by = -s * (posts[:, 0] - x) + c * (posts[:, 1] - y)
        lane = np.abs(by) < self.hull.half_width + BEACON_RADIUS + CONTACT_DISTANCE
        ahead = bx[lane & (bx > 0)] - self.hull.x_max
        behind = -bx[lane & (bx <= 0)] + self.hull.x_min
        return (float(ahead.min()) if len(ahead) else math.inf,
                float(behind.min()) if len(behind) else math.inf)

    def away(self, pose, posts) -> float:
        """m/s: CREEP straight on or back, whichever way has the more room before a post
        in the hull's lane (on through a gate, whose posts are beside it; back off a
        beacon just touched: a turn in place there would swing the rear, camera mast
        and all, into it); on where no post is in the lane; the way already under way
        while it keeps KEEP_ROOM."""
        room_on, room_back = self.room(pose, posts)
        # a creep under way goes on while its side has room: boxed in between two posts
        # in its lane, the side with more room changes as the robot creeps, and choosing
        # afresh every step rocked it on the spot (a heap's robot for 90 s)
        if self._creep and (room_on if self._creep > 0 else room_back) >= KEEP_ROOM:
            return self._creep
        self._creep = CREEP if room_on >= room_back else -CREEP
        return self._creep


__all__ = ["Look", "CREEP", "KEEP_ROOM"]
