"""Active sensing in the closed loop: `[control] active = "look" | "blend"`.

The receding-horizon D-optimal planner of `beaconbot.active` drives the robot in two ways:

- **look** ("look before you go"): before driving to a target -- the heap's current target
  beacon, a `beacon`/`gates` stage's beacon, or a gate's two posts -- the planner's purely
  information-seeking motion (goal weight 0) runs until every target beacon's range
  uncertainty (from the driving filter's covariance) is below REL_RANGE_STD of its
  estimated range, or LOOK_CAP_S has passed; then the normal guidance takes over. A target
  is looked at once.
- **blend**: from the moment a target is known, the planner with a goal weight
  (`[control] active_weight`, nats per metre of progress over the horizon) toward the
  target: the robot heads for it on parallax-rich arcs. It hands over to the guidance once
  the target's range has converged (REL_RANGE_STD) or the goal is within HANDOVER_RANGE
  (the final approach, the touch and the gate passage stay the guidance's).

Everything is the robot's own: the targets come from the task planner
(`Planner.active_targets`: the heap's target, a stage's beacons), positions and covariances from the driving
filter (moved by the pending odometry, as the filter bank does for the means). While engaged,
the planner's (v, omega) at each 10 ms substep replaces the output of the steering law (36)
as the body-velocity reference of the same wheel-speed loop; the steering law's state is
set to it, so its rate limiter continues smoothly at the handover. The plan is re-made at
every camera frame (or when the frame interval's worth of it is used up).

Safety: besides the planner's own distance constraint on the target beacons (0.30 m axle
to beacon), in `beacon` and `gates` every other known beacon (gate posts, other stages)
must stay 0.30 m away along the plan -- touching those is a collision. In `heap` nothing
else is an obstacle, as for the guidance: touching a lit beacon is a touch, brushing a dark
one is allowed. A candidate is also feasible when it never gets closer than the robot
already is (so a robot inside the distance can leave); if none is, the one keeping the
most distance is taken. Each target is driven by the planner for at most LOOK_CAP_S
(look) or BLEND_CAP_S (blend) in all; then the guidance takes it.

Not handled (guidance only): `snake`, `figure_eight`, `moving_beacon`, `map`.
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.geometry import CameraGeometry
from beaconbot.onboard.active.planner import (
    ActiveConfig,
    ActivePlanner,
    Limits,
    rollout,
)

MODES = ("off", "look", "blend")
#: a target counts as localised when its camera-range std is below this fraction of range
REL_RANGE_STD = 0.05
#: s: the longest "look" per target
LOOK_CAP_S = 3.0
#: s: the longest the blend drives one target (a myopic plan can stall, e.g. pinned by a
#: beacon inside the safety distance); then the guidance takes that target
BLEND_CAP_S = 4.0
#: m, axle to goal: closer than this the guidance drives (touch / gate passage)
HANDOVER_RANGE = 0.8


def range_std(mean, cov, d: float):
    """(camera range r, std of r) of a body-frame estimate: camera at x' = -d."""
    cx, cy = float(mean[0]) + d, float(mean[1])
    r = math.hypot(cx, cy)
    if r < 1e-9:
        return r, math.inf
    u = np.array([cx, cy]) / r
    return r, math.sqrt(max(float(u @ cov @ u), 0.0))


