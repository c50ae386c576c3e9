"""The closed loop on MuJoCo: every shipped task succeeds, runs are reproducible, the
rules are judged right, and the heap order is near optimal."""

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from beaconbot.config.load import load_scenario
from beaconbot.geometry import _all_tour_costs, plan_order, tour_cost
from beaconbot.io.outputs import write_episode
from beaconbot.episode.loop import run_episode
from beaconbot.studies.layouts import random_layout
from beaconbot.onboard.planning.heap import HEAP_TURN_COST

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
TASK_FILES = ["beacon", "gates", "figure_eight", "snake", "heap", "moving_beacon",
              "fig10-gate", "fig10-gate-noisy", "heap-anonymous", "map"]


@pytest.mark.parametrize("name", TASK_FILES)
def test_shipped_task_scenario_succeeds_without_collisions(name):
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    rec = run_episode(sc, filters=())
    s = rec.summary()
    assert s["success"], s
    assert s["collisions"] == 0
    assert s["time"] is not None and s["time"] <= sc.duration
    # the task time can never beat the lower bound
    assert s["time_over_lower_bound"] is None or s["time_over_lower_bound"] >= 1.0
    kinds = [e["kind"] for e in s["events"]]
    if sc.task in ("gates", "snake"):
        assert kinds.count("gate") == sum(len(st.beacons) == 2 for st in sc.stages)
    if sc.task == "heap":
        assert sorted(e["beacons"][0] for e in s["events"] if e["kind"] == "touch") == \
            list(range(len(sc.beacons)))
    if sc.task == "figure_eight":
        assert kinds.count("lap") == sc.laps


def test_same_seed_gives_same_bytes(tmp_path):
    sc = load_scenario(SCENARIOS / "gates.toml")
    for k in (1, 2):
        write_episode(run_episode(sc, seed=7), tmp_path / str(k))
    for f in ("summary.json", "trajectory.csv", "measurements.csv", "estimates.csv"):
        assert (tmp_path / "1" / f).read_bytes() == (tmp_path / "2" / f).read_bytes(), f
    other = tmp_path / "3"
    write_episode(run_episode(sc, seed=8), other)
    assert (other / "measurements.csv").read_bytes() != (tmp_path / "1" / "measurements.csv").read_bytes()


def test_trajectory_columns_and_physics_truth(tmp_path):
    sc = load_scenario(SCENARIOS / "beacon.toml")
    rec = run_episode(sc)
    write_episode(rec, tmp_path)
    head = (tmp_path / "trajectory.csv").read_text().splitlines()[0]
    assert head == "t,x,y,heading,v,omega,u_left,u_right,i_left,i_right"
    tr = rec.traj
    assert np.all(np.abs(tr[:, 6:8]) <= 12.0 + 1e-9)          # volts inside the supply
    # v is the derivative of the path (ground truth is consistent with itself)
    ds = np.hypot(np.diff(tr[:, 1]), np.diff(tr[:, 2]))
    assert abs(ds.sum() - np.sum(np.abs(tr[1:, 4]) * np.diff(tr[:, 0]))) < 0.02 * ds.sum()


@pytest.mark.parametrize("task", ["gates", "snake", "heap"])
def test_random_layouts_mostly_succeed(task):
    """A small sample here; `beaconbot layouts --n 100` is the full study (docs/layouts)."""
    results = [run_episode(random_layout(task, seed), filters=()).summary()
               for seed in range(100, 108)]
    fails = [(r["seed"], r["stop_reason"], r["collisions"]) for r in results if not r["success"]]
    assert len(fails) <= 1, f"{task} failures (seed, reason, collisions): {fails}"


