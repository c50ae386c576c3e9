"""Beacon filters vectorised across N independent runs (numpy only).

Each class holds N states and covariances at once and applies the same motion to all of
them (in a Monte Carlo every run shares the robot's motion; only the noise differs).
Shapes: mean (N, 2) m, cov (N, 2, 2) m^2, bearings (N,) rad, all in the body frame.
The single-run filters in `filters.py` are either these with N = 1 (`paper`, `mpekf`) or
filterpy adapters (`ekf`, `ukf`) that the tests cross-check against these to ~1e-9.

Interface (all filters):
    predict(v, omega, dt)           exact transition of (25), see core.transition
    update(bearing, sigma, present) one bearing per run; returns the accepted mask (N,)
    mean, cov                       body-frame Cartesian estimate and covariance
    rejected                        {reason: count}; accepted: count

The camera offset d (`camera.offset_d`, m) is one number for all runs, or, for the paper
filter, the EKF and the modified-polar EKF, an (N,) array of one offset per run (the batch
closed loop: each episode measures d on its own start pose, which can differ in the last
bit). The UKF needs one number.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from beaconbot.geometry import CameraGeometry, wrap_angle, wrap_angle_float
from beaconbot.onboard.estimation.core import OK, REJECT_REASONS, screen, transition


def _apply_phi(phi, x):
    """Phi x per run: phi (2, 2) shared by all runs or (N, 2, 2) one per run."""
    if phi.ndim == 3:
        return np.einsum("nij,nj->ni", phi, x)
    return np.einsum("...ij,nj->ni", phi, x)


def _sym(P):
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def _cols(*cols):
    """np.stack(cols, -1) of 1-D float arrays of one length n -> (n, k): the same numbers
    (a copy), without np.stack's checks, which cost more than the arithmetic on the few
    rows of a bank's filter."""
    out = np.empty((len(cols[0]), len(cols)))
    for j, c in enumerate(cols):
        out[:, j] = c
    return out


def _mat2(a, b, c, d):
    """(n, 2, 2) matrices [[a, b], [c, d]] of 1-D float arrays: np.stack of np.stacks, the
    same numbers (see `_cols`)."""
    out = np.empty((len(a), 2, 2))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = a, b, c, d
    return out


