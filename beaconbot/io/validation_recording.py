"""The validation suite as a rerun recording (`validation.rrd` of `beaconbot validate`).

Per case, MuJoCo against the extended, the paper's and the kinematic reference overlaid:
the paths on a top-down map (static, one entity per case and model, `cases/<case>/paths/
<model>`) and, on the `sim_time` timeline, v (m/s), omega (rad/s), the left motor current
(A) and the position error of each reference against MuJoCo (m), subsampled to
`rate_hz`. Reads a `beaconbot.validate.SuiteResult`; computes nothing physical itself.
rerun is imported when the recording is written.
"""

from __future__ import annotations

import uuid
from pathlib import Path

import numpy as np

from beaconbot.io.rerun_stream import log_series, recording_file, rr

MODEL_COLORS = {"mujoco": (20, 20, 20), "extended": (40, 120, 230), "paper": (230, 60, 60),
                "kinematic": (40, 170, 80)}


def write_validation_recording(res, path, *, rate_hz: float = 100.0) -> Path:
    """The validation suite as a rerun recording: per case, MuJoCo against the extended,
    the paper's and the kinematic reference overlaid -- paths on a top-down map (static,
    one entity per case and model) and, on the `sim_time` timeline, v, omega, the motor
    currents and the position error of each reference. `res` is a
    `beaconbot.validate.SuiteResult`. Written under a temporary name, then renamed."""
    path = Path(path)
    names = [r.case.name for r in res.results]
    rid = uuid.uuid5(uuid.NAMESPACE_URL, "beaconbot:validation:" + ",".join(names))
    with recording_file(path, "beaconbot-validation", rid, _blueprint(names)) as rs:
        for r in res.results:
            _log_case(rs, r, rate_hz)
    return path


def _blueprint(names: list[str]):
    """The paths' map on the left; v, omega, position error and current on the right."""
    import rerun.blueprint as rrb
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial3DView(origin="cases", name="paths: MuJoCo vs references", line_grid=False),
        rrb.Vertical(
            rrb.TimeSeriesView(contents=[f"cases/{n}/v/**" for n in names], name="v (m/s)"),
            rrb.TimeSeriesView(contents=[f"cases/{n}/omega/**" for n in names],
                               name="omega (rad/s)"),
            rrb.TimeSeriesView(contents=[f"cases/{n}/position_error/**" for n in names],
                               name="position error vs MuJoCo (m)"),
            rrb.TimeSeriesView(contents=[f"cases/{n}/current/**" for n in names],
                               name="motor current (A)"),
        ), column_shares=[3, 2]), collapse_panels=False)


def _log_case(rs, r, rate_hz: float) -> None:
    """One case (a validate.CaseResult): its paths, its series, its position errors, on
    every `stride`-th row of the comparison grid (about rate_hz rows per simulated s)."""
    s = r.series
    t = s["t"]
    stride = max(1, int(round(1.0 / (rate_hz * max(float(t[1] - t[0]), 1e-9)))))
    idx = np.arange(0, len(t), stride)
    mjt, ref, kin = s["mj"], s["ref"], s["kin"]
    poses = {"mujoco": mjt.pose, "extended": ref["extended"].s[:3],
             "paper": ref["paper"].s[:3], "kinematic": kin}
    y_off = 0.0          # paths of different cases drawn side by side
    for model, pose in poses.items():
        xy = np.column_stack([pose[0, idx], pose[1, idx] + y_off, np.zeros(len(idx))])
        rs.log(f"cases/{r.case.name}/paths/{model}",
               rr().LineStrips3D([xy], colors=[MODEL_COLORS[model]], radii=[0.004]),
               static=True)
    tt = t[idx]
    series = {"v": {"mujoco": mjt.v, "extended": ref["extended"].v,
                    "paper": ref["paper"].v},
              "omega": {"mujoco": mjt.omega, "extended": ref["extended"].omega,
                        "paper": ref["paper"].omega},
              "current": {"mujoco": mjt.current[0], "extended": ref["extended"].current[0],
                          "paper": ref["paper"].current[0]}}
    for what, per in series.items():
        for model, vals in per.items():
            log_series(rs, f"cases/{r.case.name}/{what}/{model}", tt,
                       np.asarray(vals)[idx], color=MODEL_COLORS[model],
                       name=f"{r.case.name} {model}")
    for model in ("extended", "paper", "kinematic"):
        pose = poses[model]
        err = np.hypot(pose[0, idx] - mjt.pose[0, idx], pose[1, idx] - mjt.pose[1, idx])
        log_series(rs, f"cases/{r.case.name}/position_error/{model}", tt, err,
                   color=MODEL_COLORS[model], name=f"{r.case.name} {model}")
