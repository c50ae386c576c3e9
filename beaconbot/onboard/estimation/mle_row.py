"""The batch estimator's one-row path: `mle.MLEBatch` of a bank's beacon in plain floats.

A filter bank holds one one-row `MLEBatch` per beacon and solves it after every bearing.
Its stored bearings are numpy's work (sums over W columns), but its per-row algebra --
the point q = (beta, rho) and its Jacobian, the prior's residual, the 2 x 2 information,
the Gauss--Newton step, the Box bias, the unscented covariance -- is a few dozen numbers
that the N-row code computes in some hundred numpy calls of one element each, which
cost more than the sums over the bearings. Here those numbers are plain floats, each
computed in the order the N-row code's numpy passes take them (an einsum's two-term
sum added to its zeroed output, 0.0 + a + b, which keeps even the sign of a zero; the
written-out products in their order), so the results are the same bit for bit (tests/test_mle.py compares the two paths on generated tracks); the 2 x 2 matrix
products stay numpy's matmul, whose kernels round their sums their own way.

The functions take the filter `f` (one row, one camera offset) and read or set its
arrays; `MLEBatch` calls them where `n == 1`. Frames and units as `mle`.
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.geometry import wrap_angle, wrap_angle_float


def _point(b: float, rho: float, d: float) -> tuple:
    """`MLEBatch._point` of one row: (p0, p1) m and G = dp/dq by rows (G00, G01, G10,
    G11)."""
    cb, sb = math.cos(b), math.sin(b)
    rho2 = rho * rho
    return (cb / rho - d, sb / rho), (-sb / rho, -cb / rho2, cb / rho, -sb / rho2)


def _clamp(b: float, rho: float, lo: float, hi: float) -> tuple[float, float]:
    return wrap_angle_float(b), min(max(rho, lo), hi)


def _prior(f) -> tuple:
    """The prior's (W0 by rows, z0, polar) of the row as floats (read once a solve)."""
    return tuple(f.W0[0].reshape(4).tolist()), tuple(f.z0[0].tolist()), bool(f.polar0[0])


def _at(f, b: float, rho: float, d: float, prior) -> dict:
    """`MLEBatch._at` of one row: the same parts, p and G as float tuples, r0 a pair,
    cost a float; cx, cy, res (1, W) arrays (None without stored bearings)."""
    p, G = _point(b, rho, d)
    (w00, w01, w10, w11), (z0, z1), polar = prior
    if polar:
        e0, e1 = wrap_angle_float(b - z0), rho - z1
    else:
        e0, e1 = p[0] - z0, p[1] - z1
    r0 = (0.0 + w00 * e0 + w01 * e1, 0.0 + w10 * e0 + w11 * e1)
    cost = r0[0] * r0[0] + r0[1] * r0[1]
    cx = cy = res = None
    if f.al.shape[1] > 0:
        Ak, ck = f.Ak, f.ck
        cx = Ak[..., 0, 0] * p[0] + Ak[..., 0, 1] * p[1] + ck[..., 0] + d
        cy = Ak[..., 1, 0] * p[0] + Ak[..., 1, 1] * p[1] + ck[..., 1]
        res = np.where(f.ok, wrap_angle(f.al - np.arctan2(cy, cx)), 0.0) * f.wt
        cost = cost + float(np.sum(res * res, -1)[0])
    return dict(p=p, G=G, r0=r0, cost=cost, cx=cx, cy=cy, res=res)


def _jac(f, at: dict, prior) -> tuple:
    """`MLEBatch._evaluate`'s gradient (g0, g1) and information (by rows, 4 floats) at
    the parts `at`, which gain f0, f1 and ff as there."""
    G, r0, res = at["G"], at["r0"], at["res"]
    if prior[2]:
        J0 = f.W0
    else:
        J0 = f.W0 @ np.array([[[G[0], G[1]], [G[2], G[3]]]])
    (j00, j01), (j10, j11) = J0[0].tolist()
    g0, g1 = 0.0 + j00 * r0[0] + j10 * r0[1], 0.0 + j01 * r0[0] + j11 * r0[1]
    info = (np.swapaxes(J0, -1, -2) @ J0)[0].reshape(4).tolist()
    if res is not None:
        f0, f1 = f._bearing_rows(at["cx"], at["cy"])
        gp0, gp1 = float(np.sum(f0 * res, -1)[0]), float(np.sum(f1 * res, -1)[0])
        g0, g1 = g0 + (G[0] * gp0 + G[2] * gp1), g1 + (G[1] * gp0 + G[3] * gp1)
        ff = (float(np.sum(f0 * f0, -1)[0]), float(np.sum(f0 * f1, -1)[0]),
              float(np.sum(f1 * f1, -1)[0]))
        s00, s01, s11 = _sandwich(G, ff)
        info = [info[0] + s00, info[1] + s01, info[2] + s01, info[3] + s11]
        at.update(f0=f0, f1=f1, ff=ff)
    return (g0, g1), info


