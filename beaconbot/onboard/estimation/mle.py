"""The batch estimator: maximum likelihood over all of a beacon's bearings at once.

A recursive filter linearises each bearing once, at the estimate it had then -- early on a
poor range -- and never revisits it; its estimate and covariance carry that error to the
end. `MLEBatch` keeps every bearing with the robot's motion at its capture (the transform
from the filter's anchor frame, the body frame it was built in, which is fixed in the
world: an odometry frame) and, after each bearing, solves for the one beacon position that
explains all of them and the prior together (Gauss--Newton with Levenberg--Marquardt
damping, warm-started at the previous solution):

    q* = argmin  |r_0(q)|^2 + sum_k  wrap(alpha_k - h(A_k p(q) + c_k))^2 / sigma_k^2

with p (m, anchor frame) the beacon, s_k = A_k p + c_k its body-frame position at bearing
k (the exact transition of (25) accumulated, `core.transition`), h the bearing (26) and
r_0 the prior's whitened residual: r_0 = L^-1 (p - m_0) for a Gaussian prior N(m_0, L L^T)
in the body frame (the Monte Carlo's and the filter bank's), or W (q - q_0) for a prior
Gaussian in inverse depth (the tracker's single-bearing prior). With the prior as one more
measurement this is the MAP estimate; with a flat prior it is the maximum-likelihood one.

The unknown is parameterised in modified polar form about the anchor camera (x' = -d),
q = (beta, rho): bearing (rad) and inverse range (1/m), p = (-d, 0) + (cos beta, sin beta)
/ rho -- the parameterisation in which a far or barely observed range is nearly linear
(the modified-polar EKF's), so the iteration converges from a poor start. The covariance
is the inverse of the Fisher information at the solution, I = J^T J (J: the whitened
residuals' Jacobian in q), mapped to the current body frame by the linearisation:
P = (A G) I^-1 (A G)^T, G = dp/dq.

Options: `window` (None: every bearing, the full smoother of a static beacon; an integer
L: a fixed-lag smoother -- the bearings older than the last L updates are folded into the
prior, linearised at the estimate of the time they leave the window, so the cost per
bearing stays bounded); `iterations` (the most Gauss--Newton steps per bearing).

Cost: one iteration is O(W) for W stored bearings (two evaluations of every residual);
warm-started it converges in 2-3 iterations per new bearing, so the cost per bearing
grows linearly with the bearings so far (`docs/estimation.md` gives the measured figure).

Shapes as the N-row family (`filters.py`): N rows, mean (N, 2) m, cov (N, 2, 2) m^2, body
frame; bearings (N,) rad.
"""

from __future__ import annotations

import numpy as np

from beaconbot.geometry import wrap_angle
from beaconbot.onboard.estimation import mle_row
from beaconbot.onboard.estimation.filters import BatchFilter


def _inv2(M):
    """Inverse of (..., 2, 2) matrices in closed form."""
    a, b, c, d = M[..., 0, 0], M[..., 0, 1], M[..., 1, 0], M[..., 1, 1]
    det = a * d - b * c
    out = np.empty_like(M)
    out[..., 0, 0], out[..., 0, 1] = d / det, -b / det
    out[..., 1, 0], out[..., 1, 1] = -c / det, a / det
    return out


def _atan2_hessian(x, y, r2):
    """Hessian of atan2(y, x) in (x, y): [[2xy, y^2 - x^2], [y^2 - x^2, -2xy]] / r^4, as
    its two distinct entries (diagonal h = 2xy / r^4, off-diagonal o = (y^2 - x^2) / r^4)."""
    r4 = r2 * r2
    return 2 * x * y / r4, (y * y - x * x) / r4


def _sym22(M):
    """The (N, 2, 2) symmetric matrices of entries M = (m00, m01, m11), each (N,)."""
    m00, m01, m11 = M
    out = np.empty(m00.shape + (2, 2))
    out[..., 0, 0], out[..., 1, 1] = m00, m11
    out[..., 0, 1] = out[..., 1, 0] = m01
    return out


