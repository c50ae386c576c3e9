"""The information-seeking planner (beaconbot/active.py) and active-mode kinematic runs."""

import csv
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from beaconbot.config.load import load_scenario
from beaconbot.geometry import CameraGeometry
from beaconbot.onboard.active.planner import (
    ActiveConfig,
    ActivePlanner,
    Limits,
    rollout,
)
from beaconbot.onboard.estimation.core import polar_cov
from beaconbot.studies.active_sim import simulate_active
from beaconbot.studies.active_study import per_run_convergence
from beaconbot.studies.kinematic import run_estimate_scenario
from beaconbot.studies.montecarlo import run_montecarlo

ROOT = Path(__file__).resolve().parents[1]
CAM = CameraGeometry(0.2, 90.0)
SIGMA = math.radians(0.3)


@pytest.fixture(scope="module")
def active_sc():
    sc = load_scenario(ROOT / "scenarios" / "fig6-active.toml")
    return replace(sc, duration=3.0, estimate=replace(sc.estimate, filters=("mpekf", "ukf")))


def _random_estimates(rng, N, B=2):
    rngs = rng.uniform(0.6, 3.0, (N, B))
    brg = rng.uniform(-0.6, 0.6, (N, B))
    means = np.stack([rngs * np.cos(brg) - CAM.offset_d, rngs * np.sin(brg)], -1)
    covs = polar_cov(brg, rngs, rng.uniform(0.05, 0.5, (N, B)), math.radians(3.0))
    return means, covs


@pytest.mark.parametrize("lim", [Limits(), Limits(v_max=0.3, omega_max=1.5, accel_max=0.5, alpha_max=3.0)])
def test_plans_respect_speed_acceleration_and_turn_limits(lim):
    rng = np.random.default_rng(3)
    N = 40
    pl = ActivePlanner(CAM, SIGMA, 5.0, limits=lim, config=ActiveConfig(horizon_s=1.0))
    v0 = rng.uniform(-lim.v_max, lim.v_max, N)
    w0 = rng.uniform(-lim.omega_max, lim.omega_max, N)
    means, covs = _random_estimates(rng, N)
    ev = pl.evaluate(v0, w0, means, covs)
    plan = pl.plan(v0, w0, means, covs)
    tol = 1e-12
    for v, w in ((ev["v"], ev["omega"]), (plan.v, plan.omega)):
        assert np.all(np.abs(v) <= lim.v_max + tol) and np.all(np.abs(w) <= lim.omega_max + tol)
        vv = np.concatenate([np.broadcast_to(v0.reshape((N,) + (1,) * (v.ndim - 1)), v[..., :1].shape), v], -1)
        ww = np.concatenate([np.broadcast_to(w0.reshape((N,) + (1,) * (w.ndim - 1)), w[..., :1].shape), w], -1)
        assert np.all(np.abs(np.diff(vv, axis=-1)) <= lim.accel_max * pl.dt + tol)
        assert np.all(np.abs(np.diff(ww, axis=-1)) <= lim.alpha_max * pl.dt + tol)


def test_executed_active_motion_respects_limits_and_keeps_its_distance(active_sc):
    lim = Limits.from_control(active_sc.control)
    sim = simulate_active(active_sc, range(10, 30))
    m = sim.motion
    dt = m.dt[0]
    v = np.concatenate([np.zeros((20, 1)), m.v], 1)  # starts at rest
    w = np.concatenate([np.zeros((20, 1)), m.omega], 1)
    assert np.abs(m.v).max() <= lim.v_max + 1e-12 and np.abs(m.omega).max() <= lim.omega_max + 1e-12
    assert np.abs(np.diff(v, axis=1)).max() <= lim.accel_max * dt + 1e-12
    assert np.abs(np.diff(w, axis=1)).max() <= lim.alpha_max * dt + 1e-12
    assert np.any(m.v != 0.0)  # it does move
    beacon = np.array(active_sc.beacons[0].pos)
    dist = np.hypot(m.pose[..., 0] - beacon[0], m.pose[..., 1] - beacon[1])
    assert dist.min() >= ActiveConfig().safe_distance - 0.02  # estimate-based constraint
    # the beacon stays in view: nearly every frame yields a bearing
    assert np.isfinite(sim.meas).mean() >= 0.95