def _sandwich(G, M) -> tuple[float, float, float]:
    """`mle._sandwich` of one row: G^T M G's entries (00, 01, 11)."""
    g00, g01, g10, g11 = G
    m00, m01, m11 = M
    a0, a1 = m00 * g00 + m01 * g10, m00 * g01 + m01 * g11
    b0, b1 = m01 * g00 + m11 * g10, m01 * g01 + m11 * g11
    return g00 * a0 + g10 * b0, g00 * a1 + g10 * b1, g01 * a1 + g11 * b1


def _curvature(b: float, rho: float, r0, prior) -> tuple[float, float, float]:
    """`MLEBatch._prior_curvature` of one row, entries (00, 01, 11)."""
    if prior[2]:
        return 0.0, 0.0, 0.0
    (w00, w01, w10, w11) = prior[0]
    cb, sb = math.cos(b), math.sin(b)
    lx, ly = 0.0 + r0[0] * w00 + r0[1] * w10, 0.0 + r0[0] * w01 + r0[1] * w11
    rho2, rho3 = rho * rho, rho ** 3
    return (lx * (-cb / rho) + ly * (-sb / rho), lx * (sb / rho2) + ly * (-cb / rho2),
            lx * (2 * cb / rho3) + ly * (2 * sb / rho3))


def _sqrt0(x: float) -> float:
    """sqrt(max(x, 0)) as numpy's `np.sqrt(np.maximum(x, 0.0))` gives it: NaN stays NaN."""
    return math.sqrt(x) if x > 0.0 else (0.0 if x <= 0.0 else math.nan)


def _inv2(a: float, b: float, c: float, e: float) -> tuple:
    """`mle._inv2` of one matrix [[a, b], [c, e]], entries by rows."""
    det = a * e - b * c
    return e / det, -b / det, -c / det, a / det


def solve(f, rows) -> None:
    """`MLEBatch._solve` of a one-row filter (rows: (1,) bool): the same iteration, the
    same numbers."""
    if not rows[0]:
        return                   # nothing moves, and info and bias keep their values
    b, rho = f.q[0].tolist()
    d, prior = float(f._d()[0]), _prior(f)
    lo, hi, tol = f.RHO_MIN, f.RHO_MAX, f.TOL
    lam, live = 1e-6, True
    info_q = at = None
    for _ in range(f.iterations):
        if not live:
            break
        at = _at(f, b, rho, d, prior) if at is None else at
        cost = at["cost"]
        (g0, g1), info_q = _jac(f, at, prior)
        h00, h01, h10, h11 = info_q
        c00, c01, c11 = _curvature(b, rho, at["r0"], prior)
        n00, n01, n10, n11 = h00 + c00, h01 + c01, h10 + c01, h11 + c11
        if n00 > 0 and n00 * n11 - n01 * n10 > 0:
            h00, h01, h10, h11 = n00, n01, n10, n11
        i00, i01, i10, i11 = _inv2(h00 + lam * (h00 * 1.0), h01 + lam * (h01 * 0.0),
                                   h10 + lam * (h10 * 0.0), h11 + lam * (h11 * 1.0))
        s0, s1 = -(0.0 + i00 * g0 + i01 * g1), -(0.0 + i10 * g0 + i11 * g1)
        s0, s1 = (s0 if math.isfinite(s0) else 0.0), (s1 if math.isfinite(s1) else 0.0)
        dec = np.einsum("ni,nij,nj->n", np.array([[s0, s1]]),
                        np.array([[[h00, h01], [h10, h11]]]), np.array([[s0, s1]]))[0]
        live = not dec < tol
        if not live:
            break
        tb, trho = _clamp(b + s0, rho + s1, lo, hi)
        t_at = _at(f, tb, trho, d, prior)
        better = t_at["cost"] <= cost
        if better:
            b, rho, info_q, at = tb, trho, None, t_at
        lam = lam * 0.1 if better else lam * 10.0
        live = lam < 1e12
    f.q = np.array([[b, rho]])
    if info_q is None:
        at = _at(f, b, rho, d, prior)
        info_q = _jac(f, at, prior)[1]
    f.info = np.array(info_q).reshape(1, 2, 2)
    if f.debias:
        f.bias = np.array([box_bias(f, at, d, prior)])