class BatchFilter:
    """Common part: screening, gating, counting. Subclasses implement
    _predict(Phi, u), _innovation(alpha, sigma) -> (nu, S) and _apply(alpha, sigma, m)."""

    name = "base"
    #: the arrays that hold the N rows' state (what `keep_rows` / `set_rows` touch)
    STATE = ("x", "P")
    #: the arrays `_predict` reads and writes, all (N, ...) row by row, nothing else of
    #: the filter but `camera`: filters of one class and camera can then be predicted as
    #: one stack of rows (`predict_together`); None (a subclass that does not say): one
    #: at a time
    PREDICT_STATE: tuple[str, ...] | None = None
    #: the arrays `update` reads and writes, likewise row by row (with `camera` and
    #: `gate_nis`): one-row filters of one class, camera and gate can then be updated as
    #: one stack (`update_together`); None: one at a time
    UPDATE_STATE: tuple[str, ...] | None = None
    #: the fewest filters of one class that `estimation.together` stacks into one, by
    #: operation ("predict", "update", "read": mean and cov; None: never): below it, one
    #: at a time is faster -- numpy's cost per call against the stacking's. Measured on
    #: 2-state rows: a stacked predict of x, P pays from about 6 filters, a stacked update
    #: from 2, and a mean and cov that are the state arrays themselves never
    STACK_FROM: dict = {"predict": 6, "update": 2, "read": None}

    def __init__(self, mean, cov, camera: CameraGeometry, *, gate_nis: float | None = None):
        self.camera = camera
        self.gate_nis = gate_nis
        self.rejected = {r: 0 for r in REJECT_REASONS}
        self.accepted = 0
        self._init(np.array(mean, float).reshape(-1, 2), np.array(cov, float).reshape(-1, 2, 2))

    def _init(self, mean, cov):
        self.x = mean
        self.P = cov

    @property
    def n(self) -> int:
        return self.x.shape[0]

    def state(self) -> dict:
        """The rows' state arrays, by name (STATE), as they are now."""
        return {n: getattr(self, n) for n in self.STATE}

    def keep_rows(self, mask: np.ndarray, before: dict) -> None:
        """Rows where mask (N,) is False go back to `before` (a `state()` taken earlier
        and copied): a transition applied to some rows only."""
        for n in self.STATE:
            old = before[n]
            setattr(self, n, np.where(mask.reshape((len(mask),) + (1,) * (old.ndim - 1)),
                                      getattr(self, n), old))

    def set_rows(self, rows: np.ndarray, other: "BatchFilter") -> None:
        """Rows `rows` take `other`'s state (a filter of len(rows) rows): new tracks."""
        for n in self.STATE:
            getattr(self, n)[rows] = getattr(other, n)

    def copy(self) -> "BatchFilter":
        """An independent copy: its own state arrays and counters (the camera geometry,
        which never changes, is shared)."""
        c = copy.copy(self)
        for k, v in vars(self).items():
            if isinstance(v, np.ndarray):
                setattr(c, k, v.copy())
        c.rejected = dict(self.rejected)
        return c

    @property
    def mean(self) -> np.ndarray:
        return self.x

    @property
    def cov(self) -> np.ndarray:
        return self.P

    def predict(self, v, omega, dt):
        """Propagate every run by the exact transition of (25) over dt (s)."""
        if np.any(np.asarray(dt) < 0):
            raise ValueError("dt must be >= 0")
        phi, u = transition(v, omega, dt)
        self._predict(phi, u)

    def predict_transition(self, phi, u):
        """Propagate by a given transition s <- Phi s + u (Phi (2,2) or (N,2,2), u (2,) or (N,2))."""
        self._predict(np.asarray(phi, float), np.asarray(u, float))

    def update(self, bearing, sigma: float, present=None) -> np.ndarray:
        """Measurement update with one bearing (rad) per run; sigma (rad) its noise.

        Bad bearings (NaN, behind the camera, outside the fov) and, with gate_nis, those
        whose normalised innovation nu^2/S exceeds the gate, are rejected and counted.
        Returns the mask (N,) of runs that were updated.
        """
        if not sigma > 0:
            raise ValueError(f"sigma must be > 0, got {sigma!r}")
        a, code = self._admit(bearing, sigma, present)
        if code.shape[0] == 1:         # one row (a bank's beacon): the same counts, less work
            c = int(code[0])
            if c == OK:
                self.accepted += 1
                self._apply(a, sigma, code == OK)
                return np.ones(1, bool)
            if c >= 0:
                self.rejected[REJECT_REASONS[c]] += 1
            return np.zeros(1, bool)
        for i, r in enumerate(REJECT_REASONS):
            self.rejected[r] += int(np.count_nonzero(code == i))
        ok = code == OK
        self.accepted += int(np.count_nonzero(ok))
        if ok.any():
            self._apply(a, sigma, ok)
        return ok

    def _admit(self, bearing, sigma: float, present=None):
        """(a, code): the bearings per row with every bad one set to 0 (never feed a bad
        number into arithmetic, even masked), and each row's code -- OK, the index of its
        reject reason (screen's, or 3: gated on its NIS), -2 not a measurement."""
        if self.n == 1 and present is None and np.size(bearing) == 1:
            return self._admit_one(float(np.reshape(bearing, -1)[0]), sigma)
        a = np.broadcast_to(np.asarray(bearing, float), (self.n,)).copy()
        code = screen(a, self.camera, present)
        ok = code == OK
        a[~ok] = 0.0
        if self.gate_nis is not None and ok.any():
            nu, S = self._innovation(a, sigma)
            code[ok & (nu * nu / S > self.gate_nis)] = 3
        return a, code

    def _admit_one(self, a: float, sigma: float):
        """`_admit` of one row's bearing a (rad) without the numpy passes of `screen` (the
        same tests in plain floats); the gate's innovation is the filter's own."""
        cam = self.camera
        if not math.isfinite(a):
            code = 0
        elif cam.pinhole and abs(a) > math.pi / 2:
            code = 1
        elif abs(a) > cam.half_fov + 1e-12:
            code = 2
        else:
            code = OK
        arr = np.array([a if code == OK else 0.0])
        if code == OK and self.gate_nis is not None:
            nu, S = self._innovation(arr, sigma)
            if nu[0] * nu[0] / S[0] > self.gate_nis:
                code = 3
        return arr, np.array([code])

    def nees(self, truth) -> np.ndarray:
        """Normalised estimation error squared e^T P^-1 e per run, truth (N, 2) or (2,)."""
        e = self.mean - np.asarray(truth, float)
        return np.einsum("ni,nij,nj->n", e, np.linalg.inv(self.cov), e)


