"""Filters: exact transition, the paper's invariant, convergence, cross-checks, rejection."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from beaconbot.crlb import crlb_rmse, posterior_crlb
from beaconbot.geometry import CameraGeometry
from beaconbot.onboard.estimation import FILTER_NAMES
from beaconbot.onboard.estimation.core import polar_cov, prior_from_bearing, transition
from beaconbot.onboard.estimation.filters import make_batch_filter
from beaconbot.onboard.estimation.single import make_filter

CAM = CameraGeometry(offset_d=0.2, fov_deg=90)
SIG = math.radians(0.5)


@pytest.mark.parametrize("v,omega", [(0.3, 0.7), (0.3, 0.0), (0.0, -1.2), (-0.2, 1e-9)])
def test_transition_is_the_exact_solution_of_25(v, omega):
    s0 = np.array([1.2, -0.4])
    sol = solve_ivp(lambda t, s: [omega * s[1] - v, -omega * s[0]], (0, 0.35), s0,
                    rtol=1e-12, atol=1e-12)
    phi, u = transition(v, omega, 0.35)
    assert np.allclose(phi @ s0 + u, sol.y[:, -1], atol=1e-9)


def _spin_run(filters, n_frames=31, noise=0.0, seed=0, truth0=(1.25, 0.37), prior_err=(0.25, 0.1),
              sigma=SIG, cam=CAM):
    """Fig. 6 motion; returns the filters after the run and the true final position."""
    rng = np.random.default_rng(seed)
    s = np.array(truth0, float)
    m0 = s + np.array(prior_err)
    P0 = polar_cov(cam.bearing(s), cam.camera_range(s), 0.3, math.radians(3))
    fs = [make_filter(n, m0, P0, cam) for n in filters]
    t = 0.0
    for k in range(n_frames):
        if k:
            for _ in range(20):
                om = (math.sin(3.5 * (t + 0.01)) - math.sin(3.5 * t)) / 3.5 / 0.01
                phi, u = transition(0.0, om, 0.01)
                s = phi @ s + u
                for f in fs:
                    f.predict(0.0, om, 0.01)
                t += 0.01
        a = cam.bearing(s) + noise * rng.standard_normal()
        for f in fs:
            f.update(a, sigma)
    return fs, s


def test_paper_filter_trace_invariant_between_measurements():
    f = make_filter("paper", [1.0, 0.2], [[0.09, 0.02], [0.02, 0.01]], CAM)
    tr = np.trace(f.P)
    for om in (0.5, -2.0, 3.0):
        f.predict(0.0, om, 0.13)
        assert np.trace(f.P) == pytest.approx(tr, rel=1e-13)  # p11 + p22 constant (32)
    f.predict(0.4, 1.0, 0.1)  # also with v: the v-term shifts x, not P
    assert np.trace(f.P) == pytest.approx(tr, rel=1e-13)
    f.update(CAM.bearing([1.0, 0.2]), SIG)
    assert np.trace(f.P) < tr


@pytest.mark.parametrize("name", FILTER_NAMES)
def test_noise_free_run_converges_to_truth(name):
    (f,), s = _spin_run([name], n_frames=60, noise=0.0, sigma=math.radians(0.05))
    start_err = np.hypot(0.25, 0.1)
    assert np.linalg.norm(f.x - s) < 0.02 * start_err


def test_ekf_and_ukf_agree_when_the_problem_is_nearly_linear():
    P = np.diag([1e-4, 1e-4])
    e = make_filter("ekf", [3.0, 0.5], P, CAM)
    u = make_filter("ukf", [3.0, 0.5], P, CAM)
    for a in (CAM.bearing([3.0, 0.5]) + 0.002, CAM.bearing([3.0, 0.5]) - 0.001):
        e.predict(0.0, 0.3, 0.2)
        u.predict(0.0, 0.3, 0.2)
        e.update(a, SIG)
        u.update(a, SIG)
    assert np.allclose(e.x, u.x, atol=1e-6)
    assert np.allclose(e.P, u.P, rtol=1e-3, atol=1e-10)


@pytest.mark.parametrize("name", FILTER_NAMES)
def test_a_batch_filters_copy_is_independent(name):
    """BatchFilter.copy (the tracker's snapshots): stepping the original leaves the copy's
    state and counters as they were, and stepping the copy alike gives the same numbers."""
    m0 = np.array([[1.4, 0.5], [1.0, 0.2]])
    b = make_batch_filter(name, m0, np.broadcast_to(polar_cov(0.3, 1.4, 0.3, 0.05), (2, 2, 2)),
                          CAM)
    c = b.copy()
    mean0, cov0, acc0 = c.mean.copy(), c.cov.copy(), c.accepted
    for f in (b, c):
        f.predict(0.05, 0.4, 0.2)
        f.update(np.array([0.35, 0.2]), SIG)
        if f is b:
            assert np.array_equal(c.mean, mean0) and np.array_equal(c.cov, cov0)
            assert c.accepted == acc0 and c.rejected is not b.rejected
    assert np.array_equal(b.mean, c.mean) and np.array_equal(b.cov, c.cov)
    assert b.accepted == c.accepted


@pytest.mark.parametrize("name", FILTER_NAMES)
def test_vectorised_filter_matches_single_run_filter(name):
    """ekf / ukf: numpy batch vs filterpy; paper / mpekf: batch with N = 3 vs N = 1."""
    rng = np.random.default_rng(5)
    m0 = np.array([[1.4, 0.5], [1.0, 0.2], [1.6, 0.3]])
    P0 = polar_cov(0.3, 1.4, 0.3, math.radians(3))
    b = make_batch_filter(name, m0, np.broadcast_to(P0, (3, 2, 2)), CAM)
    singles = [make_filter(name, m, P0, CAM) for m in m0]
    for k in range(25):
        om = 0.9 * math.cos(0.7 * k)
        b.predict(0.05, om, 0.2)
        a = 0.3 + 0.05 * rng.standard_normal(3)
        b.update(a, SIG)
        for f, ak in zip(singles, a):
            f.predict(0.05, om, 0.2)
            f.update(ak, SIG)
    for i, f in enumerate(singles):
        assert np.allclose(b.mean[i], f.x, rtol=0, atol=1e-9)
        assert np.allclose(b.cov[i], f.P, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", FILTER_NAMES)
def test_bad_bearings_are_rejected_counted_and_harmless(name):
    f = make_filter(name, [1.5, 0.2], polar_cov(0.1, 1.7, 0.3, 0.05), CAM, gate_nis=16.0)
    x, P = f.x, f.P
    bad = [float("nan"), float("inf"), math.radians(60), math.radians(-46), math.radians(120),
           math.radians(-179), 0.7]  # 0.7 rad is inside the fov but far off: gated
    results = [f.update(a, SIG) for a in bad]
    assert results == [False] * len(bad)
    assert f.rejected == {"nan": 2, "outside_fov": 2, "behind_camera": 2, "gated": 1}
    assert f.accepted == 0
    assert np.array_equal(f.x, x) and np.array_equal(f.P, P)
    assert f.update(CAM.bearing([1.5, 0.2]), SIG) and f.accepted == 1


def test_batch_rejection_counts_and_masks():
    b = make_batch_filter("ekf", np.tile([1.5, 0.2], (4, 1)), np.tile(np.eye(2) * 0.01, (4, 1, 1)), CAM)
    ok = b.update(np.array([0.1, np.nan, 2.0, 0.9]), SIG, present=[True, True, True, False])
    assert ok.tolist() == [True, False, False, False]
    assert b.rejected["nan"] == 1 and b.rejected["behind_camera"] == 1 and b.accepted == 1
    assert np.allclose(b.mean[1:], [1.5, 0.2])


def test_bearing_residual_wraps_across_pi():
    pano = CameraGeometry(0.0, fov_deg=360)
    f = make_filter("ekf", [-2.0, 0.01], np.eye(2) * 0.01, pano)
    f.update(-math.pi + 0.004, SIG)  # truth just across the +-pi seam from the estimate
    assert np.linalg.norm(f.x - [-2.0, 0.01]) < 0.02


def test_mpekf_prior_round_trip_and_prior_from_bearing():
    m, P = prior_from_bearing(0.3, CAM, 1.5, 0.3, math.radians(3))
    assert CAM.bearing(m) == pytest.approx(0.3) and CAM.camera_range(m) == pytest.approx(1.5)
    f = make_filter("mpekf", m, P, CAM)
    assert np.allclose(f.x, m) and np.allclose(f.P, P, atol=1e-12)


def test_paper_filter_is_biased_towards_the_camera_the_others_much_less():
    """200 noisy Fig. 6 runs (vectorised): the paper filter's range comes out short (its H
    is built from the noisy angle); the modified-polar EKF's bias is far smaller."""
    n, sig = 200, math.radians(1.5)
    rng = np.random.default_rng(1)
    s = np.array([1.25, 0.37])
    P0 = polar_cov(CAM.bearing(s), CAM.camera_range(s), 0.3, math.radians(3))
    fs = {k: make_batch_filter(k, np.tile(s, (n, 1)), np.broadcast_to(P0, (n, 2, 2)), CAM)
          for k in ("paper", "mpekf")}
    t = 0.0
    for k in range(31):
        if k:
            om = (math.sin(3.5 * (t + 0.2)) - math.sin(3.5 * t)) / 3.5 / 0.2
            phi, u = transition(0.0, om, 0.2)
            s = phi @ s + u
            for f in fs.values():
                f.predict(0.0, om, 0.2)
            t += 0.2
        a = CAM.bearing(s) + sig * rng.standard_normal(n)
        for f in fs.values():
            f.update(a, sig)
    bias = {k: np.mean(CAM.camera_range(f.mean) - CAM.camera_range(s)) for k, f in fs.items()}
    assert bias["paper"] < -0.05
    assert abs(bias["mpekf"]) < abs(bias["paper"]) / 2


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 80), st.lists(st.integers(1, 30), min_size=1, max_size=8),
       st.integers(0, 2**32 - 1))