def _sandwich(G, M):
    """G^T M G for (N, 2, 2) G and symmetric M given by its entries (m00, m01, m11) (N,):
    an information in p carried to q = p^-1 (entries written out, no small-matrix calls)."""
    m00, m01, m11 = M
    g00, g01, g10, g11 = G[:, 0, 0], G[:, 0, 1], G[:, 1, 0], G[:, 1, 1]
    out = np.empty_like(G)
    a0, a1 = m00 * g00 + m01 * g10, m00 * g01 + m01 * g11     # (M G) row 0
    b0, b1 = m01 * g00 + m11 * g10, m01 * g01 + m11 * g11     # (M G) row 1
    out[:, 0, 0] = g00 * a0 + g10 * b0
    out[:, 0, 1] = out[:, 1, 0] = g00 * a1 + g10 * b1
    out[:, 1, 1] = g01 * a1 + g11 * b1
    return out


def _whitening(cov):
    """W (N, 2, 2) with W^T W = cov^-1 (eigen-decomposition: defined also for a nearly
    singular covariance, whose zero variances are floored)."""
    lam, V = np.linalg.eigh(0.5 * (cov + np.swapaxes(cov, -1, -2)))
    lam = np.maximum(lam, 1e-18 + 1e-12 * lam.max(-1, keepdims=True))
    return np.swapaxes(V, -1, -2) / np.sqrt(lam)[..., :, None]


