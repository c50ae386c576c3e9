"""The batch closed loop (task beacon on mujoco.batch.Batch) equals run_episode episode by
episode: outcome, events, touch times and the whole trajectory, bit for bit."""

import dataclasses

import numpy as np
import pytest

from beaconbot import batch_loop as bl
from beaconbot.config.load import load_scenario
from beaconbot.errors import BeaconbotError
from beaconbot.geometry import CameraGeometry
from beaconbot.onboard.estimation.filters import make_batch_filter
from beaconbot.episode.loop import run_episode

SC = "scenarios/beacon.toml"
SUMMARY_KEYS = ("success", "time", "events", "min_clearance", "collisions", "stop_reason",
                "simulated_time")


@pytest.fixture(scope="module")
def beacon():
    return load_scenario(SC)


def _against_run_episode(sc, specs, res):
    """Compare every batch episode with run_episode of the same scenario, layout and seed;
    returns the run_episode records."""
    recs = []
    for i, sp in enumerate(specs):
        rec = run_episode(bl.episode_scenario(sc, sp), seed=sp.seed)
        s, e = rec.summary(), res.episode(i)
        for k in SUMMARY_KEYS:
            assert s[k] == e[k], (i, k, s[k], e[k])
        K = len(rec.traj)
        assert res.steps[i] == K - 1
        assert np.array_equal(res.traj[i, :K], rec.traj), i       # bit-identical
        assert np.isnan(res.traj[i, K:]).all()                    # frozen after its end
        assert np.array_equal(res.final_pose[i], rec.traj[-1, 1:4])
        recs.append(rec)
    return recs


@pytest.fixture(scope="module")
def mixed(beacon):
    """Random layouts (own seeds, beacons, start poses) that complete, pass within 4 cm of
    a beacon, and collide; and the scenario's own layout."""
    rand = bl.beacon_specs(beacon, 8)
    specs = [rand[0], rand[5], rand[7], bl.beacon_specs(beacon, 1, random_layout=False)[0]]
    res = bl.run_batch_loop(beacon, specs, record_trajectory=True, nthread=2)
    return specs, res


def test_batch_equals_run_episode(beacon, mixed):
    specs, res = mixed
    recs = _against_run_episode(beacon, specs, res)
    s = [r.summary() for r in recs]
    assert [x["success"] for x in s] == [True, True, False, True]
    assert s[2]["collisions"] >= 1 and s[1]["min_clearance"] < 0.05
    assert all(x["stop_reason"] == "completed" for x in s)
    # touches happened, the robot backed away from them (planner's believed touch)
    assert all(sum(ev["kind"] == "touch" for ev in x["events"]) == 3 for x in s)
    assert (res.traj[0, :, 4] < -0.1).any()
    # the episodes' camera offsets differ in the last bit: the per-row filter path ran
    assert np.ptp(res.camera_d) > 0


def test_finished_episodes_are_frozen(mixed):
    specs, res = mixed
    assert np.array_equal(res.stepped, res.steps)              # stepped as long as recorded
    assert res.physics_steps == int(res.stepped.sum()) * 10
    n = res.active_steps[res.active_steps > 0]
    assert n[0] == len(specs) and np.all(np.diff(n) <= 0)
    assert res.active_steps[res.steps.max():].sum() == 0


def test_dropouts_detection_and_ekf_equal_run_episode(beacon):
    sc = dataclasses.replace(beacon, duration=12.0, control={"filter": "ekf"},
                             camera=dataclasses.replace(beacon.camera, dropout_probability=0.25,
                                                        detection_probability=0.8,
                                                        noise_deg=1.0))
    specs = bl.beacon_specs(sc, 2, seed=40)
    res = bl.run_batch_loop(sc, specs, record_trajectory=True, nthread=1)
    recs = _against_run_episode(sc, specs, res)
    assert any(r.summary()["events"] for r in recs)


