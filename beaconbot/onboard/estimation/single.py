"""Single-beacon filters behind one small interface (the kinematic estimator's:
beaconbot.studies.kinematic).

    f = make_filter("ekf", mean, cov, CameraGeometry(d, fov_deg), gate_nis=None)
    f.predict(v, omega, dt)        # every control step: exact transition of (25)
    accepted = f.update(bearing, sigma)   # at a measurement (rad); False if rejected
    f.x, f.P                       # body-frame estimate (2,) m and covariance (2, 2) m^2
    f.rejected, f.accepted         # counts; f.copy() for delayed measurements

`paper` and `mpekf` are the batch implementations with one run; `ekf` and `ukf` are thin
adapters over filterpy 2.0's ExtendedKalmanFilter and UnscentedKalmanFilter (state in the
body frame, exact transition passed as F/B or inside fx, no process noise, angle-aware
residuals). `filters.py` holds the N-row family of all four (what the closed loop runs),
cross-checked against these in the tests.
"""

from __future__ import annotations

import copy

import numpy as np
from filterpy.kalman import (
    ExtendedKalmanFilter,
    MerweScaledSigmaPoints,
    UnscentedKalmanFilter,
)

from beaconbot.geometry import CameraGeometry, wrap_angle
from beaconbot.onboard.estimation.core import OK, REJECT_REASONS, screen, transition
from beaconbot.onboard.estimation.filters import BatchFilter, MPEKFBatch, PaperBatch
from beaconbot.onboard.estimation.mle import MLEBatch


class BeaconFilter:
    """One beacon, one filter. Subclasses implement _predict(Phi, u) and _update(a, sigma)
    -> NIS of the innovation, and the x / P properties."""

    name = "base"

    def __init__(self, camera: CameraGeometry, gate_nis: float | None):
        self.camera = camera
        self.gate_nis = gate_nis
        self.rejected = {r: 0 for r in REJECT_REASONS}
        self.accepted = 0
        self.last_nis = float("nan")

    def predict(self, v: float, omega: float, dt: float) -> None:
        """Propagate by the exact transition of (25): v m/s, omega rad/s, constant over dt s."""
        if dt < 0:
            raise ValueError("dt must be >= 0")
        phi, u = transition(v, omega, dt)
        self._predict(phi, u)

    def update(self, bearing: float, sigma: float) -> bool:
        """Use one bearing (rad, left positive from the optical axis) with noise sigma (rad).
        Returns False, and counts the reason, if it is rejected."""
        if not sigma > 0:
            raise ValueError(f"sigma must be > 0, got {sigma!r}")
        code = int(screen(np.array([bearing]), self.camera)[0])
        if code != OK:
            self.rejected[REJECT_REASONS[code]] += 1
            return False
        saved = self._save() if self.gate_nis is not None else None
        nis = self._update(float(bearing), sigma)
        self.last_nis = nis
        if saved is not None and nis > self.gate_nis:
            self._restore(saved)
            self.rejected["gated"] += 1
            return False
        self.accepted += 1
        return True

    def copy(self) -> "BeaconFilter":
        return copy.deepcopy(self)

    _inner = ""  # the attribute holding the wrapped filter

    def _save(self):
        return copy.deepcopy(getattr(self, self._inner))

    def _restore(self, saved):
        setattr(self, self._inner, saved)


class _BatchOfOne(BeaconFilter):
    batch_cls: type[BatchFilter]
    _inner = "b"

    def __init__(self, mean, cov, camera, *, gate_nis=None, **opts):
        super().__init__(camera, gate_nis)
        self.b = self.batch_cls(mean, cov, camera, **opts)

    def _predict(self, phi, u):
        self.b.predict_transition(phi, u)

    def _update(self, a, sigma):
        nu, S = self.b._innovation(np.array([a]), sigma)
        self.b._apply(np.array([a]), sigma, np.array([True]))
        return float(nu[0] ** 2 / S[0])

    @property
    def x(self):
        return self.b.mean[0].copy()

    @property
    def P(self):
        return self.b.cov[0].copy()


class MLEFilter(_BatchOfOne):
    """Batch maximum-likelihood estimator over all bearings; see mle.MLEBatch."""

    name = "mle"
    batch_cls = MLEBatch


class PaperFilter(_BatchOfOne):
    """The paper's filter (31)-(33); see batch.PaperBatch."""

    name = "paper"
    batch_cls = PaperBatch


