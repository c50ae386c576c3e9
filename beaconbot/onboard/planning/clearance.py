"""Keeping the hull clear of the beacons the robot knows or suspects (task map's explorer).

A dynamic-window check on the steering law's own commands: each candidate (psi, speed
scale) is rolled out for HORIZON seconds as the steering law (36) would drive it
(omega = k psi within omega_max, v = v_cruise (1 - (psi / turn_in_place)^2) scale), and
the smallest distance from the hull's footprint (the rectangle, as it turns) to every
believed beacon's post along the way is its clearance (where the robot is inside that
margin already -- a suspected beacon's estimate moved -- a command that comes no closer
will do). A beacon whose position is
uncertain is not one point: it is sampled along its covariance's major axis out to
SPREAD standard deviations (capped at SPREAD_MAX), so the robot keeps clear of where it
may be, not only of where it probably is (but for the part of that extent the robot
stands in now: the lamp is not there, or it would have been touched). The candidate nearest the wanted heading among
those that keep CLEAR wins -- standing still only when no turn on the spot, back-up or
move does (STILL_COST) --; when none keeps CLEAR, the one that keeps the most.

Body frame O'X'Y' (X' forward, Y' left), m, rad, s.
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.config.arena import BEACON_RADIUS


class Clearance:
    """hull: the robot's `Footprint`; v_cruise (m/s); k_psi (1/s), omega_max (rad/s),
    turn_in_place (rad): the steering law's settings (`ControlConfig`); spread_max (m):
    SPREAD_MAX for this explorer (None: the class's)."""

    HORIZON = 1.2          # s rolled out
    STEP = 0.1             # s between the roll-out's poses
    CLEAR = 0.08           # m: the hull keeps this much from every post
    SPREAD = 2.0           # standard deviations of an uncertain beacon kept clear of
    SPREAD_MAX = 0.6       # m: ... at most this far along its major axis
    PSI = np.linspace(-1.2, 1.2, 13)
    STILL_COST = 3.0       # the stop's extra cost: above any turn's or back-up's
    TURNING = 0.5          # rad: a command this sharp is a turn away from the goal ...
    FLIP_COST = 1.0        # ... and a sharp turn the other way right after it costs this
    GRIDS_KEPT = 8         # scales whose candidate roll-outs are kept (`_candidates`)

    def __init__(self, hull, v_cruise: float, k_psi: float, omega_max: float,
                 turn_in_place: float, *, spread_max: float | None = None):
        self.hull, self.v, self.k = hull, v_cruise, k_psi
        if spread_max is not None:
            self.SPREAD_MAX = float(spread_max)
        self.omega_max, self.tip = omega_max, turn_in_place
        self.last_clearance = math.inf
        self._turning = 0.0           # the side of the last sharp turn (+1 left, -1 right)
        self._grid: dict = {}         # scale -> the fixed candidates and their roll-outs

    def points(self, mean, cov) -> np.ndarray:
        """(P, 2) points standing for the believed beacons: each mean, and for each its
        major axis out to SPREAD sigma (at most SPREAD_MAX)."""
        if len(mean) == 0:
            return np.zeros((0, 2))
        pts = [mean]
        if cov is not None:
            lam, vec = np.linalg.eigh(cov)
            sd = np.sqrt(np.maximum(lam[:, 1], 0.0))
            ax = vec[:, :, 1]
            spread = []
            for f in (0.5, 1.0):
                off = np.minimum(f * self.SPREAD * sd, f * self.SPREAD_MAX)[:, None] * ax
                spread += [mean + off, mean - off]
            spread = np.concatenate(spread)
            # where the robot stands (within the margin now) the lamp is not: it would
            # have been touched; keeping such points would pin the robot where it is
            # and it would never gain the parallax that shrinks the spread
            far = self.hull.distance(spread) - BEACON_RADIUS > self.CLEAR
            pts.append(spread[far])
        return np.concatenate(pts)

    def _rollout(self, psi, scale) -> np.ndarray:
        """Poses (C, S, 3) of the candidates (psi, scale) (C,) over the horizon."""
        om = np.clip(self.k * psi, -self.omega_max, self.omega_max)
        a = np.abs(psi) / self.tip
        v = np.where(scale < 0, self.v * np.maximum(scale, -1.0),
                     self.v * np.maximum(0.0, 1.0 - a * a) * np.clip(scale, 0.0, 1.0))
        om = np.where(scale < 0, 0.0, om)
        t = np.arange(1, int(round(self.HORIZON / self.STEP)) + 1) * self.STEP
        th = om[:, None] * t[None]
        # exact arcs: sin(th)/om, (1 - cos th)/om (-> t, 0 as om -> 0)
        safe = np.where(np.abs(om) > 1e-9, om, 1.0)[:, None]
        x = np.where(np.abs(om)[:, None] > 1e-9, np.sin(th) / safe, t[None]) * v[:, None]
        y = np.where(np.abs(om)[:, None] > 1e-9, (1 - np.cos(th)) / safe, 0.0) * v[:, None]
        return np.stack([x, y, th], -1)

    def clearance(self, psi, scale, pts) -> np.ndarray:
        """(C,) m: the least hull-to-post distance of each candidate's roll-out."""
        return self._least(self._poses(psi, scale), pts)

    def _poses(self, psi, scale) -> tuple:
        """(x, y, cos th, sin th), each (C, S): the candidates' roll-out poses."""
        pose = self._rollout(psi, scale)
        return pose[..., 0], pose[..., 1], np.cos(pose[..., 2]), np.sin(pose[..., 2])

    def _least(self, poses, pts) -> np.ndarray:
        """`clearance` of the roll-outs `poses` (`_poses`), the same numbers at less cost:
        posts that cannot be any candidate's nearest are left out (a post r from O' is
        within r -+ (the farthest roll-out pose from O' + the hull's reach) of the hull at
        every pose, so one farther than the nearest post's upper bound is never the least),
        and the square roots are taken only of the near-least squared distances (hypot is
        monotonic to within a few ulp: nothing 1e-9 above the least square can be the
        least), so the result is the full computation's bit for bit."""
        if len(pts) == 0:
            return np.full(len(poses[0]), math.inf)
        x, y, c, s = poses
        spread = float(np.sqrt(x * x + y * y).max()) + self.hull.reach
        r = np.hypot(pts[:, 0], pts[:, 1])
        if not np.isfinite(r).all():        # a post at no number: every post, as it is
            return self._every_post(poses, pts)
        pts = pts[r <= r.min() + 2 * spread + 1e-6]
        dx = pts[None, None, :, 0] - x[..., None]
        dy = pts[None, None, :, 1] - y[..., None]
        rx = c[..., None] * dx + s[..., None] * dy
        ry = -s[..., None] * dx + c[..., None] * dy
        ex, ey = self.hull.gaps(rx, ry)
        d2 = (ex * ex + ey * ey).reshape(len(x), -1)
        near = d2 <= d2.min(axis=1, keepdims=True) * (1.0 + 1e-9) + 1e-290
        ex, ey = ex.reshape(d2.shape)[near], ey.reshape(d2.shape)[near]
        out = np.full(len(x), math.inf)
        np.minimum.at(out, np.nonzero(near)[0], np.hypot(ex, ey))
        return out - BEACON_RADIUS

    def _every_post(self, poses, pts) -> np.ndarray:
        """`clearance` of the roll-outs `poses`, every post at every pose in full."""
        x, y, c, s = poses
        dx = pts[None, None, :, 0] - x[..., None]
        dy = pts[None, None, :, 1] - y[..., None]
        rel = np.stack([c[..., None] * dx + s[..., None] * dy,
                        -s[..., None] * dx + c[..., None] * dy], -1)
        return self.hull.distance(rel).min(axis=(1, 2)) - BEACON_RADIUS

    def _candidates(self, psi_goal: float, scale: float) -> tuple:
        """The commands `steer` weighs -- the wanted one, the PSI grid at the wanted speed
        and at 0.4 of it, stop, back up, turn on the spot either way -- as (psi (C,),
        scale (C,), their roll-outs' `_poses`). The roll-outs of all but the wanted
        command depend on the scale only: kept for the last few scales (each candidate's
        roll-out is its own row's arithmetic, so the same numbers as computed afresh)."""
        grid = self._grid.get(scale)
        if grid is None:
            gpsi = np.concatenate([self.PSI, self.PSI, [0.0, 0.0, 1.0, -1.0]])
            gsc = np.concatenate([np.full(len(self.PSI), scale),
                                  np.full(len(self.PSI), 0.4 * scale),
                                  [0.0, -0.4, 0.0, 0.0]])    # stop, back up, turn on the spot
            grid = self._grid[scale] = (gpsi, gsc, self._poses(gpsi, gsc))
            while len(self._grid) > self.GRIDS_KEPT:
                self._grid.pop(next(iter(self._grid)))
        gpsi, gsc, gposes = grid
        psi, sc = np.concatenate([[psi_goal], gpsi]), np.concatenate([[scale], gsc])
        first = self._poses(psi[:1], sc[:1])
        return psi, sc, tuple(np.concatenate([a, b]) for a, b in zip(first, gposes))

    def steer(self, psi_goal: float, scale: float, mean, cov):
        """(psi, scale): the command nearest (psi_goal, scale) that keeps CLEAR from every
        believed beacon over the horizon (the best there is when none does)."""
        pts = self.points(mean, cov)
        psi, sc, poses = self._candidates(psi_goal, scale)
        clear = self._least(poses, pts)
        now = float(self.hull.distance(pts).min()) - BEACON_RADIUS if len(pts) else math.inf
        ok = clear >= min(self.CLEAR, now)      # inside the margin already: no closer
        if ok.any():
            dev = np.abs(np.angle(np.exp(1j * (psi - psi_goal))))
            # standing still is the last resort, after backing up or turning on the spot:
            # cheaper than a turn when the goal is straight ahead, it held the robot in
            # a pocket of posts for the rest of the run (every pass "stalled" in turn)
            still = (sc == 0) & (psi == 0)
            # keep turning the way it turned: with the way ahead shut, the nearest clear
            # heading flips side as the robot turns, and it dithered on the spot
            flip = (np.sign(psi) * self._turning < 0) & (np.abs(psi) >= self.TURNING)
            cost = (dev + 0.5 * np.abs(sc - scale) + np.where(sc < 0, 1.0, 0.0)
                    + np.where(still, self.STILL_COST, 0.0)
                    + np.where(flip, self.FLIP_COST, 0.0))
            i = int(np.argmin(np.where(ok, cost, np.inf)))
        else:
            i = int(np.argmax(clear))
        self.last_clearance = float(clear[i])
        self._turning = float(np.sign(psi[i])) if abs(psi[i]) >= self.TURNING else 0.0
        return float(psi[i]), float(sc[i])


__all__ = ["Clearance"]
