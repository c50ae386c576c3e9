"""Building the shipped autopilot's parts for a scenario (`Autopilot.build`).

The robot is built from what it knows: the scenario's course card and its camera's
specification (rate, noise, field of view, detection probability, clutter, latency --
its spec sheet, not the truth), and itself (`autopilot.Self`: parameters and hull from
the MJCF, the camera's offset, the control period). The choices made here:

- the estimator: per-beacon filters with identities (`estimation.bank.FilterBank`; the
  driving filter `[control] filter` first, then the extra names to record), the tracker
  and its binding without (`tracking.estimator.TrackedBeacons`);
- priors of a first bearing: the scenario's `[estimate]` table, else range 2 m, sigma
  1.5 m along the line of sight, 3 deg across;
- the driving filter gates bearings whenever the camera has outliers or clutter;
- with anonymous bearings the robot searches slowly enough that a beacon stays in view
  for the tracker's M-of-N confirmation (about N frames, twice over):
  omega = fov * rate / (2 (N + 2));
- the motion: the scenario's open-loop [motion] (estimate, mode spin), else the steering
  law, with active sensing (`[control] active`, or [motion] mode active) in front of it;
  the watchdog watches the wheels whenever the robot is not running an open-loop motion.
"""

from __future__ import annotations

import math

from beaconbot.config.load import check_anonymous
from beaconbot.config.names import ASSOCIATORS, TASKS, lookup
from beaconbot.geometry import CameraGeometry
from beaconbot.onboard.control.motion import OpenLoopMotion
from beaconbot.onboard.control.steering import Steering
from beaconbot.onboard.control.watchdog import StuckWatch
from beaconbot.onboard.control.wheels import WheelSpeedController
from beaconbot.onboard.estimation.bank import FilterBank
from beaconbot.onboard.odometry import Odometry
from beaconbot.onboard.planning import planner_for

#: the prior of a newly seen beacon without an [estimate] table: range (m), sigma along
#: the line of sight (m), sigma across it (rad)
DEFAULT_PRIOR = (2.0, 1.5, math.radians(3.0))


def prior_of(scenario) -> tuple[float, float, float]:
    e = scenario.estimate
    return DEFAULT_PRIOR if e is None else (e.prior_range, e.prior_sigma_range,
                                            e.prior_sigma_bearing)


def build_parts(scenario, me, *, tracked: bool | None = None, associator=None) -> dict:
    """Keyword arguments of `Autopilot` for `scenario` and the robot `me`. tracked: use the
    anonymous-bearings tracker (default: when the camera gives no identities);
    associator: the tracker's data associator (default `[control] associator`)."""
    cfg, p, cam = me.control, me.params, scenario.camera
    geom = CameraGeometry(me.camera_d, cam.fov_deg)
    planner = planner_for(scenario, me.hull, geom.half_fov, v_cruise=cfg.v_max,
                          camera_d=me.camera_d)
    anonymous = not (cam.identities if tracked is None else not tracked)
    if anonymous and not planner.MAKES_MAP:
        estimator = tracked_beacons(scenario, me, geom, planner, associator)
    else:
        estimator = _bank(scenario, me, geom, planner) if not anonymous else None
        if planner.MAKES_MAP:
            estimator = map_builder(scenario, me, geom, planner, estimator, associator)
    motion = scenario.motion
    open_loop = (OpenLoopMotion(motion, p.l, p.rho)
                 if motion is not None and motion.mode != "active" else None)
    return dict(odometry=Odometry(p.rho, p.l, me.dt, history=cam.latency_s > 0),
                estimator=estimator, planner=planner, steer=Steering(p, cfg, me.dt),
                wheels=WheelSpeedController(p, cfg.bandwidth, me.dt),
                active=_active(scenario, me, geom), open_loop=open_loop,
                watchdog=StuckWatch() if motion is None else None,
                start=scenario.robot.start)


def _bank(scenario, me, geom, planner):
    """The filter bank, for bearings with identities: the driving filter first, then the
    extra ones to record."""
    cfg, cam = me.control, scenario.camera
    return FilterBank(
        len(scenario.beacons), tuple(dict.fromkeys((cfg.filter,) + tuple(me.filters))),
        geom, cam.filter_sigma, prior=prior_of(scenario),
        gate_nis=scenario.estimate.gate_nis if scenario.estimate else None,
        robust=cam.outlier_probability > 0 or cam.clutter_rate > 0,
        moving=TASKS[scenario.task].moving == "required", with_cov=planner.NEEDS_COV,
        aside=me.aside)