def test_the_recording_crlb_fed_in_pieces_equals_one_pass(n, cuts, seed):
    """RunningCrlb (the recording's bound, carried as the run goes) gives crlb_of_rows's
    numbers bit for bit however the rows arrive, and so equals posterior_crlb."""
    from beaconbot.io.drawing import RunningCrlb, crlb_of_rows
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.1, 0.3, n))
    heading = np.cumsum(rng.normal(0, 0.3, n))
    p = rng.uniform([0.3, -1.0], [2.0, 1.0], (n, 2))
    rows = [(t[k], 0, "paper", 0.0, 0.0, 0.04, 0.001 * k, 0.02, p[k, 0], p[k, 1])
            for k in range(n)]
    want_t, want = crlb_of_rows(rows, heading, SIG, 0.15)
    run, k0 = RunningCrlb(SIG, 0.15), 0
    arr = np.array([[r[0], r[1], 0.0, *r[3:]] for r in rows])
    for c in cuts + [n]:
        k1 = min(n, k0 + c)
        run.add(arr[k0:k1], heading[k0:k1])
        k0 = k1
    got_t, got = run.series()
    assert np.array_equal(got_t, want_t) and np.array_equal(got, want)
    dth = np.diff(heading, prepend=heading[0])
    c, s_ = np.cos(dth), np.sin(dth)
    phis = np.stack([np.stack([c, s_], -1), np.stack([-s_, c], -1)], -2)
    meas = np.ones(n, bool)
    meas[0] = False
    ref = crlb_rmse(posterior_crlb(np.array([[0.04, 0.0], [0.0, 0.02]]), phis, p, SIG, 0.15,
                                   measured=meas))
    assert np.array_equal(got, ref)


