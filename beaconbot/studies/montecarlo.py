"""Monte Carlo of an `estimate` scenario: N runs vectorised across runs, statistics per
filter and measurement time against the posterior Cramer-Rao bound.

The robot's motion is integrated kinematically (5) (no physics): the heading has the
closed form phi(t) = phi_0 + (A / f) sin(f t) for omega = A cos(f t) (the Fig. 6 spin),
and between grid points v and the mean omega are held constant, which is exact for v = 0.
The filters predict with the same piecewise-constant (v, omega) at every substep (as the
closed-loop runner does with odometry) and update at each camera frame.

Run i uses seed `seed + i` for its own camera (BearingSensor) and its own prior draw, so
run i reproduces `estimate_episode.run_estimate_scenario(scenario, out, seed + i)`.

The prior: at t = 0 the beacon is known to N(m_0, P_0), with P_0 = sigma_range^2 along the
true line of sight and (r sigma_bearing)^2 across it, and the prior mean drawn per run as
m_0 ~ N(s_0, P_0). Drawing the mean around the truth (rather than fixing it) is what makes
J_0 = P_0^-1 the right start of the Bayesian bound and NEES = 2 the right target at t = 0.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from beaconbot.io.files import atomic_open, atomic_write_text, strict_json
from beaconbot.config.arena import BEACON_RADIUS
from beaconbot.config.schema import Scenario
from beaconbot.crlb import crlb_rmse, posterior_crlb
from beaconbot.errors import BeaconbotError
from beaconbot.geometry import CameraGeometry, world_to_body
from beaconbot.onboard.estimation.core import REJECT_REASONS, polar_cov, transition
from beaconbot.onboard.estimation.filters import make_batch_filter
from beaconbot.sensors.camera import BearingSensor

CSV_COLUMNS = ("t", "filter", "rmse", "bias_x", "bias_y", "nees", "nees_lo", "nees_hi",
               "crlb", "beacon", "nees_runs")


@dataclass(frozen=True)
class KinematicMotion:
    """The robot's motion on a time grid that contains every camera frame time.

    t (S+1,) s; v, omega, dt (S,) piecewise constant per substep; pose (S+1, 3) world
    (x m, y m, heading rad); frame_idx (K,) grid indices of the frame times.
    """

    t: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    dt: np.ndarray
    pose: np.ndarray
    frame_idx: np.ndarray

    @property
    def frame_times(self) -> np.ndarray:
        return self.t[self.frame_idx]


def kinematic_motion(sc: Scenario) -> KinematicMotion:
    """Integrate the scenario's [motion] (mode spin) kinematically on a substep grid.
    (mode active has a motion per run: active.simulate_active.)"""
    if sc.task != "estimate" or sc.motion is None:
        raise BeaconbotError(f"{sc.path}: task: the Monte Carlo needs task = \"estimate\", got {sc.task!r}")
    if sc.motion.mode != "spin":
        raise BeaconbotError(f"{sc.path}: motion.mode: kinematic_motion is for \"spin\"; "
                             f"{sc.motion.mode!r} motion is planned per run (active.simulate_active)")
    period = 1.0 / sc.camera.rate_hz
    n_frames = int(math.floor(sc.duration * sc.camera.rate_hz + 1e-9)) + 1
    n_sub = max(1, int(math.ceil(period / sc.estimate.substep_s - 1e-9)))
    t = np.arange((n_frames - 1) * n_sub + 1) * (period / n_sub)
    frame_idx = np.arange(n_frames) * n_sub
    x0, y0, phi0 = sc.robot.start
    phi = phi0 + sc.motion.heading_change(t)
    dt = np.diff(t)
    omega = np.diff(phi) / dt  # mean omega over each substep: heading exact
    v = np.full_like(dt, sc.motion.v)
    th = omega * dt
    # displacement in the frame at the substep's start (exact for constant v, omega)
    fx = v * dt * np.sinc(th / np.pi)
    fy = v * dt * (th / 2.0) * np.sinc(th / (2.0 * np.pi)) ** 2
    c, s = np.cos(phi[:-1]), np.sin(phi[:-1])
    x = x0 + np.concatenate([[0.0], np.cumsum(c * fx - s * fy)])
    y = y0 + np.concatenate([[0.0], np.cumsum(s * fx + c * fy)])
    return KinematicMotion(t=t, v=v, omega=omega, dt=dt, pose=np.stack([x, y, phi], -1),
                           frame_idx=frame_idx)


def truth_body(sc: Scenario, motion: KinematicMotion) -> np.ndarray:
    """True body-frame beacon positions at the frame times, (K, B, 2) m."""
    world = np.array([b.pos for b in sc.beacons], float)
    return np.stack([world_to_body(world, motion.pose[i]) for i in motion.frame_idx])


def prior_cov(sc: Scenario, s0) -> np.ndarray:
    """P_0 (..., 2, 2) for true initial body positions s0 (..., 2). A beacon whose post
    holds the camera at the start (within BEACON_RADIUS of x' = -offset_d) has no bearing
    and no prior: refused (BeaconbotError), before anything is simulated."""
    g = CameraGeometry(sc.camera.offset_d, sc.camera.fov_deg)
    rng = g.camera_range(s0)
    close = np.flatnonzero(np.atleast_1d(rng) < BEACON_RADIUS)
    if len(close):
        raise BeaconbotError(f"{sc.path}: beacons[{int(close[0])}].pos: the camera "
                             f"(x' = -{sc.camera.offset_d} m) is inside this beacon's post at "
                             "the start, so it has no bearing")
    return polar_cov(g.bearing(s0), rng, sc.estimate.prior_sigma_range,
                     sc.estimate.prior_sigma_bearing)


def run_streams(sc: Scenario, seed: int, s0: np.ndarray, L: np.ndarray | None = None):
    """One run's random sources: its camera (a BearingSensor with its own stream) and its
    prior means (B, 2) drawn around the true initial positions s0 (B, 2); L: the prior
    covariance's Cholesky factor at s0, when the caller has it (the same for every run
    of one motion).
    Stream layout: SeedSequence(seed).spawn(2) -> (camera, prior)."""
    cam_ss, prior_ss = np.random.SeedSequence(seed).spawn(2)
    sensor = BearingSensor(sc.camera, np.random.default_rng(cam_ss))
    if L is None:
        L = np.linalg.cholesky(prior_cov(sc, s0))
    n = np.random.default_rng(prior_ss).standard_normal(np.shape(s0))
    return sensor, s0 + np.einsum("bij,bj->bi", L, n)


def draw_run(sc: Scenario, seed: int, truth: np.ndarray, L: np.ndarray | None = None):
    """One run's random inputs: bearings (K, B) (NaN: none), prior means (B, 2); L as
    for `run_streams`."""
    sensor, m0 = run_streams(sc, seed, truth[0], L)
    meas, _ = sensor.measure_sequence(truth)
    return meas, m0


@dataclass
class MonteCarloResult:
    scenario: Scenario
    seeds: list[int]
    times: np.ndarray  # (K,) frame times, s
    truth: np.ndarray  # (K, B, 2); with per-run motion (active) the mean over runs
    means: dict = field(default_factory=dict)  # filter -> (N, K, B, 2)
    covs: dict = field(default_factory=dict)  # filter -> (N, K, B, 2, 2)
    crlb_cov: np.ndarray | None = None  # (N, K, B, 2, 2)
    rejected: dict = field(default_factory=dict)  # filter -> {reason: count}
    accepted: dict = field(default_factory=dict)
    measured: np.ndarray | None = None  # (N, K, B) bool, a bearing was reported
    elapsed_s: float = 0.0
    truth_runs: np.ndarray | None = None  # (N, K, B, 2) when every run moves differently
    motion: object | None = None  # KinematicMotion (shared) or active.ActiveMotion (per run)

    @property
    def truth_n(self) -> np.ndarray:
        """Truth broadcastable against means: (N or 1, K, B, 2)."""
        return self.truth[None] if self.truth_runs is None else self.truth_runs


def run_montecarlo(sc: Scenario, runs: int, *, seed: int | None = None,
                   filters: tuple[str, ...] | None = None,
                   motion: KinematicMotion | None = None, active=None) -> MonteCarloResult:
    """Run `runs` episodes of an estimate scenario, all filters vectorised across runs.

    motion: a KinematicMotion to use instead of the scenario's [motion] (shared by all
    runs; e.g. a baseline built in code). With `motion.mode = "active"` every run's motion
    comes from the information-seeking planner (active.simulate_active, settings `active`,
    an active.ActiveConfig or None for the defaults) driven by that run's own estimate; the
    listed filters then replay each run's own motion and bearings.
    """
    if runs < 1:
        raise BeaconbotError(f"--runs: must be >= 1, got {runs}")
    t0 = time.perf_counter()
    seed0 = sc.seed if seed is None else seed
    seeds = [seed0 + i for i in range(runs)]
    filters = tuple(filters or sc.estimate.filters)
    sigma = sc.camera.filter_sigma     # a noise-free camera: the filters' (and bound's) floor
    per_run = motion is None and sc.motion is not None and sc.motion.mode == "active"
    motion, truth, truth_runs, meas, m0, P0 = _draw_runs(sc, seeds, motion, active, per_run)
    cam = CameraGeometry(sc.camera.offset_d, sc.camera.fov_deg)
    res = MonteCarloResult(scenario=sc, seeds=seeds, times=motion.frame_times, truth=truth,
                           measured=np.isfinite(meas), truth_runs=truth_runs, motion=motion)
    # transitions per substep: (S, 2, 2) shared by all runs, or (N, S, 2, 2) per run
    phis, us = transition(motion.v, motion.omega, motion.dt)
    if per_run:
        phis, us = np.swapaxes(phis, 0, 1), np.swapaxes(us, 0, 1)  # (S, N, ...)
    for name in filters:
        means, covs, rej, acc = _run_filter(sc, name, motion, meas, m0, P0, cam, phis, us)
        res.means[name], res.covs[name] = means, covs
        res.rejected[name], res.accepted[name] = rej, acc
    res.crlb_cov = _crlb(res, motion, truth, truth_runs, P0, cam, phis, per_run, sigma)
    res.elapsed_s = time.perf_counter() - t0
    return res


def _draw_runs(sc: Scenario, seeds: list[int], motion, active, per_run: bool):
    """The runs' motion, true body-frame beacons (mean over runs (K, B, 2), and per run
    (N, K, B, 2) or None when the motion is shared), bearings (N, K, B) and prior (means
    (N, B, 2), covariance (B, 2, 2)): from the active planner per run, or one motion
    (given, or the scenario's) with each run's own camera stream."""
    if per_run:
        from beaconbot.studies.active_sim import simulate_active

        sim = simulate_active(sc, seeds, config=active)
        truth_runs = sim.truth
        return sim.motion, truth_runs.mean(0), truth_runs, sim.meas, sim.m0, sim.P0
    motion = motion if motion is not None else kinematic_motion(sc)
    truth = truth_body(sc, motion)  # (K, B, 2)
    P0 = prior_cov(sc, truth[0])  # (B, 2, 2), the same for every run
    L = np.linalg.cholesky(P0)
    draws = [draw_run(sc, s, truth, L) for s in seeds]
    meas = np.stack([d[0] for d in draws])  # (N, K, B)
    m0 = np.stack([d[1] for d in draws])  # (N, B, 2)
    return motion, truth, None, meas, m0, P0


def _run_filter(sc: Scenario, name: str, motion, meas, m0, P0, cam, phis, us):
    """One filter, vectorised across runs, beacon by beacon: its means (N, K, B, 2) and
    covariances (N, K, B, 2, 2) after each frame's update, rejections by reason and
    accepted updates summed over beacons."""
    runs = len(m0)
    K, B = meas.shape[1:]
    sigma = sc.camera.filter_sigma
    means = np.empty((runs, K, B, 2))
    covs = np.empty((runs, K, B, 2, 2))
    rej = {r: 0 for r in REJECT_REASONS}
    acc = 0
    for b in range(B):
        f = make_batch_filter(name, m0[:, b], np.broadcast_to(P0[b], (runs, 2, 2)), cam,
                              gate_nis=sc.estimate.gate_nis)
        for k in range(K):
            if k:
                for j in range(motion.frame_idx[k - 1], motion.frame_idx[k]):
                    f.predict_transition(phis[j], us[j])
            present = np.isfinite(meas[:, k, b])
            if present.any():
                f.update(meas[:, k, b], sigma, present)
            means[:, k, b] = f.mean
            covs[:, k, b] = f.cov
        for r in REJECT_REASONS:
            rej[r] += f.rejected[r]
        acc += f.accepted
    return means, covs, rej, acc


def _crlb(res: MonteCarloResult, motion, truth, truth_runs, P0, cam, phis, per_run: bool,
          sigma: float) -> np.ndarray:
    """The posterior CRLB (N, K, B, 2, 2) per run (the measured mask may differ between
    runs), with the transitions from frame to frame accumulated from the substeps'."""
    runs = len(res.seeds)
    K, B = truth.shape[:2]
    fr = motion.frame_idx
    lead = phis.shape[1:-2]  # () shared, (N,) per run
    phik = np.empty((K,) + lead + (2, 2))
    phik[0] = np.eye(2)
    for k in range(1, K):
        acc_phi = np.broadcast_to(np.eye(2), lead + (2, 2))
        for j in range(fr[k - 1], fr[k]):
            acc_phi = phis[j] @ acc_phi
        phik[k] = acc_phi
    if per_run:
        phik = np.swapaxes(phik, 0, 1)  # (N, K, 2, 2)
    crlb = np.empty((runs, K, B, 2, 2))
    for b in range(B):
        states = truth[:, b] if truth_runs is None else truth_runs[:, :, b]
        crlb[:, :, b] = posterior_crlb(P0[b], phik, states, sigma, cam.offset_d,
                                       measured=res.measured[:, :, b])
    return crlb


def nees_defined(means, covs) -> tuple[np.ndarray, np.ndarray]:
    """(the covariances with every undefined one replaced by the identity, mask (...) of
    the defined ones). A run's NEES at a frame is defined where its filter has a finite
    estimate and a finite, positive-definite covariance: not before the filter starts
    (NaN estimates), nor where a covariance has collapsed to singular (or lost positive
    definiteness to rounding) -- there a normalised error means nothing."""
    a, b, d = covs[..., 0, 0], covs[..., 0, 1], covs[..., 1, 1]
    with np.errstate(invalid="ignore", over="ignore"):
        det = a * d - b * covs[..., 1, 0]
        ok = (np.all(np.isfinite(covs), (-1, -2)) & np.all(np.isfinite(means), -1)
              & (a > 0) & (det > 1e-12 * (a * d)))
    return np.where(ok[..., None, None], covs, np.eye(2)), ok


def _over_runs(x, ok):
    """Mean over runs (axis 0) of x where ok, NaN where no run is; exactly np.mean where
    every run is."""
    with np.errstate(invalid="ignore", divide="ignore"):
        part = np.sum(np.where(ok, x, 0.0), 0) / np.sum(ok, 0)
    return np.where(np.all(ok, 0), np.mean(np.where(ok, x, 0.0), 0), part)


def statistics(res: MonteCarloResult) -> list[dict]:
    """Rows of montecarlo.csv: per filter, beacon and frame time. RMSE and bias are over
    the runs whose estimate is finite at that frame, the mean NEES over the runs whose NEES
    is defined (`nees_defined`; `nees_runs` says how many) with the 95% band of that many
    runs; NaN where no run counts."""
    bound = crlb_rmse(res.crlb_cov)  # (N, K, B)
    bound_rms = np.sqrt(np.mean(bound ** 2, axis=0))  # (K, B)
    rows = []
    for name, means in res.means.items():
        err = means - res.truth_n  # (N, K, B, 2)
        covs, ok = nees_defined(means, res.covs[name])
        with np.errstate(invalid="ignore", over="ignore"):
            nees = np.einsum("nkbi,nkbij,nkbj->nkb", err, np.linalg.inv(covs), err)
        fin = np.all(np.isfinite(err), -1)
        err0 = np.where(fin[..., None], err, 0.0)
        rmse = np.sqrt(_over_runs(np.sum(err0 ** 2, -1), fin))
        bias = np.stack([_over_runs(err0[..., i], fin) for i in range(2)], -1)
        mnees = _over_runs(nees, ok)
        n_ok = np.sum(ok, 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            lo, hi = (chi2.ppf([0.025, 0.975], 2 * n_ok[..., None]) / n_ok[..., None]
                      ).transpose(2, 0, 1)
        for b in range(res.truth.shape[1]):
            for k, t in enumerate(res.times):
                rows.append(dict(t=float(t), filter=name, rmse=float(rmse[k, b]),
                                 bias_x=float(bias[k, b, 0]), bias_y=float(bias[k, b, 1]),
                                 nees=float(mnees[k, b]), nees_lo=float(lo[k, b]),
                                 nees_hi=float(hi[k, b]), crlb=float(bound_rms[k, b]),
                                 beacon=b, nees_runs=int(n_ok[k, b])))
    return rows


def convergence_time(times, err, threshold) -> float | None:
    """First time after which err (K,) stays below threshold (same unit); None if never."""
    err = np.asarray(err)
    above = np.nonzero(~(err < threshold))[0]
    if len(above) == 0:
        return float(times[0])
    if above[-1] == len(err) - 1:
        return None
    return float(times[above[-1] + 1])


def headline(res: MonteCarloResult, rows: list[dict], *, conv_fraction: float = 0.05) -> dict:
    """The numbers summary.json reports per filter (beacon 0 and the end of the run); a
    number that is not defined (no run with a finite estimate or a defined NEES) is None."""
    out = {}
    cam = CameraGeometry(res.scenario.camera.offset_d, res.scenario.camera.fov_deg)
    rng0 = float(np.mean(cam.camera_range(res.truth_n[:, -1, 0])))
    for name in res.means:
        r = [row for row in rows if row["filter"] == name and row["beacon"] == 0]
        rmse = np.array([x["rmse"] for x in r])
        crlb = np.array([x["crlb"] for x in r])
        nees = np.array([x["nees"] for x in r])
        lo, hi = np.array([x["nees_lo"] for x in r]), np.array([x["nees_hi"] for x in r])
        defined = np.isfinite(nees)
        inband = (nees >= lo) & (nees <= hi)
        err = res.means[name][:, -1, 0] - res.truth_n[:, -1, 0]
        est_range = cam.camera_range(res.means[name][:, -1, 0])
        fin = np.isfinite(est_range)
        mean_range = float(np.mean(est_range[fin])) if fin.any() else math.nan
        out[name] = _defined(dict(
            final_rmse_m=float(rmse[-1]), final_crlb_m=float(crlb[-1]),
            final_rmse_over_crlb=float(rmse[-1] / crlb[-1]),
            final_bias_m=[float(np.mean(err[fin, 0])) if fin.any() else math.nan,
                          float(np.mean(err[fin, 1])) if fin.any() else math.nan],
            final_mean_range_m=mean_range, true_range_m=rng0,
            final_range_bias_m=mean_range - rng0,
            final_nees=float(nees[-1]), final_nees_band=[float(lo[-1]), float(hi[-1])],
            final_nees_runs=int(r[-1]["nees_runs"]),
            nees_in_band_fraction=(float(np.mean(inband[defined])) if defined.any()
                                   else math.nan),
            convergence_time_s=convergence_time(res.times, rmse, conv_fraction * rng0),
            rejected=res.rejected[name], accepted=res.accepted[name],
        ))
    crlb = np.array([x["crlb"] for x in rows if x["beacon"] == 0 and x["filter"] == next(iter(res.means))])
    out["_crlb"] = _defined(dict(final_m=float(crlb[-1]), convergence_time_s=convergence_time(
        res.times, crlb, conv_fraction * rng0)))
    return out


def _defined(v):
    """v with every non-finite float replaced by None (strict JSON has no NaN)."""
    if isinstance(v, dict):
        return {k: _defined(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_defined(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def write_outputs(res: MonteCarloResult, out_dir: str | Path, *, plots: bool = True) -> dict:
    """Write montecarlo.csv, summary.json and montecarlo.png into out_dir."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = statistics(res)
    with atomic_open(out / "montecarlo.csv") as fh:
        fh.write(",".join(CSV_COLUMNS) + "\n")
        for r in rows:
            fh.write(",".join(_fmt(r[c]) for c in CSV_COLUMNS) + "\n")
    head = headline(res, rows)
    best = min((n for n in res.means), key=lambda n: (head[n]["final_rmse_over_crlb"] is None,
                                                       head[n]["final_rmse_over_crlb"] or 0.0))
    sc = res.scenario
    summary = dict(
        scenario=sc.name, task=sc.task, file=sc.path, runs=len(res.seeds),
        seeds=dict(first=res.seeds[0], last=res.seeds[-1], rule="run i uses seed first + i"),
        sigma_deg=sc.camera.noise_deg, offset_d_m=sc.camera.offset_d,
        rate_hz=sc.camera.rate_hz, duration_s=sc.duration,
        beacons=[list(b.pos) for b in sc.beacons], robot_start=list(sc.robot.start),
        prior=dict(sigma_range_m=sc.estimate.prior_sigma_range,
                   sigma_bearing_deg=sc.estimate.prior_sigma_bearing_deg),
        nees_band=_defined([rows[0]["nees_lo"], rows[0]["nees_hi"]]),
        convergence_rule="first time after which the RMSE stays below 5% of the true range",
        best_filter=best, filters=head, elapsed_s=res.elapsed_s,
    )
    atomic_write_text(out / "summary.json", strict_json(summary, indent=2))
    if plots:
        plot(res, rows, out / "montecarlo.png")
    return summary


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))


def plot(res: MonteCarloResult, rows: list[dict], path: Path, beacon: int = 0) -> None:
    """Three panels: RMSE against the CRLB, mean NEES with its 95% band, bias (body frame)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(7, 8.5), sharex=True)
    names = list(res.means)
    for name in names:
        r = [x for x in rows if x["filter"] == name and x["beacon"] == beacon]
        t = [x["t"] for x in r]
        ax[0].semilogy(t, [x["rmse"] for x in r], label=name)
        ax[1].semilogy(t, [x["nees"] for x in r], label=name)
        ax[2].plot(t, [math.hypot(x["bias_x"], x["bias_y"]) for x in r], label=name)
    r = [x for x in rows if x["filter"] == names[0] and x["beacon"] == beacon]
    t = [x["t"] for x in r]
    ax[0].semilogy(t, [x["crlb"] for x in r], "k--", label="CRLB")
    ax[1].axhspan(r[0]["nees_lo"], r[0]["nees_hi"], color="0.85", label="95% band")
    ax[0].set_ylabel("position RMSE (m)")
    ax[1].set_ylabel("mean NEES")
    ax[2].set_ylabel("|bias| (m)")
    ax[2].set_xlabel("t (s)")
    sc = res.scenario
    ax[0].set_title(f"{sc.name}: {len(res.seeds)} runs, sigma={sc.camera.noise_deg} deg, "
                    f"d={sc.camera.offset_d} m", fontsize=10)
    for a in ax:
        a.legend(fontsize=8, ncol=3)
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
