"""One episode: the world side, the robot's computer, and the loop that orders their calls.

`Episode.step()` is the whole control step, as dm_control's `Environment.step` is:

    obs = task.observation(physics)     # the world: what the robot senses
    act = autopilot.act(obs)            # the robot: what it does
    task.actuate(act, physics)          # the world: telemetry, faults, ctrl
    if act.stop: the episode ends       # the robot gave up (before any physics)
    task.before_physics(physics)        # faults acting on the physics
    physics.step(nsub)                  # mj_step x (control period / timestep)
    task.after_step(physics)            # instability, beacons, referee, lamps, record

`run_episode` steps one to the end and returns its `EpisodeRecord`; the dm_env
environment (`episode.env.make_env`) drives the same task and physics through dm_control,
and the batch engine (`episode.batch`) the same step over many lanes.
"""

from __future__ import annotations

import time

from beaconbot import workers
from beaconbot.config.names import AUTOPILOTS, lookup
from beaconbot.config.schema import ControlConfig, Scenario
from beaconbot.episode.record import EpisodeRecord
from beaconbot.episode.task import EpisodeTask
from beaconbot.onboard.autopilot import Self
from beaconbot.sim.physics import Physics

#: what a robot without a `report` method reports at the end
EMPTY_REPORT = {"rejected": {}, "reacquired": []}


def recorded_filters(scenario: Scenario) -> tuple[str, ...]:
    """The filters `beaconbot run` records beside the driving one: the scenario's
    [estimate] filters, else the paper's filter, the EKF and the UKF."""
    if scenario.estimate is not None:
        return tuple(scenario.estimate.filters)
    return ("paper", "ekf", "ukf")


#: simulated s from which `beaconbot run` keeps the extra filters in a worker process
#: (`onboard.estimation.aside`; the same files either way): a shorter run is over before
#: the worker's start (a fresh interpreter, about 0.3 s) has paid for itself
ASIDE_FROM_S = 10.0


def filters_aside(sc, filters) -> bool:
    """Whether `beaconbot run` runs the record's extra filters beside the loop: there
    are some beyond the driving one, another CPU to run them on, and the run is long."""
    extra = set(filters) - {ControlConfig(**sc.control).filter}
    return bool(extra) and workers.spare_core() and sc.duration >= ASIDE_FROM_S


def build_autopilot(scenario: Scenario, me: Self, name: str | None = None):
    """The autopilot `name` (default `[control] autopilot`): a registry name
    (config.names.AUTOPILOTS) or a user's class "module:Class", built with its
    `build(scenario, me)` if it has one, else `Class(scenario, me)`."""
    cls = lookup(AUTOPILOTS, name or me.control.autopilot)
    return cls.build(scenario, me) if hasattr(cls, "build") else cls(scenario, me)


def robot_facts(scenario: Scenario, physics, task: EpisodeTask, filters=()) -> Self:
    """What the robot knows of itself, from the compiled model and the task's timing."""
    return Self(physics.params, physics.world.hull, task.camera_d, task.dt, task.cfg,
                tuple(filters or ()), physics.limits, task.aside)


class Episode:
    """One closed-loop episode of `scenario` on MuJoCo (see the module docstring).

    seed: the camera's and faults' streams (default the scenario's); control: the loop's
    settings (default the scenario's [control]); scene: an MJCF scene file (default
    models/scene.xml); filters: extra filter names the robot runs for the record;
    autopilot: an object with `act(observation) -> Action` to drive instead of the
    scenario's (`[control] autopilot`), or a callable (scenario, me: onboard.autopilot.Self)
    that builds one; filters_aside: run the extra filters in a worker process beside the
    loop (`onboard.estimation.aside`: the same record, the closed loop not held up by
    filters that only the record reads)."""

    def __init__(self, scenario: Scenario, *, seed: int | None = None,
                 control: ControlConfig | None = None, scene=None, filters=None,
                 autopilot=None, filters_aside: bool = False):
        self._wall0 = time.perf_counter()
        self.scenario = scenario
        cfg = control or ControlConfig(**scenario.control)
        self.physics = Physics.for_scenario(scenario, scene)
        aside = None
        if filters_aside:
            from beaconbot.onboard.estimation.aside import AsideFilters
            aside = AsideFilters()
        self.task = EpisodeTask(scenario, self.physics, seed=seed, control=cfg, aside=aside)
        self.me = robot_facts(scenario, self.physics, self.task, filters)
        if autopilot is None:
            autopilot = build_autopilot(scenario, self.me)
        elif not hasattr(autopilot, "act"):
            autopilot = autopilot(scenario, self.me)
        self.autopilot = autopilot
        reset = getattr(self.autopilot, "reset", None)
        if reset is not None:
            reset(self.task.encoders())
        #: why the episode ended ("completed", "duration", a stop or instability), None
        #: while it runs
        self.reason: str | None = None

    def step(self) -> bool:
        """One control step; True while the episode runs (`reason` says why it ended)."""
        task, physics = self.task, self.physics
        if self.reason is not None or task.k >= task.n_steps:
            self.reason = self.reason or "duration"
            return False
        obs = task.observation(physics)
        act = self.autopilot.act(obs)
        task.actuate(act, physics)
        if act.stop:
            self.reason = act.stop
            return False
        task.before_physics(physics)
        physics.step(task.nsub)
        why = task.after_step(physics)
        if why is None and task.k >= task.n_steps:
            why = "duration"
        self.reason = why
        return why is None

    def run(self, *, progress=None, stop_flag=None) -> EpisodeRecord:
        """Step to the end (the scenario's duration, completion, or a stop).

        progress: optional callable(t_sim) called about once per simulated second.
        stop_flag: optional callable() -> bool; True stops the run early ("interrupted")."""
        next_progress, task = 1.0, self.task
        while self.step():
            t = task.k * task.dt
            if progress is not None and t >= next_progress:
                progress(t)
                next_progress += 1.0
            if stop_flag is not None and stop_flag():
                self.reason = "interrupted"
                break
        return self.finish()

    def record(self) -> EpisodeRecord:
        """The record of the episode so far (stop reason "running" while it runs)."""
        report = getattr(self.autopilot, "report", None)
        return self.task.finish(self.reason or "running",
                                report() if report is not None else dict(EMPTY_REPORT),
                                wall_time=time.perf_counter() - self._wall0)

    def finish(self) -> EpisodeRecord:
        """The record, with the robot's report and the wall time since construction; the
        episode's resources (the pixel camera's renderer) are released."""
        rec = self.record()
        self.task.close()
        return rec


def run_episode(scenario: Scenario, *, seed: int | None = None,
                control: ControlConfig | None = None, scene=None,
                filters: tuple[str, ...] | None = None, progress=None, stop_flag=None,
                autopilot=None, filters_aside: bool = False) -> EpisodeRecord:
    """Run one closed-loop episode on MuJoCo and return its record.

    filters: estimators to run and record (the driving one, `control.filter`, always runs).
    progress: optional callable(t_sim) called about once per simulated second.
    stop_flag: optional callable() -> bool; True stops the run early ("interrupted").
    autopilot: drive with this object (`act(observation) -> Action`) instead.
    filters_aside: the extra filters in a worker process (`Episode`)."""
    return Episode(scenario, seed=seed, control=control, scene=scene, filters=filters,
                   autopilot=autopilot, filters_aside=filters_aside).run(
        progress=progress, stop_flag=stop_flag)


__all__ = ["Episode", "run_episode", "build_autopilot", "robot_facts", "recorded_filters",
           "filters_aside"]