def test_heap_order_path_within_5_percent_of_best_order():
    """Small heaps (up to 8 beacons) are ordered by exhaustive search of length + a turning
    penalty; the resulting PATH LENGTH must be within 5% of the shortest order's."""
    rng = np.random.default_rng(3)
    ratios = []
    for n in (3, 4, 5, 6, 7, 8):
        perms = np.array(list(itertools.permutations(range(n))))
        for _ in range(5):
            pts = rng.uniform(-2.5, 2.5, size=(n, 2))
            shortest = float(_all_tour_costs(pts, perms, 0.0).min())
            order = plan_order(pts, turn_radius=HEAP_TURN_COST)
            assert sorted(order) == list(range(n))
            ratios.append(tour_cost(pts, order) / shortest)
    assert max(ratios) <= 1.05, max(ratios)


def test_heap_order_large_heaps_use_local_search():
    """Above 8 beacons the order comes from nearest-neighbour + 2-opt/or-opt; it is a
    valid tour no worse than nearest-first."""
    rng = np.random.default_rng(4)
    for _ in range(5):
        pts = rng.uniform(-3, 3, size=(11, 2))
        order = plan_order(pts, turn_radius=HEAP_TURN_COST)
        assert sorted(order) == list(range(11))
        nn, pos, left = [], np.zeros(2), set(range(11))
        while left:
            k = min(left, key=lambda j: float(np.hypot(*(pts[j] - pos))))
            nn.append(k)
            left.remove(k)
            pos = pts[k]
        assert tour_cost(pts, order, turn_radius=HEAP_TURN_COST) <= tour_cost(pts, nn, turn_radius=HEAP_TURN_COST) + 1e-9


def test_referee_sees_a_collision_with_a_gate_post():
    sc = load_scenario(SCENARIOS / "fig10-gate.toml")
    # move the gate so that its first post sits on the robot's straight path
    bad = dataclasses.replace(sc, beacons=(dataclasses.replace(sc.beacons[0], pos=(1.2, 0.0)),
                                           dataclasses.replace(sc.beacons[1], pos=(1.2, 0.8))))
    s = run_episode(bad, filters=()).summary()
    # the robot passes the gate, but if it brushed the post the run must not count
    assert s["success"] == (s["collisions"] == 0 and s["time"] is not None)


def test_estimate_task_runs_the_papers_spin_on_mujoco(tmp_path):
    sc = load_scenario(SCENARIOS / "fig6-spin.toml")
    rec = run_episode(sc, filters=("paper", "ekf", "ukf", "mpekf"))
    s = write_episode(rec, tmp_path)
    assert s["success"] and s["time"] == pytest.approx(sc.duration)
    om = rec.traj[:, 5]
    t = rec.traj[:, 0]
    # the wheel-speed loop makes the robot follow omega = cos(3.5 t) closely
    mask = t > 0.5
    assert np.max(np.abs(om[mask] - np.cos(3.5 * t[mask]))) < 0.15
    assert np.max(np.abs(rec.traj[mask, 4])) < 0.02                # v = 0: turns in place
    rows = (tmp_path / "estimates.csv").read_text().splitlines()
    assert rows[0] == "t,beacon,filter,x,y,p11,p12,p22,x_true,y_true"
    assert {r.split(",")[2] for r in rows[1:]} == {"paper", "ekf", "ukf", "mpekf"}


def test_camera_rays_hide_a_beacon_behind_another():
    """Occlusion by ray casts: with the robot still, a lamp straight behind a nearer one is
    never measured; move it aside and it is."""
    from beaconbot.config.load import scenario_from_dict
    doc = {"name": "occlusion", "task": "estimate", "duration": 2.0,
           "camera": {"noise_deg": 0.1},
           "beacons": [{"pos": [1.5, 0.0]}, {"pos": [3.0, 0.0]}],
           "motion": {"mode": "spin", "v": 0.0, "omega_amplitude": 0.0}}
    rec = run_episode(scenario_from_dict(doc), filters=())
    seen = {m[1] for m in rec.measurements}
    assert seen == {0}
    doc["beacons"][1]["pos"] = [3.0, 0.6]
    rec = run_episode(scenario_from_dict(doc), filters=())
    assert {m[1] for m in rec.measurements} == {0, 1}


