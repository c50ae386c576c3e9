"""The racing autopilot: `Racer.act(observation) -> action`, at the robot's limits.

Each control step, from what the robot senses:

    odometry   encoders -> the step's arc, dead reckoning (as the paper's autopilot)
    estimator  bearings -> beacon estimates (the filter bank with identities, the tracker
               and its binding without), turned into the odometry frame (`Seen`)
    course     the task's goals and the robot's beliefs (touched, passed, the stage)
    plan       at each camera frame, or when a goal is done: the fastest path from here
               through the next HORIZON goals it knows (`raceline.course.solve`, warm
               started from the last plan), within `PLAN` of the robot's limits, each
               post kept MARGIN + K_SIGMA sigma from the swept hull (margins shrink as
               the estimates firm up)
    follow     the path and its speed profile -> (v, omega); a touch no faster than
               `raceline.legs.touch_speed` over the range the estimate may be off by
               (`_touch_cap`); no known target: `look`
    drive      (v, omega) within the limits -> wheel-speed references -> volts, with the
               commanded acceleration's torque fed forward (`wheels.RacingWheels`)
    watchdog   a wheel that does not turn under drive: give up

Tasks without a racing course (`config.names.TaskEntry.race`: estimate, map, moving
beacon) are driven by the paper's autopilot (`Racer.build` returns it).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from beaconbot.config.arena import CONTACT_DISTANCE
from beaconbot.config.names import TASKS, resolve
from beaconbot.geometry import CameraGeometry
from beaconbot.onboard.autopilot import Autopilot
from beaconbot.onboard.control.watchdog import StuckWatch
from beaconbot.onboard.odometry import Odometry
from beaconbot.onboard.racing.course import DARK_RANGE, Goal, Seen
from beaconbot.onboard.racing.follow import Drive, Follower
from beaconbot.onboard.racing.look import CREEP, KEEP_ROOM, Look
from beaconbot.onboard.racing.wheels import RacingWheels
from beaconbot.raceline.course import Course, solve
from beaconbot.raceline.legs import front_reach, gate_leg, loop_leg, touch_leg, touch_speed
from beaconbot.sensors.observation import Action, Telemetry

#: fractions of the robot's limits the plans keep (the rest is the loop's to correct with)
PLAN = dict(v_top=0.97, a_acc=0.85, a_brk=0.65, a_lat=0.85, alpha_spin=0.7, omega_spin=0.9)
#: m: clearance every post keeps from the hull beyond the judges' contact distance, plus
#: K_SIGMA times its estimate's standard deviation, at most SIGMA_MARGIN_MAX
MARGIN, K_SIGMA, SIGMA_MARGIN_MAX = 0.03, 2.5, 0.15
#: goals planned through at once
HORIZON = 3
#: m/s below which a plan may start with a turn in place
SPIN_BELOW = 0.15
#: m: a touch is probed for (straight on at the touch speed) only where the range is
#: known this well; a poorer range is firmed up on the way (`_parallax`)
PROBE_SIGMA = 0.15
#: m: how far the robot drives for a new view after a whole turn without its goal,
#: and the gap ahead of its front within which a post makes it back off first
SEE_STEP, SEE_CLEAR = 0.6, 0.15
#: the touch speed holds from K_CAP standard deviations of range short of the estimate
K_CAP = 2.0
#: m driven straight on past a last gate or loop believed passed (`Racer._run_out`):
#: several times the few centimetres odometry and the estimates are off by then
RUN_OUT = 0.3
#: the aim beside a beacon whose range is poor: K_PARALLAX sigma, at most PARALLAX_MAX m
K_PARALLAX, PARALLAX_MAX, PARALLAX_ANGLE = 1.0, 0.6, 0.45


def plan_limits(lim):
    """The limits the racer plans with: PLAN of the robot's."""
    return dataclasses.replace(lim, **{k: getattr(lim, k) * f for k, f in PLAN.items()})


