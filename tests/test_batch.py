"""The batch engine: N closed-loop estimate episodes on mujoco.batch.Batch equal the same
episodes run one by one through the single-episode reference loop (same seeds, layouts,
start poses)."""

import dataclasses

import numpy as np
import pytest

from beaconbot import batch
from beaconbot.config.load import load_scenario
from beaconbot.errors import BeaconbotError

SC = "scenarios/fig6-spin.toml"


@pytest.fixture(scope="module")
def runs():
    sc = load_scenario(SC)
    # latency and dropouts so the camera schedule and per-episode misses are exercised
    sc = dataclasses.replace(sc, camera=dataclasses.replace(
        sc.camera, latency_s=0.05, dropout_probability=0.2), duration=1.6)
    specs = batch.episode_specs(sc, 5, seed=11)
    specs[2] = dataclasses.replace(specs[2], start=(0.3, -0.2, 0.7))
    res = batch.run_batch(sc, specs, nthread=2)
    one = batch.stack([batch.run_reference(sc, sp) for sp in specs])
    return sc, specs, res, one


def test_batch_equals_one_by_one(runs):
    sc, specs, res, one = runs
    # physics and control: the same IEEE operations on the same state -> bit-identical
    assert np.array_equal(res.ctrl, one.ctrl)
    assert np.array_equal(res.pose, one.pose)
    assert np.array_equal(res.bearing, one.bearing, equal_nan=True)
    # filters: the same algorithm; paper, ekf and mpekf come out bit-identical, the UKF's
    # weighted sums (matmul over the sigma points) may round differently for N rows than
    # for one (seen: ~1e-14)
    for name in ("paper", "ekf", "mpekf"):
        assert np.array_equal(res.means[name], one.means[name], equal_nan=True), name
        assert np.array_equal(res.covs[name], one.covs[name], equal_nan=True), name
    assert batch.max_difference(res, one) < 1e-12
    for name in res.filters:
        assert np.array_equal(np.isnan(res.means[name]), np.isnan(one.means[name]))


def test_episodes_really_differ_and_estimates_converge(runs):
    sc, specs, res, one = runs
    assert len({sp.beacons for sp in specs}) == len(specs)          # per-episode layouts
    assert not np.allclose(res.bearing[0], res.bearing[1], equal_nan=True)
    assert np.isnan(res.bearing).any()                                # dropouts happened
    # the robot spins in place; episode 2 started elsewhere
    assert np.allclose(res.pose[2, 0], (0.3, -0.2, 0.7), atol=1e-6)
    assert np.ptp(res.pose[0, :, 2]) > 0.3
    assert np.all(np.abs(res.pose[[0, 1, 3, 4], :, :2]) < 0.02)
    err0 = np.linalg.norm(res.means["mpekf"][:, 0] - res.truth[:, 0], axis=-1)
    seen = np.isfinite(err0)
    assert seen.any() and np.all(res.final_errors("mpekf")[seen] < 1.5)
    # truth is the beacon layout seen from the pose
    b = np.array(specs[3].beacons)[0]
    k = int(round(res.times[0] / 0.01))            # tick 0: control step of the arrival
    x, y, h = res.pose[3, k]
    rel = b - (x, y)
    np.testing.assert_allclose(res.truth[3, 0, 0], [np.cos(h) * rel[0] + np.sin(h) * rel[1],
                                                     -np.sin(h) * rel[0] + np.cos(h) * rel[1]],
                               atol=1e-12)


def test_a_different_seed_changes_the_episode(runs):
    sc, specs, res, one = runs
    first = batch.run_reference(sc, specs[0])
    other = batch.run_reference(sc, dataclasses.replace(specs[0], seed=specs[0].seed + 100))
    assert batch.max_difference(first, batch.stack([first])) == 0.0
    assert batch.max_difference(first, other) > 1e-6


def test_schedule_matches_sensor():
    cap, arr = batch._schedule(60, 0.01, 5.0, 0.05)
    assert list(np.flatnonzero(cap)) == [1, 21, 41]
    assert list(np.flatnonzero(arr)) == [6, 26, 46]


def test_only_estimate_spin_geometric():
    sc = load_scenario("scenarios/beacon.toml")
    with pytest.raises(BeaconbotError, match="estimate"):
        batch.run_batch(sc, batch.episode_specs(sc, 2))


def test_benchmark_reports_ratios():
    r = batch.benchmark(SC, n=3, one_by_one=2, duration=0.4)
    assert r["max_abs_difference"] < 1e-12
    for k in ("batch_steps_per_s", "one_by_one_steps_per_s", "bare_batch_steps_per_s",
              "bare_physics_steps_per_s"):
        assert r[k] > 0
