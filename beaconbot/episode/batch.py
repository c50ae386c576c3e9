"""Many episodes at once: the same control step over N lanes of `mujoco.batch`.

`BatchEpisode(scenarios)` steps one episode per scenario ("lane"; all with the same
number of beacons and control rate) on one `sim.batch.BatchPhysics`, in the order of
`episode.loop.Episode.step`, every lane at once:

    obs = lanes.sense(A)            # the world side of every active lane
    act = lanes.act(obs, A)         # every lane's robot
    A = lanes.actuate(act, A)       # telemetry, faults, ctrl; a robot that stops ends
    lanes.before_physics(A)         # faults acting on the physics
    physics.step(A, nsub)           # Batch.step of the active lanes (the others frozen)
    lanes.after_step(A)             # referee, lamps, record; lanes that end drop out

numpy has no vmap, so "one loop, batched" is one step order with two kinds of lane sets:
`PerLane` runs each lane's own scalar parts (`EpisodeTask` and the autopilot, exactly as
`Episode` does: every task, every option, equal to `Episode` by construction) and
`episode.twins.BeaconTwins` runs vectorised twins of the parts of task beacon (numpy
across lanes; what makes a large Monte Carlo fast). `BatchEpisode` picks the twins when
every lane fits them (`engine="auto"`), else `PerLane`; each lane's result equals
`run_episode` of its scenario and seed (tests/test_batch.py).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from beaconbot.episode.loop import EMPTY_REPORT, build_autopilot, robot_facts
from beaconbot.episode.task import EpisodeTask
from beaconbot.errors import BeaconbotError
from beaconbot.sim.batch import BatchPhysics

ENGINES = ("auto", "lanes", "twins")


@dataclass
class LaneResult:
    """One lane's outcome: its scenario and seed, the summary (the keys of
    `EpisodeRecord.summary`; the twins' has the judged ones), the final pose (x m, y m,
    heading rad), the control steps it ran, and the whole record (`PerLane`) or the
    trajectory rows (the twins, when recorded)."""

    scenario: object
    seed: int
    summary: dict
    final_pose: tuple
    steps: int
    record: object = None
    traj: np.ndarray | None = None
    ctrl: np.ndarray | None = None


class PerLane:
    """Each lane's own world side and robot (see the module docstring). filters: extra
    filter names the robots run for the record; autopilot: as `Episode`'s."""

    def __init__(self, scenarios, physics: BatchPhysics, seeds, *, filters=None,
                 autopilot=None):
        self.physics = physics
        self.tasks = [EpisodeTask(sc, physics.lane(e), seed=seeds[e])
                      for e, sc in enumerate(scenarios)]
        self.robots = []
        for sc, task in zip(scenarios, self.tasks):
            me = robot_facts(sc, task.physics, task, filters)
            robot = (build_autopilot(sc, me) if autopilot is None else
                     autopilot if hasattr(autopilot, "act") else autopilot(sc, me))
            if hasattr(robot, "reset"):
                robot.reset(task.encoders())
            self.robots.append(robot)
        self.nsub = _one({t.nsub for t in self.tasks}, "control rate")
        self.dt = self.tasks[0].dt
        self.reason: list[str | None] = [None if t.n_steps > 0 else "duration"
                                         for t in self.tasks]

    def sense(self, A: np.ndarray) -> dict:
        lanes = np.flatnonzero(A).tolist()
        tasks = self.tasks
        self.physics.cast_rays([e for e in lanes if tasks[e].sensor.due(tasks[e].t_now)])
        return {e: tasks[e].observation(tasks[e].physics) for e in lanes}

    def act(self, obs: dict, A: np.ndarray) -> dict:
        return {e: self.robots[e].act(o) for e, o in obs.items()}

    def actuate(self, acts: dict, A: np.ndarray) -> np.ndarray:
        A = A.copy()
        for e, a in acts.items():
            self.tasks[e].actuate(a, self.tasks[e].physics)
            if a.stop:
                self.reason[e], A[e] = a.stop, False
        return A

    def before_physics(self, A: np.ndarray) -> None:
        for e in np.flatnonzero(A).tolist():
            self.tasks[e].before_physics(self.tasks[e].physics)

    def after_step(self, A: np.ndarray) -> None:
        for e in np.flatnonzero(A).tolist():
            task = self.tasks[e]
            why = task.after_step(task.physics)
            if why is None and task.k >= task.n_steps:
                why = "duration"
            self.reason[e] = why

    def running(self) -> np.ndarray:
        return np.array([r is None for r in self.reason])

    def stop_all(self, why: str) -> None:
        self.reason = [why if r is None else r for r in self.reason]

    def results(self) -> list[LaneResult]:
        out = []
        for task, robot, why in zip(self.tasks, self.robots, self.reason):
            report = robot.report() if hasattr(robot, "report") else dict(EMPTY_REPORT)
            rec = task.finish(why, report)
            out.append(LaneResult(task.sc, task.seed, rec.summary(),
                                  tuple(float(v) for v in rec.traj[-1, 1:4]), task.k,
                                  record=rec))
        return out