class MLEBatch(BatchFilter):
    """Batch maximum-likelihood (MAP with the prior) estimator of a static beacon's
    position from all of its bearings (see the module docstring). N independent rows.

    mean, cov: the prior, body frame (m, m^2); camera: `CameraGeometry` (offset d one
    number or (N,)); gate_nis: as every filter; window: None (all bearings) or the number
    of most recent updates kept exactly (older ones folded into the prior); iterations:
    the most Gauss--Newton steps per update."""

    name = "mle"
    #: per-row state (what keep_rows / set_rows touch); the stored bearings are columns
    #: (COLUMNS, (N, W, ...)) handled beside them
    STATE = ("q", "A", "c", "W0", "z0", "polar0", "info", "bias")
    PREDICT_STATE = ("q", "A", "c")      # q rides along (n is its rows)
    STACK_FROM = {"predict": 2, "update": 2, "read": 2}     # computed mean and cov
    COLUMNS = ("al", "wt", "ok", "Ak", "ck")
    RHO_MIN, RHO_MAX = 1e-4, 1e2      # 1/m: ranges between 1 cm and 10 km
    TOL = 1e-12                       # Newton decrement (chi^2 units): converged
    #: a one-row filter (a bank's beacon) solved, and its mean and covariance read, in
    #: plain floats (`mle_row`: the same numbers at a fraction of numpy's per-call cost);
    #: False: the (N, ...) array code for every filter (what the tests compare it with)
    ONE_ROW = True

    def __init__(self, mean, cov, camera, *, gate_nis: float | None = None,
                 window: int | None = None, iterations: int = 20, debias: bool = True,
                 unscented: bool = True):
        if window is not None and window < 1:
            raise ValueError(f"window must be >= 1 or None, got {window!r}")
        self.window, self.iterations = window, int(iterations)
        self.debias, self.unscented = bool(debias), bool(unscented)
        super().__init__(mean, cov, camera, gate_nis=gate_nis)

    # ------------------------------------------------------------------ set-up
    def _init(self, mean, cov):
        n = len(mean)
        self.A = np.broadcast_to(np.eye(2), (n, 2, 2)).copy()
        self.c = np.zeros((n, 2))
        self.W0 = _whitening(cov)
        self.z0 = mean.copy()
        self.polar0 = np.zeros(n, bool)
        cx, cy = mean[:, 0] + self._d(n), mean[:, 1]
        r = np.maximum(np.hypot(cx, cy), 1.0 / self.RHO_MAX)
        self.q = np.stack([np.arctan2(cy, cx), 1.0 / r], -1)
        self.al = np.zeros((n, 0))
        self.wt = np.zeros((n, 0))
        self.ok = np.zeros((n, 0), bool)
        self.Ak = np.zeros((n, 0, 2, 2))
        self.ck = np.zeros((n, 0, 2))
        self.info = self._evaluate(self.q, jac=True)[2]
        self.bias = np.zeros((n, 2))

    @classmethod
    def inverse_depth(cls, alpha, rho0: float, sigma_beta: float, sigma_rho: float, camera,
                      **opts) -> "MLEBatch":
        """A filter whose prior is Gaussian in inverse depth about the camera: bearing
        alpha (N,) rad with sigma_beta (rad), inverse range rho0 with sigma_rho (1/m)
        (the tracker's single-bearing prior, exactly the modified-polar EKF's)."""
        alpha = np.atleast_1d(np.asarray(alpha, float))
        n = len(alpha)
        d = np.broadcast_to(np.asarray(camera.offset_d, float), (n,))
        mean = np.stack([np.cos(alpha) / rho0 - d, np.sin(alpha) / rho0], -1)
        f = cls(mean, np.broadcast_to(np.eye(2), (n, 2, 2)), camera, **opts)
        f.z0 = np.stack([wrap_angle(alpha), np.full(n, float(rho0))], -1)
        f.W0 = np.broadcast_to(np.diag([1.0 / sigma_beta, 1.0 / sigma_rho]), (n, 2, 2)).copy()
        f.polar0 = np.ones(n, bool)
        f.q = f.z0.copy()
        f.info = f._evaluate(f.q, jac=True)[2]
        return f

    def _d(self, n=None):
        """The camera offset d (m) per row (N,), kept: the geometry never changes."""
        n = n or self.n
        d = self.__dict__.get("_dn")
        if d is None or d.shape[0] != n:
            d = self._dn = np.broadcast_to(np.asarray(self.camera.offset_d, float), (n,))
        return d

    @property
    def n(self) -> int:
        return self.q.shape[0]

    @property
    def bearings(self) -> int:
        """Bearings stored (columns, the same for every row; masked where a row had none)."""
        return self.al.shape[1]

    # ------------------------------------------------------------------ geometry
    def _point(self, q):
        """p (N, 2) m in the anchor frame and G = dp/dq (N, 2, 2) for q (N, 2)."""
        b, rho = q[:, 0], q[:, 1]
        cb, sb = np.cos(b), np.sin(b)
        rho2 = rho ** 2
        p = np.empty_like(q)
        p[:, 0], p[:, 1] = cb / rho - self._d(), sb / rho
        G = np.empty((len(q), 2, 2))
        G[:, 0, 0], G[:, 0, 1] = -sb / rho, -cb / rho2
        G[:, 1, 0], G[:, 1, 1] = cb / rho, -sb / rho2
        return p, G

    def _camera_xy(self, p):
        """(cx, cy) (N, W): every stored bearing's beacon position from its camera,
        s_k = A_k p + c_k moved by the offset d (component arithmetic: the (N, W, 2, 2)
        products written out are several times faster than their einsum)."""
        Ak, ck = self.Ak, self.ck
        px, py = p[:, 0, None], p[:, 1, None]
        cx = Ak[..., 0, 0] * px + Ak[..., 0, 1] * py + ck[..., 0] + self._d()[:, None]
        cy = Ak[..., 1, 0] * px + Ak[..., 1, 1] * py + ck[..., 1]
        return cx, cy

    def _bearing_rows(self, cx, cy):
        """(f0, f1) (N, W): each whitened bearing residual's gradient in p (its Jacobian
        row F_k = -(wt ok) (d alpha / d s) A_k), zero where a bearing does not count."""
        r2 = cx * cx + cy * cy
        w = -(self.wt * self.ok) / r2
        ex, ey = -cy * w, cx * w                          # -(wt ok) d alpha / d s
        Ak = self.Ak
        return ex * Ak[..., 0, 0] + ey * Ak[..., 1, 0], ex * Ak[..., 0, 1] + ey * Ak[..., 1, 1]

    def _at(self, q) -> dict:
        """What an evaluation at q computes before its Jacobian: p and G (`_point`), the
        prior's whitened residual r0, the cost, and over the stored bearings their camera
        positions (cx, cy) and whitened residuals res (None without stored bearings)."""
        p, G = self._point(q)
        e = np.where(self.polar0[:, None], q - self.z0, p - self.z0)
        e[:, 0] = np.where(self.polar0, wrap_angle(e[:, 0]), e[:, 0])
        r0 = np.einsum("nij,nj->ni", self.W0, e)
        cost = np.sum(r0 * r0, -1)
        cx = cy = res = None
        if self.al.shape[1] > 0:
            cx, cy = self._camera_xy(p)
            res = np.where(self.ok, wrap_angle(self.al - np.arctan2(cy, cx)), 0.0) * self.wt
            cost = cost + np.sum(res * res, -1)
        return dict(p=p, G=G, r0=r0, cost=cost, cx=cx, cy=cy, res=res)

    def _bearing_hessians(self, cx, cy):
        """(k00, k01, k11) (N, W): the entries of A_k^T (d2 alpha / ds2) A_k of every stored
        bearing (the Box bias's Hessians before their weight), written out in components."""
        h, o = _atan2_hessian(cx, cy, cx * cx + cy * cy)
        Ak = self.Ak
        a, b, c, e = Ak[..., 0, 0], Ak[..., 0, 1], Ak[..., 1, 0], Ak[..., 1, 1]
        return (h * (a * a - c * c) + 2 * o * a * c,
                h * (a * b - c * e) + o * (a * e + b * c),
                h * (b * b - e * e) + 2 * o * b * e)

    def _evaluate(self, q, *, jac: bool, at: dict | None = None):
        """cost (N,), and with jac the gradient g = J^T r (N, 2) and the Fisher information
        J^T J (N, 2, 2) of the whitened residuals at q, and the evaluation's parts (`_at`,
        with jac also the bearings' gradient rows f0, f1 and the sums of their products
        ff). The bearings' part is summed in p (J_k = F_k G: g = G^T sum F_k^T r_k,
        J^T J = G^T (sum F_k^T F_k) G). at: the parts of an evaluation at this same q,
        not computed again (the same numbers)."""
        at = self._at(q) if at is None else at
        cost = at["cost"]
        if not jac:
            return cost, None, None, at
        G, r0, res = at["G"], at["r0"], at["res"]
        J0 = np.where(self.polar0[:, None, None], self.W0, self.W0 @ G)
        g = np.einsum("nji,nj->ni", J0, r0)
        info = np.swapaxes(J0, -1, -2) @ J0
        if res is not None:
            f0, f1 = self._bearing_rows(at["cx"], at["cy"])
            gp0, gp1 = np.sum(f0 * res, -1), np.sum(f1 * res, -1)
            g = g + np.stack([G[:, 0, 0] * gp0 + G[:, 1, 0] * gp1,
                              G[:, 0, 1] * gp0 + G[:, 1, 1] * gp1], -1)
            ff = (np.sum(f0 * f0, -1), np.sum(f0 * f1, -1), np.sum(f1 * f1, -1))
            info = info + _sandwich(G, ff)
            at = dict(at, f0=f0, f1=f1, ff=ff)
        return cost, g, info, at

    def _prior_curvature(self, q, at: dict):
        """sum_i r0_i d2 r0_i / dq2 (N, 2, 2) of a Gaussian prior in the body frame, whose
        residual r0 = W0 (p(q) - z0) is curved in q (p ~ 1 / rho): the term Gauss--Newton
        leaves out, which with a prior mean a standard deviation off would slow its
        convergence to a crawl. Zero for a prior in q. at: the evaluation's parts at q
        (its r0 is W0 (p - z0) in every row this is not zero in)."""
        b, rho = q[:, 0], q[:, 1]
        cb, sb = np.cos(b), np.sin(b)
        r0 = at["r0"]
        lam = np.einsum("ni,nij->nj", r0, self.W0)            # weights of d2 p_x, d2 p_y
        lx, ly = lam[:, 0], lam[:, 1]
        rho2, rho3 = rho ** 2, rho ** 3
        curv = np.empty((len(q), 2, 2))
        curv[:, 0, 0] = lx * (-cb / rho) + ly * (-sb / rho)
        curv[:, 0, 1] = curv[:, 1, 0] = lx * (sb / rho2) + ly * (-cb / rho2)
        curv[:, 1, 1] = lx * (2 * cb / rho3) + ly * (2 * sb / rho3)
        return np.where(self.polar0[:, None, None], 0.0, curv)

    def _clamp(self, q):
        q = q.copy()
        q[:, 0] = wrap_angle(q[:, 0])
        q[:, 1] = np.clip(q[:, 1], self.RHO_MIN, self.RHO_MAX)
        return q

    def _solve(self, rows) -> None:
        """Gauss--Newton (Newton in a curved prior's term) with Levenberg--Marquardt
        damping on the rows `rows` (N,) bool, from the current q; leaves q at the solution
        and `info` the Fisher information there (one row: `mle_row`, the same numbers)."""
        if self.n == 1 and self.ONE_ROW:
            mle_row.solve(self, rows)
        else:
            self._solve_rows(rows)

    def _solve_rows(self, rows) -> None:
        """`_solve` on numpy's (N, ...) arrays."""
        q = self.q
        lam = np.full(self.n, 1e-6)
        live = rows.copy()
        info_q = None                # the information at q, while q has not moved since
        at = None                    # the parts of an evaluation at q (`_evaluate`)
        for _ in range(self.iterations):
            if not live.any():
                break
            cost, g, H, at = self._evaluate(q, jac=True, at=at)
            info_q = H
            Hn = H + self._prior_curvature(q, at)      # Newton in the prior, where it is curved
            pd = (Hn[:, 0, 0] > 0) & (Hn[:, 0, 0] * Hn[:, 1, 1] - Hn[:, 0, 1] * Hn[:, 1, 0] > 0)
            H = np.where(pd[:, None, None], Hn, H)
            Hd = H + lam[:, None, None] * (H * np.eye(2))
            step = -np.einsum("nij,nj->ni", _inv2(Hd), g)
            step = np.where(live[:, None] & np.isfinite(step), step, 0.0)
            # converged: the step left is a millionth of a standard deviation (its Newton
            # decrement step^T H step below TOL); rounding decides whether it still lowers
            # the cost
            live &= ~(np.einsum("ni,nij,nj->n", step, H, step) < self.TOL)
            if not live.any():       # every row converged: no trial step would be taken
                break
            trial = self._clamp(q + step)
            t_cost, _, _, t_at = self._evaluate(trial, jac=False)
            better = live & (t_cost <= cost)
            if better.all():         # every row moves: the trial's parts are q's next
                q, info_q, at = trial, None, t_at
            elif better.any():
                q, info_q, at = np.where(better[:, None], trial, q), None, None
            lam = np.where(better, lam * 0.1, lam * 10.0)
            live &= lam < 1e12
        # only rows of `rows` ever move, so q is self.q elsewhere
        self.q = np.where(rows[:, None], q, self.q)
        if info_q is None:
            info_q, at = self._evaluate(self.q, jac=True)[2:]
        self.info = np.where(rows[:, None, None], info_q, self.info)
        if self.debias:
            self.bias = np.where(rows[:, None], self._box_bias(at), self.bias)

    def _box_bias(self, at: dict):
        """The second-order bias of the solution (Box 1971), anchor frame (N, 2) m:
        b = -1/2 I^-1 sum_i F_i^T tr(I^-1 H_i) over the whitened rows i (the prior's and
        each bearing's) with their Jacobians F_i and Hessians H_i in the Cartesian position
        and I = sum F_i^T F_i. Capped at one standard deviation (b^T I b <= 1): beyond
        that the expansion it comes from does not hold. at: the parts of the evaluation
        with its Jacobian at q (`_evaluate`)."""
        p, G = at["p"], at["G"]
        d = self._d()
        F0 = np.where(self.polar0[:, None, None], self.W0 @ _inv2(G), self.W0)
        info = np.swapaxes(F0, -1, -2) @ F0
        vx, vy = p[:, 0] + d, p[:, 1]                         # from the anchor camera
        r2 = vx * vx + vy * vy
        r = np.sqrt(r2)
        hb, ob = _atan2_hessian(vx, vy, r2)                   # d2 beta / dp2
        Hb = np.stack([np.stack([hb, ob], -1), np.stack([ob, -hb], -1)], -2)
        v = np.stack([vx, vy], -1)
        Hr = -np.eye(2) / (r2 * r)[:, None, None] + 3 * v[:, :, None] * v[:, None, :] / (
            r2 * r2 * r)[:, None, None]                       # d2 rho / dp2
        H0 = (self.W0[:, :, 0, None, None] * Hb[:, None] + self.W0[:, :, 1, None, None]
              * Hr[:, None]) * self.polar0[:, None, None, None]
        stored = at["res"] is not None
        if stored:
            cx, cy, f0, f1 = at["cx"], at["cy"], at["f0"], at["f1"]
            info = info + _sym22(at["ff"])
        Ii = _inv2(info)
        vec = np.einsum("nij,ni->nj", F0, np.einsum("nkl,nilk->ni", Ii, H0))
        if stored:
            # tr(I^-1 H_k), H_k = A_k^T (d2 alpha / ds2) A_k (wt ok): its entries written
            # out over the W bearings (the same sums in components)
            k00, k01, k11 = self._bearing_hessians(cx, cy)
            w = self.wt * self.ok
            tr = (Ii[:, 0, 0, None] * k00 + 2 * Ii[:, 0, 1, None] * k01
                  + Ii[:, 1, 1, None] * k11) * w
            vec = vec - np.stack([np.sum(f0 * tr, -1), np.sum(f1 * tr, -1)], -1)   # F = -f
        b = -0.5 * np.einsum("nij,nj->ni", Ii, vec)
        m2 = np.einsum("ni,nij,nj->n", b, info, b)
        b = b / np.sqrt(np.maximum(m2, 1.0))[:, None]
        return np.where(np.isfinite(b), b, 0.0)

    # ------------------------------------------------------------------ the filter interface
    @property
    def mean(self):
        if self.n == 1 and self.ONE_ROW:
            return mle_row.mean(self)
        p, _ = self._point(self.q)
        return np.einsum("nij,nj->ni", self.A, p - self.bias) + self.c

    @property
    def cov(self):
        """The Fisher information's inverse in q, mapped to the body frame: through the
        unscented transform (the Merwe points of the UKF, alpha = 1, beta = 2, kappa = 1:
        the inverse-depth Gaussian's skew in range kept), as the second moment about the
        estimate; or (unscented = False) linearised, (A G) I^-1 (A G)^T."""
        if self.n == 1 and self.ONE_ROW and self.unscented:
            return mle_row.cov(self)
        Ci = _inv2(self.info)
        if not self.unscented:
            _, G = self._point(self.q)
            P = G @ Ci @ np.swapaxes(G, -1, -2)
        else:
            a, b, c = 3.0 * Ci[:, 0, 0], 3.0 * Ci[:, 0, 1], 3.0 * Ci[:, 1, 1]
            l11 = np.sqrt(np.maximum(a, 0.0))
            l21 = np.where(l11 > 0, b / np.where(l11 > 0, l11, 1.0), 0.0)
            cols = (np.stack([l11, l21], -1),
                    np.stack([np.zeros_like(l11), np.sqrt(np.maximum(c - l21 ** 2, 0.0))], -1))
            centre = self._point(self.q)[0] - self.bias
            P = np.zeros((self.n, 2, 2))
            for w, pt in [(1 / 3, self.q)] + [(1 / 6, self.q + sg * col) for col in cols
                                               for sg in (1.0, -1.0)]:
                e = self._point(self._clamp(pt))[0] - centre
                P = P + w * e[:, :, None] * e[:, None, :]
        P = self.A @ P @ np.swapaxes(self.A, -1, -2)
        return 0.5 * (P + np.swapaxes(P, -1, -2))

    def _predict(self, phi, u):
        phi = np.broadcast_to(phi, (self.n, 2, 2))
        self.A = phi @ self.A
        self.c = np.einsum("nij,nj->ni", phi, self.c) + u

    def _innovation(self, a, sigma):
        m, P = self.mean, self.cov
        H = self.camera.bearing_jacobian(m)
        nu = wrap_angle(a - self.camera.bearing(m))
        return nu, np.einsum("ni,nij,nj->n", H, P, H) + sigma ** 2

    def _apply(self, a, sigma, m):
        self._append(np.where(m, a, 0.0), 1.0 / sigma, m)
        self._solve(m)
        if self.window is not None and self.al.shape[1] > self.window:
            self._fold_oldest()

    def _append(self, al, wt: float, ok) -> None:
        """One more stored bearing per row: al (N,) rad, its weight 1 / sigma, ok (N,)
        whether it counts, with the transform A, c it was captured at. The columns are
        views of buffers with room to spare (`_grow`), so a bearing costs a column's
        writes, not a copy of every stored one; A_k and c_k are kept component by
        component (each (N, W) contiguous in its rows: the sums over bearings read
        them so) and shown as (N, W, 2, 2) and (N, W, 2) views."""
        W = self.al.shape[1]
        buf = self.__dict__.get("_buf")
        if (buf is None or W >= buf["al"].shape[1]
                or any(getattr(self, k) is not v for k, v in buf["views"].items())):
            buf = self._grow(W)
        buf["al"][:, W], buf["wt"][:, W], buf["ok"][:, W] = al, wt, ok
        buf["Ak"][..., W], buf["ck"][..., W] = self.A, self.c
        views = {"al": buf["al"][:, :W + 1], "wt": buf["wt"][:, :W + 1],
                 "ok": buf["ok"][:, :W + 1],
                 "Ak": np.moveaxis(buf["Ak"][..., :W + 1], -1, 1),
                 "ck": np.moveaxis(buf["ck"][..., :W + 1], -1, 1)}
        for k, v in views.items():
            setattr(self, k, v)
        buf["views"] = views

    def _grow(self, W: int) -> dict:
        """Buffers for twice the W stored bearings (at least 16) holding them; a column
        set some other way (a refit, a fold, a copy of the filter) is taken from where it
        is."""
        n, cap = self.n, max(16, 2 * (W + 1))
        buf = {"al": np.zeros((n, cap)), "wt": np.zeros((n, cap)),
               "ok": np.zeros((n, cap), bool), "Ak": np.zeros((n, 2, 2, cap)),
               "ck": np.zeros((n, 2, cap)), "views": {}}
        buf["al"][:, :W], buf["wt"][:, :W], buf["ok"][:, :W] = self.al, self.wt, self.ok
        buf["Ak"][..., :W] = np.moveaxis(self.Ak, 1, -1)
        buf["ck"][..., :W] = np.moveaxis(self.ck, 1, -1)
        self._buf = buf
        return buf

    def _fold_oldest(self) -> None:
        """The fixed-lag smoother's marginalisation: the oldest stored bearing leaves the
        window and, with the prior, becomes a Gaussian prior in q, the quadratic model of
        their cost at the current solution (rows that had no bearing there keep theirs)."""
        rows = self.ok[:, 0].copy()
        keep = {k: getattr(self, k) for k in self.COLUMNS}
        for k in self.COLUMNS:                          # the prior and the oldest column only
            setattr(self, k, keep[k][:, :1])
        _, g, H, _ = self._evaluate(self.q, jac=True)
        for k in self.COLUMNS:
            setattr(self, k, keep[k][:, 1:])
        centre = self.q - np.einsum("nij,nj->ni", _inv2(H), g)
        W = np.swapaxes(np.linalg.cholesky(0.5 * (H + np.swapaxes(H, -1, -2))), -1, -2)
        self.z0 = np.where(rows[:, None], centre, self.z0)
        self.W0 = np.where(rows[:, None, None], W, self.W0)
        self.polar0 = self.polar0 | rows

    def refit(self, alpha, ok, A, c, sigma) -> None:
        """Solve afresh over the given bearings instead of the stored ones: alpha (N, W)
        rad, ok (N, W) bool (which count), A (N, W, 2, 2) and c (N, W, 2) the transforms
        from the anchor frame to the body frame of each bearing, sigma (rad) their noise
        (one number or (N, W)); warm-started from the current solution. The current frame
        is left as it is (the map's landmarks keep their anchor and read `solution`)."""
        self.al, self.ok = np.where(ok, alpha, 0.0), np.asarray(ok, bool)
        self.wt = np.broadcast_to(1.0 / np.asarray(sigma, float), self.al.shape).copy()
        self.Ak, self.ck = np.asarray(A, float), np.asarray(c, float)
        self._solve(np.ones(self.n, bool))

    def solution(self):
        """(position (N, 2) m, covariance (N, 2, 2) m^2) in the anchor frame."""
        A, c = self.A, self.c
        self.A, self.c = np.broadcast_to(np.eye(2), A.shape), np.zeros_like(c)
        try:
            return self.mean, self.cov
        finally:
            self.A, self.c = A, c

    def residuals(self) -> np.ndarray:
        """(N, W) normalised bearing residuals wrap(alpha - h) / sigma at the solution (0
        where a bearing does not count)."""
        cx, cy = self._camera_xy(self._point(self.q)[0])
        return np.where(self.ok, wrap_angle(self.al - np.arctan2(cy, cx)), 0.0) * self.wt

    # ------------------------------------------------------------------ rows
    def state(self) -> dict:
        out = super().state()
        out.update({k: getattr(self, k) for k in self.COLUMNS})
        return out

    def keep_rows(self, mask: np.ndarray, before: dict) -> None:
        """As the family's, for the per-row state; stored bearings are kept as they are
        (a transition never changes them)."""
        for k in self.STATE:
            old = before[k]
            setattr(self, k, np.where(mask.reshape((len(mask),) + (1,) * (old.ndim - 1)),
                                      getattr(self, k), old))

    def set_rows(self, rows, other: "MLEBatch") -> None:
        """Rows `rows` start afresh from `other`'s prior and state; their stored bearings
        are masked out (other's, if it has any, are not carried)."""
        for k in self.STATE:
            getattr(self, k)[rows] = getattr(other, k)
        self.ok[rows] = False


__all__ = ["MLEBatch"]
