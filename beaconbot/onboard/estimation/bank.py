"""The filter bank: one filter per beacon and filter name, for bearings with identities.

Every filter of every beacon is propagated by the odometry accumulated since the last
bearing (the exact transition of (25), `onboard.odometry`) when a bearing arrives, and
the bearing's beacon is updated in each named filter -- the beacons of one frame as one
stack of rows (`together.update_together`: one numpy pass per frame, each filter's own
numbers bit for bit). The driving filter
(`[control] filter`) is what the planner sees; the others run for the record. A beacon's
filters start from `prior_from_bearing` at its first bearing.

With outliers or clutter in the camera (`robust`), or `[estimate] gate_nis`, the driving
filter gates bearings on their NIS (chi2(1) 0.999 = GATE_NIS = 10.83) and restarts a track
that rejects GATE_REACQUIRE bearings in a row (GATE_REACQUIRE_YOUNG while it has fewer
than TRACK_MATURE accepted bearings: a track started from an outlier is caught fast).
With camera latency a bearing is applied in the frame the robot had when its frame was
captured (filters moved back, updated, moved forward by the odometry in between -- exact
for the affine, noise-free motion model). A moving beacon has its own constant-velocity
filter in the odometry frame (`moving.MovingBeaconEKF`), whose position and velocity the
planner sees instead.

With an `aside.AsideFilters` the filters other than the driving one run in a worker
process on the same inputs (`_inputs`, `apply`), and `update` returns the driving rows
only (the episode's record joins the others back, and adds their rejected bearings).

`estimates()` hands the planner the driving filters' means moved by the pending odometry
(cached between bearings: the means change only at measurements). Units: m, rad, s; body
frame O'X'Y' (camera at x' = -d).
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.config.names import FILTERS, lookup
from beaconbot.geometry import pose_compose
from beaconbot.onboard.belief import Estimates
from beaconbot.onboard.estimation.core import prior_from_bearing
from beaconbot.onboard.estimation.together import (
    covs_together,
    means_together,
    predict_together,
    update_together,
)

#: chi2(1) quantile 0.999: a bearing whose innovation^2/S exceeds it is an outlier.
GATE_NIS = 10.83
#: this many gated bearings of one beacon in a row: the track is wrong, restart it
#: (GATE_REACQUIRE_YOUNG while the track has fewer than TRACK_MATURE accepted bearings: a
#: track started from an outlier is caught fast).
GATE_REACQUIRE, GATE_REACQUIRE_YOUNG, TRACK_MATURE = 5, 2, 5
#: banks of more beacons than this move the planner's means with numpy (one pass over the
#: arena, not a Python loop; the same products and sums, so the same numbers)
VECTOR_BEYOND = 16


def _waves(bearings) -> list[list]:
    """The bearings with identities (index, bearing), in waves that can be applied at
    once: each beacon at most once per wave, one capture time per wave; a beacon's
    second bearing of the same step (two frames arriving together) in a later wave, so
    each beacon takes its bearings in order."""
    count: dict[int, int] = {}
    waves: dict[tuple, list] = {}
    for k, m in enumerate(bearings):
        if m.beacon < 0:
            continue
        r = count.get(m.beacon, 0)
        count[m.beacon] = r + 1
        waves.setdefault((r, m.t), []).append((k, m))
    return [waves[key] for key in sorted(waves, key=lambda key: key[0])]


class FilterBank:
    """Per-beacon filters for bearings with identities (see the module docstring).

    n_beacons: B; names: the filters to run (registry names or "module:Class"), the
    driving one first; geom: the camera geometry; sigma: bearing noise (rad); prior:
    (range m, sigma_range m, sigma_bearing rad) of a first bearing's prior; gate_nis: the
    scenario's NIS gate for every filter (None: only the driving one, and only when
    `robust`); moving: track moving beacons; with_cov: hand the planner covariances;
    drive: names[0] drives (False: none does -- a bank that only keeps filters for the
    record); aside: an `aside.AsideFilters` to run names[1:] in, in a worker process
    (this bank then runs and returns the driving filter only)."""

    def __init__(self, n_beacons: int, names: tuple[str, ...], geom, sigma: float, *,
                 prior: tuple[float, float, float], gate_nis: float | None = None,
                 robust: bool = False, moving: bool = False, with_cov: bool = False,
                 drive: bool = True, aside=None):
        self.B, self.names = n_beacons, tuple(names)
        self.driving = names[0] if drive else None
        self.geom, self.sigma, self.prior = geom, sigma, prior
        self.gate_nis, self.robust = gate_nis, robust
        self._aside = None
        local = self.names
        if aside is not None and drive and len(self.names) > 1:
            # the filters kept for the record run in the aside's worker, fed the same
            # inputs (`apply`); this bank runs the driving one
            try:
                aside.open(dict(n_beacons=n_beacons, names=self.names[1:], geom=geom,
                                sigma=sigma, prior=prior, gate_nis=gate_nis, robust=robust,
                                drive=False), self.names[1:])
                self._aside, local = aside, self.names[:1]
            except OSError:         # no worker (no process to spare): every filter here
                pass
        self._classes = {n: lookup(FILTERS, n) for n in local}
        self.filters: dict[str, list] = {n: [None] * n_beacons for n in local}
        self.last_seen = np.full(n_beacons, -np.inf)
        self.missed = np.zeros(n_beacons, int)     # frames arrived since the last bearing
        self._gated_run = np.zeros(n_beacons, int)
        self.reacquired: list[tuple[int, float]] = []
        self.moving: dict | None = {} if moving else None   # beacon -> MovingBeaconEKF
        self.with_cov = with_cov
        # driving means at the last update: [(beacon, x, y)], or beyond VECTOR_BEYOND
        # beacons (beacons, x, y) as arrays
        self._means = None
        self.known = np.zeros(n_beacons, bool)

    @property
    def drive(self) -> list:
        """The driving filter of each beacon (None: not seen yet)."""
        return self.filters[self.driving]

    def _new(self, name: str, alpha: float, gate):
        mean, cov = prior_from_bearing(alpha, self.geom, *self.prior)
        return self._classes[name](mean, cov, self.geom, gate_nis=gate)

    # ---- one control step
    def update(self, obs, odo) -> list:
        """Bearings of this step (obs: sensors.observation.Observation) -> estimate rows
        (t, beacon, filter, x, y, p11, p12, p22) of the beacons updated; odo: the robot's
        Odometry (its pending transition is taken when bearings arrive). With an aside
        (the filters kept for the record run in a worker), the driving filter's rows."""
        if obs.frames:
            self.missed += obs.frames
        if not obs.bearings:
            return []
        step = self._inputs(obs, odo)
        odo.take()
        if self._aside is not None:
            self._aside.send(step)
        if self.moving is not None:
            for wave, _ in step[3]:
                for _, m in wave:
                    self._update_moving(obs.t, m, odo)
        return self.apply(*step)

    def _inputs(self, obs, odo) -> tuple:
        """What every filter's update of this step takes, the odometry read out: (t,
        Phi, u, [(wave, T)]) -- the pending transition (Phi, u) and each wave of bearings
        (`_waves`: [(index, bearing)]) with its capture-to-now transition T (latency;
        None when the bearings are of this step or the odometry keeps no history)."""
        Phi, u = odo.pending()
        waves = []
        for wave in _waves(obs.bearings):
            t_cap = wave[0][1].t
            T = (odo.capture_to_now(t_cap) if odo.history and obs.t - t_cap > 1e-9
                 else None)
            waves.append((wave, T))
        return obs.t, Phi, u, waves

    def apply(self, t: float, Phi, u, waves) -> list:
        """Every filter of this bank propagated by (Phi, u) and updated with the waves'
        bearings (`_inputs`); the estimate rows of the beacons updated, by bearing, each
        bearing's rows in the order of the filters' names. The filters of one name never
        read another's, so a bank of some names (the aside's worker) gives those names'
        numbers bit for bit."""
        for fl in self.filters.values():      # every beacon's filter in one pass
            predict_together([f for f in fl if f is not None], Phi, u)
        rows: dict[int, list] = {}
        for wave, T in waves:
            self._update_wave(t, [m for _, m in wave], T)
            rows.update((k, []) for k, _ in wave)
            for name, fl in self.filters.items():      # each filter's estimate after it
                fs = [fl[m.beacon] for _, m in wave]
                mu, P = means_together(fs), covs_together(fs)
                for j, (k, m) in enumerate(wave):
                    rows[k].append((t, m.beacon, name, mu[j, 0], mu[j, 1], P[j, 0, 0],
                                    P[j, 0, 1], P[j, 1, 1]))
        return [r for k in sorted(rows) for r in rows[k]]

    def _update_wave(self, t: float, ms: list, T) -> None:
        """Every named filter of the beacons of bearings ms (each beacon once, one capture
        time; T its capture-to-now transition or None) takes its bearing -- the beacons
        seen before in one stacked update (`update_together`), a beacon seen for the
        first time started from its prior."""
        Tb = None if T is None else (T[0].T, -T[0].T @ T[1])
        for name, fl in self.filters.items():
            driving = name == self.driving
            gate = self.gate_nis if self.gate_nis is not None else (
                GATE_NIS if self.robust and driving else None)
            seen = [m for m in ms if fl[m.beacon] is not None]
            for m in ms:
                if fl[m.beacon] is None:
                    fl[m.beacon] = self._new(name, m.bearing, gate)
                    if T is not None:
                        fl[m.beacon].predict_transition(*T)
                    if driving:
                        self._seen(m.beacon, t)
            if seen:
                ok = self._apply(name, fl, seen, t, T, Tb, gate, driving)
                if driving:
                    for m, good in zip(seen, ok):
                        if good:
                            self._seen(m.beacon, t)

    def _seen(self, i: int, t: float) -> None:
        self.last_seen[i] = t
        self.missed[i] = 0

    def _apply(self, name, fl, ms, t, T, Tb, gate, driving) -> list:
        """Update the filters fl[m.beacon] with their bearings ms (in their capture frame
        with latency); the driving filter restarts a track that keeps rejecting
        bearings. Returns whether each bearing counted."""
        fs = [fl[m.beacon] for m in ms]
        g0 = [f.rejected["gated"] for f in fs]
        if Tb is not None:
            predict_together(fs, *Tb)
        ok = update_together(fs, [m.bearing for m in ms], self.sigma).tolist()
        if T is not None:
            predict_together(fs, *T)
        if driving and gate is not None:
            for k, (m, f) in enumerate(zip(ms, fs)):
                if self._gated(name, fl, m, f, g0[k], t, T, gate):
                    ok[k] = True
        return ok

    def _gated(self, name, fl, m, f, g0: int, t: float, T, gate) -> bool:
        """The driving filter's gated run of beacon m.beacon: True when this bearing
        restarts its track (GATE_REACQUIRE gated bearings in a row, GATE_REACQUIRE_YOUNG
        while the track is young)."""
        i = m.beacon
        self._gated_run[i] = self._gated_run[i] + 1 if f.rejected["gated"] > g0 else 0
        young = f.accepted < TRACK_MATURE
        if self._gated_run[i] < (GATE_REACQUIRE_YOUNG if young else GATE_REACQUIRE):
            return False
        fl[i] = self._new(name, m.bearing, gate)
        fl[i].rejected = dict(f.rejected)
        if T is not None:
            fl[i].predict_transition(*T)
        self._gated_run[i] = 0
        self.reacquired.append((i, t))
        return True

    def _update_moving(self, t: float, m, odo) -> None:
        i, pose = m.beacon, np.array(odo.pose)
        if i not in self.moving:
            rng, sr, sb = self.prior
            # imported here: it is filterpy's EKF, and filterpy imports scipy.stats (1-2 s),
            # which a run without moving beacons does not need
            from beaconbot.onboard.estimation.moving import MovingBeaconEKF
            self.moving[i] = MovingBeaconEKF(m.bearing, pose, self.geom.offset_d, range0=rng,
                                             sigma_range=sr, sigma_bearing=sb)
            self.moving[i].t = t
        else:
            self.moving[i].update(t, m.bearing, self.sigma, pose)

    def estimates(self, t: float, odo, planner, fresh: bool) -> Estimates:
        """What the planner sees at t: the driving means moved by odo's pending
        transition; fresh: bearings arrived this step (the cached means are renewed)."""
        if fresh or self._means is None:
            drv = self.drive
            self.known = np.array([f is not None for f in drv], bool)
            if self.B > VECTOR_BEYOND:    # every driving filter's mean in one pass
                ids = [i for i in range(self.B) if drv[i] is not None]
                m = means_together([drv[i] for i in ids]).reshape(-1, 2)
                self._means = (np.array(ids, int), m[:, 0].copy(), m[:, 1].copy())
            else:
                self._means = [(i, *drv[i].mean[0].tolist()) for i in range(self.B)
                               if drv[i] is not None]
        c, s = math.cos(odo.acc_th), math.sin(odo.acc_th)
        au0, au1 = odo.au0, odo.au1
        if self.B > VECTOR_BEYOND:    # the same arithmetic in numpy, element by element
            idx, mx, my = self._means
            means = np.zeros((self.B, 2))
            means[idx, 0] = c * mx + s * my + au0
            means[idx, 1] = -s * mx + c * my + au1
        else:
            rows_m = [(0.0, 0.0)] * self.B        # unknown beacons: 0
            for i, mx, my in self._means:
                rows_m[i] = (c * mx + s * my + au0, -s * mx + c * my + au1)
            means = np.array(rows_m) if self.B else np.zeros((0, 2))
        self.means = means
        velocity = None
        if self.moving is not None:
            velocity = np.zeros((self.B, 2))
            for i, mf in self.moving.items():
                means[i], velocity[i] = mf.body_state(t, np.array(odo.pose))
        covs = None
        if self.with_cov:      # the explorer needs the uncertainties too
            Phi_p = np.array([[c, s], [-s, c]])
            covs = np.zeros((self.B, 2, 2))
            for i in np.flatnonzero(self.known):
                covs[i] = Phi_p @ self.drive[i].cov[0] @ Phi_p.T
        return Estimates(means, self.known, self.last_seen, velocity, self.missed, covs)

    def after_plan(self, planner, est: Estimates) -> None:
        """Nothing to forget: a beacon's filters live for the whole run."""

    # ---- at the end
    def report(self) -> dict:
        """rejected: bearings every filter of this bank rejected, by reason (an aside's
        filters report through it); reacquired: (beacon, t) of the driving filter's
        restarts."""
        rejected: dict[str, int] = {}
        for fl in self.filters.values():
            for f in fl:
                if f is not None:
                    for r, n in f.rejected.items():
                        rejected[r] = rejected.get(r, 0) + n
        return {"rejected": rejected, "reacquired": list(self.reacquired)}

    def world_map(self, odo, start) -> list:
        """Task map: each beacon's estimate (the driving filter, body frame, moved by the
        pending odometry) placed in the world with the robot's dead-reckoned pose (start
        pose composed with wheel odometry; its drift is not in the covariance): rows
        (beacon, x, y, p11, p12, p22), m and m^2, world frame."""
        px, py, ph = pose_compose(start, np.array(odo.pose))
        c, s = math.cos(odo.acc_th), math.sin(odo.acc_th)
        Phi = np.array([[c, s], [-s, c]])
        acc_u = np.array([odo.au0, odo.au1])
        R = np.array([[math.cos(ph), -math.sin(ph)], [math.sin(ph), math.cos(ph)]])
        rows = []
        for i, f in enumerate(self.drive):
            if f is None:
                continue
            mb = Phi @ f.mean[0] + np.asarray(acc_u, float)
            Pb = Phi @ f.cov[0] @ Phi.T
            mw = np.array([px, py]) + R @ mb
            Pw = R @ Pb @ R.T
            rows.append((i, float(mw[0]), float(mw[1]), float(Pw[0, 0]), float(Pw[0, 1]),
                         float(Pw[1, 1])))
        return rows


