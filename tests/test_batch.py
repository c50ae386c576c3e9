"""The batch engine (`episode.batch.BatchEpisode` on mujoco.batch.Batch) equals run_episode
lane by lane: outcome, events, times and the whole trajectory, bit for bit -- for every
task on the per-lane engine, and for task beacon on the vectorised twins."""

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from beaconbot.config.load import ScenarioError, load_scenario, parse_scenario
from beaconbot.episode.batch import BatchEpisode
from beaconbot.episode.loop import run_episode
from beaconbot.errors import BeaconbotError
from beaconbot.geometry import CameraGeometry
from beaconbot.onboard.estimation.filters import make_batch_filter
from beaconbot.studies import batch_bench
from beaconbot.tasks import beacon as beacon_task
from beaconbot.tasks import rules_for

ROOT = Path(__file__).resolve().parents[1]
SC = ROOT / "scenarios" / "beacon.toml"
SUMMARY_KEYS = ("success", "time", "events", "min_clearance", "collisions", "stop_reason",
                "simulated_time")


@pytest.fixture(scope="module")
def beacon():
    return load_scenario(SC)


def _lanes(sc, seeds):
    rules = rules_for(sc)
    return [rules.random_episode(s) for s in seeds]


def _same_as_run_episode(results, *, traj=True):
    """Every lane against run_episode of its scenario and seed; returns the records."""
    recs = []
    for r in results:
        rec = run_episode(r.scenario, seed=r.seed, filters=())
        s = rec.summary()
        for k in SUMMARY_KEYS:
            assert s[k] == r.summary[k], (r.seed, k, s[k], r.summary[k])
        assert r.steps == len(rec.traj) - 1
        assert np.array_equal(r.final_pose, rec.traj[-1, 1:4])
        if traj:
            lane = r.record.traj if r.record is not None else r.traj
            assert np.array_equal(lane, rec.traj), r.seed           # bit-identical
        if r.record is not None:
            assert r.record.summary() == s                          # the whole summary
        recs.append(rec)
    return recs


@pytest.mark.parametrize("name, n", [("gates", 3), ("snake", 2), ("heap", 2), ("map", 1),
                                     ("figure_eight", 2), ("fig6-spin", 3),
                                     ("heap-anonymous", 1)])
def test_every_task_per_lane_equals_run_episode(name, n):
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    sc = dataclasses.replace(sc, duration=min(sc.duration, 12.0))
    scs = [dataclasses.replace(s, duration=min(s.duration, 12.0))
           for s in _lanes(sc, range(sc.seed, sc.seed + n))]
    by_b: dict[int, list] = {}
    for s in scs:
        by_b.setdefault(len(s.beacons), []).append(s)
    for group in by_b.values():
        be = BatchEpisode(group, engine="auto", nthread=2)
        assert be.engine == "lanes"
        _same_as_run_episode(be.run())


def test_faults_and_moving_beacons_per_lane():
    sys.path.insert(0, str(ROOT / "tests" / "golden"))
    import capture
    for name in ("all-faults", "stuck-wheel", "slip-patch"):
        sc = dataclasses.replace(parse_scenario(capture.PATHS[name], f"{name}.toml"),
                                 duration=15.0)
        _same_as_run_episode(BatchEpisode([dataclasses.replace(sc, seed=s) for s in (1, 2)],
                                          engine="lanes").run())
    mv = load_scenario(ROOT / "scenarios" / "moving_beacon.toml")
    _same_as_run_episode(BatchEpisode([dataclasses.replace(mv, seed=s) for s in (1, 2)]).run())


@pytest.fixture(scope="module")
def mixed(beacon):
    """Random layouts (own seeds, beacons, start poses) that complete, pass within 4 cm of
    a beacon, and collide; and the scenario's own layout, on the twins."""
    rand = _lanes(beacon, range(1, 9))
    scs = [rand[0], rand[5], rand[7], beacon]
    be = BatchEpisode(scs, record_trajectory=True, nthread=2)
    return be, be.run()


def test_twins_equal_run_episode(mixed):
    be, res = mixed
    assert be.engine == "twins"
    s = [r.summary() for r in _same_as_run_episode(res)]
    assert [x["success"] for x in s] == [True, True, False, True]
    assert s[2]["collisions"] >= 1 and s[1]["min_clearance"] < 0.05
    assert all(x["stop_reason"] == "completed" for x in s)
    # touches happened, the robot backed away from them (planner's believed touch)
    assert all(sum(ev["kind"] == "touch" for ev in x["events"]) == 3 for x in s)
    assert (res[0].traj[:, 4] < -0.1).any()
    # the episodes' camera offsets differ in the last bit: the per-row filter path ran
    assert np.ptp(be.physics.camera_d) > 0


def test_finished_lanes_are_frozen(mixed):
    be, res = mixed
    assert be.physics_steps == sum(r.steps for r in res) * be.nsub
    assert len({r.steps for r in res}) > 1


def test_twins_with_dropouts_detection_and_ekf(beacon):
    sc = dataclasses.replace(beacon, duration=12.0, control={"filter": "ekf"},
                             camera=dataclasses.replace(beacon.camera, dropout_probability=0.25,
                                                        detection_probability=0.8,
                                                        noise_deg=1.0))
    be = BatchEpisode(_lanes(sc, (40, 41)), record_trajectory=True, nthread=1)
    assert be.engine == "twins"
    recs = _same_as_run_episode(be.run())
    assert any(r.summary()["events"] for r in recs)


