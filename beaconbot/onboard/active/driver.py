"""Active sensing in the closed loop: `[control] active = "look" | "blend"` (issue 10).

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

Everything is the robot's own: the targets come from the task planner's state
(`tasks.Planner`: its heap target, its stage), positions and covariances from the driving
filter (moved by the pending odometry, as the runner does for the means). While engaged,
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

Not handled (guidance only): `snake`, `figure_eight`, `moving_beacon`, `estimate`.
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
#: tasks the hook drives
TASKS = ("heap", "beacon", "gates", "estimate")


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
                 camera_rate: float, limits: Limits, dt: float, wheel_l: float, rho: float,
                 task: str):
        if mode not in MODES[1:]:
            raise ValueError(f"active mode {mode!r}: one of {', '.join(MODES[1:])}")
        self.mode, self.task = mode, task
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

    # -- what to look at / drive to --------------------------------------------------
    def _targets(self, t, tp, known):
        """(targets, touch, goal-kind) from the task planner's state, or None."""
        if self.task not in TASKS or t < tp._back_until or t < tp._hold_until:
            return None
        if self.task == "estimate":
            # [motion] mode = "active": look at every beacon known so far, the whole run
            tg = tuple(int(i) for i in np.flatnonzero(known))
            return (tg, False) if tg else None
        if self.task == "heap":
            i = tp._target
            if i < 0 or not known[i] or i in tp.touched:
                return None
            return (i,), True
        if tp.finished():
            return None
        tg = tuple(tp.targets())
        if not tg or not all(known[i] for i in tg):
            return None
        return tg, len(tg) == 1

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
        """One control step. tp: tasks.Planner (after its step); drv: the driving filters
        per beacon; means (B, 2) their means now (pending odometry applied); known (B,);
        acc_th: pending odometry rotation; fresh: a camera frame was processed this step;
        steer: control.Steering (its state is kept in step). Returns the wheel-speed
        references (left, right), or None: let the steering law drive."""
        sel = self._targets(t, tp, known)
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
        if self.task != "estimate":       # (as the motion of an estimate run: no cap, no hand-over)
            if tg in self._done:
                return self._release(t, tg, "done")
            used = self._driven.get(tg, 0) * self.dt       # s this target was driven
            if used >= (LOOK_CAP_S if self.mode == "look" else BLEND_CAP_S) - 1e-9:
                self._done.add(tg)
                return self._release(t, tg, "time cap")
            if self.mode == "look":
                if conv:
                    self._done.add(tg)
                    return self._release(t, tg, "converged")
            else:
                if conv:
                    return self._release(t, tg, "converged")
                if math.hypot(goal[0], goal[1]) < HANDOVER_RANGE:
                    return self._release(t, tg, "near the goal")
        if self._v is None or fresh or self._j >= self.frame_steps or tg != self._key:
            self._replan(steer, means, known, mt, covs, tg, touch, goal)
        v, w = float(self._v[self._j]), float(self._w[self._j])
        self._j += 1
        self.steps += 1
        self._driven[tg] = self._driven.get(tg, 0) + 1
        steer.v, steer.omega = v, w
        half = 0.5 * w * self.l
        return (v - half) / self.rho, (v + half) / self.rho

    def _replan(self, steer, means, known, mt, covs, tg, touch, goal):
        pl = self.planner
        ev = pl.evaluate(np.array([steer.v]), np.array([steer.omega]), mt[None], covs[None],
                         goal=None if self.mode == "look" else goal[None])
        safe = pl.cfg.safe_distance
        d_now = min(math.hypot(m[0], m[1]) for m in mt)
        dist = ev["min_dist"][0].copy()
        ok = dist >= min(safe, d_now - 1e-3)
        others = ([] if self.task == "heap" else
                  [i for i in np.flatnonzero(known) if i not in tg])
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
