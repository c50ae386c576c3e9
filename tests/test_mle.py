"""The batch estimator (`onboard.estimation.mle`): the solution is the optimum of its cost,
the covariance the inverse Fisher information, the fixed lag folds exactly, rows are
independent, and over many runs it is consistent and at the bound."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from scipy.optimize import least_squares

from beaconbot.geometry import CameraGeometry, wrap_angle
from beaconbot.onboard.estimation.core import polar_cov, transition
from beaconbot.onboard.estimation.filters import make_batch_filter
from beaconbot.onboard.estimation.mle import MLEBatch

CAM = CameraGeometry(offset_d=0.2, fov_deg=360)
SIG = math.radians(0.5)


def _track(s0, moves, rng, noise=SIG):
    """Bearings of a beacon at body position s0 along (v, omega, dt) moves: the true
    positions and the noisy bearings, one per move's end (and one at the start)."""
    s = np.array(s0, float)
    states, bearings = [s.copy()], [wrap_angle(CAM.bearing(s) + noise * rng.standard_normal())]
    for v, om, dt in moves:
        phi, u = transition(v, om, dt)
        s = phi @ s + u
        states.append(s.copy())
        bearings.append(wrap_angle(CAM.bearing(s) + noise * rng.standard_normal()))
    return np.array(states), np.array(bearings)


def _run(f, moves, bearings, sigma=SIG):
    f.update(bearings[0], sigma)
    for (v, om, dt), a in zip(moves, bearings[1:]):
        f.predict(v, om, dt)
        f.update(a, sigma)
    return f


def _cost_residuals(p, m0, P0, moves, bearings, sigma=SIG):
    """The same cost, written out independently: whitened prior and bearing residuals of a
    beacon at p (body frame at the start)."""
    L = np.linalg.cholesky(P0)
    res = list(np.linalg.solve(L, p - m0))
    s = np.array(p, float)
    res.append(wrap_angle(bearings[0] - CAM.bearing(s)) / sigma)
    for (v, om, dt), a in zip(moves, bearings[1:]):
        phi, u = transition(v, om, dt)
        s = phi @ s + u
        res.append(wrap_angle(a - CAM.bearing(s)) / sigma)
    return np.array(res)


moves_st = st.lists(st.tuples(st.floats(-0.5, 0.5), st.floats(-2.0, 2.0), st.floats(0.05, 0.4)),
                    min_size=3, max_size=20)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(r=st.floats(0.4, 5.0), b=st.floats(-math.pi, math.pi), moves=moves_st,
       seed=st.integers(0, 2 ** 16))
def test_solution_is_the_optimum_and_cov_the_inverse_fisher_information(r, b, moves, seed):
    """Over generated geometries the estimate (without the bias correction) is where an
    independent least-squares solver puts the optimum of the same cost, and the linearised
    covariance is the inverse of J^T J of that cost's residuals at it."""
    rng = np.random.default_rng(seed)
    s0 = np.array([r * math.cos(b) - 0.2, r * math.sin(b)])
    if np.hypot(*(s0 + [0.2, 0.0])) < 0.3:
        return
    states, al = _track(s0, moves, rng)
    P0 = polar_cov(CAM.bearing(s0), CAM.camera_range(s0), 0.3 * r, math.radians(3))
    m0 = s0 + np.linalg.cholesky(P0) @ rng.standard_normal(2)
    f = _run(MLEBatch(m0, P0, CAM, debias=False, unscented=False), moves, al)
    Ainv = np.linalg.inv(f.A[0])
    p_start = Ainv @ (f.mean[0] - f.c[0])             # the estimate in the start frame
    ref = least_squares(_cost_residuals, p_start, args=(m0, P0, moves, al), jac="3-point", xtol=1e-14,
                        ftol=1e-14, gtol=1e-14)
    cost = lambda p: float(np.sum(_cost_residuals(p, m0, P0, moves, al) ** 2))  # noqa: E731
    assert cost(p_start) <= cost(ref.x) * (1 + 1e-9) + 1e-12
    J = ref.jac
    cov_start = np.linalg.inv(J.T @ J)
    cov_now = f.A[0] @ cov_start @ f.A[0].T
    assert np.allclose(f.cov[0], cov_now, rtol=1e-5, atol=1e-12)