class PaperBatch(BatchFilter):
    """The paper's pseudo-linear filter, (31)-(33).

    Between measurements (31)-(32): x_hat' and y_hat' follow (25), P follows (32) (exactly:
    P <- Phi P Phi^T). At a measurement (33), with the MEASURED angle alpha (29)-(30):
        z = d sin(alpha),  H = [-sin(alpha), cos(alpha)],
        k = P H^T (H P H^T + r)^-1,  x+ = x + k (z - H x),  P+ = (I - k H) P.
    The pseudo-noise is r_c * sin(alpha - alpha_true) ~ r_c * eps, so its variance is
    r = (sigma * r_c_hat)^2 with r_c_hat the estimated range from the camera (m) -- the
    paper's sigma^2 in (33), scaled with range. H is built from the noisy angle, which is
    correlated with the pseudo-noise: the filter is biased (towards the camera) and its P is
    overconfident; the Monte Carlo shows how much.
    """

    name = "paper"
    PREDICT_STATE = ("x", "P")
    UPDATE_STATE = ("x", "P")

    def _predict(self, phi, u):
        self.x = _apply_phi(phi, self.x) + u
        self.P = phi @ self.P @ np.swapaxes(phi, -1, -2)

    def _hz(self, a, sigma):
        d = self.camera.offset_d
        H = _cols(-np.sin(a), np.cos(a))  # (30)
        z = d * np.sin(a)  # (29)
        rc = np.hypot(self.x[:, 0] + d, self.x[:, 1])
        r = (sigma * rc) ** 2
        return H, z, r

    def _innovation(self, a, sigma):
        H, z, r = self._hz(a, sigma)
        nu = z - np.einsum("ni,ni->n", H, self.x)
        S = np.einsum("ni,nij,nj->n", H, self.P, H) + r
        return nu, S

    def _apply(self, a, sigma, m):
        H, z, r = self._hz(a, sigma)
        nu = z - np.einsum("ni,ni->n", H, self.x)
        PHt = np.einsum("nij,nj->ni", self.P, H)
        S = np.einsum("ni,ni->n", H, PHt) + r
        k = PHt / S[:, None]  # (33)
        x = self.x + k * nu[:, None]
        P = self.P - k[:, :, None] * np.einsum("ni,nij->nj", H, self.P)[:, None, :]  # (I - kH) P
        self.x = np.where(m[:, None], x, self.x)
        self.P = np.where(m[:, None, None], P, self.P)


class EKFBatch(BatchFilter):
    """EKF on the true bearing model (26): h(s) = atan2(y', x' + d), H = dh/ds at the
    prediction, angle-wrapped innovation, Joseph-form covariance (as filterpy's EKF)."""

    name = "ekf"
    PREDICT_STATE = ("x", "P")
    UPDATE_STATE = ("x", "P")

    def _predict(self, phi, u):
        self.x = _apply_phi(phi, self.x) + u
        self.P = phi @ self.P @ np.swapaxes(phi, -1, -2)

    def _innovation(self, a, sigma):
        H = self.camera.bearing_jacobian(self.x)
        nu = wrap_angle(a - self.camera.bearing(self.x))
        S = np.einsum("ni,nij,nj->n", H, self.P, H) + sigma ** 2
        return nu, S

    def _apply(self, a, sigma, m):
        H = self.camera.bearing_jacobian(self.x)
        nu = wrap_angle(a - self.camera.bearing(self.x))
        PHt = np.einsum("nij,nj->ni", self.P, H)
        S = np.einsum("ni,ni->n", H, PHt) + sigma ** 2
        K = PHt / S[:, None]
        x = self.x + K * nu[:, None]
        IKH = np.eye(2) - K[:, :, None] * H[:, None, :]
        P = IKH @ self.P @ np.swapaxes(IKH, -1, -2) + sigma ** 2 * K[:, :, None] * K[:, None, :]
        self.x = np.where(m[:, None], x, self.x)
        self.P = np.where(m[:, None, None], P, self.P)


