"""Large arenas: the parts whose cost would grow with the beacons give the same answers
as their plain versions.

- The physics steps the scene without the beacons (`World.dynamics`): the robot's motion
  is bit-identical to stepping the whole arena, and the camera's arena (`sim.sight`)
  holds exactly the poses the stepped one had (rays see the same).
- The referee judges an arena of more than `VECTOR_BEYOND` beacons with one numpy pass
  plus exact clearances near the hull: events, touches and the closest approach equal
  the plain-float judge's on every step of random drives through random arenas.
- The referee's calm stretches (no post can be near while O' stays within the slack of
  where none was) and its kept gate geometry change nothing: a judge that never takes
  them gives the same events, touches and closest approach on every step.
"""

from __future__ import annotations

import math
from unittest.mock import patch

import mujoco
import numpy as np
import pytest
from hypothesis import given, reject, settings
from hypothesis import strategies as st

import beaconbot.tasks.base as base
from beaconbot.config.load import ScenarioError, parse_scenario
from beaconbot.sim.physics import Physics
from beaconbot.sim.robot import Robot
from beaconbot.sim.world import build_world
from beaconbot.tasks import rules_for


def _arena(task: str, pts, extra: str = "") -> str:
    lines = ['name = "scale"', f'task = "{task}"', "duration = 10.0", "[robot]",
             "start = [0.0, 0.0, 0.0]", "[camera]", 'mode = "geometric"', extra]
    for x, y in pts:
        lines += ["[[beacons]]", f"pos = [{x:.4f}, {y:.4f}]"]
    return "\n".join(lines) + "\n"


def _spread(n: int, seed: int, side: float):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        p = rng.uniform(-side / 2, side / 2, 2)
        if np.hypot(*p) > 0.5 and all(np.hypot(*(p - q)) > 0.3 for q in out):
            out.append(p)
    return out


def test_physics_without_beacons_is_bit_identical_and_sight_sees_the_same():
    sc = parse_scenario(_arena("heap", _spread(40, 1, 5.0)))
    world = build_world(sc, render=False)
    assert world.dynamics.nbody < world.model.nbody
    full = Robot(world.model)                  # the whole arena stepped, as before
    full.set_pose(0.1, -0.2, 0.4)
    ph = Physics.for_scenario(sc)
    ph.robot.set_pose(0.1, -0.2, 0.4)
    rng = np.random.default_rng(3)
    ids = list(range(len(sc.beacons)))
    base_occluder = None
    for k in range(60):
        u = rng.uniform(-12, 12, 2)
        for r in (full, ph.robot):
            r.set_voltage(*u)
        mujoco.mj_step(world.model, full.data, 10)
        ph.step(10)
        assert np.array_equal(full.data.qpos, ph.data.qpos)
        ph.sync_sight()
        d = ph.sight.data
        assert np.array_equal(d.geom_xpos, full.data.geom_xpos)
        assert np.array_equal(d.cam_xpos, full.data.cam_xpos)
        if k % 10 == 0:        # rays cast in the camera's arena equal rays in the stepped one
            from beaconbot.sim.physics import RayOccluder
            base_occluder = base_occluder or RayOccluder(world, full)
            occ = ph.visible(ids)
            assert np.array_equal(occ, base_occluder.visible(ids))


def _drive(seed: int, n: int):
    rng = np.random.default_rng(seed)
    pose = np.array([0.0, 0.0, rng.uniform(-math.pi, math.pi)])
    poses = [pose.copy()]
    for _ in range(150):
        pose[2] += rng.normal(0, 0.15)
        pose[:2] += 0.04 * np.array([math.cos(pose[2]), math.sin(pose[2])])
        poses.append(pose.copy())
    return poses


@settings(max_examples=25, deadline=None, derandomize=True)
@given(task=st.sampled_from(["heap", "gates", "snake", "beacon"]), n=st.integers(17, 60),
       seed=st.integers(0, 10_000))
def test_vectorised_referee_equals_the_plain_one(task, n, seed):
    pts = _spread(n, seed, max(2.2, 0.42 * math.sqrt(n)))   # dense: the drive brushes posts
    text = _arena(task, pts, _stages(task, n, seed))
    try:
        sc = parse_scenario(text)
    except ScenarioError:        # a random pair too narrow for a gate: not a valid arena
        reject()
    hull = build_world(sc, render=False).hull
    rules = rules_for(sc)
    fast = rules.referee(hull)
    with patch.object(base, "VECTOR_BEYOND", 10**9):
        plain = rules.referee(hull)
        bw = np.array(pts, float)
        poses = _drive(seed, n)
        for k in range(1, len(poses)):
            t = 0.02 * k
            plain.update(t, bw, poses[k].tolist(), poses[k - 1].tolist())
            with patch.object(base, "VECTOR_BEYOND", 16):
                fast.update(t, bw, poses[k].tolist(), poses[k - 1].tolist())
            assert fast.min_clearance == plain.min_clearance
            assert np.array_equal(fast.touched, plain.touched)
            assert np.array_equal(fast.in_contact, plain.in_contact)
    assert [(e.t, e.kind, e.beacons) for e in fast.events] == \
        [(e.t, e.kind, e.beacons) for e in plain.events]