class MPEKFFilter(_BatchOfOne):
    """Modified-polar EKF; see batch.MPEKFBatch."""

    name = "mpekf"
    batch_cls = MPEKFBatch


def _angle_residual(a, b):
    return wrap_angle(np.asarray(a, float) - np.asarray(b, float))


class EKFFilter(BeaconFilter):
    """filterpy ExtendedKalmanFilter on h(s) = atan2(y', x' + d) (26)."""

    name = "ekf"
    _inner = "kf"

    def __init__(self, mean, cov, camera, *, gate_nis=None):
        super().__init__(camera, gate_nis)
        kf = ExtendedKalmanFilter(dim_x=2, dim_z=1, dim_u=2)
        kf.x = np.array(mean, float).reshape(2)
        kf.P = np.array(cov, float).reshape(2, 2).copy()
        kf.Q = np.zeros((2, 2))  # the beacon is fixed (24): no process noise
        kf.B = np.eye(2)
        self.kf = kf
        cam = camera
        self._hx = lambda x: np.array([cam.bearing(x)])
        self._H = lambda x: cam.bearing_jacobian(x).reshape(1, 2)

    def _predict(self, phi, u):
        self.kf.F = phi
        self.kf.predict(u=u)  # x = F x + B u ; P = F P F' + Q

    def _update(self, a, sigma):
        self.kf.update(np.array([a]), self._H, self._hx, R=np.array([[sigma ** 2]]),
                       residual=_angle_residual)
        return float(self.kf.y[0] ** 2 / self.kf.S[0, 0])

    @property
    def x(self):
        return self.kf.x.copy()

    @property
    def P(self):
        return self.kf.P.copy()


class UKFFilter(BeaconFilter):
    """filterpy UnscentedKalmanFilter, Merwe sigma points (alpha=1, beta=2, kappa=1);
    the exact transition of (25) is applied to each sigma point in fx."""

    name = "ukf"
    _inner = "ukf"

    def __init__(self, mean, cov, camera, *, gate_nis=None, alpha=1.0, beta=2.0, kappa=1.0):
        super().__init__(camera, gate_nis)
        cam = camera

        def hx(x):  # (26); a closure, not a bound method, so deepcopy stays shallow in self
            return np.array([cam.bearing(x)])

        pts = MerweScaledSigmaPoints(2, alpha=alpha, beta=beta, kappa=kappa)
        ukf = UnscentedKalmanFilter(dim_x=2, dim_z=1, dt=1.0, hx=hx, fx=self._fx,
                                    points=pts, z_mean_fn=self._zmean,
                                    residual_z=_angle_residual)
        ukf.x = np.array(mean, float).reshape(2)
        ukf.P = np.array(cov, float).reshape(2, 2).copy()
        ukf.Q = np.zeros((2, 2))
        self.ukf = ukf

    @staticmethod
    def _fx(x, dt, phi=None, u=None):
        return phi @ x + u

    @staticmethod
    def _zmean(sigmas, Wm):
        h = np.asarray(sigmas)[:, 0]
        return np.array([np.arctan2(np.sin(h) @ Wm, np.cos(h) @ Wm)])

    def _predict(self, phi, u):
        self.ukf.predict(phi=phi, u=u)

    def _update(self, a, sigma):
        u = self.ukf
        # sigma points from the current (x, P): the same as filterpy leaves after predict(),
        # and correct also for an update that follows another update or the prior.
        u.sigmas_f = u.points_fn.sigma_points(u.x, u.P)
        u.update(np.array([a]), R=np.array([[sigma ** 2]]))
        return float(u.y[0] ** 2 / u.S[0, 0])

    @property
    def x(self):
        return self.ukf.x.copy()

    @property
    def P(self):
        return self.ukf.P.copy()


#: the single-run adapter of each filter of the registry (config.names.FILTERS), by name
ADAPTERS = {"paper": PaperFilter, "ekf": EKFFilter, "ukf": UKFFilter, "mpekf": MPEKFFilter,
            "mle": MLEFilter}


def make_filter(name: str, mean, cov, camera: CameraGeometry, *,
                gate_nis: float | None = None) -> BeaconFilter:
    """Build a single-beacon filter by name: paper | ekf | ukf | mpekf | mle.
    mean (2,) m and cov (2, 2) m^2: the prior in the body frame."""
    try:
        cls = ADAPTERS[name]
    except KeyError:
        raise ValueError(f"unknown filter {name!r}; known: {', '.join(ADAPTERS)}") from None
    return cls(mean, cov, camera, gate_nis=gate_nis)