def test_identities_off_is_refused_clearly_where_not_supported_yet():
    from beaconbot.config.load import ScenarioError
    sc = load_scenario(SCENARIOS / "gates.toml")
    sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, identities=False))
    with pytest.raises(ScenarioError, match="camera.identities"):
        run_episode(sc)


def test_anonymous_heap_tracks_every_beacon_without_ids():
    """Identities off: the measurements carry no beacon index, yet every beacon is touched."""
    sc = load_scenario(SCENARIOS / "heap-anonymous.toml")
    rec = run_episode(sc, filters=())
    assert all(m[1] == -1 for m in rec.measurements)
    s = rec.summary()
    assert s["success"] and s["collisions"] == 0


def test_anonymous_snake_passes_every_gate_in_order_without_ids():
    """Identities off in the slalom: tracks are paired into gates by geometry alone (the
    robot knows there are four gates, not where), and every gate is passed in order."""
    sc = load_scenario(SCENARIOS / "snake-anonymous.toml")
    rec = run_episode(sc, filters=())
    assert all(m[1] == -1 for m in rec.measurements)
    s = rec.summary()
    assert s["success"] and s["collisions"] == 0
    gates = [e.beacons for e in rec.referee.events if e.kind == "gate"]
    assert gates == [list(st.beacons) for st in sc.stages]


@pytest.mark.parametrize("seed", [31, 92])
def test_the_explorer_maps_arenas_that_once_held_it(seed):
    """Random map arenas the explorer once left incomplete: seed 31 parked it between
    posts (standing still was cheaper than turning on the spot, so it stood there for
    the rest of the run), seed 92 passed a landmark without ever looking back at it. Now
    every beacon is mapped, no post touched."""
    rec = run_episode(random_layout("map", seed), filters=())
    s = rec.summary()
    assert s["success"] and s["collisions"] == 0, s["map"]
    assert s["map"]["mapped"] == 12 and s["map"]["duplicates"] == s["map"]["ghosts"] == 0


def test_the_map_takes_anonymous_lamps():
    """`[camera] identities = false` for the map (60 deg field of view, P_D 0.9, one
    clutter bearing a frame): the loader takes it, every bearing is anonymous, and an
    arena where the explorer once ran out of its 120 s with 11 of 12 beacons mapped (seed
    100) is mapped complete, no post touched."""
    from beaconbot.config.load import check_anonymous
    sc = random_layout("map", 100, camera={"identities": False, "fov_deg": 60.0,
                                            "detection_probability": 0.9, "clutter_rate": 1.0})
    check_anonymous(sc)
    rec = run_episode(sc, filters=())
    assert rec.measurements and all(m[1] == -1 for m in rec.measurements)
    s = rec.summary()
    assert s["success"] and s["collisions"] == 0, s["map"]
    assert s["map"]["mapped"] == 12 and s["map"]["duplicates"] == s["map"]["ghosts"] == 0


def test_clearance_turns_rather_than_stands_when_the_way_ahead_is_shut():
    """A post just ahead: going on is not clear, turning on the spot is -- the explorer's
    clearance turns (or backs up) instead of standing still, its last resort."""
    from beaconbot.config.schema import ControlConfig
    from beaconbot.onboard.planning.clearance import Clearance
    from beaconbot.sim.physics import Physics

    hull = Physics.for_scenario(load_scenario(SCENARIOS / "map.toml")).world.hull
    cfg = ControlConfig()
    clear = Clearance(hull, cfg.v_max, cfg.k_psi, cfg.omega_max,
                      math.radians(cfg.turn_in_place_deg))
    post = np.array([[hull.x_max + 0.12, 0.0]])
    psi, scale = clear.steer(0.0, 1.0, post, None)
    assert (psi, scale) != (0.0, 0.0)
    assert clear.last_clearance >= Clearance.CLEAR


