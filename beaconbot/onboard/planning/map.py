"""The map planner (task `map`): look around, then drive past each landmark that is not
yet certain, sideways to it for parallax, until every landmark found is certain and a
look-around finds no new one; it then declares the map done (`map_done`).

It drives on the map estimator's landmarks (`onboard.tracking.mapper.MapBuilder`: every
confirmed landmark in the body frame with its covariance and whether it is certain) and
never touches a post: every command goes through `clearance.Clearance`, which keeps the
hull clear of every landmark -- certain or suspected, along the extent of its uncertainty.

- Look-around: a turn in place (LOOK_PSI, the steering law's k psi rad/s) for a full turn;
  with anonymous bearings slower (the tracker confirms a lamp after several frames in
  view; `onboard.build` caps the rate as for the search of the anonymous heap).
- Pass: the nearest uncertain landmark (path plus turn) is passed at PASS_OFFSET to the
  side nearer the robot's line: the camera's sideways motion is the parallax that fixes
  its range. A landmark passed PASSES times, or pursued TARGET_S, without becoming certain
  is given up (a ghost of two lamps' crossing bearings, or clutter: not a lamp); a pass
  whose point comes no nearer (PROGRESS in STALL_S: the clearance keeps the robot off it)
  counts as one; the next pass of the same landmark goes by its other side. After a
  pass of a landmark still uncertain the robot turns on the spot to face it (FACE_S at
  most): beside it, it was out of the field of view, and its bearings from the new place
  are the parallax that fixes it.
- With anonymous bearings the speed is capped at ANON_V (the tracker's association needs
  its predicted bearings to stay within their gates from frame to frame; 0.5 m/s
  completed the most maps on arenas 0-19, confirmed on 100-139, docs/estimation.md);
  the robot looks around only when nothing is left to map (`look_every`: a look with a 60 deg
  field of view takes about 20 s), gives up on a landmark for a round, not for good
  (`_retry`, ROUNDS: its first passes were cut short), keeps the side of a pass for the
  whole pass (`_side`), and keeps clear of an uncertain landmark's extent only out to
  ANON_SPREAD (the many long ellipses of fresh tracks walled the robot in). When a look
  finds nothing new the map is surveyed (`surveyed`: the map builder keeps what it holds
  then, `MapBuilder._final`), and the robot verifies it before calling it done: it drives
  to the vantage point (`Estimates.vantage`: inside the map, farthest from its trail) and
  looks around there, VANTAGES times (a ghost is refuted from elsewhere, a lamp missed
  from one place is found from another). With identities the explorer is as it was
  measured (seeds 0-199, every map complete).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from beaconbot.config.schema import ControlConfig
from beaconbot.onboard.belief import Estimates
from beaconbot.onboard.planning.base import Planner
from beaconbot.onboard.planning.clearance import Clearance


@dataclass
class MapPlanner(Planner):
    NEEDS_COV = True
    MAKES_MAP = True
    _mapping: dict = field(default_factory=dict)
    _clear: Clearance | None = None
    #: the map would have been done (a look found nothing new): the survey is taken, what
    #: follows verifies it (anonymous bearings)
    surveyed: bool = False

    LOOK_PSI = 0.5         # rad: turn-in-place command of a look-around (k psi = 1.5 rad/s)
    LOOK_MARGIN = 0.4      # s beyond a full turn
    LOOK_EVERY = 20.0      # s between look-arounds while surveying
    PASS_OFFSET = 0.6      # m: pass a landmark at this lateral distance
    PASSED = 0.3           # m: the pass point is reached
    PASSES = 3             # passes of one landmark before it is given up
    TARGET_S = 25.0        # s of pursuing one landmark before it is given up ...
    ROUNDS = 3             # ... for a round: the rounds of passes a landmark may take
    ANON_V = 0.5           # m/s: the cruise speed with anonymous bearings
    ANON_SPREAD = 0.3      # m: the clearance's SPREAD_MAX with anonymous bearings
    PROGRESS = 0.05        # m the pass point must come nearer ...
    STALL_S = 5.0          # s ... within this time, or the pass counts as done
    FACE_S = 2.0           # s: after a pass, the most spent turning to face the landmark
    VANTAGES = 2           # look-arounds from vantage points before the map is done (anonymous)

    def _goal_step(self, t: float, est: Estimates):
        return self._map(t, est)

    @property
    def clear(self) -> Clearance:
        if self._clear is None:
            cfg = ControlConfig(**self.scenario.control)
            self._clear = Clearance(self.hull, self.v_cruise, cfg.k_psi, cfg.omega_max,
                                    math.radians(cfg.turn_in_place_deg),
                                    spread_max=self.ANON_SPREAD if self.anonymous else None)
            self._k_psi = cfg.k_psi
        return self._clear

    @property
    def anonymous(self) -> bool:
        """The camera gives no identities: the anonymous explorer's settings apply."""
        return not self.scenario.camera.identities

    @property
    def look_every(self) -> float:
        """s between look-arounds while surveying: with anonymous bearings a look is slow
        (a full turn of about 20 s with a 60 deg field of view) and the map is built on
        the way, so the robot looks again only when nothing is left to map."""
        return math.inf if self.anonymous else self.LOOK_EVERY

    @property
    def speed(self) -> float:
        """m/s the explorer cruises at."""
        return min(self.v_cruise, self.ANON_V) if self.anonymous else self.v_cruise

    def _map(self, t: float, est: Estimates):
        st = self._mapping
        ids = np.arange(len(est.known)) if est.ids is None else np.asarray(est.ids)
        n_known = len(ids)
        if t < st.get("look_until", -1.0):
            return self._safe(self.LOOK_PSI, 0.0, est)
        if "look_from" in st:                      # a look-around just ended
            st["new_in_look"] = bool(set(ids.tolist()) - st.pop("look_from"))
        if "looked_at" not in st or t - st["looked_at"] > self.look_every:
            return self._look(t, ids, est)
        cand = self._candidates(t, est, ids)
        if not cand and self.anonymous:
            cand = self._retry(t, est, ids)
        face = self._face(t, cand, est, ids)
        if face is not None:
            return face
        if not cand:
            if n_known and st.get("new_in_look") is False:
                self.surveyed = True
                go = self._vantage(t, ids, est) if self.anonymous else None
                if go is not None:
                    return go
                self.map_done = True             # a look found nothing new: all mapped
                return None, 0.0
            return self._look(t, ids, est)       # look once more before calling it done
        i = self._target(t, cand, est, ids)
        px, py = float(est.mean[i][0]), float(est.mean[i][1])
        r = max(math.hypot(px, py), 1e-9)
        side = self._side(int(ids[i]), py)
        wx = px + side * self.PASS_OFFSET * (-py / r)
        wy = py + side * self.PASS_OFFSET * (px / r)
        self.plan = (1, wx, wy, math.nan, math.nan)
        if math.hypot(wx, wy) < self.PASSED or self._stalled(t, math.hypot(wx, wy)):
            st["passes"][int(ids[i])] = st["passes"].get(int(ids[i]), 0) + 1
            st["target"] = None                  # passed it: the next one (or it again)
            st["face"] = (int(ids[i]), t + self.FACE_S)
        return self._safe(math.atan2(wy, wx), self.speed / self.v_cruise, est)

    def _vantage(self, t: float, ids, est: Estimates):
        """Before the map is called done, with anonymous bearings: drive to the vantage
        point (`Estimates.vantage`: inside the map, away from the robot's trail) and look
        around there, VANTAGES times at most (a ghost fitted from one place is refuted
        from another; a lamp hidden or lost from here is found). A vantage reached (its
        number moved on) or stalled on (the clearance keeps the robot off it) is looked
        from; None: no vantage left, the map is done."""
        st = self._mapping
        going = st.get("vantage")
        if going is not None and est.vantage_no != going:
            return self._at_vantage(t, ids, est)
        if (est.vantage is None or st.get("vantages", 0) >= self.VANTAGES
                or est.vantage_no in st.setdefault("vantage_stalled", set())):
            return None
        wx, wy = (float(v) for v in est.vantage)
        st["vantage"] = est.vantage_no
        if self._stalled(t, math.hypot(wx, wy), of=("vantage", est.vantage_no)):
            st["vantage_stalled"].add(est.vantage_no)
            return self._at_vantage(t, ids, est)
        self.plan = (1, wx, wy, math.nan, math.nan)
        return self._safe(math.atan2(wy, wx), self.speed / self.v_cruise, est)

    def _at_vantage(self, t: float, ids, est: Estimates):
        st = self._mapping
        st.pop("vantage")
        st["vantages"] = st.get("vantages", 0) + 1
        return self._look(t, ids, est)

    def _side(self, lid: int, py: float) -> float:
        """The side (+1 left of the line to it, -1 right) a pass of landmark lid takes:
        chosen when the pass starts, between the robot's line and the landmark, the next
        pass of the same landmark on its other side (a stalled pass was blocked on this
        one). With anonymous bearings it is kept for the whole pass (chosen afresh each
        step, it flipped whenever the landmark came dead ahead, and the robot dithered
        in front of it); with identities it is chosen afresh, as the explorer was
        measured."""
        st = self._mapping
        passes = st["passes"].get(lid, 0)
        if not self.anonymous or st.get("side_of") != (lid, passes):
            side = -1.0 if py >= 0 else 1.0
            st["side"] = -side if passes % 2 else side
            st["side_of"] = (lid, passes)
        return st["side"]

    def _face(self, t: float, cand, est: Estimates, ids):
        """Just after a pass of a landmark still uncertain: turn on the spot to face it
        (for FACE_S at most). Passing beside a landmark takes it out of the field of view
        before its range is fixed; its bearings from the pass point are the parallax."""
        face = self._mapping.get("face")
        if face is None:
            return None
        rows = [i for i in cand if int(ids[i]) == face[0]]
        if t >= face[1] or not rows:
            self._mapping.pop("face")
            return None
        p = est.mean[rows[0]]
        return self._safe(math.atan2(float(p[1]), float(p[0])), 0.0, est)

    def _candidates(self, t: float, est: Estimates, ids) -> list[int]:
        """Rows of the landmarks still to map: not certain, not given up."""
        st = self._mapping
        st.setdefault("passes", {})
        st.setdefault("pursued", {})
        given_up = st.setdefault("given_up", set())
        certain = est.certain if est.certain is not None else self._good(est)
        out = []
        for i in np.flatnonzero(est.known & ~certain):
            lid = int(ids[i])
            if lid in given_up:
                continue
            if st["passes"].get(lid, 0) >= self.PASSES or st["pursued"].get(lid, 0.0) > self.TARGET_S:
                given_up.add(lid)
                continue
            out.append(int(i))
        return out

    def _retry(self, t: float, est: Estimates, ids) -> list[int]:
        """Nothing left but landmarks given up: another round of passes for those still
        seen and not yet certain (a lamp whose first passes were cut short: the map is
        only done when every landmark found is certain), ROUNDS rounds at most each."""
        st = self._mapping
        rounds = st.setdefault("rounds", {})
        again = [lid for lid in st["given_up"] if rounds.get(lid, 0) < self.ROUNDS - 1]
        if not again:
            return []
        for lid in again:
            rounds[lid] = rounds.get(lid, 0) + 1
            st["given_up"].discard(lid)
            st["passes"].pop(lid, None)
            st["pursued"].pop(lid, None)
        return self._candidates(t, est, ids)

    @staticmethod
    def _good(est: Estimates) -> np.ndarray:
        """Without the map estimator's verdict: sqrt(trace P) within 4 cm."""
        if est.cov is None:
            return np.zeros(len(est.known), bool)
        return np.sqrt(np.maximum(np.trace(est.cov, axis1=-2, axis2=-1), 0.0)) < 0.04

    def _target(self, t: float, cand, est: Estimates, ids) -> int:
        """The row to pass now: the current target while it is a candidate, else the one
        nearest by path plus turn; its pursuit time is counted."""
        st = self._mapping
        row = {int(ids[i]): i for i in cand}
        lid = st.get("target")
        if lid not in row:
            def cost(i):
                p = est.mean[i]
                return math.hypot(*p) + 0.3 * abs(math.atan2(p[1], p[0]))
            lid = int(ids[min(cand, key=cost)])
            st["target"], st["since"] = lid, t
        st["pursued"][lid] = st["pursued"].get(lid, 0.0) + (t - st.get("last_t", t))
        st["last_t"] = t
        return row[lid]

    def _stalled(self, t: float, dist: float, of=None) -> bool:
        """The pass point (of the target, or of `of`) came no nearer than PROGRESS in
        STALL_S (the clearance keeps the robot off it: another post in the way, or the
        landmark itself a duplicate of one already mapped): count it as a pass."""
        st = self._mapping
        best = st.get("best")
        of = st.get("target") if of is None else of
        if best is None or st.get("best_of") != of or dist < best[0] - self.PROGRESS:
            st["best"], st["best_of"] = (dist, t), of
            return False
        if t - best[1] > self.STALL_S:
            st["best"] = None
            return True
        return False

    def _look(self, t: float, ids, est: Estimates):
        st = self._mapping
        turn = 2 * math.pi / (self._k_rate() * self.LOOK_PSI)
        st["look_until"] = t + turn + self.LOOK_MARGIN
        st["looked_at"] = st["look_until"]       # LOOK_EVERY counts from the look's end
        st["look_from"] = set(ids.tolist())
        st["last_t"] = t
        return self._safe(self.LOOK_PSI, 0.0, est)

    def _k_rate(self) -> float:
        self.clear                                   # noqa: B018 (sets _k_psi)
        return self._k_psi

    def _safe(self, psi: float, scale: float, est: Estimates):
        """The command kept clear of every landmark (`Clearance`)."""
        if not len(est.known):
            return psi, scale
        return self.clear.steer(psi, scale, est.mean[est.known],
                                None if est.cov is None else est.cov[est.known])


__all__ = ["MapPlanner"]
