"""Information-seeking motion: a receding-horizon D-optimal planner for (v, omega).

The paper leaves open which motion v(t), omega(t) makes the beacon estimates converge
fastest. This module answers it by planning: every camera frame, over a horizon of
H frames (T_h = H / rate, default 0.6 s), it scores a small set of manoeuvres and applies
the best one until the next frame (receding horizon).

Candidates
----------
Each candidate c is a target pair (v_c, omega_c) with v_c in v_max x `v_levels` and
omega_c in omega_max x `omega_levels` (default 5 x 11 = 55). From the robot's current
commanded (v_0, omega_0) the command approaches the target at the acceleration limits, per
substep j = 1..S of length dt (the same rate limiting as onboard.control.steering.Steering):

    v_j     = v_0     + clip(v_c - v_0,         -a_max j dt,     a_max j dt)
    omega_j = omega_0 + clip(omega_c - omega_0, -alpha_max j dt, alpha_max j dt)

so |v| <= v_max, |omega| <= omega_max, |dv/dt| <= a_max, |domega/dt| <= alpha_max hold
for every candidate by construction (v_0, omega_0 inside the limits).

Prediction (current estimate as the linearisation point)
-------------------------------------------------------
The robot pose relative to the current body frame after substep j, with v, omega constant
over the substep (exact arc, core.transition): theta_j = sum_{i<=j} omega_i dt,
p_j = sum_{i<=j} R(theta_{i-1}) [v_i dt sinc(th_i), v_i dt (th_i/2) sinc^2(th_i/2)],
th_i = omega_i dt (sinc(x) = sin x / x). A beacon estimated at s_0 = (x', y') (body frame
now) is at s_k = R(theta_k)^T (s_0 - p_k) in the body frame of frame k. The camera sits at
x' = -d, so the predicted bearing (26) and its gradient are

    alpha_k = atan2(y_k, x_k + d),   h_k = [-y_k, x_k + d] / ((x_k + d)^2 + y_k^2),

and, because s_k is affine in s_0, the gradient of alpha_k with respect to s_0 (the state
now) is g_k = R(theta_k) h_k.

Predicted Fisher information (no process noise, the beacon is fixed) in today's frame:

    J_0 = P^-1 (the filter's current covariance),
    J_k = J_{k-1} + m_k g_k g_k^T / sigma^2,     k = 1..H,

with m_k = 1 when the beacon is predicted inside the field of view (|alpha_k| <= fov/2,
x_k + d > 0) and 0 otherwise. This is the CRLB recursion of crlb.py written in a fixed
frame (Phi is a rotation, so det is frame-independent); log det J_k never decreases in k.

Objective (maximised over c, per run)
-------------------------------------
    score_c = sum_b [log det J_H,b - log det J_0,b]                      (D-optimal, nats)
              - w_fov  sum_b sum_k (max(0, |alpha_k,b| - (fov/2 - margin)) / margin)^2
              + w_goal (|g| - |g - p_H|)                                 (progress, m)

b runs over the beacons with an estimate; g is a goal point in the current body frame
(w_goal = 0 in the `estimate` task; tasks set a goal and a weight). A candidate whose
predicted axle-to-beacon distance drops below `safe_distance` at any substep is infeasible;
if every candidate is, the one keeping the largest distance is taken.

Why the answer is not "spin": a rotation in place moves the camera on a circle of radius d,
so its baseline is at most 2 d and the beacon soon leaves the field of view; driving on an
arc with the beacon near the edge of the view gives the camera a sustained velocity across
the line of sight of about v sin(fov/2) -- parallax that keeps growing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from beaconbot.config.schema import ControlConfig
from beaconbot.errors import BeaconbotError
from beaconbot.geometry import CameraGeometry


@dataclass(frozen=True)
class Limits:
    """The robot's motion limits (SI): speed, turn rate and their accelerations."""

    v_max: float = ControlConfig.v_max
    omega_max: float = ControlConfig.omega_max
    accel_max: float = ControlConfig.accel_max
    alpha_max: float = ControlConfig.alpha_max

    @classmethod
    def from_control(cls, control: dict | None = None) -> "Limits":
        """From a scenario's [control] overrides (keys of control.ControlConfig)."""
        cfg = ControlConfig(**{k: v for k, v in (control or {}).items()
                               if k in {f.name for f in fields(ControlConfig)}})
        return cls(cfg.v_max, cfg.omega_max, cfg.accel_max, cfg.alpha_max)