def test_crlb_closed_form_for_a_static_camera():
    s = np.array([1.0, 0.5])
    P0 = np.eye(2) * 0.04
    K = 5
    bound = posterior_crlb(P0, np.broadcast_to(np.eye(2), (K, 2, 2)), np.tile(s, (K, 1)), SIG, 0.2)
    h = CAM.bearing_jacobian(s)
    J = np.linalg.inv(P0) + K * np.outer(h, h) / SIG ** 2
    assert np.allclose(bound[-1], np.linalg.inv(J))
    r = crlb_rmse(bound)
    assert np.all(np.diff(r) < 0)
    # standing still, range is never learned: the bound along the line of sight stays at the prior
    los = np.array([s[0] + 0.2, s[1]]) / np.hypot(s[0] + 0.2, s[1])
    assert los @ bound[-1] @ los == pytest.approx(0.04, rel=1e-6)


def _stack_every_group(monkeypatch, name: str) -> None:
    """The filter class of `name` stacks every group of two or more, whatever its own
    STACK_FROM (which may leave a few filters one at a time): the stacked path is tested."""
    from beaconbot.config.names import FILTERS, lookup
    monkeypatch.setattr(lookup(FILTERS, name), "STACK_FROM",
                        {"predict": 2, "update": 2, "read": 2})