class ActiveDriver:
    """The closed loop's active-sensing hook. Call once per control step (see __call__)."""

    def __init__(self, mode: str, weight: float, *, geom: CameraGeometry, sigma: float,
                 camera_rate: float, limits: Limits, dt: float, wheel_l: float, rho: float):
        if mode not in MODES[1:]:
            raise ValueError(f"active mode {mode!r}: one of {', '.join(MODES[1:])}")
        self.mode = mode
        self.d = geom.offset_d
        self.l, self.rho = wheel_l, rho
        cfg = ActiveConfig(goal_weight=float(weight) if mode == "blend" else 0.0)
        self.planner = ActivePlanner(geom, sigma, camera_rate, limits=limits, config=cfg,
                                     substep_s=dt)
        self.frame_steps = self.planner.n_sub        # plan substeps per camera frame
        self._v = self._w = None                     # current plan (S,)
        self._j = 0
        self._key = None
        self._driven: dict = {}                # target -> control steps driven
        self._done: set = set()
        self.steps = 0                               # control steps driven by the planner
        self.plans = 0
        self.handovers: list = []                    # (t, targets, why)
        self.dt = dt

    @staticmethod
    def _goal(means, tg):
        if len(tg) == 1:
            return means[tg[0]]
        ra, rb = means[tg[0]], means[tg[1]]
        c = 0.5 * (ra + rb)
        ab = rb - ra
        n = np.array([-ab[1], ab[0]]) / max(math.hypot(ab[0], ab[1]), 1e-9)
        if n @ c < 0:                      # from the robot's side through the gate
            n = -n
        return c - 0.5 * n                 # the guidance's approach point

    def _release(self, t, key, why):
        if self._v is not None:
            self.handovers.append((round(t, 6), list(key), why))
        self._v = self._w = None
        self._key = None
        return None

    def __call__(self, t, tp, drv, means, known, acc_th, fresh, steer):
        """One control step. tp: the task planner (after its step: `active_targets` says
        what to drive to); drv: the driving filters per beacon; means (B, 2) their means
        now (pending odometry applied); known (B,); acc_th: pending odometry rotation;
        fresh: a camera frame was processed this step; steer: the steering law
        (onboard.control.steering.Steering; its state follows the plan's velocity).
        Returns the wheel-speed references (left, right), or None: let the steering law
        drive."""
        sel = tp.active_targets(t, known)
        if sel is None:
            return self._release(t, self._key or (), "no target")
        tg, touch = sel
        c, s = math.cos(acc_th), math.sin(acc_th)
        R = np.array([[c, s], [-s, c]])
        covs = np.stack([R @ drv[i].cov[0] @ R.T for i in tg])
        mt = np.stack([means[i] for i in tg])
        conv = all(r > 0 and sd < REL_RANGE_STD * r
                   for r, sd in (range_std(mt[k], covs[k], self.d) for k in range(len(tg))))
        goal = self._goal(means, tg)
        if tp.ACTIVE_HANDOVER:       # (as the motion of an estimate run: no cap, no hand-over)
            why = self._hand_over(tg, conv, goal)
            if why is not None:
                return self._release(t, tg, why)
        if self._v is None or fresh or self._j >= self.frame_steps or tg != self._key:
            others = ([i for i in np.flatnonzero(known) if i not in tg]
                      if tp.ACTIVE_AVOIDS_OTHERS else [])
            self._replan(steer, means, others, mt, covs, tg, touch, goal)
        v, w = float(self._v[self._j]), float(self._w[self._j])
        self._j += 1
        self.steps += 1
        self._driven[tg] = self._driven.get(tg, 0) + 1
        steer.hold(v, w)
        half = 0.5 * w * self.l
        return (v - half) / self.rho, (v + half) / self.rho

    def _hand_over(self, tg, conv: bool, goal) -> str | None:
        """Why the guidance takes target tg over now, or None: it was done before, its
        time cap is used up, it has converged (look: for good), or (blend) the goal is
        near."""
        if tg in self._done:
            return "done"
        used = self._driven.get(tg, 0) * self.dt       # s this target was driven
        if used >= (LOOK_CAP_S if self.mode == "look" else BLEND_CAP_S) - 1e-9:
            self._done.add(tg)
            return "time cap"
        if self.mode == "look":
            if conv:
                self._done.add(tg)
                return "converged"
        else:
            if conv:
                return "converged"
            if math.hypot(goal[0], goal[1]) < HANDOVER_RANGE:
                return "near the goal"
        return None

    def _replan(self, steer, means, others, mt, covs, tg, touch, goal):
        pl = self.planner
        ev = pl.evaluate(np.array([steer.v]), np.array([steer.omega]), mt[None], covs[None],
                         goal=None if self.mode == "look" else goal[None])
        safe = pl.cfg.safe_distance
        d_now = min(math.hypot(m[0], m[1]) for m in mt)
        dist = ev["min_dist"][0].copy()
        ok = dist >= min(safe, d_now - 1e-3)
        if others:
            _, px, py = rollout(ev["v"][0], ev["omega"][0], pl.dt)      # (C, S)
            ob = means[others]
            d_ob = np.hypot(px[..., None] - ob[:, 0], py[..., None] - ob[:, 1]).min((-1, -2))
            ob_now = float(np.hypot(ob[:, 0], ob[:, 1]).min())
            ok &= d_ob >= min(safe, ob_now - 1e-3)
            dist = np.minimum(dist, d_ob)
        score = np.where(ok, ev["score"][0], -np.inf)
        idx = int(np.argmax(score)) if ok.any() else int(np.argmax(dist))
        self._v, self._w = ev["v"][0, idx], ev["omega"][0, idx]
        self._j = 0
        self._key = tg
        self.plans += 1

    def stats(self) -> dict:
        return {"mode": self.mode, "weight": self.planner.cfg.goal_weight,
                "driven_s": round(self.steps * self.dt, 6), "plans": self.plans,
                "handovers": self.handovers}