@dataclass(frozen=True)
class ActiveConfig:
    """Planner settings. Angles in degrees where the name says so, else SI."""

    horizon_s: float = 0.6       # s; 3 frames at 5 Hz (horizon sweep: docs/active-sensing.md)
    v_levels: tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0)  # fractions of v_max
    omega_levels: tuple[float, ...] = (-1.0, -0.5, -0.25, -0.12, -0.05, 0.0,
                                       0.05, 0.12, 0.25, 0.5, 1.0)  # fractions of omega_max
    fov_margin_deg: float = 6.0   # keep beacons this far inside the edge of the view
    fov_weight: float = 2.0       # nats per frame at the edge of the view (quadratic)
    goal_weight: float = 0.0      # nats per metre of progress towards the goal
    safe_distance: float = 0.30   # m, axle to beacon (0.05 post + 0.20 hull + margin)
    drive_filter: str = "mpekf"   # whose estimate the planner linearises at

    def candidates(self, lim: Limits) -> tuple[np.ndarray, np.ndarray]:
        """Target (v, omega) of every candidate, (C,) each."""
        v = np.array(self.v_levels, float) * lim.v_max
        w = np.array(self.omega_levels, float) * lim.omega_max
        vv, ww = np.meshgrid(v, w, indexing="ij")
        return vv.ravel(), ww.ravel()


@dataclass
class Plan:
    """The chosen manoeuvre per run (N runs). v, omega (N, S) the commands per substep over
    the horizon (apply the first frame's worth, then re-plan); target (N, 2); index (N,)
    into the candidate set; score (N,); logdet (N, H + 1) the predicted sum over beacons of
    log det J_k (k = 0: now); scores (N, C) every candidate's score."""

    v: np.ndarray
    omega: np.ndarray
    target: np.ndarray
    index: np.ndarray
    score: np.ndarray
    logdet: np.ndarray
    scores: np.ndarray


def ramp(x0, targets, rate: float, dt: float, steps: int) -> np.ndarray:
    """Rate-limited approach to a target: x0 (N,), targets (C,) -> (N, C, steps)."""
    j = np.arange(1, steps + 1) * (rate * dt)
    diff = np.asarray(targets, float)[None, :, None] - np.asarray(x0, float)[:, None, None]
    return np.asarray(x0, float)[:, None, None] + np.clip(diff, -j, j)


def rollout(v, omega, dt: float):
    """Exact pose after each substep for piecewise-constant (v, omega) (..., S), relative to
    the frame at the start: returns theta (..., S), px (..., S), py (..., S)."""
    th = omega * dt
    theta = np.cumsum(th, -1)
    th0 = theta - th
    fx = v * dt * np.sinc(th / np.pi)
    fy = v * dt * (th / 2.0) * np.sinc(th / (2.0 * np.pi)) ** 2
    c, s = np.cos(th0), np.sin(th0)
    return theta, np.cumsum(c * fx - s * fy, -1), np.cumsum(s * fx + c * fy, -1)