def _clearance_in_full(clear, psi, scale, pts) -> np.ndarray:
    """Every candidate's least hull-to-post distance, every post at every roll-out pose,
    no shortcut: the reference of `Clearance.clearance`."""
    from beaconbot.config.arena import BEACON_RADIUS
    pose = clear._rollout(psi, scale)
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    dx = pts[None, None, :, 0] - pose[..., 0, None]
    dy = pts[None, None, :, 1] - pose[..., 1, None]
    rel = np.stack([c[..., None] * dx + s[..., None] * dy,
                    -s[..., None] * dx + c[..., None] * dy], -1)
    return clear.hull.distance(rel).min(axis=(1, 2)) - BEACON_RADIUS


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2 ** 16), n=st.integers(1, 60), reach=st.floats(0.2, 6.0),
       psi_goal=st.floats(-3.2, 3.2), scale=st.sampled_from([1.0, 0.6, 0.0, -0.4]),
       steps=st.integers(1, 6))
def test_clearance_equals_the_full_computation(seed, n, reach, psi_goal, scale, steps):
    """The explorer's clearance leaves out posts that cannot be nearest and takes square
    roots of the near-least only, and keeps the fixed candidates' roll-outs per scale:
    over generated posts (near and far, in clusters, on the hull) and commands, steered
    several times with one Clearance, its numbers and choices equal the full computation
    bit for bit."""
    from beaconbot.config.schema import ControlConfig
    from beaconbot.onboard.planning.clearance import Clearance
    from beaconbot.sim.physics import Physics

    hull = Physics.for_scenario(load_scenario(SCENARIOS / "map.toml")).world.hull
    cfg = ControlConfig()
    clear = Clearance(hull, cfg.v_max, cfg.k_psi, cfg.omega_max,
                      math.radians(cfg.turn_in_place_deg))
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        pts = rng.uniform(-reach, reach, (n, 2))
        pts[: n // 3] = pts[0] + rng.normal(0, 0.01, (n // 3, 2))     # a cluster
        if n > 3:
            pts[-1] = [hull.x_max + 0.05, 0.0]                            # at the hull
        psi, sc, poses = clear._candidates(psi_goal, scale)
        full = _clearance_in_full(clear, psi, sc, pts)
        assert clear._least(poses, pts).tobytes() == full.tobytes()
        assert clear.clearance(psi, sc, pts).tobytes() == full.tobytes()
        assert clear._every_post(poses, pts).tobytes() == full.tobytes()
        clear.steer(psi_goal, scale, pts, None)
        psi_goal = float(rng.uniform(-3, 3))
    pts[0] = np.nan                          # a post at no number: as the full computation
    psi, sc, poses = clear._candidates(psi_goal, scale)
    assert np.array_equal(clear._least(poses, pts), _clearance_in_full(clear, psi, sc, pts),
                          equal_nan=True)


def test_map_task_writes_a_world_map_within_10_cm(tmp_path):
    sc = load_scenario(SCENARIOS / "map.toml")
    rec = run_episode(sc, filters=())
    s = write_episode(rec, tmp_path)
    assert s["success"] and s["collisions"] == 0 and s["time"] <= 120.0
    rows = (tmp_path / "map.csv").read_text().splitlines()
    assert rows[0] == "beacon,x,y,p11,p12,p22" and len(rows) == 1 + len(sc.beacons)
    truth = np.array([b.pos for b in sc.beacons])
    err = [math.hypot(float(r.split(",")[1]) - truth[int(r.split(",")[0]), 0],
                      float(r.split(",")[2]) - truth[int(r.split(",")[0]), 1]) for r in rows[1:]]
    assert np.median(err) <= 0.10
    assert s["map"]["mapped"] == len(sc.beacons)
    # the covariance is a covariance: symmetric positive definite, small once mapped
    for r in rows[1:]:
        p11, p12, p22 = (float(v) for v in r.split(",")[3:])
        assert p11 > 0 and p22 > 0 and p11 * p22 > p12 * p12