def _one(values: set, what: str):
    if len(values) != 1:
        raise BeaconbotError(f"the batch needs lanes with the same {what}, got {sorted(values)}")
    return values.pop()


class BatchEpisode:
    """N episodes stepped together (see the module docstring). scenarios: one per lane
    (each with its own seed unless `seeds` are given); engine: "auto" (the twins where
    every lane fits them), "lanes" (PerLane) or "twins"; nthread: the Batch's threads
    (0: all CPUs); record_trajectory, record_ctrl: the twins keep every lane's trajectory
    rows and voltages (PerLane keeps whole records)."""

    def __init__(self, scenarios, *, seeds=None, scene=None, nthread: int = 0,
                 filters=None, autopilot=None, engine: str = "auto",
                 record_trajectory: bool = False, record_ctrl: bool = False):
        if not scenarios:
            raise BeaconbotError("the batch needs at least one episode")
        if engine not in ENGINES:
            raise BeaconbotError(f"batch engine: one of {', '.join(ENGINES)}, got {engine!r}")
        self._wall0 = time.perf_counter()
        seeds = [sc.seed for sc in scenarios] if seeds is None else [int(s) for s in seeds]
        from beaconbot.episode.twins import BeaconTwins
        if engine == "twins" or (engine == "auto" and autopilot is None
                                 and BeaconTwins.fits(scenarios)):
            BeaconTwins.check(scenarios)
            engine = "twins"
        else:
            engine = "lanes"
        self.physics = BatchPhysics(scenarios, scene, nthread=nthread)
        if engine == "lanes":
            self.lanes = PerLane(scenarios, self.physics, seeds, filters=filters,
                                 autopilot=autopilot)
        else:
            self.lanes = BeaconTwins(scenarios, self.physics, seeds,
                                     record_trajectory=record_trajectory,
                                     record_ctrl=record_ctrl)
        self.engine, self.nsub = engine, self.lanes.nsub
        self.active = self.lanes.running()
        self.physics_steps = 0

    def step(self) -> bool:
        """One control step of every running lane; False once none runs."""
        A = self.active
        obs = self.lanes.sense(A)
        act = self.lanes.act(obs, A)
        A = self.lanes.actuate(act, A)
        self.lanes.before_physics(A)
        self.physics.step(A, self.nsub)
        self.physics_steps += int(A.sum()) * self.nsub
        self.lanes.after_step(A)
        self.active = self.lanes.running()
        return bool(self.active.any())

    def run(self, *, progress=None, stop_flag=None) -> list[LaneResult]:
        """Step until every lane has ended; progress: callable(step, lanes running), about
        every 100 control steps; stop_flag: callable() -> bool, True stops every lane
        ("interrupted")."""
        k = 0
        while self.active.any() and self.step():
            k += 1
            if progress is not None and k % 100 == 0:
                progress(k, int(self.active.sum()))
            if stop_flag is not None and stop_flag():
                self.lanes.stop_all("interrupted")
                break
        self.wall_s = time.perf_counter() - self._wall0
        return self.lanes.results()


def run_batch(scenarios, **kw) -> list[LaneResult]:
    """Every scenario as a lane of one `BatchEpisode`, run to the end (see there)."""
    return BatchEpisode(scenarios, **kw).run()


__all__ = ["BatchEpisode", "PerLane", "LaneResult", "run_batch", "ENGINES"]