@pytest.mark.parametrize("horizon", [0.6, 1.0, 1.6])
@pytest.mark.parametrize("v0", [0.0, 0.35])
def test_prefers_sideways_translation_over_rotation_for_a_beacon_ahead(horizon, v0):
    """Beacon dead ahead at 1.7 m from the camera: driving straight gives no parallax,
    turning in place moves the camera at most 2d; the planner takes an arc whose camera
    displacement across the line of sight beats every rotation in place."""
    pl = ActivePlanner(CAM, SIGMA, 5.0, config=ActiveConfig(horizon_s=horizon))
    means = np.array([[[1.5, 0.0]]])
    covs = polar_cov(0.0, 1.7, 0.3, math.radians(3.0))[None, None]
    ev = pl.evaluate([v0], [0.0], means, covs)
    plan = pl.plan([v0], [0.0], means, covs)
    i = plan.index[0]
    assert pl.vt[i] != 0.0 and pl.wt[i] != 0.0  # an arc: translation while turning
    score = ev["score"][0]
    rotate, straight = pl.vt == 0.0, pl.wt == 0.0
    assert score[i] > score[rotate].max() + 0.2
    assert score[i] > score[straight].max() + 0.2
    if horizon < 1.5:
        return  # from rest, 0.6-1 s of acceleration limits cannot move the camera beyond 2d
    # geometry over a long enough horizon: the chosen arc keeps the beacon in view and
    # sees it under a larger parallax than any rotation in place that keeps it in view
    theta, px, py = rollout(ev["v"], ev["omega"], pl.dt)
    fi = np.arange(1, pl.H + 1) * pl.n_sub - 1
    th, x0, y0 = theta[0][:, fi], px[0][:, fi], py[0][:, fi]
    dx, dy = means[0, 0, 0] - x0, means[0, 0, 1] - y0
    seen = CAM.in_fov(np.stack([np.cos(th) * dx + np.sin(th) * dy,
                                -np.sin(th) * dx + np.cos(th) * dy], -1)).all(-1)
    assert seen[i]
    # parallax: the angle at the beacon between the camera's start and end positions
    cam_x = px[0, :, -1] - CAM.offset_d * np.cos(theta[0, :, -1])
    cam_y = py[0, :, -1] - CAM.offset_d * np.sin(theta[0, :, -1])
    b = means[0, 0]
    a0 = math.atan2(-b[1], -CAM.offset_d - b[0])
    parallax = np.abs(np.angle(np.exp(1j * (np.arctan2(cam_y - b[1], cam_x - b[0]) - a0))))
    assert parallax[i] > parallax[rotate & seen].max()
    assert np.hypot(cam_x[i] + CAM.offset_d, cam_y[i]) > 2 * CAM.offset_d  # beyond any rotation


def test_information_never_decreases_along_the_plan():
    rng = np.random.default_rng(8)
    N = 30
    pl = ActivePlanner(CAM, SIGMA, 5.0, config=ActiveConfig(horizon_s=1.6))
    means, covs = _random_estimates(rng, N, B=3)
    ev = pl.evaluate(rng.uniform(-0.7, 0.7, N), rng.uniform(-4, 4, N), means, covs)
    assert np.all(np.diff(ev["logdet"], axis=-1) >= -1e-9)
    plan = pl.plan(np.zeros(N), np.zeros(N), means, covs)
    assert np.all(np.diff(plan.logdet, axis=-1) >= -1e-9)
    # and it really gains something when a beacon is in view
    assert np.all(plan.logdet[:, -1] > plan.logdet[:, 0])
    # logdet at k = 0 is that of the current covariance
    want = -np.sum(np.log(np.linalg.det(covs)), 1)
    assert np.allclose(plan.logdet[:, 0], want, rtol=1e-9)


def test_keeps_beacons_in_view():
    """A beacon near the edge of the view: plans that would lose it are penalised, and the
    chosen plan keeps it inside the field of view at every predicted frame."""
    pl = ActivePlanner(CAM, SIGMA, 5.0, config=ActiveConfig(horizon_s=1.0))
    b = math.radians(38.0)
    means = np.array([[[1.2 * math.cos(b) - 0.2, 1.2 * math.sin(b)]]])
    covs = polar_cov(b, 1.2, 0.3, math.radians(3.0))[None, None]
    ev = pl.evaluate([0.0], [0.0], means, covs)
    plan = pl.plan([0.0], [0.0], means, covs)
    i = plan.index[0]
    assert ev["fov_penalty"][0, i] < ev["fov_penalty"][0].max()
    theta, px, py = rollout(plan.v, plan.omega, pl.dt)
    fi = np.arange(1, pl.H + 1) * pl.n_sub - 1
    th, x0, y0 = theta[0, fi], px[0, fi], py[0, fi]
    dx, dy = means[0, 0, 0] - x0, means[0, 0, 1] - y0
    x = np.cos(th) * dx + np.sin(th) * dy
    y = -np.sin(th) * dx + np.cos(th) * dy
    assert np.all(CAM.in_fov(np.stack([x, y], -1)))