class UKFBatch(BatchFilter):
    """UKF on the true bearing model, the same algorithm as filterpy 2.0's
    UnscentedKalmanFilter with MerweScaledSigmaPoints(2, alpha, beta, kappa), a circular
    mean of the predicted bearings and angle-wrapped residuals. The transition of (25) is
    linear, so the unscented predict equals Phi x + u, Phi P Phi^T (done exactly here)."""

    name = "ukf"
    PREDICT_STATE = ("x", "P")
    # no UPDATE_STATE: its weighted sums over the sigma points are matrix-vector
    # products, whose BLAS kernel rounds differently with one row and with many, so a
    # stacked update would not be each filter's own to the bit

    def __init__(self, mean, cov, camera, *, gate_nis=None, alpha=1.0, beta=2.0, kappa=1.0):
        super().__init__(mean, cov, camera, gate_nis=gate_nis)
        n = 2
        self.lam = alpha ** 2 * (n + kappa) - n
        c = 0.5 / (n + self.lam)
        self.Wm = np.full(2 * n + 1, c)
        self.Wc = np.full(2 * n + 1, c)
        self.Wm[0] = self.lam / (n + self.lam)
        self.Wc[0] = self.lam / (n + self.lam) + (1 - alpha ** 2 + beta)

    def _predict(self, phi, u):
        self.x = _apply_phi(phi, self.x) + u
        self.P = phi @ self.P @ np.swapaxes(phi, -1, -2)

    def sigma_points(self):
        """(N, 5, 2): x, x + U[0], x + U[1], x - U[0], x - U[1], U = upper chol((n+lam) P)."""
        A = (2 + self.lam) * self.P
        a, b, c = A[:, 0, 0], A[:, 0, 1], A[:, 1, 1]
        u00 = np.sqrt(a)
        u01 = b / u00
        u11 = np.sqrt(np.maximum(c - u01 ** 2, 0.0))
        U0 = np.stack([u00, u01], -1)
        U1 = np.stack([np.zeros_like(u11), u11], -1)
        x = self.x
        return np.stack([x, x + U0, x + U1, x - U0, x - U1], 1)

    def _zstats(self, sigma):
        sig = self.sigma_points()
        h = self.camera.bearing(sig)  # (N, 5)
        zp = np.arctan2(np.sin(h) @ self.Wm, np.cos(h) @ self.Wm)
        dz = wrap_angle(h - zp[:, None])
        S = (dz * dz) @ self.Wc + sigma ** 2
        Pxz = np.einsum("k,nki,nk->ni", self.Wc, sig - self.x[:, None, :], dz)
        return zp, S, Pxz

    def _innovation(self, a, sigma):
        zp, S, _ = self._zstats(sigma)
        return wrap_angle(a - zp), S

    def _apply(self, a, sigma, m):
        zp, S, Pxz = self._zstats(sigma)
        K = Pxz / S[:, None]
        y = wrap_angle(a - zp)
        x = self.x + K * y[:, None]
        P = self.P - S[:, None, None] * K[:, :, None] * K[:, None, :]
        self.x = np.where(m[:, None], x, self.x)
        self.P = np.where(m[:, None, None], P, self.P)