@pytest.mark.parametrize("task", ["heap", "gates", "snake", "beacon", "figure_eight"])
@settings(max_examples=10, deadline=None, derandomize=True)
@given(n=st.integers(2, 40), seed=st.integers(0, 10_000))
def test_calm_stretches_judge_as_looking_at_every_post(task, n, seed):
    n = 2 if task == "figure_eight" else n
    pts = _spread(n, seed, max(2.2, 0.42 * math.sqrt(n)))
    text = _arena(task, pts, _stages(task, n, seed)).replace("duration", "laps = 2\nduration")
    text = text if task == "figure_eight" else text.replace("laps = 2\n", "")
    try:
        sc = parse_scenario(text)
    except ScenarioError:
        reject()
    hull = build_world(sc, render=False).hull
    rules = rules_for(sc)
    calm, every = rules.referee(hull), rules.referee(hull)
    every._static = False          # never calm, gate geometry looked up every step
    bw = np.array(pts, float)
    poses = _drive(seed, n)
    looked = []
    near = calm._clearances_near
    calm._clearances_near = lambda *a: looked.append(1) or near(*a)
    for k in range(1, len(poses)):
        t = 0.02 * k
        for r in (calm, every):
            r.update(t, bw, poses[k].tolist(), poses[k - 1].tolist())
        assert calm.min_clearance == every.min_clearance
        assert np.array_equal(calm.touched, every.touched)
        assert np.array_equal(calm.in_contact, every.in_contact)
        assert calm.stage == every.stage
    if task != "heap":     # (every heap post is a goal: no closest approach, no calm)
        assert len(looked) < len(poses) - 1      # there were calm steps to take
    assert [(e.t, e.kind, e.beacons) for e in calm.events] == \
        [(e.t, e.kind, e.beacons) for e in every.events]


@settings(max_examples=25, deadline=None, derandomize=True)
@given(task=st.sampled_from(["gates", "snake", "beacon"]), n=st.integers(2, 12),
       seed=st.integers(0, 10_000), spin=st.floats(0.0, 0.3))
def test_a_posts_last_clearance_judges_as_computing_it_every_step(task, n, seed, spin):
    """A robot turning on the spot and creeping among posts (the closest approach keeps
    lowering the floor, so the posts stay near): the last exact clearance of a post, less
    how far the hull can have moved since (`Referee._still_clear`), stands in for it
    where it is clear of the floor -- the same closest approach, contacts and events as
    computing every clearance every step, with fewer computed."""
    pts = _spread(n, seed, 1.6)
    try:
        sc = parse_scenario(_arena(task, pts, _stages(task, n, seed)))
    except ScenarioError:
        reject()
    hull = build_world(sc, render=False).hull
    rules = rules_for(sc)
    kept, every = rules.referee(hull), rules.referee(hull)
    every._static = False          # no anchors (and no calm): every clearance computed
    rng = np.random.default_rng(seed)
    pose = np.array([0.0, 0.0, rng.uniform(-math.pi, math.pi)])
    computed = []
    exact = kept._clearances
    kept._clearances = lambda pts_, pose_: computed.append(len(pts_)) or exact(pts_, pose_)
    bw = np.array(pts, float)
    for k in range(1, 300):
        prev = pose.copy()
        pose[2] = math.remainder(pose[2] + spin * math.cos(0.05 * k), 2 * math.pi)
        pose[:2] += 0.01 * np.array([math.cos(pose[2]), math.sin(pose[2])])
        for r in (kept, every):
            r.update(0.01 * k, bw, pose.tolist(), prev.tolist())
        assert kept.min_clearance == every.min_clearance
        assert np.array_equal(kept.in_contact, every.in_contact)
        assert np.array_equal(kept.touched, every.touched)
    assert [(e.t, e.kind, e.beacons) for e in kept.events] == \
        [(e.t, e.kind, e.beacons) for e in every.events]
    assert sum(computed) < 299 * n


def _stages(task: str, n: int, seed: int) -> str:
    """A few stages of the task's shape (a gate is a pair, other stages one beacon)."""
    if task == "heap":
        return ""
    rng = np.random.default_rng(seed)
    k = 1 if task == "beacon" else 2
    picks = rng.choice(n, size=min(n, 3 * k), replace=False).tolist()
    return "".join(f"[[stages]]\nbeacons = {picks[i:i + k]}\n"
                   for i in range(0, len(picks) - k + 1, k))


def test_bank_moves_a_large_arenas_means_as_the_plain_loop_does():
    """Beyond the bank's VECTOR_BEYOND the planner's means come from one numpy pass: the
    episode (a 40-beacon heap, 3 s) is bit-identical to the plain loop's."""
    import dataclasses

    import beaconbot.onboard.estimation.bank as bank
    from beaconbot.episode.loop import run_episode

    sc = parse_scenario(_arena("heap", _spread(40, 4, 4.0)))
    sc = dataclasses.replace(sc, duration=3.0)
    vec = run_episode(sc)
    with patch.object(bank, "VECTOR_BEYOND", 10**9):
        plain = run_episode(sc)
    assert np.array_equal(vec.traj, plain.traj)
    assert vec.summary() == plain.summary()


def test_a_twenty_beacon_heap_is_finished():
    """A heap of 20 beacons is touched to the last: the robot no longer stands for ever on
    the estimate of a beacon that went dark unnoticed (`Planner._standing_on`); in this
    arena it stood from 50 s on, 13 of 20 touched."""
    import tempfile
    from pathlib import Path

    from beaconbot.config.load import load_scenario
    from beaconbot.episode.loop import run_episode
    from beaconbot.studies.bench_scale import heap_arena

    with tempfile.TemporaryDirectory() as tmp:
        sc = load_scenario(heap_arena(20, Path(tmp) / "heap20.toml", seed=2))
    s = run_episode(sc).summary()
    assert s["success"], s["failure"]
    assert s["collisions"] == 0