def _tracker(scenario, me, geom, planner, associator=None):
    """The anonymous-bearings tracker; the planner's search slowed so that a lamp stays
    in view for the tracker's M-of-N confirmation (planner: the paper's planner; None:
    no such planner)."""
    from beaconbot.onboard.tracking.tracker import Tracker
    check_anonymous(scenario)
    cfg, cam = me.control, scenario.camera
    prior_range, prior_sr, _ = prior_of(scenario)
    tracker = Tracker(geom, cam.filter_sigma,
                      filter=cfg.filter if cfg.filter in Tracker.FILTERS else "mpekf",
                      prior_range=prior_range, prior_sigma_range=prior_sr,
                      p_detect=min(max(cam.detection_probability, 0.05), 0.99),
                      clutter_density=max(cam.clutter_rate, 0.1) / (2 * geom.half_fov),
                      associator=associator or lookup(ASSOCIATORS, cfg.associator)())
    if planner is not None:
        planner.SEARCH_PSI = min(planner.SEARCH_PSI, search_omega(tracker, geom, cam.rate_hz)
                                 / cfg.k_psi)
    return tracker


def tracked_beacons(scenario, me, geom, planner, associator=None):
    """The tracker and its binding, for anonymous bearings; associator: an object with
    the associator's method (default: `[control] associator` from the registry);
    planner: the paper's planner, whose search turn is slowed for the tracker (None: no
    such planner)."""
    from beaconbot.onboard.tracking.binding import TrackerEstimates
    from beaconbot.onboard.tracking.estimator import TrackedBeacons
    tracker = _tracker(scenario, me, geom, planner, associator)
    binder = TrackerEstimates.for_scenario(scenario, camera_d=me.camera_d,
                                           fov_half=geom.half_fov, p_detect=tracker.p_detect)
    return TrackedBeacons(tracker, binder, len(scenario.beacons),
                          identities=scenario.camera.identities)


def map_builder(scenario, me, geom, planner, bank=None, associator=None):
    """The map task's estimator: landmarks in the odometry frame, fitted by the batch
    estimator, fed by the bank's identities or by the tracker (`bank` None: anonymous
    bearings); the look-around slowed as the anonymous search is."""
    from beaconbot.onboard.tracking.landmarks import LandmarkMap, OdometryDrift
    from beaconbot.onboard.tracking.mapper import MapBuilder
    cam = scenario.camera
    lm = LandmarkMap(geom, cam.filter_sigma, prior_of(scenario),
                     drift=OdometryDrift(me.params.l))
    if bank is not None:
        return MapBuilder(lm, bank=bank)
    tracker = _tracker(scenario, me, geom, planner, associator)
    planner.LOOK_PSI = min(planner.LOOK_PSI, planner.SEARCH_PSI)
    return MapBuilder(lm, tracker=tracker)


def search_omega(tracker, geom, rate_hz: float) -> float:
    """rad/s: the fastest turn that keeps a beacon in view for the tracker's M-of-N
    confirmation (about N frames, twice over): fov * rate / (2 (N + 2))."""
    return 2 * geom.half_fov * rate_hz / (2 * (tracker.confirm[1] + 2))


def _active(scenario, me, geom):
    """Active sensing: `[control] active` in the closed loop, or [motion] mode active as
    the whole motion of an estimate run; else None."""
    cfg, motion = me.control, scenario.motion
    whole = motion is not None and motion.mode == "active"
    if not (whole or (cfg.active != "off" and motion is None)):
        return None
    from beaconbot.onboard.active.driver import ActiveDriver
    from beaconbot.onboard.active.planner import Limits
    p = me.params
    return ActiveDriver("look" if whole else cfg.active, cfg.active_weight, geom=geom,
                        sigma=scenario.camera.filter_sigma, camera_rate=scenario.camera.rate_hz,
                        dt=me.dt, wheel_l=p.l, rho=p.rho,
                        limits=Limits(cfg.v_max, cfg.omega_max, cfg.accel_max, cfg.alpha_max))