class FilterBankN:
    """`FilterBank`'s twin for N episodes (rows) at once: the driving filter only, no
    gating, latency or moving beacons (the scope of the batch engine's twins). One
    N-row filter per beacon; each row is propagated and updated exactly as the scalar
    bank would (only where that episode got a bearing). camera_d (N,) m: each episode's
    camera offset (one geometry per row; the UKF needs them all equal)."""

    def __init__(self, n: int, n_beacons: int, name: str, camera_d: np.ndarray,
                 fov_deg: float, sigma: float, prior: tuple[float, float, float]):
        from beaconbot.geometry import CameraGeometry
        from beaconbot.onboard.estimation.core import polar_cov
        self.N, self.B, self.sigma, self.prior, self.fov = n, n_beacons, sigma, prior, fov_deg
        self.d = np.asarray(camera_d, float)
        self._cls = lookup(FILTERS, name)
        self.geom = CameraGeometry(float(self.d[0]) if np.ptp(self.d) == 0 else self.d, fov_deg)
        pr, psr, psb = prior
        placeholder = np.stack([pr * np.ones(n) - self.d, np.zeros(n)], -1)
        cov = np.broadcast_to(polar_cov(0.0, pr, psr, psb), (n, 2, 2))
        self.bank = [self._cls(placeholder, cov, self.geom) for _ in range(n_beacons)]
        self.known = np.zeros((n, n_beacons), bool)
        self.means = np.zeros((n, n_beacons, 2))      # driving means at the last update
        self.last_seen = np.full((n, n_beacons), -np.inf)
        self.missed = np.zeros((n, n_beacons), int)

    def update(self, t: float, got: dict, frames: np.ndarray, odo) -> None:
        """got: episode -> its bearings this step (sensors.observation.Bearing); frames (N,)
        camera frames that arrived; odo: the OdometryN (taken where bearings arrived)."""
        self.missed += frames[:, None]
        has = np.zeros(self.N, bool)
        has[list(got)] = True
        if not has.any():
            return
        Phi = odo.rotation()
        for bi in range(self.B):
            sel = has & self.known[:, bi]
            if sel.any():
                f = self.bank[bi]
                old = {n: a.copy() for n, a in f.state().items()}
                f.predict_transition(Phi, odo.acc_u)
                f.keep_rows(sel, old)
        odo.take(has)
        # each episode's bearings in its own order (rank r), one beacon bank at a time
        for r in range(max(len(m) for m in got.values())):
            al = np.full((self.N, self.B), np.nan)
            for e, ms in got.items():
                if r < len(ms) and ms[r].beacon >= 0:
                    al[e, ms[r].beacon] = ms[r].bearing
            self._update_rank(t, al)
        for bi in range(self.B):
            sel = has & self.known[:, bi]
            if sel.any():
                self.means[sel, bi] = self.bank[bi].mean[sel]

    def _update_rank(self, t: float, al: np.ndarray) -> None:
        from beaconbot.geometry import CameraGeometry
        from beaconbot.onboard.estimation.core import polar_cov
        here = np.isfinite(al)
        pr, psr, psb = self.prior
        for bi in range(self.B):
            new = here[:, bi] & ~self.known[:, bi]
            upd = here[:, bi] & self.known[:, bi]
            ok = np.zeros(self.N, bool)
            f = self.bank[bi]
            if upd.any():
                ok = f.update(np.where(upd, al[:, bi], 0.0), self.sigma, upd)
            rows = np.flatnonzero(new)
            if len(rows):
                a0, dn = al[rows, bi], self.d[rows]
                m0 = np.stack([pr * np.cos(a0) - dn, pr * np.sin(a0)], -1)
                gn = CameraGeometry(dn if np.ndim(self.geom.offset_d) else self.geom.offset_d,
                                    self.fov)
                f.set_rows(rows, self._cls(m0, polar_cov(a0, pr, psr, psb), gn))
                self.known[rows, bi] = True
                ok = ok | new
            self.last_seen[ok, bi] = t
            self.missed[ok, bi] = 0

    def moved_means(self, odo) -> np.ndarray:
        """(N, B, 2): the driving means moved by the pending odometry (0: unknown)."""
        c, sn = np.cos(odo.acc_th)[:, None], np.sin(odo.acc_th)[:, None]
        m, u = self.means, odo.acc_u
        out = np.empty((self.N, self.B, 2))
        out[..., 0] = c * m[..., 0] + sn * m[..., 1] + u[:, None, 0]
        out[..., 1] = -sn * m[..., 0] + c * m[..., 1] + u[:, None, 1]
        out[~self.known] = 0.0
        return out


__all__ = ["FilterBank", "FilterBankN", "GATE_NIS"]