@pytest.mark.parametrize("stack_all", [False, True])
@pytest.mark.parametrize("name", FILTER_NAMES)
def test_predict_together_equals_one_at_a_time(name, stack_all, monkeypatch):
    """A bank's filters predicted as one stack of rows give each filter the same numbers,
    bit for bit, as its own predict (together.predict_together), after updates too; their
    means computed on one stack equal each filter's own (together.means_together). Both
    with the class's own STACK_FROM and with every group stacked."""
    import copy

    from beaconbot.onboard.estimation.together import means_together, predict_together

    if stack_all:
        _stack_every_group(monkeypatch, name)

    rng = np.random.default_rng(3)
    alone, together = [], []
    for k in range(7):
        alpha = rng.uniform(-0.6, 0.6)
        mean, cov = prior_from_bearing(alpha, CAM, rng.uniform(1, 4), 1.0, 0.01)
        f = make_batch_filter(name, mean, cov, CAM)
        for _ in range(k % 3):       # different histories (mle: stored bearings differ)
            f.update(alpha + rng.normal(0, 0.01), 0.01)
        alone.append(f)
        together.append(copy.deepcopy(f))
        together[-1].camera = CAM        # one camera, as in a bank: the stack is taken
    for step in range(4):
        phi, u = transition(rng.uniform(0, 1), rng.uniform(-2, 2), 0.2)
        for f in alone:
            f.predict_transition(phi, u)
        predict_together(together, phi, u)
        for a, b in zip(alone, together):
            for n in a.STATE:
                assert np.array_equal(getattr(a, n), getattr(b, n)), (name, step, n)
        assert np.array_equal(means_together(together), np.concatenate([a.mean for a in alone]))
        for a, b in zip(alone, together):    # updates after a stacked predict
            z = rng.uniform(-0.5, 0.5)
            assert np.array_equal(a.update(z, 0.01), b.update(z, 0.01))


@pytest.mark.parametrize("stack_all", [False, True])
@pytest.mark.parametrize("name", FILTER_NAMES)
@pytest.mark.parametrize("gate", [None, 3.0])
def test_update_together_equals_one_at_a_time(name, gate, stack_all, monkeypatch):
    """A bank's filters of the beacons seen in one frame updated as one stack
    (together.update_together) end bit for bit where each filter's own update leaves it,
    with the same accepted mask and the same counts -- bearings gated on their NIS,
    outside the field of view or NaN among them; covariances on one stack equal each
    filter's own (together.covs_together)."""
    import copy

    from beaconbot.onboard.estimation.together import covs_together, update_together

    if stack_all:
        _stack_every_group(monkeypatch, name)
    rng = np.random.default_rng(11)
    for trial in range(6):
        alone, together = [], []
        for k in range(int(rng.integers(1, 8))):
            alpha = rng.uniform(-0.6, 0.6)
            mean, cov = prior_from_bearing(alpha, CAM, rng.uniform(1, 4), 1.0, 0.02)
            f = make_batch_filter(name, mean, cov, CAM, gate_nis=gate)
            for _ in range(k % 3):
                f.update(alpha + rng.normal(0, 0.01), 0.01)
            alone.append(f)
            together.append(copy.deepcopy(f))
            together[-1].camera = CAM
        z = [f.camera.bearing(f.mean)[0] + rng.normal(0, 0.05) for f in alone]
        z[0] = [np.nan, 2.0, z[0] + 0.5, z[0]][trial % 4]     # NaN, outside, an outlier
        ok = [bool(f.update(a, 0.01)[0]) for f, a in zip(alone, z)]
        assert update_together(together, z, 0.01).tolist() == ok
        for a, b in zip(alone, together):
            for n in a.STATE:
                assert np.array_equal(getattr(a, n), getattr(b, n)), (name, trial, n)
            assert (a.accepted, a.rejected) == (b.accepted, b.rejected)
        assert np.array_equal(covs_together(together), np.concatenate([a.cov for a in alone]))