class MPEKFBatch(BatchFilter):
    """Modified-polar EKF (Aidala & Hammel 1983), the bias-aware option.

    Internal state q = (beta, rho): bearing (rad) and inverse range (1/m) of the beacon
    seen from the camera, in the current body frame. The bearing measurement is then
    linear, alpha = beta + noise (H = [1, 0]); all nonlinearity sits in the transition,
    which is exact in the mean (the Cartesian motion of (25) mapped through
    w = Phi (cos beta, sin beta) + rho (u + (d, 0) - Phi (d, 0)): beta+ = atan2(w), rho+ = rho/|w|)
    and linearised for the covariance. Range uncertainty never leaks into the bearing, which
    is what keeps the estimate unbiased and its covariance honest under weak parallax.
    `mean` / `cov` report the Cartesian body-frame estimate (linearised covariance).
    """

    name = "mpekf"
    STATE = ("q", "Q")
    PREDICT_STATE = ("q", "Q")
    UPDATE_STATE = ("q", "Q")
    #: its predict and its Cartesian mean and cov are some 40 numpy calls: stacking pays
    #: from 2 filters for the predict, from about 6 for mean and cov
    STACK_FROM = {"predict": 2, "update": 2, "read": 6}
    RHO_MIN = 1e-4  # 1/m: ranges beyond 10 km are clamped

    def _init(self, mean, cov):
        d = self.camera.offset_d
        cx, cy = mean[:, 0] + d, mean[:, 1]
        r2 = cx * cx + cy * cy
        r = np.sqrt(r2)
        self.q = _cols(np.arctan2(cy, cx), 1.0 / r)
        J = _mat2(-cy / r2, cx / r2, -cx / (r2 * r), -cy / (r2 * r))
        self.Q = J @ cov @ np.swapaxes(J, -1, -2)

    @property
    def n(self):
        return self.q.shape[0]

    def _cart_jac(self):
        if self.q.shape[0] == 1:        # one row: plain floats, the same numbers
            b, rho = self.q[0].tolist()
            c, s, r2 = math.cos(b), math.sin(b), rho * rho
            return np.array([[[-s / rho, -c / r2], [c / rho, -s / r2]]])
        b, rho = self.q[:, 0], self.q[:, 1]
        c, s = np.cos(b), np.sin(b)
        return _mat2(-s / rho, -c / rho ** 2, c / rho, -s / rho ** 2)

    @property
    def mean(self):
        d = self.camera.offset_d
        if self.q.shape[0] == 1 and np.ndim(d) == 0:     # one row: plain floats, the same
            b, rho = self.q[0].tolist()
            return np.array([[math.cos(b) / rho - float(d), math.sin(b) / rho]])
        b, rho = self.q[:, 0], self.q[:, 1]
        return _cols(np.cos(b) / rho - d, np.sin(b) / rho)

    @property
    def cov(self):
        G = self._cart_jac()
        return G @ self.Q @ np.swapaxes(G, -1, -2)

    def _predict(self, phi, u):
        d = self.camera.offset_d
        if self.q.shape[0] == 1 and np.ndim(d) == 0 and phi.size == 4 and u.size == 2:
            return self._predict_one(phi.reshape(4).tolist(), u.reshape(2).tolist(), float(d))
        b, rho = self.q[:, 0], self.q[:, 1]
        c, s = np.cos(b), np.sin(b)
        phi = np.broadcast_to(phi, (self.n, 2, 2))
        a = _cols(c, s)
        if np.ndim(d) == 0:     # (u broadcasts in the sums, element by element alike)
            dv = np.array([d, 0.0])
            off = u + dv - np.einsum("nij,j->ni", phi, dv)
        else:   # one camera offset per run, (N,): the same arithmetic row by row
            dv = np.stack([d, np.zeros_like(d)], -1)
            off = u + dv - np.einsum("nij,nj->ni", phi, dv)
        w = np.einsum("nij,nj->ni", phi, a) + rho[:, None] * off
        dw_db = np.einsum("nij,nj->ni", phi, _cols(-s, c))
        dw_drho = off
        wx, wy = w[:, 0], w[:, 1]
        nw2 = wx * wx + wy * wy
        nw = np.sqrt(nw2)
        db_dw = _cols(-wy / nw2, wx / nw2)
        drho_dw = -rho[:, None] * w / (nw2 * nw)[:, None]
        F = np.empty((self.n, 2, 2))
        F[:, 0, 0] = np.einsum("ni,ni->n", db_dw, dw_db)
        F[:, 0, 1] = np.einsum("ni,ni->n", db_dw, dw_drho)
        F[:, 1, 0] = np.einsum("ni,ni->n", drho_dw, dw_db)
        F[:, 1, 1] = 1.0 / nw + np.einsum("ni,ni->n", drho_dw, dw_drho)
        self.q = _cols(np.arctan2(wy, wx), rho / nw)
        self.Q = _sym(F @ self.Q @ np.swapaxes(F, -1, -2))

    def _predict_one(self, phi: list, u: list, d: float) -> None:
        """`_predict` of a one-row filter (a bank's beacon, every bearing) in plain floats:
        the same numbers bit for bit -- each element's sums in the order the numpy passes
        take them (tests/test_estimation.py compares the two on random states) -- at a
        fifth of the cost; the covariance's products stay numpy's matmul, whose kernels
        round their sums their own way. phi: Phi's four entries by rows, u (2,) m."""
        p00, p01, p10, p11 = phi
        b, rho = self.q[0].tolist()
        c, s = math.cos(b), math.sin(b)
        off0 = (u[0] + d) - (p00 * d + p01 * 0.0)      # u + (d, 0) - Phi (d, 0)
        off1 = (u[1] + 0.0) - (p10 * d + p11 * 0.0)
        w0, w1 = (p00 * c + p01 * s) + rho * off0, (p10 * c + p11 * s) + rho * off1
        dwb0, dwb1 = p00 * -s + p01 * c, p10 * -s + p11 * c
        nw2 = w0 * w0 + w1 * w1
        nw = math.sqrt(nw2)
        db0, db1 = -w1 / nw2, w0 / nw2
        k = nw2 * nw
        dr0, dr1 = -rho * w0 / k, -rho * w1 / k
        F = np.array([[[db0 * dwb0 + db1 * dwb1, db0 * off0 + db1 * off1],
                       [dr0 * dwb0 + dr1 * dwb1, 1.0 / nw + (dr0 * off0 + dr1 * off1)]]])
        self.q = np.array([[math.atan2(w1, w0), rho / nw]])
        self.Q = _sym(F @ self.Q @ np.swapaxes(F, -1, -2))

    def _innovation(self, a, sigma):
        return wrap_angle(a - self.q[:, 0]), self.Q[:, 0, 0] + sigma ** 2

    def _apply(self, a, sigma, m):
        if self.q.shape[0] == 1:
            if m[0]:
                self._apply_one(float(a[0]), sigma)
            return
        nu = wrap_angle(a - self.q[:, 0])
        S = self.Q[:, 0, 0] + sigma ** 2
        K = self.Q[:, :, 0] / S[:, None]
        q = self.q + K * nu[:, None]
        q[:, 0] = wrap_angle(q[:, 0])
        q[:, 1] = np.maximum(q[:, 1], self.RHO_MIN)
        IKH = np.eye(2) - K[:, :, None] * np.array([1.0, 0.0])[None, None, :]
        Q = IKH @ self.Q @ np.swapaxes(IKH, -1, -2) + sigma ** 2 * K[:, :, None] * K[:, None, :]
        self.q = np.where(m[:, None], q, self.q)
        self.Q = np.where(m[:, None, None], _sym(Q), self.Q)

    def _apply_one(self, a: float, sigma: float) -> None:
        """`_apply` of a one-row filter's accepted bearing a (rad) in plain floats, the same
        numbers bit for bit (as `_predict_one`; the covariance's products numpy's)."""
        (q0, q1), ((Q00, _), (Q10, _)) = self.q[0].tolist(), self.Q[0].tolist()
        nu = wrap_angle_float(a - q0)
        S = Q00 + sigma ** 2
        K0, K1 = Q00 / S, Q10 / S
        q = np.array([[wrap_angle_float(q0 + K0 * nu), max(q1 + K1 * nu, self.RHO_MIN)]])
        IKH = np.array([[[1.0 - K0 * 1.0, 0.0 - K0 * 0.0], [0.0 - K1 * 1.0, 1.0 - K1 * 0.0]]])
        s2 = sigma ** 2
        KK = np.array([[[s2 * K0 * K0, s2 * K0 * K1], [s2 * K1 * K0, s2 * K1 * K1]]])
        self.q = q
        self.Q = _sym(IKH @ self.Q @ np.swapaxes(IKH, -1, -2) + KK)


def make_batch_filter(name: str, mean, cov, camera: CameraGeometry, **opts) -> BatchFilter:
    """Build the filter a registry name (config.names.FILTERS) or a plug-in "module:Class"
    names."""
    from beaconbot.config.names import FILTERS, lookup
    try:
        cls = lookup(FILTERS, name)
    except KeyError:
        raise ValueError(f"unknown filter {name!r}; known: {', '.join(FILTERS)}") from None
    return cls(mean, cov, camera, **opts)