def box_bias(f, at: dict, d: float, prior) -> tuple[float, float]:
    """`MLEBatch._box_bias` of one row at the parts of its last evaluation."""
    p, G = at["p"], at["G"]
    polar = prior[2]
    if polar:
        F0 = f.W0 @ np.array(_inv2(*G)).reshape(1, 2, 2)
    else:
        F0 = f.W0
    info = (np.swapaxes(F0, -1, -2) @ F0)[0].reshape(4).tolist()
    if at["res"] is not None:
        ff = at["ff"]
        info = [info[0] + ff[0], info[1] + ff[1], info[2] + ff[1], info[3] + ff[2]]
    ii = _inv2(*info)
    t0, t1 = _prior_traces(ii, p, d, prior)
    (f00, f01), (f10, f11) = F0[0].tolist()
    v0, v1 = 0.0 + f00 * t0 + f10 * t1, 0.0 + f01 * t0 + f11 * t1
    if at["res"] is not None:
        k00, k01, k11 = f._bearing_hessians(at["cx"], at["cy"])
        w = f.wt * f.ok
        trk = (ii[0] * k00 + 2 * ii[1] * k01 + ii[3] * k11) * w
        v0 = v0 - float(np.sum(at["f0"] * trk, -1)[0])
        v1 = v1 - float(np.sum(at["f1"] * trk, -1)[0])
    b0, b1 = -0.5 * (0.0 + ii[0] * v0 + ii[1] * v1), -0.5 * (0.0 + ii[2] * v0 + ii[3] * v1)
    m2 = np.einsum("ni,nij,nj->n", np.array([[b0, b1]]), np.array(info).reshape(1, 2, 2),
                   np.array([[b0, b1]]))[0]
    s = math.sqrt(max(m2, 1.0)) if not math.isnan(m2) else math.nan
    b0, b1 = b0 / s, b1 / s
    return (b0 if math.isfinite(b0) else 0.0), (b1 if math.isfinite(b1) else 0.0)


def _prior_traces(ii, p, d: float, prior) -> list[float]:
    """tr(I^-1 H0_i) of the prior's two whitened residuals, H0_i = (W0_i0 Hb + W0_i1 Hr)
    polar: the Hessians of the anchor camera's bearing (Hb) and inverse range (Hr) in p,
    which count only for a prior in inverse depth (zero otherwise, as the N-row code's
    product with polar0 makes them)."""
    polar = prior[2]
    vx, vy = p[0] + d, p[1]
    r2 = vx * vx + vy * vy
    r = math.sqrt(r2)
    r4 = r2 * r2
    hb, ob = 2 * vx * vy / r4, (vy * vy - vx * vx) / r4
    k, k3 = r2 * r, r2 * r2 * r
    hbm = ((hb, ob), (ob, -hb))
    hr = ((-1.0 / k + 3 * vx * vx / k3, -0.0 / k + 3 * vx * vy / k3),
          (-0.0 / k + 3 * vy * vx / k3, -1.0 / k + 3 * vy * vy / k3))
    w0 = prior[0]
    h0 = [[[(w0[2 * i] * hbm[l][m] + w0[2 * i + 1] * hr[l][m]) * polar for m in range(2)]
           for l in range(2)] for i in range(2)]
    return np.einsum("nkl,nilk->ni", np.array(ii).reshape(1, 2, 2), np.array([h0]))[0].tolist()


def mean(f) -> np.ndarray:
    """`MLEBatch.mean` of one row (1, 2)."""
    b, rho = f.q[0].tolist()
    p, _ = _point(b, rho, float(f._d()[0]))
    e0, e1 = p[0] - float(f.bias[0, 0]), p[1] - float(f.bias[0, 1])
    (a00, a01), (a10, a11) = f.A[0].tolist()
    c0, c1 = f.c[0].tolist()
    return np.array([[(0.0 + a00 * e0 + a01 * e1) + c0, (0.0 + a10 * e0 + a11 * e1) + c1]])


def cov(f) -> np.ndarray:
    """`MLEBatch.cov` of one row (unscented), (1, 2, 2)."""
    ci = _inv2(*f.info[0].reshape(4).tolist())
    a, bc, c = 3.0 * ci[0], 3.0 * ci[1], 3.0 * ci[3]
    l11 = _sqrt0(a)
    l21 = bc / l11 if l11 > 0 else 0.0
    l22 = _sqrt0(c - l21 * l21)
    b, rho = f.q[0].tolist()
    d, lo, hi = float(f._d()[0]), f.RHO_MIN, f.RHO_MAX
    bias0, bias1 = f.bias[0].tolist()
    p, _ = _point(b, rho, d)
    m0, m1 = p[0] - bias0, p[1] - bias1
    pts = [(1 / 3, b, rho)] + [(1 / 6, b + sg * cb, rho + sg * cr)
                               for cb, cr in ((l11, l21), (0.0, l22)) for sg in (1.0, -1.0)]
    P00 = P01 = P10 = P11 = 0.0
    for w, pb, pr in pts:
        (x, y), _ = _point(*_clamp(pb, pr, lo, hi), d)
        e0, e1 = x - m0, y - m1
        P00, P01 = P00 + w * e0 * e0, P01 + w * e0 * e1
        P10, P11 = P10 + w * e1 * e0, P11 + w * e1 * e1
    P = f.A @ np.array([[[P00, P01], [P10, P11]]]) @ np.swapaxes(f.A, -1, -2)
    return 0.5 * (P + np.swapaxes(P, -1, -2))


__all__ = ["solve", "box_bias", "mean", "cov"]