class Racer:
    """The racing autopilot (see the module docstring). Build it with `Racer.build`."""

    def __init__(self, scenario, me, estimator, course, *, start=(0.0, 0.0, 0.0)):
        p, cam = me.params, scenario.camera
        self.sc, self.me, self.hull = scenario, me, me.hull
        self.lim = plan_limits(me.limits)
        self.v_touch = touch_speed(me.limits)
        self.odometry = Odometry(p.rho, p.l, me.dt, history=cam.latency_s > 0)
        self.estimator, self.course = estimator, course
        self.follower = Follower(self.lim)
        self.drive = Drive(self.lim, p, me.dt)
        self.wheels = RacingWheels(p, me.control.bandwidth, me.dt)
        self.watchdog = StuckWatch()
        self.half_fov = math.radians(0.5 * cam.fov_deg)
        self.look = Look(self.lim, me.hull, math.radians(cam.fov_deg), cam.rate_hz)
        self.start = tuple(start)
        self.mode = "look"
        self._x0 = None                  # the last plan's variables (a warm start)
        self._goals = None               # the goals the last plan went through
        self._aim = (math.nan,) * 6
        self._left, self._t_plan = math.inf, 0.0    # the last plan's time, and when
        self._look_goal, self._looked = None, 0.0   # the goal looked for, rad turned
        self._heading = 0.0              # rad: the odometry heading at the last step
        self._see_from = None            # where to drive for a new view (`_move_to_see`)
        self._last_goal = None           # the goal ahead before the course was done, while
        #                                  a run-out past it may still come (`_run_out`)
        self._done_at = None             # (x, y) where it was believed done (`_run_out`)
        self.plans = 0

    @classmethod
    def build(cls, scenario, me):
        """The racer for `scenario`; the paper's autopilot for a task it does not race."""
        entry = TASKS[scenario.task]
        if entry.race is None:
            return Autopilot.build(scenario, me)
        if me.limits is None:
            raise ValueError("the racer needs the robot's DriveLimits (Self.limits)")
        from beaconbot.onboard.build import tracked_beacons
        from beaconbot.onboard.estimation.bank import FilterBank
        from beaconbot.onboard.build import prior_of
        course = resolve(entry.race)(scenario, me.hull)
        cam, cfg = scenario.camera, me.control
        geom = CameraGeometry(me.camera_d, cam.fov_deg)
        if cam.identities:
            est = FilterBank(len(scenario.beacons),
                             tuple(dict.fromkeys((cfg.filter,) + tuple(me.filters))), geom,
                             cam.filter_sigma, prior=prior_of(scenario),
                             robust=cam.outlier_probability > 0 or cam.clutter_rate > 0,
                             with_cov=True, aside=me.aside)
        else:
            est = tracked_beacons(scenario, me, geom, None)
        racer = cls(scenario, me, est, course, start=scenario.robot.start)
        if not cam.identities:
            # the tracker confirms a track in M of N frames: the look turn slows to
            # keep a beacon in view that long
            from beaconbot.onboard.build import search_omega
            racer.look.omega = min(racer.look.omega,
                                   search_omega(est.tracker, geom, cam.rate_hz))
        return racer

    def reset(self, wheel_angles) -> None:
        self.odometry.reset(wheel_angles)

    # ---- one control step
    def act(self, obs) -> Action:
        odo = self.odometry
        odo.step(obs.wheel_angles)
        rows = self.estimator.update(obs, odo)
        est = self.estimator.estimates(obs.t, odo, self.course, bool(obs.bearings))
        self.estimator.after_plan(self.course, est)
        pose = odo.pose
        seen = self._seen(est, pose)
        self.course.update(obs.t, seen, pose)
        p = self.me.params
        v_now = 0.5 * p.rho * (obs.wheel_speeds[0] + obs.wheel_speeds[1])
        goals = self.course.goals()
        if goals:
            self._last_goal, self._done_at = goals[0], None
        if self.course.finished():
            # believed done, yet the judges let the run go on: a gate believed passed
            # by odometry a little short of its line is driven through; a touch
            # believed from the estimate alone: look round (backing off first) for a
            # beacon still lit, which takes the touch back (`RaceCourse._untouch`)
            run_out = self._run_out(seen, pose)
            if run_out is None:
                self.mode = "look"
            v, om = run_out or self._command(seen, pose, v_now)
        else:
            if obs.frames or self.course.changed or self.follower.done:
                self._plan(obs.t, seen, pose, v_now)
            v, om = self._command(seen, pose, v_now)
        self._heading = pose[2]
        w_ref = self.drive(v, om)
        u = self.wheels.drive(w_ref, obs.wheel_speeds, self.drive.a, self.drive.alpha)
        stop = self.watchdog(obs.t, w_ref, obs.wheel_speeds)
        return Action(u, stop, False, Telemetry(self._aim, rows,
                                                (self.drive.v, self.drive.omega), w_ref))

    def _run_out(self, seen: Seen, pose) -> tuple[float, float] | None:
        """(v, omega) straight on at CREEP for RUN_OUT m past where the course was
        believed done, when its last goal was a gate or a loop and no known post is in
        the hull's lane ahead: the pass was judged by odometry, and an estimate a few
        centimetres ahead of the truth left O' short of the line (a snake's robot
        stopped 1.2 cm before the last gate and looked round until the time ran out);
        None otherwise."""
        if self._last_goal is None or self._last_goal.kind == "touch":
            return None
        if self._done_at is None:
            self._done_at = (pose[0], pose[1])
        if (math.hypot(pose[0] - self._done_at[0], pose[1] - self._done_at[1]) >= RUN_OUT
                or self.look.room(pose, seen.pos[seen.known])[0] < KEEP_ROOM):
            self._last_goal = None       # over (not taken up again): the look from here
            return None
        self.mode = "run-out"
        return CREEP, 0.0

    def _seen(self, est, pose) -> Seen:
        """The estimates in the odometry frame, with each one's larger standard
        deviation (the tracker's slots: a fixed 5 cm)."""
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        m = est.mean
        pos = np.stack([x + c * m[:, 0] - s * m[:, 1], y + s * m[:, 0] + c * m[:, 1]], -1)
        r = np.maximum(np.hypot(m[:, 0], m[:, 1]), 1e-6)
        if est.cov is not None:
            sig = np.sqrt(np.maximum(np.linalg.eigvalsh(est.cov)[:, -1], 0.0))
            u = m / r[:, None]
            sig_r = np.sqrt(np.maximum(np.einsum("bi,bij,bj->b", u, est.cov, u), 0.0))
        else:
            sig = sig_r = np.full(len(m), 0.05)
        cx = m[:, 0] + self.me.camera_d
        brg = np.arctan2(m[:, 1], cx)
        view = (cx > 0) & (np.abs(brg) < 0.8 * self.half_fov) & (np.hypot(m[:, 0], m[:, 1]) < DARK_RANGE)
        missed = np.zeros(len(m), int) if est.missed is None else np.asarray(est.missed)
        return Seen(pos, np.asarray(est.known, bool), np.asarray(est.last_seen, float), sig,
                    missed, view & np.asarray(est.known, bool), sig_r)

    # ---- planning
    def _plan(self, t: float, seen: Seen, pose, v_now: float) -> None:
        goals = self.course.goals()
        if (goals and goals[0].kind == "touch" and seen.known[goals[0].beacons[0]]
                and self._at_touch(goals[0].beacons[0], seen, pose)):
            self.mode = "probe"
            return
        legs = []
        for k, g in enumerate(goals[:HORIZON]):
            if not seen.known[list(g.beacons)].all():
                break
            avoid = tuple(i for i in self.course.avoid(k) if seen.known[i])
            legs.append(self._leg(g, seen, avoid, legs, pose))
        if not legs:
            self.mode = "look"
            self._goals = None
            return
        margins = self._margins(seen.sigma)
        course = Course(tuple(pose), legs, seen.pos, margins, v0=max(v_now, 0.0),
                        spin_start=v_now < SPIN_BELOW)
        key = tuple(goals[:len(legs)])
        warm = self._x0 if self._goals == key else None
        plan = None
        if warm is not None:
            plan = solve(course, self.lim, self.hull, x0=warm, steps=(0.1, 0.03), starts=0,
                         repairs=1)
        # a warm start follows its last plan into a local optimum: search afresh when
        # the goals changed, or when the plan got much slower than the last one's rest
        left = self._left - (t - self._t_plan)
        if plan is None or plan.time > 1.2 * left + 0.3 or not plan.feasible:
            fresh = solve(course, self.lim, self.hull, steps=(0.3, 0.1, 0.03), starts=2,
                          repairs=1)
            if plan is None or (fresh.feasible, -fresh.time) > (plan.feasible, -plan.time):
                plan = fresh
        if plan.clearance < -0.5 * MARGIN:
            # the clearance check on the planned path (the hull footprint swept along
            # it): a plan that eats more than half the buffer beyond the contact
            # distance is repaired further before it is driven
            fixed = solve(course, self.lim, self.hull, x0=plan.x, steps=(0.03, 0.01),
                          starts=0, repairs=4)
            if fixed.clearance > plan.clearance:
                plan = fixed
        self._left, self._t_plan = plan.time, t
        self.plans += 1
        self._x0, self._goals = plan.x, key
        self.follower.set(plan.path, plan.profile)
        self.mode = "follow"

    def _at_touch(self, i: int, seen: Seen, pose) -> bool:
        """O' is where the touch should be (within the estimate's range uncertainty): from
        here the robot probes straight on at the touch speed."""
        d = math.hypot(seen.pos[i, 0] - pose[0], seen.pos[i, 1] - pose[1])
        sr = seen.sigma_range[i]
        return sr < PROBE_SIGMA and d <= front_reach(self.hull, 0.0) + 0.05 + 2.0 * sr

    @staticmethod
    def _margins(sigma):
        """m: each post's clearance from the hull: the contact distance, MARGIN, and
        K_SIGMA of its estimate's uncertainty up to SIGMA_MARGIN_MAX (a post known only
        by its bearing is kept clear as it firms up, not at its whole prior)."""
        return CONTACT_DISTANCE + MARGIN + np.minimum(K_SIGMA * sigma, SIGMA_MARGIN_MAX)

    def _leg(self, g: Goal, seen: Seen, avoid, legs, pose):
        pos = seen.pos
        if g.kind == "touch":
            at = pos[g.beacons[0]]
            if not legs:
                at = self._parallax(g.beacons[0], seen, pose)
            return touch_leg(at, self.hull, self.lim, avoid, gap=0.0,
                             offset=0.5 * self.hull.half_width)
        if g.kind == "gate":
            a, b = pos[g.beacons[0]], pos[g.beacons[1]]
            sense = getattr(self.course, "sense", None)
            came = pose[:2] if not legs else legs[-1].goal.guess()
            leg = gate_leg(a, b, self.hull, came, avoid, sense=sense,
                           margin=CONTACT_DISTANCE + MARGIN)
            if hasattr(self.course, "sense") and self.course.sense is None:
                self.course.sense = leg.goal.normal
            return leg
        post, other = pos[g.beacons[0]], pos[g.beacons[1]]
        return loop_leg(post, other, self.hull, self.course.sense, avoid,
                        margin=CONTACT_DISTANCE + MARGIN)

    def _parallax(self, i: int, seen: Seen, pose) -> np.ndarray:
        """Where to aim for beacon i: its estimate, put aside across the line of sight by
        K_PARALLAX times its range's standard deviation (at most PARALLAX_MAX m, or
        PARALLAX_ANGLE times its range) on the
        side the robot heads to -- driving at a beacon shows no parallax, so while its
        range is poor the path passes beside it and bends in as the range firms up."""
        p = seen.pos[i]
        dx, dy = p[0] - pose[0], p[1] - pose[1]
        r = math.hypot(dx, dy)
        off = min(PARALLAX_MAX, K_PARALLAX * seen.sigma_range[i], PARALLAX_ANGLE * r)
        if r < 0.5 or off < 0.01:
            return p
        side = math.copysign(1.0, dx * math.sin(pose[2]) - dy * math.cos(pose[2]) or 1.0)
        return np.array([p[0] - side * off * dy / r, p[1] + side * off * dx / r])

    # ---- following
    def _command(self, seen: Seen, pose, v_now: float) -> tuple[float, float]:
        if self.mode != "look":
            self.look.forget()          # the next look starts with no creep under way
        if self.mode == "probe":
            goals = self.course.goals()
            if goals and goals[0].kind == "touch":
                p = seen.pos[goals[0].beacons[0]]
                err = math.remainder(math.atan2(p[1] - pose[1], p[0] - pose[0]) - pose[2],
                                     2 * math.pi)
                if abs(err) < 1.2:
                    return self.v_touch, 4.0 * err
            self.mode = "look"
        if self.mode == "look":
            goals = self.course.goals()
            idx = [i for i in range(len(seen.known)) if seen.known[i]]
            posts = seen.pos[idx]
            # a touched beacon may be brushed, but not swept by the rear: the contact
            # distance only (MARGIN and the uncertainty would push the robot off far)
            margins = np.array([CONTACT_DISTANCE if i in self.course.touched
                                else self._margins(seen.sigma[i]) for i in idx])
            g = goals[0] if goals else None
            side = self._look_side(g, seen, pose)
            self._aim = (math.nan,) * 6
            moved = self._move_to_see(g, seen, pose, posts)
            if moved is not None:
                return moved
            v, om = self.look(pose, posts, margins, side)
            # the turn the robot made, not the one commanded: a turn broken off for a
            # back-off has not looked as far as its command says
            self._looked += abs(math.remainder(pose[2] - self._heading, 2 * math.pi))
            return v, om
        v, om = self.follower(pose, v_now, self.drive.omega)
        return min(v, self._touch_cap(seen, pose)), om

    def _touch_cap(self, seen: Seen, pose) -> float:
        """m/s: no faster than braking (at the planned a_brk) to the touch speed by the
        nearest the post may be: its estimate less twice its uncertainty."""
        goals = self.course.goals()
        if not goals or goals[0].kind != "touch":
            return math.inf
        i = goals[0].beacons[0]
        d = math.hypot(seen.pos[i, 0] - pose[0], seen.pos[i, 1] - pose[1])
        gap = d - front_reach(self.hull, 0.0) - K_CAP * seen.sigma_range[i]
        return math.sqrt(self.v_touch ** 2 + 2.0 * self.lim.a_brk * max(gap, 0.0))

    def _look_side(self, g: Goal | None, seen: Seen, pose) -> float:
        """+1 to look left, -1 right: past a gate's known post, else the last side --
        chosen once per goal (turning back each time the post crosses the heading
        would only rock the robot on the spot)."""
        if g != self._look_goal:
            self._look_goal, self._looked = g, 0.0
            known = [] if g is None else [i for i in g.beacons if seen.known[i]]
            if known:
                q = seen.pos[known[0]]
                brg = math.atan2(q[1] - pose[1], q[0] - pose[0]) - pose[2]
                self.look.side = math.copysign(1.0, math.remainder(brg, 2 * math.pi))
        return self.look.side

    def _move_to_see(self, g: Goal | None, seen: Seen, pose, posts):
        """(v, omega) after a whole turn round without the goal found: the rest of it
        is hidden (behind another post, say), so drive on slowly for a new point of
        view -- beside the goal's known post, or sideways off the nearest post (a beacon
        just touched hides what lies beyond it) -- and turn again once there; None to
        turn."""
        if self._looked < 2.0 * math.pi:
            return None
        x, y, th = pose
        if self._see_from is None:
            known = [] if g is None else [i for i in g.beacons if seen.known[i]]
            near = (np.hypot(posts[:, 0] - x, posts[:, 1] - y) if len(posts)
                    else np.zeros(0))
            if known:
                q = seen.pos[known[0]]
                dx, dy = q[0] - x, q[1] - y
                r = max(math.hypot(dx, dy), 1e-6)
                step = min(SEE_STEP, 0.5 * r)
                self._see_from = (x + step * (dx - 0.5 * dy) / r, y + step * (dy + 0.5 * dx) / r)
            elif len(near) and near.min() < 1.5:
                q = posts[int(np.argmin(near))]
                dx, dy = q[0] - x, q[1] - y
                r = max(math.hypot(dx, dy), 1e-6)
                self._see_from = (x - SEE_STEP * dy / r, y + SEE_STEP * dx / r)
            else:
                self._see_from = (x + SEE_STEP * math.cos(th), y + SEE_STEP * math.sin(th))
        tx, ty = self._see_from
        if math.hypot(tx - x, ty - y) < 0.05:
            self._see_from, self._looked = None, 0.0
            return None
        if len(posts):
            # a post just ahead of the front: back off it first
            c, s = math.cos(th), math.sin(th)
            bx = c * (posts[:, 0] - x) + s * (posts[:, 1] - y)
            by = -s * (posts[:, 0] - x) + c * (posts[:, 1] - y)
            ahead = (bx > 0) & (bx < self.hull.x_max + SEE_CLEAR) & (
                np.abs(by) < self.hull.half_width + 0.05)
            if ahead.any():
                return -CREEP, 0.0
        err = math.remainder(math.atan2(ty - y, tx - x) - th, 2 * math.pi)
        return CREEP * max(math.cos(err), 0.0), 3.0 * err

    def report(self) -> dict:
        out = self.estimator.report()
        out["racer"] = {"plans": self.plans, "touched": sorted(int(i) for i in self.course.touched)}
        return out


__all__ = ["Racer", "plan_limits", "PLAN", "MARGIN", "K_SIGMA", "HORIZON"]
