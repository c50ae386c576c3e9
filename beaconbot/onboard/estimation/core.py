"""Shared pieces of every beacon filter: the exact transition of (25), measurement
screening, and the prior.

State: the beacon's position s = (x', y') in the body frame (m; origin at the axle
midpoint, X' forward, Y' left) with its covariance P (m^2). The beacon is fixed in the
world (24), so in the body frame it moves by (25):

    x'_dot = omega * y' - v,    y'_dot = -omega * x'.

For v and omega constant over dt, with theta = omega * dt, (25) integrates exactly to

    s(t + dt) = Phi s(t) + u,   Phi = [[cos theta, sin theta], [-sin theta, cos theta]],
    u = (-v sin(theta)/omega, v (1 - cos theta)/omega)   (-> (-v dt, 0) as omega -> 0),

and, with no process noise, P(t + dt) = Phi P Phi^T, the exact solution of (32). Phi is
a rotation, so p11 + p22 is invariant between measurements, as the paper notes after (32).
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.geometry import CameraGeometry, wrap_angle

#: Why a bearing was rejected, in the order they are checked.
REJECT_REASONS = ("nan", "behind_camera", "outside_fov", "gated")
OK = -1


def transition(v, omega, dt):
    """Exact transition of (25) for piecewise-constant v (m/s), omega (rad/s) over dt (s).

    Scalars or arrays broadcast together to shape (...); returns Phi (..., 2, 2) and
    u (..., 2) (m) with s(t + dt) = Phi s(t) + u.
    """
    v, omega, dt = np.broadcast_arrays(*(np.asarray(a, float) for a in (v, omega, dt)))
    th = omega * dt
    c, s = np.cos(th), np.sin(th)
    phi = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)
    # sin(th)/omega = dt * sinc(th/pi); (1 - cos th)/omega = dt * (th/2) * sinc(th/2pi)^2
    ux = -v * dt * np.sinc(th / np.pi)
    uy = v * dt * (th / 2.0) * np.sinc(th / (2.0 * np.pi)) ** 2
    return phi, np.stack([ux, uy], -1)


def encoder_step(ds_l: float, ds_r: float, track: float):
    """One encoder step as the body-frame transition of a fixed point (plain floats).

    ds_l, ds_r: distances rolled by the left and right wheel (m, rho * angle change);
    track: l (m). The robot moved along an arc: heading change th = (ds_r - ds_l) / l,
    path ds = (ds_r + ds_l) / 2, so a point fixed in the world moves in the body frame by
    s <- R(-th) s + (ux, uy) with ux = -ds sin(th)/th, uy = ds (1 - cos th)/th -- the exact
    transition of (25) for the step. Returns (th, ds, ux, uy).
    """
    th = (ds_r - ds_l) / track
    ds = 0.5 * (ds_r + ds_l)
    sinc = math.sin(th) / th if abs(th) > 1e-9 else 1.0
    cosc = (1 - math.cos(th)) / th if abs(th) > 1e-9 else 0.5 * th
    return th, ds, -ds * sinc, ds * cosc


def compose_step(u0: float, u1: float, th: float, ux: float, uy: float):
    """Accumulated translation after one more step: u <- R(-th) u + (ux, uy) (floats);
    the accumulated rotation is the sum of the th's."""
    c, s = math.cos(th), math.sin(th)
    return c * u0 + s * u1 + ux, -s * u0 + c * u1 + uy


def odometry_steps(ds_l, ds_r, track: float, acc_u):
    """`encoder_step` then `compose_step` for N episodes at once (the batch engines):
    ds_l, ds_r (N,) m rolled by each wheel, acc_u (N, 2) the translation accumulated so
    far. Returns (th (N,) rad, the new accumulated translation (N, 2))."""
    th = (ds_r - ds_l) / track
    ds = 0.5 * (ds_r + ds_l)
    big = np.abs(th) > 1e-9
    th_ = np.where(big, th, 1.0)
    sinc = np.where(big, np.sin(th) / th_, 1.0)
    cosc = np.where(big, (1 - np.cos(th)) / th_, 0.5 * th)
    c, s = np.cos(th), np.sin(th)
    return th, np.stack([c * acc_u[:, 0] + s * acc_u[:, 1] - ds * sinc,
                         -s * acc_u[:, 0] + c * acc_u[:, 1] + ds * cosc], -1)


def screen(bearing, camera: CameraGeometry, present=None) -> np.ndarray:
    """Check bearings (rad, shape (N,)) before any filter sees them.

    Returns codes (N,): OK (-1), or the index into REJECT_REASONS: 0 not finite,
    1 behind the camera (|alpha| > 90 deg with a pinhole camera, fov <= 180 deg),
    2 outside the field of view. Rows with present == False are not measurements and get
    code -2 (neither accepted nor rejected).
    """
    a = np.atleast_1d(np.asarray(bearing, float))
    code = np.full(a.shape, OK, dtype=int)
    with np.errstate(invalid="ignore"):
        fov = np.abs(a) > camera.half_fov + 1e-12
        behind = (np.abs(a) > np.pi / 2) & camera.pinhole
    code[fov] = 2
    code[behind] = 1
    code[~np.isfinite(a)] = 0
    if present is not None:
        code[~np.asarray(present, bool)] = -2
    return code


def prior_from_bearing(alpha: float, camera: CameraGeometry, range0: float,
                       sigma_range: float, sigma_bearing: float):
    """A Gaussian prior for a newly seen beacon: mean at range0 (m) from the camera along
    the bearing alpha (rad); covariance sigma_range^2 along the line of sight and
    (range0 * sigma_bearing)^2 across it. Returns mean (2,), cov (2, 2), body frame."""
    mean = np.array([range0 * np.cos(alpha) - camera.offset_d, range0 * np.sin(alpha)])
    return mean, polar_cov(alpha, range0, sigma_range, sigma_bearing)


def polar_cov(alpha, rng, sigma_range, sigma_bearing):
    """Covariance (..., 2, 2) with sigma_range along direction alpha and rng*sigma_bearing
    across it (m^2)."""
    alpha, rng = np.broadcast_arrays(np.asarray(alpha, float), np.asarray(rng, float))
    c, s = np.cos(alpha), np.sin(alpha)
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    d = np.zeros(alpha.shape + (2, 2))
    d[..., 0, 0] = sigma_range ** 2
    d[..., 1, 1] = (rng * sigma_bearing) ** 2
    return rot @ d @ np.swapaxes(rot, -1, -2)


__all__ = ["transition", "encoder_step", "compose_step", "screen", "prior_from_bearing", "polar_cov", "REJECT_REASONS",
           "wrap_angle", "OK"]