def _spin(n=300, sigma=math.radians(1.0), s=(2.3, 0.68), prior_sr=0.6, frames=51, seed=3,
          **opts):
    """The far Fig. 6 spin, n runs vectorised: prior mean drawn around the truth."""
    rng = np.random.default_rng(seed)
    cam = CameraGeometry(0.2, 90.0)
    s = np.tile(s, (n, 1)).astype(float)
    P0 = polar_cov(cam.bearing(s[0]), cam.camera_range(s[0]), prior_sr, math.radians(3))
    m0 = s + rng.standard_normal((n, 2)) @ np.linalg.cholesky(P0).T
    f = MLEBatch(m0, np.broadcast_to(P0, (n, 2, 2)), cam, **opts)
    t = 0.0
    for k in range(frames):
        if k:
            om = (math.sin(3.5 * (t + 0.2)) - math.sin(3.5 * t)) / 3.5 / 0.2
            phi, u = transition(0.0, om, 0.2)
            s = s @ phi.T + u
            f.predict(0.0, om, 0.2)
            t += 0.2
        f.update(cam.bearing(s) + sigma * rng.standard_normal(n), sigma)
    return f, s


def test_bias_correction_and_unscented_covariance_pay_where_range_is_weak():
    """Weak parallax (the far spin): the second-order bias correction takes most
    of the range bias out, and the unscented covariance keeps the NEES near 2 where the
    linearised one claims more than it knows (300 runs)."""
    plain, s = _spin(debias=False, unscented=False)
    full, _ = _spin()
    bias = lambda f: np.linalg.norm(np.mean(f.mean - s, 0))  # noqa: E731
    assert bias(full) < 0.6 * bias(plain)
    nees = lambda f: float(np.mean(f.nees(s)))  # noqa: E731
    assert nees(plain) > nees(full)
    assert 1.6 < nees(full) < 2.4


def test_fixed_lag_equals_the_full_batch_while_it_holds_every_bearing():
    rng = np.random.default_rng(4)
    moves = [(0.3, 0.8, 0.2)] * 12
    s0 = np.array([1.5, 0.6])
    _, al = _track(s0, moves, rng)
    P0 = polar_cov(CAM.bearing(s0), CAM.camera_range(s0), 0.5, math.radians(3))
    full = _run(MLEBatch(s0 + 0.2, P0, CAM), moves, al)
    lag13 = _run(MLEBatch(s0 + 0.2, P0, CAM, window=13), moves, al)
    assert np.array_equal(full.mean, lag13.mean) and np.array_equal(full.cov, lag13.cov)
    lag4 = _run(MLEBatch(s0 + 0.2, P0, CAM, window=4), moves, al)
    assert lag4.bearings == 4 and full.bearings == 13
    # folded bearings keep their information: the lagged estimate stays within a fraction
    # of a standard deviation of the full one, its covariance close
    e = lag4.mean[0] - full.mean[0]
    assert e @ np.linalg.solve(full.cov[0], e) < 0.05
    assert np.allclose(lag4.cov, full.cov, rtol=0.1)


def test_inverse_depth_prior_is_the_modified_polar_ekfs():
    a = np.array([0.3, -0.2])
    f = MLEBatch.inverse_depth(a, 0.5, math.radians(0.5), 0.375, CAM, unscented=False,
                               debias=False)
    m = make_batch_filter("mpekf", f.mean, np.broadcast_to(np.eye(2), (2, 2, 2)), CAM)
    m.q = np.stack([a, [0.5, 0.5]], -1)
    m.Q = np.broadcast_to(np.diag([math.radians(0.5) ** 2, 0.375 ** 2]), (2, 2, 2)).copy()
    assert np.allclose(f.mean, m.mean) and np.allclose(f.cov, m.cov, rtol=1e-9)