def test_goal_weight_trades_information_for_progress():
    pl0 = ActivePlanner(CAM, SIGMA, 5.0, config=ActiveConfig(horizon_s=1.0))
    pl1 = ActivePlanner(CAM, SIGMA, 5.0, config=ActiveConfig(horizon_s=1.0, goal_weight=50.0))
    means = np.array([[[1.5, 0.3]]])
    covs = polar_cov(0.2, 1.7, 0.3, math.radians(3.0))[None, None]
    goal = np.array([[-2.0, -1.0]])  # behind the robot, away from the beacon
    p0 = pl0.plan([0.0], [0.0], means, covs, goal=goal)
    p1 = pl1.plan([0.0], [0.0], means, covs, goal=goal)
    ev = pl1.evaluate([0.0], [0.0], means, covs, goal=goal)
    assert ev["progress"][0, p1.index[0]] > ev["progress"][0, p0.index[0]] + 0.1
    assert ev["info_gain"][0, p1.index[0]] <= ev["info_gain"][0, p0.index[0]]


def test_active_runs_are_reproducible_with_a_seed(active_sc, tmp_path):
    a = simulate_active(active_sc, [5, 6, 7])
    b = simulate_active(active_sc, [5, 6, 7])
    one = simulate_active(active_sc, [6])
    assert np.array_equal(a.motion.pose, b.motion.pose) and np.array_equal(a.meas, b.meas, equal_nan=True)
    assert np.allclose(one.motion.pose[0], a.motion.pose[1], rtol=0, atol=1e-12)
    assert np.allclose(one.meas[0], a.meas[1], rtol=0, atol=1e-12, equal_nan=True)
    # the motion is closed-loop: it depends on each run's estimate (the candidate set is
    # discrete, so several runs may still take the same decisions)
    many = simulate_active(active_sc, range(20))
    assert len(np.unique(np.round(many.motion.pose[:, -1], 9), axis=0)) > 1
    # the single kinematic episode with seed 6 is run 1 of a Monte Carlo starting at seed 5
    res = run_montecarlo(active_sc, 3, seed=5)
    run_estimate_scenario(active_sc, tmp_path, seed=6)
    with (tmp_path / "trajectory.csv").open() as fh:
        traj = np.array([[float(r["x"]), float(r["y"]), float(r["heading"])] for r in csv.DictReader(fh)])
    assert np.allclose(traj, res.motion.pose[1], rtol=0, atol=1e-12)
    with (tmp_path / "estimates.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["filter"] == "mpekf"]
    got = np.array([[float(r["x"]), float(r["y"])] for r in rows])
    assert np.allclose(got, res.means["mpekf"][1, :, 0], rtol=0, atol=1e-9)
    truth = np.array([[float(r["x_true"]), float(r["y_true"])] for r in rows])
    assert np.allclose(truth, res.truth_runs[1, :, 0], rtol=0, atol=1e-12)


def test_active_converges_at_least_twice_as_fast_as_the_spin():
    """The headline of docs/active-sensing.md on 100 runs (5%-of-range rule, mpekf)."""
    spin = load_scenario(ROOT / "scenarios" / "fig6-spin.toml")
    act = load_scenario(ROOT / "scenarios" / "fig6-active.toml")
    med = {}
    for name, sc in (("spin", spin), ("active", act)):
        sc = replace(sc, estimate=replace(sc.estimate, filters=("mpekf",)))
        res = run_montecarlo(sc, 100, seed=1)
        truth = np.broadcast_to(res.truth_n, res.means["mpekf"].shape)[:, :, 0]
        err = np.linalg.norm(res.means["mpekf"][:, :, 0] - truth, axis=-1)
        rel = err / CameraGeometry(0.2).camera_range(truth)
        med[name] = np.median(per_run_convergence(res.times, rel))
    assert np.isfinite(med["active"]) and med["active"] * 2.0 <= med["spin"]


# -- the closed-loop hook: [control] active = "off" | "look" | "blend" (MuJoCo) ---------

def _short_heap(active=None, **control):
    from beaconbot.config.load import scenario_from_dict

    doc = {"name": "heap-active", "task": "heap", "duration": 40.0, "seed": 3,
           "robot": {"start": [0.0, 0.0, 0.0]},
           "camera": {"rate_hz": 5.0, "noise_deg": 0.5, "fov_deg": 90.0, "mode": "geometric"},
           "beacons": [{"pos": [1.6, 0.4]}, {"pos": [2.4, -0.9]}, {"pos": [0.9, 1.4]}]}
    if active is not None or control:
        doc["control"] = dict(control, **({} if active is None else {"active": active}))
    return scenario_from_dict(doc, file="<test heap>")


def test_off_is_byte_identical_to_no_active_key(tmp_path):
    from beaconbot.io.outputs import write_episode
    from beaconbot.episode.loop import run_episode

    none, off = _short_heap(), _short_heap("off")
    assert off.control == none.control
    recs = {}
    for name, sc in (("none", none), ("off", off)):
        recs[name] = run_episode(sc, filters=())
        write_episode(recs[name], tmp_path / name)
    assert recs["off"].active is None and recs["none"].active is None
    for f in ("summary.json", "trajectory.csv", "measurements.csv", "estimates.csv"):
        assert (tmp_path / "off" / f).read_bytes() == (tmp_path / "none" / f).read_bytes(), f


def test_blend_mode_runs_a_heap_on_mujoco(tmp_path):
    from beaconbot.episode.loop import run_episode

    off = run_episode(_short_heap(), filters=())
    rec = run_episode(_short_heap("blend", active_weight=10.0), filters=())
    s = rec.summary()
    assert s["success"] and s["collisions"] == 0, s
    assert sorted(e["beacons"][0] for e in s["events"] if e["kind"] == "touch") == [0, 1, 2]
    # the planner really drove (and made the motion differ from the guidance-only run)
    assert rec.active["mode"] == "blend" and rec.active["weight"] == 10.0
    assert rec.active["driven_s"] >= 0.5 and rec.active["plans"] >= 3
    n = min(len(rec.traj), len(off.traj))
    assert np.abs(rec.traj[:n, 1:3] - off.traj[:n, 1:3]).max() > 0.05
    # executed body velocities stay near the limits (0.7 m/s, 4 rad/s), with the same
    # physical overshoot slack the guidance-only run needs (it reaches ~0.74, ~4.26)
    assert np.abs(rec.traj[:, 4]).max() <= 0.7 * 1.1 and np.abs(rec.traj[:, 5]).max() <= 4.0 * 1.1


def test_look_mode_hands_over_once_the_target_range_is_localised():
    """look: the planner drives until the target's range std (driving filter) < 5% of its
    range, then the guidance; every handover is either that or the time cap."""
    from beaconbot.onboard.active.driver import LOOK_CAP_S
    from beaconbot.episode.loop import run_episode

    rec = run_episode(_short_heap("look"), filters=())
    assert rec.summary()["success"]
    hand = rec.active["handovers"]
    assert hand and all(why in ("converged", "time cap") for _, _, why in hand)
    assert any(why == "converged" for _, _, why in hand)
    assert 0.0 < rec.active["driven_s"] <= LOOK_CAP_S * len(hand) + 0.2
    # at a "converged" handover the recorded driving-filter estimate of that target has a
    # range std below 5% of its range (the last estimate row at or before the handover)
    est = [e for e in rec.estimates if e[2] == "mpekf"]
    for t, (i,), why in hand:
        if why != "converged":
            continue
        row = [e for e in est if e[1] == i and e[0] <= t + 1e-9][-1]
        x, y, p11, p12, p22 = row[3:8]
        cx = x + rec.camera_d
        r = math.hypot(cx, y)
        u = np.array([cx, y]) / r
        P = np.array([[p11, p12], [p12, p22]])
        assert math.sqrt(u @ P @ u) < 0.05 * r * 1.3      # odometry since the row moved it a bit


def test_active_control_keys_are_validated():
    from beaconbot.config.load import ScenarioError

    assert _short_heap("blend", active_weight=20.0).control == {"active": "blend", "active_weight": 20.0}
    with pytest.raises(ScenarioError, match="control.active"):
        _short_heap("sometimes")
    with pytest.raises(ScenarioError, match="control.active_weight"):
        _short_heap("blend", active_weight=-1.0)


def test_fig6_active_runs_on_mujoco_and_converges_before_the_spin():
    """`beaconbot run scenarios/fig6-active.toml`: the planner drives the physics robot for
    the whole run; its range error falls under 5 % within 1.5 s and stays below the
    paper's spin (the same scenario with [motion] mode = "spin") from then on."""
    from beaconbot.episode.loop import run_episode

    def rel_err(name):
        rec = run_episode(load_scenario(ROOT / "scenarios" / f"{name}.toml"), filters=())
        d = rec.camera_d
        return rec, [(e[0], abs(math.hypot(e[3] + d, e[4]) - math.hypot(e[8] + d, e[9]))
                      / math.hypot(e[8] + d, e[9])) for e in rec.estimates if e[2] == "mpekf"]

    rec, act = rel_err("fig6-active")
    assert rec.active["driven_s"] == pytest.approx(rec.scenario.duration, abs=0.02)
    _, spin = rel_err("fig6-spin")
    assert max(err for t, err in act if t >= 1.5) < 0.05
    late = [t for t, _ in act if t >= 2.0]
    a = np.interp(late, *zip(*act))
    s = np.interp(late, *zip(*spin))
    assert np.mean(a) < np.mean(s)