def test_bank_waves_keep_each_beacons_bearings_in_order():
    """The bank applies a step's bearings in waves (estimation.bank._waves): each beacon
    at most once per wave, one capture time per wave, a beacon's later bearing (two frames
    arriving in one step) in a later wave; clutter (beacon -1) in none."""
    from beaconbot.onboard.estimation.bank import _waves
    from beaconbot.sensors.observation import Bearing

    ms = [Bearing(0.2, 3, 0.1), Bearing(0.2, 1, 0.2), Bearing(0.2, -1, 0.0),
          Bearing(0.4, 3, 0.3), Bearing(0.4, 2, 0.4), Bearing(0.4, 3, 0.5)]
    waves = _waves(ms)
    assert [[k for k, _ in w] for w in waves] == [[0, 1], [4], [3], [5]]
    for w in waves:
        assert len({m.beacon for _, m in w}) == len(w) and len({m.t for _, m in w}) == 1


@settings(max_examples=300, deadline=None)
@given(st.floats(-3.2, 3.2), st.floats(1e-4, 20.0), st.floats(1e-8, 4.0), st.floats(-0.99, 0.99),
       st.floats(-math.pi, math.pi), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0),
       st.floats(-2.0, 2.0), st.sampled_from([None, 3.0]), st.sampled_from([0.0, 0.2]))
def test_mpekf_one_row_equals_its_rows_in_a_stack(beta, rho, var, corr, th, ux, uy, z, gate,
                                                  d):
    """The modified-polar EKF's one-row arithmetic (a bank's beacon: `_predict_one`,
    `_apply_one`, the one-row admit, mean and covariance, in plain floats) gives the same
    numbers, bit for bit, as the numpy passes on that row inside a stack of two."""
    from beaconbot.onboard.estimation.filters import MPEKFBatch

    cam = CameraGeometry(offset_d=d, fov_deg=90)
    one = MPEKFBatch([1.0, 0.0], np.eye(2), cam, gate_nis=gate)
    two = MPEKFBatch([[1.0, 0.0], [2.0, 0.5]], np.stack([np.eye(2)] * 2), cam, gate_nis=gate)
    sd_b = math.sqrt(var)
    Q = np.array([[var, corr * sd_b * 0.3 * rho], [corr * sd_b * 0.3 * rho, (0.3 * rho) ** 2]])
    one.q, one.Q = np.array([[beta, rho]]), Q[None].copy()
    two.q, two.Q = np.array([[beta, rho], [0.1, 0.5]]), np.stack([Q, np.eye(2) * 0.01])
    c, s = math.cos(th), math.sin(th)
    phi, u = np.array([[c, s], [-s, c]]), np.array([ux, uy])
    for f in (one, two):
        f.predict_transition(phi, u)
    assert np.array_equal(one.q, two.q[:1]) and np.array_equal(one.Q, two.Q[:1])
    assert np.array_equal(one.mean, two.mean[:1]) and np.array_equal(one.cov, two.cov[:1])
    ok1, ok2 = one.update(z, 0.01), two.update(np.array([z, 0.1]), 0.01)
    assert ok1[0] == ok2[0]
    assert np.array_equal(one.q, two.q[:1]) and np.array_equal(one.Q, two.Q[:1])