def test_new_rows_forget_the_bearings_stored_before_them():
    """set_rows (the batch engine's new tracks): a row restarted from a prior ignores the
    bearings the row had before, and the other rows are untouched."""
    P0 = polar_cov(0.3, 1.5, 0.3, math.radians(3))
    f = MLEBatch(np.tile([1.3, 0.45], (2, 1)), np.broadcast_to(P0, (2, 2, 2)), CAM)
    for a in (0.31, 0.33, 0.36):
        f.predict(0.2, 0.5, 0.2)
        f.update(np.array([a, a]), SIG)
    keep = f.mean[1].copy(), f.cov[1].copy()
    fresh = MLEBatch(np.array([[2.0, -0.5]]), P0[None], CAM)
    f.set_rows(np.array([0]), fresh)
    assert np.allclose(f.mean[0], fresh.mean[0]) and np.allclose(f.cov[0], fresh.cov[0])
    assert np.allclose(MLEBatch(fresh.mean, P0[None], CAM, unscented=False).cov[0], P0)
    assert np.array_equal(f.mean[1], keep[0]) and np.array_equal(f.cov[1], keep[1])
    a = CAM.bearing([2.0, -0.5]) + 0.005
    f.update(np.array([a, 0.4]), SIG, np.array([True, False]))
    fresh.update(np.array([a]), SIG)
    assert np.allclose(f.mean[0], fresh.mean[0], rtol=0, atol=1e-12)
    assert np.allclose(f.cov[0], fresh.cov[0], rtol=1e-12, atol=0)


@pytest.mark.parametrize("noise", [0.0, 1e-5])
def test_noise_free_bearings_from_two_places_triangulate(noise):
    """Bearings without noise (at the sigma floor) from well-separated places: the
    estimate is the intersection of the lines of sight, to a tenth of a millimetre (the
    prior started 0.6 m off)."""
    rng = np.random.default_rng(0)
    moves = [(0.5, 0.0, 0.4)] * 4 + [(0.0, 0.6, 0.3)] * 3
    s0 = np.array([1.8, 1.1])
    states, al = _track(s0, moves, rng, noise=noise)
    P0 = polar_cov(CAM.bearing(s0 + [0.5, -0.3]), 2.0, 1.5, math.radians(3))
    f = _run(MLEBatch(s0 + [0.5, -0.3], P0, CAM), moves, al, sigma=math.radians(0.01))
    assert np.linalg.norm(f.mean[0] - states[-1]) < 1e-4


class _Rows(MLEBatch):
    """The (N, ...) array code for every filter, one-row ones too."""
    ONE_ROW = False


def _states(f) -> list[bytes]:
    return [np.asarray(x).tobytes() for x in (f.q, f.info, f.bias, f.mean, f.cov)]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(r=st.floats(0.3, 8.0), b=st.floats(-math.pi, math.pi), moves=moves_st,
       seed=st.integers(0, 2 ** 16), polar=st.booleans(), debias=st.booleans(),
       off=st.floats(-0.5, 0.5), noise_deg=st.sampled_from([0.0, 0.3, 2.0]))
@example(r=0.375, b=-1.0, moves=[(0.0, 0.0, 0.25)] * 3, seed=0, polar=False, debias=True,
         off=0.0, noise_deg=0.0)     # a bias of zeros: the sign of each zero the same too
def test_one_row_path_equals_the_array_code(r, b, moves, seed, polar, debias, off,
                                            noise_deg):
    """A one-row filter (a bank's beacon, `mle_row` in plain floats) gives the numbers of
    the (N, ...) array code bit for bit after every bearing -- its solution, information,
    bias, mean and covariance -- over generated tracks, priors in the body frame and in
    inverse depth, with and without the bias correction, noise-free too."""
    rng = np.random.default_rng(seed)
    s0 = np.array([r * math.cos(b) - 0.2, r * math.sin(b)])
    _, al = _track(s0, moves, rng, noise=math.radians(noise_deg))
    sig = math.radians(max(noise_deg, 0.1))
    if polar:
        make = lambda cls: cls.inverse_depth(al[0] + off * 0.1, 1 / (r + off), 0.05, 0.5,  # noqa: E731
                                             CAM, debias=debias)
    else:
        P0 = polar_cov(CAM.bearing(s0), CAM.camera_range(s0), 0.4, math.radians(3))
        make = lambda cls: cls(s0 + off, P0, CAM, debias=debias)  # noqa: E731
    one, rows = make(MLEBatch), make(_Rows)
    for f in (one, rows):
        f.update(al[0], sig)
    assert _states(one) == _states(rows)
    for (v, om, dt), a in zip(moves, al[1:]):
        for f in (one, rows):
            f.predict(v, om, dt)
            f.update(a, sig)
        assert _states(one) == _states(rows)
