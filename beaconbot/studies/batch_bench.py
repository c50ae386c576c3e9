"""How fast the batch engine is, and whether it agrees with `run_episode` (`beaconbot
bench`, sections "batch" and "batch_estimate").

N episodes of a scenario (each on its task's random layout and its own seed) are run
(1) in one `episode.batch.BatchEpisode`, (2) one by one through `run_episode`, (3) as bare
`Batch.step` of the same model replaying the voltages the batch applied (the same
physics, no robot: the batch's reference), and (4) as bare single `mj_step` of one
episode. On a shared machine the batch and the bare replay are measured in `rounds`
adjacent pairs (the one-by-one run in the first `one_by_one_rounds`) and the best (least
disturbed) wall time of each is kept; the process CPU times (all threads; steadier than
wall time under load) are reported too. The agreement: how many episodes have the same
outcome, events and times as `run_episode`, and the largest difference of any voltage
and of the final pose.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from beaconbot.config.load import load_scenario
from beaconbot.episode.batch import BatchEpisode
from beaconbot.episode.loop import run_episode
from beaconbot.sim.batch import BatchPhysics
from beaconbot.tasks import rules_for

#: the summary keys a batch lane and `run_episode` must agree on
AGREE_KEYS = ("success", "time", "events", "stop_reason", "collisions", "min_clearance")


def lane_scenarios(sc, n: int, *, seed: int | None = None, random_layout: bool = True):
    """n episodes of `sc`: episode i has seed `seed + i` (default the scenario's) and
    with random_layout its task's random layout for that seed (`random_episode`)."""
    seed0 = sc.seed if seed is None else int(seed)
    rules = rules_for(sc)
    return [rules.random_episode(seed0 + i) if random_layout
            else dataclasses.replace(sc, seed=seed0 + i) for i in range(n)]


def lane_voltages(res) -> np.ndarray:
    """(K, 2) V a lane applied each control step (twins: recorded; per lane: from the
    record's trajectory, clamped as MuJoCo clamps them)."""
    return res.ctrl if res.ctrl is not None else res.record.traj[1:, 6:8]


def bare_batch_replay(scenarios, results, nsub: int, nthread: int = 0) -> dict:
    """Bare Batch.step of the same episodes: each lane's voltages applied open loop from
    its start, nsub physics steps per control step, each lane for as many control steps
    as it ran (finished ones frozen likewise): steps/s."""
    physics = BatchPhysics(scenarios, nthread=nthread)
    mot = np.array(physics.ids.motors)[None, :]
    u = [lane_voltages(r) for r in results]
    ran = np.array([r.steps for r in results])
    c0, t0 = time.process_time(), time.perf_counter()
    for k in range(int(ran.max())):
        A = ran > k
        rows = np.flatnonzero(A)
        physics.ctrl[rows[:, None], mot] = np.array([u[e][k] for e in rows])
        physics.step(A, nsub)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    steps = int(ran.sum()) * nsub
    return dict(steps=steps, wall_s=wall, cpu_s=cpu, steps_per_s=steps / wall,
                nthread=physics.batch.nthread)


def compare(results, recs) -> dict:
    """Batch lanes against run_episode records of the same episodes (the first
    len(recs)): how many agree (AGREE_KEYS), and the largest absolute difference of the
    voltages (every control step) and the final pose."""
    same, worst = 0, 0.0
    for r, rec in zip(results, recs):
        s = rec.summary()
        same += all(s[k] == r.summary[k] for k in AGREE_KEYS)
        K = len(rec.traj) - 1
        if r.steps != K:
            worst = math.inf
            continue
        worst = max(worst, float(np.max(np.abs(np.subtract(r.final_pose, rec.traj[-1, 1:4])))))
        if K:
            worst = max(worst, float(np.max(np.abs(lane_voltages(r)[:K] - rec.traj[1:, 6:8]))))
    return dict(agree=same, compared=len(recs), max_abs_difference=worst)


def benchmark(scenario_path, *, n: int = 256, one_by_one: int | None = None,
              duration: float | None = None, nthread: int = 0, rounds: int = 1,
              one_by_one_rounds: int = 1, engine: str = "auto") -> dict:
    """The figures of the module docstring for N episodes of the scenario."""
    from beaconbot.studies.bench import replay_physics

    sc = load_scenario(scenario_path)
    if duration is not None:
        sc = dataclasses.replace(sc, duration=min(sc.duration, float(duration)))
    scs = lane_scenarios(sc, n)
    if duration is not None:
        scs = [dataclasses.replace(s, duration=min(s.duration, float(duration))) for s in scs]
    filters = tuple(sc.estimate.filters) if sc.estimate is not None else ()
    m = n if one_by_one is None else max(1, min(n, one_by_one))
    walls = dict(batch=[], bare=[], one=[], single=[])
    cpus = dict(batch=[], bare=[], one=[])
    recs = None
    for r in range(max(1, rounds)):
        c0, t0 = time.process_time(), time.perf_counter()
        be = BatchEpisode(scs, nthread=nthread, engine=engine, filters=filters,
                          record_ctrl=True)
        res = be.run()
        walls["batch"].append(time.perf_counter() - t0)
        cpus["batch"].append(time.process_time() - c0)
        bare = bare_batch_replay(scs, res, be.nsub, nthread)
        walls["bare"].append(bare["wall_s"])
        cpus["bare"].append(bare["cpu_s"])
        if r < max(1, one_by_one_rounds):
            c0, t0 = time.process_time(), time.perf_counter()
            recs = [run_episode(s, filters=filters) for s in scs[:m]]
            walls["one"].append(time.perf_counter() - t0)
            cpus["one"].append(time.process_time() - c0)
        single = replay_physics(be.physics.model_raw, scs[0].robot.start,
                                lane_voltages(res[0]), be.nsub, 20_000)
        walls["single"].append(single["wall_s"] / single["steps"])
    steps_n = be.physics_steps
    steps_1 = sum(len(r_.traj) - 1 for r_ in recs) * be.nsub
    wb, w1, wbare = min(walls["batch"]), min(walls["one"]), min(walls["bare"])
    cb, c1, cbare = min(cpus["batch"]), min(cpus["one"]), min(cpus["bare"])
    cmp_ = compare(res, recs)
    return dict(scenario=sc.name, task=sc.task, engine=be.engine, n=n, one_by_one=m,
                sim_s=sc.duration, nsub=be.nsub, filter=sc.control.get("filter", "mpekf"),
                rounds=rounds, walls_s=walls, cpu_s=cpus, physics_steps=steps_n,
                batch_wall_s=wb, batch_steps_per_s=steps_n / wb, batch_episodes_per_s=n / wb,
                one_by_one_wall_s=w1, one_by_one_steps_per_s=steps_1 / w1,
                bare_batch_steps_per_s=steps_n / wbare, bare_batch_nthread=bare["nthread"],
                bare_physics_steps_per_s=1.0 / min(walls["single"]),
                paired_ratio_vs_bare=[b_ / a_ for a_, b_ in zip(walls["batch"], walls["bare"])],
                batch_steps_per_cpu_s=steps_n / cb, bare_batch_steps_per_cpu_s=steps_n / cbare,
                one_by_one_steps_per_cpu_s=steps_1 / c1,
                completed=sum(r_.summary["time"] is not None for r_ in res),
                success=sum(bool(r_.summary["success"]) for r_ in res),
                agree_with_run_episode=cmp_["agree"], compared=cmp_["compared"],
                max_abs_difference=cmp_["max_abs_difference"])


__all__ = ["benchmark", "lane_scenarios", "bare_batch_replay", "compare"]