class ActivePlanner:
    """Receding-horizon D-optimal planner, vectorised over N runs and C candidates."""

    def __init__(self, camera: CameraGeometry, sigma: float, rate_hz: float, *,
                 limits: Limits | None = None, config: ActiveConfig | None = None,
                 substep_s: float = 0.01):
        if not sigma > 0:
            raise BeaconbotError("active planner: camera noise must be > 0")
        self.camera, self.sigma = camera, float(sigma)
        self.lim = limits or Limits()
        self.cfg = config or ActiveConfig()
        self.period = 1.0 / rate_hz
        self.n_sub = max(1, int(math.ceil(self.period / substep_s - 1e-9)))
        self.dt = self.period / self.n_sub
        self.H = max(1, int(round(self.cfg.horizon_s / self.period)))
        self.S = self.H * self.n_sub
        self.vt, self.wt = self.cfg.candidates(self.lim)

    @property
    def n_candidates(self) -> int:
        return len(self.vt)

    def evaluate(self, v0, omega0, means, covs, valid=None, goal=None):
        """Score every candidate. v0, omega0 (N,) current commands; means (N, B, 2) and
        covs (N, B, 2, 2) body-frame estimates; valid (N, B) which beacons count; goal
        (N, 2) body frame or None. Returns dict with v, omega (N, C, S), score (N, C),
        logdet (N, C, H + 1), info_gain, fov_penalty, progress (N, C), min_dist (N, C)."""
        lim, cfg, cam = self.lim, self.cfg, self.camera
        v0 = np.clip(np.atleast_1d(np.asarray(v0, float)), -lim.v_max, lim.v_max)
        w0 = np.clip(np.atleast_1d(np.asarray(omega0, float)), -lim.omega_max, lim.omega_max)
        means = np.asarray(means, float)
        covs = np.asarray(covs, float)
        N, B = means.shape[:2]
        valid = np.ones((N, B), bool) if valid is None else np.asarray(valid, bool)
        v = ramp(v0, self.vt, lim.accel_max, self.dt, self.S)
        w = ramp(w0, self.wt, lim.alpha_max, self.dt, self.S)
        theta, px, py = rollout(v, w, self.dt)  # (N, C, S)
        fi = np.arange(1, self.H + 1) * self.n_sub - 1  # substep ending at each frame
        thf, pxf, pyf = theta[..., fi], px[..., fi], py[..., fi]  # (N, C, H)
        cth, sth = np.cos(thf), np.sin(thf)
        half = cam.half_fov
        margin = math.radians(cfg.fov_margin_deg)
        sig2 = self.sigma ** 2
        C = self.n_candidates
        gain = np.zeros((N, C))
        pen = np.zeros((N, C))
        logdet = np.zeros((N, C, self.H + 1))
        min_dist = np.full((N, C), np.inf)
        for b in range(B):
            ok_b = valid[:, b]
            s0 = means[:, b]
            dx = s0[:, 0, None, None] - pxf
            dy = s0[:, 1, None, None] - pyf
            x = cth * dx + sth * dy
            y = -sth * dx + cth * dy
            cx = x + cam.offset_d
            r2 = cx * cx + y * y
            alpha = np.arctan2(y, cx)
            vis = (np.abs(alpha) <= half) & (cx > 0)
            if cam.fov_deg > 180.0:
                vis = np.abs(alpha) <= half
            hx, hy = -y / r2, cx / r2
            gx, gy = cth * hx - sth * hy, sth * hx + cth * hy
            m = vis / sig2
            A = np.cumsum(m * gx * gx, -1)
            Bc = np.cumsum(m * gx * gy, -1)
            Cc = np.cumsum(m * gy * gy, -1)
            J0 = np.linalg.inv(covs[:, b])  # (N, 2, 2)
            a0, b0, c0 = (J0[:, 0, 0, None, None], 0.5 * (J0[:, 0, 1] + J0[:, 1, 0])[:, None, None],
                          J0[:, 1, 1, None, None])
            ld0 = np.log(a0 * c0 - b0 * b0)  # (N, 1, 1)
            ld = np.log((a0 + A) * (c0 + Cc) - (b0 + Bc) ** 2)  # (N, C, H)
            ldk = np.concatenate([np.broadcast_to(ld0, (N, C, 1)), ld], -1)
            okb = ok_b[:, None]
            logdet += np.where(okb[..., None], ldk, 0.0)
            gain += np.where(okb, ld[..., -1] - ld0[..., 0], 0.0)
            excess = np.maximum(0.0, np.abs(alpha) - (half - margin)) / margin
            pen += np.where(okb, cfg.fov_weight * np.sum(excess ** 2, -1), 0.0)
            dist = np.hypot(s0[:, 0, None, None] - px, s0[:, 1, None, None] - py).min(-1)
            min_dist = np.where(okb, np.minimum(min_dist, dist), min_dist)
        if goal is not None:
            g = np.broadcast_to(np.asarray(goal, float), (N, 2))
            d0 = np.hypot(g[:, 0], g[:, 1])[:, None]
            dH = np.hypot(g[:, 0, None] - px[..., -1], g[:, 1, None] - py[..., -1])
            progress = d0 - dH
        else:
            progress = np.zeros((N, C))
        score = gain - pen + cfg.goal_weight * progress
        return dict(v=v, omega=w, score=score, logdet=logdet, info_gain=gain,
                    fov_penalty=pen, progress=progress, min_dist=min_dist)

    def plan(self, v0, omega0, means, covs, valid=None, goal=None) -> Plan:
        """Choose the best feasible candidate per run (see evaluate for the arguments)."""
        ev = self.evaluate(v0, omega0, means, covs, valid, goal)
        feasible = ev["min_dist"] >= self.cfg.safe_distance
        score = np.where(feasible, ev["score"], -np.inf)
        idx = np.argmax(score, 1)
        none = ~feasible.any(1)
        if none.any():
            idx[none] = np.argmax(ev["min_dist"][none], 1)
        n = np.arange(len(idx))
        return Plan(v=ev["v"][n, idx], omega=ev["omega"][n, idx],
                    target=np.stack([self.vt[idx], self.wt[idx]], -1), index=idx,
                    score=ev["score"][n, idx], logdet=ev["logdet"][n, idx], scores=score)


# -- kinematic episodes with the planner in the loop -----------------------------------

__all__ = ["Limits", "ActiveConfig", "ActivePlanner", "Plan", "ramp", "rollout",
           ]