def test_twins_with_the_batch_estimator_driving(beacon):
    """The batch estimator is its own twin (N rows; a row's stored bearings are masked
    where its episode had none): the twins drive on it as run_episode does -- the same
    events, the trajectories to 1e-8 m (its sums run over the masked columns too, which
    rounds differently)."""
    sc = dataclasses.replace(beacon, duration=8.0, control={"filter": "mle"})
    be = BatchEpisode(_lanes(sc, (3, 4)), record_trajectory=True, nthread=1)
    assert be.engine == "twins"
    for r in be.run():
        rec = run_episode(r.scenario, seed=r.seed, filters=())
        assert r.summary["events"] == rec.summary()["events"] and r.summary["events"]
        np.testing.assert_allclose(r.traj, rec.traj, rtol=0, atol=1e-8)


def test_twins_ukf_needs_one_offset_and_agrees_closely(beacon):
    sc = dataclasses.replace(beacon, duration=6.0, control={"filter": "ukf"})
    with pytest.raises(BeaconbotError, match="ukf"):
        BatchEpisode(_lanes(sc, (1, 2)), engine="twins")
    scs = [dataclasses.replace(sc, seed=s) for s in (1, 2)]
    for r in BatchEpisode(scs, engine="twins", record_trajectory=True).run():
        rec = run_episode(r.scenario, filters=())
        assert r.summary["events"] == rec.summary()["events"]
        # the UKF's sums over the sigma points round differently for N rows than for one
        np.testing.assert_allclose(r.traj, rec.traj, rtol=0, atol=1e-8)


def test_filter_with_one_camera_offset_per_row():
    d = np.array([0.15, 0.15 - 2e-16, 0.149999999])
    mean = np.array([[1.0, 0.2], [2.0, -0.5], [0.7, 0.1]])
    cov = np.broadcast_to(np.diag([0.5, 0.02]), (3, 2, 2))
    th = np.array([0.01, -0.02, 0.03])
    Phi = np.stack([np.stack([np.cos(th), np.sin(th)], -1),
                    np.stack([-np.sin(th), np.cos(th)], -1)], -2)
    u = np.array([[-0.01, 0.0], [-0.005, 0.001], [0.0, 0.0]])
    for name in ("mpekf", "ekf", "paper", "mle"):
        f = make_batch_filter(name, mean, cov, CameraGeometry(d, 90.0))
        f.predict_transition(Phi, u)
        f.update(np.array([0.1, -0.2, 0.05]), 0.01)
        for i in range(3):
            g = make_batch_filter(name, mean[i], cov[i], CameraGeometry(float(d[i]), 90.0))
            g.predict_transition(Phi[i], u[i])
            g.update(np.array([0.1, -0.2, 0.05])[i], 0.01)
            assert np.array_equal(f.mean[i], g.mean[0]) and np.array_equal(f.cov[i], g.cov[0])


def test_random_beacon_layouts_follow_the_rules(beacon):
    a = _lanes(beacon, range(5, 25))
    assert a == _lanes(beacon, range(5, 25))                    # a seed names a layout
    assert [s.seed for s in a] == list(range(5, 25))
    assert len({s.beacons for s in a}) == 20 and len({s.robot.start for s in a}) == 20
    lo, hi = beacon_task.LAYOUT_RANGE
    for s in a:
        p = np.array([b.pos for b in s.beacons])
        r = np.hypot(*(p - s.robot.start[:2]).T)
        assert np.all((r >= lo - 1e-6) & (r <= hi + 1e-6))
        gaps = [np.hypot(*(p[i] - p[j])) for i in range(3) for j in range(i)]
        assert min(gaps) >= beacon_task.LAYOUT_SPACING - 1e-6
        assert s.stages == beacon.stages


def test_what_the_twins_do_not_model_runs_per_lane(beacon):
    lag = dataclasses.replace(beacon, camera=dataclasses.replace(beacon.camera, latency_s=0.1))
    with pytest.raises(ScenarioError, match="latency"):
        BatchEpisode([lag], engine="twins")
    assert BatchEpisode([lag, lag]).engine == "lanes"
    est = load_scenario(ROOT / "scenarios" / "fig6-spin.toml")
    with pytest.raises(ScenarioError, match="task"):
        BatchEpisode([est], engine="twins")
    with pytest.raises(BeaconbotError, match="at least one"):
        BatchEpisode([])
    two = _lanes(load_scenario(ROOT / "scenarios" / "gates.toml"), range(6))
    if len({len(s.beacons) for s in two}) > 1:
        with pytest.raises(BeaconbotError, match="beacons"):
            BatchEpisode(two)


def test_benchmark_reports_ratios_and_agreement():
    r = batch_bench.benchmark(SC, n=3, one_by_one=2, duration=0.5)
    assert r["engine"] == "twins"
    assert r["agree_with_run_episode"] == r["compared"] == 2
    assert r["max_abs_difference"] == 0.0
    for k in ("batch_steps_per_s", "one_by_one_steps_per_s", "bare_batch_steps_per_s",
              "bare_physics_steps_per_s"):
        assert r[k] > 0