def test_ukf_needs_one_offset_and_agrees_closely(beacon):
    sc = dataclasses.replace(beacon, duration=6.0, control={"filter": "ukf"})
    with pytest.raises(BeaconbotError, match="ukf"):
        bl.run_batch_loop(sc, bl.beacon_specs(sc, 2))
    specs = bl.beacon_specs(sc, 2, random_layout=False)
    res = bl.run_batch_loop(sc, specs, record_trajectory=True)
    for i, sp in enumerate(specs):
        rec = run_episode(bl.episode_scenario(sc, sp), seed=sp.seed)
        assert res.episode(i)["events"] == rec.summary()["events"]
        # the UKF's sums over the sigma points round differently for N rows than for one
        np.testing.assert_allclose(res.traj[i, :len(rec.traj)], rec.traj, rtol=0, atol=1e-8)


def test_filter_with_one_camera_offset_per_row():
    d = np.array([0.15, 0.15 - 2e-16, 0.149999999])
    mean = np.array([[1.0, 0.2], [2.0, -0.5], [0.7, 0.1]])
    cov = np.broadcast_to(np.diag([0.5, 0.02]), (3, 2, 2))
    th = np.array([0.01, -0.02, 0.03])
    Phi = np.stack([np.stack([np.cos(th), np.sin(th)], -1),
                    np.stack([-np.sin(th), np.cos(th)], -1)], -2)
    u = np.array([[-0.01, 0.0], [-0.005, 0.001], [0.0, 0.0]])
    for name in ("mpekf", "ekf", "paper"):
        f = make_batch_filter(name, mean, cov, CameraGeometry(d, 90.0))
        f.predict_transition(Phi, u)
        f.update(np.array([0.1, -0.2, 0.05]), 0.01)
        for i in range(3):
            g = make_batch_filter(name, mean[i], cov[i], CameraGeometry(float(d[i]), 90.0))
            g.predict_transition(Phi[i], u[i])
            g.update(np.array([0.1, -0.2, 0.05])[i], 0.01)
            assert np.array_equal(f.mean[i], g.mean[0]) and np.array_equal(f.cov[i], g.cov[0])


def test_random_layouts_follow_the_rules(beacon):
    a = bl.beacon_specs(beacon, 20, seed=5)
    assert a == bl.beacon_specs(beacon, 20, seed=5)                    # a seed names a layout
    assert [sp.seed for sp in a] == list(range(5, 25))
    assert len({sp.beacons for sp in a}) == 20 and len({sp.start for sp in a}) == 20
    for sp in a:
        p = np.array(sp.beacons)
        r = np.hypot(*(p - sp.start[:2]).T)
        assert np.all((r >= bl.LAYOUT_RANGE[0] - 1e-6) & (r <= bl.LAYOUT_RANGE[1] + 1e-6))
        gaps = [np.hypot(*(p[i] - p[j])) for i in range(3) for j in range(i)]
        assert min(gaps) >= bl.LAYOUT_SPACING - 1e-6
        sc = bl.episode_scenario(beacon, sp)
        assert sc.seed == sp.seed and sc.robot.start == sp.start
    fixed = bl.beacon_specs(beacon, 2, random_layout=False)
    assert fixed[0].beacons == tuple(b.pos for b in beacon.beacons) and fixed[1].seed == 2
    with pytest.raises(BeaconbotError, match="beacons"):
        bl.episode_scenario(beacon, dataclasses.replace(a[0], beacons=a[0].beacons[:2]))


def test_refuses_what_it_does_not_model(beacon):
    est = load_scenario("scenarios/fig6-spin.toml")
    with pytest.raises(BeaconbotError, match="task"):
        bl.run_batch_loop(est, bl.beacon_specs(beacon, 1))
    lag = dataclasses.replace(beacon, camera=dataclasses.replace(beacon.camera, latency_s=0.1))
    with pytest.raises(BeaconbotError, match="latency"):
        bl.run_batch_loop(lag, bl.beacon_specs(beacon, 1))
    with pytest.raises(BeaconbotError, match="at least one"):
        bl.run_batch_loop(beacon, [])


def test_benchmark_reports_ratios_and_agreement():
    r = bl.benchmark(SC, n=3, one_by_one=2, duration=0.5)
    assert r["agree_with_run_episode"] == r["compared"] == 2
    assert r["max_abs_difference"] == 0.0
    for k in ("batch_steps_per_s", "one_by_one_steps_per_s", "bare_batch_steps_per_s",
              "bare_physics_steps_per_s"):
        assert r[k] > 0
