"""Monte Carlo of the Fig. 6 scenario, the estimate episode files, and the command."""

import argparse
import csv
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from beaconbot.commands import montecarlo as cmd
from beaconbot.config.load import load_scenario
from beaconbot.errors import BeaconbotError
from beaconbot.io.estimate_csv import (
    EstimateRecord,
    MeasurementRecord,
    write_estimate_outputs,
)
from beaconbot.studies.kinematic import run_estimate_scenario
from beaconbot.studies.montecarlo import (
    CSV_COLUMNS,
    headline,
    kinematic_motion,
    run_montecarlo,
    statistics,
    write_outputs,
)

ROOT = Path(__file__).resolve().parents[1]
FIG6 = ROOT / "scenarios" / "fig6-spin.toml"


@pytest.fixture(scope="module")
def fig6():
    return load_scenario(FIG6)


@pytest.fixture(scope="module")
def mc(fig6):
    res = run_montecarlo(fig6, 200)
    return res, statistics(res)


def test_spin_motion_heading_is_exact(fig6):
    m = kinematic_motion(fig6)
    assert np.allclose(m.pose[:, 2], np.sin(3.5 * m.t) / 3.5, atol=1e-12)
    assert np.all(m.pose[:, :2] == 0.0)  # v = 0: turning in place
    assert np.allclose(m.frame_times, np.arange(31) * 0.2)


def test_best_filter_reaches_the_bound_and_is_consistent(mc):
    res, rows = mc
    h = headline(res, rows)
    assert h["mpekf"]["final_rmse_over_crlb"] <= 1.25
    assert h["mpekf"]["nees_in_band_fraction"] >= 0.6
    for name in ("paper", "ekf", "ukf", "mpekf", "mle"):  # nobody beats the bound (by more
        assert h[name]["final_rmse_over_crlb"] > 0.85        # than Monte Carlo noise)
    # the batch estimator, all bearings relinearised at its own estimate: nearer the bound
    assert h["mle"]["final_rmse_over_crlb"] < h["mpekf"]["final_rmse_over_crlb"]
    assert h["mle"]["final_nees_band"][0] <= h["mle"]["final_nees"] <= h["mle"]["final_nees_band"][1]


def test_paper_filter_bias_and_overconfidence_are_visible(mc):
    res, rows = mc
    h = headline(res, rows)
    assert h["paper"]["final_range_bias_m"] < -0.02  # pulled towards the camera
    assert abs(h["mpekf"]["final_range_bias_m"]) < abs(h["paper"]["final_range_bias_m"])
    end = [r for r in rows if r["filter"] == "paper" and r["t"] == res.times[-1]][0]
    assert end["nees"] > end["nees_hi"]  # its covariance claims more than it knows


def test_montecarlo_run_reproduces_single_episodes(fig6, tmp_path):
    """Run i of the vectorised Monte Carlo == the single-run filters (filterpy for ekf/ukf)
    of run_estimate_scenario with seed first + i, to 1e-9."""
    res = run_montecarlo(fig6, 3, seed=40)
    for i in (0, 2):
        out = tmp_path / f"ep{i}"
        run_estimate_scenario(fig6, out, seed=40 + i)
        with (out / "estimates.csv").open() as fh:
            rows = list(csv.DictReader(fh))
        for name in fig6.estimate.filters:
            got = np.array([[float(r["x"]), float(r["y"]), float(r["p11"]), float(r["p12"]), float(r["p22"])]
                            for r in rows if r["filter"] == name])
            m, P = res.means[name][i, :, 0], res.covs[name][i, :, 0]
            want = np.column_stack([m, P[:, 0, 0], P[:, 0, 1], P[:, 1, 1]])
            assert np.allclose(got, want, rtol=0, atol=1e-9), name


def test_outputs_follow_the_interface(mc, tmp_path):
    res, _ = mc
    summary = write_outputs(res, tmp_path)
    with (tmp_path / "montecarlo.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0][:9]) == CSV_COLUMNS[:9] and tuple(rows[0]) == CSV_COLUMNS
    assert len(rows) == 1 + len(res.means) * len(res.times)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s == json.loads(json.dumps(summary))
    assert s["runs"] == 200 and s["best_filter"] == "mle"
    assert (tmp_path / "montecarlo.png").stat().st_size > 1000


def test_estimate_episode_files(fig6, tmp_path):
    s = run_estimate_scenario(fig6, tmp_path, seed=3)
    for f in ("summary.json", "trajectory.csv", "measurements.csv", "estimates.csv"):
        assert (tmp_path / f).exists()
    head = (tmp_path / "estimates.csv").read_text().splitlines()
    assert head[0] == "t,beacon,filter,x,y,p11,p12,p22,x_true,y_true"
    assert len(head) == 1 + len(fig6.estimate.filters) * 31
    assert (tmp_path / "measurements.csv").read_text().splitlines()[0] == "t,beacon,bearing,bearing_true"
    assert s["task"] == "estimate" and isinstance(s["success"], bool) and s["events"] == []


def test_latency_gives_the_same_estimate_predicted_forward(fig6, tmp_path):
    """With latency the estimate rows are the filter predicted to the arrival time; since the
    transition is exact, their error is the lag-free error rotated (same norm)."""
    lagged = replace(fig6, camera=replace(fig6.camera, latency_s=0.05))
    for sc, d in ((fig6, "a"), (lagged, "b")):
        run_estimate_scenario(sc, tmp_path / d, seed=2)

    def err(d):
        with (tmp_path / d / "estimates.csv").open() as fh:
            r = [x for x in csv.DictReader(fh) if x["filter"] == "ekf"]
        return np.array([np.hypot(float(x["x"]) - float(x["x_true"]), float(x["y"]) - float(x["y_true"]))
                         for x in r]), np.array([float(x["t"]) for x in r])

    (ea, ta), (eb, tb) = err("a"), err("b")
    assert np.allclose(tb - ta, 0.05)
    assert np.allclose(ea, eb, atol=1e-9)


def test_write_estimate_outputs_rejects_unknown_records(tmp_path):
    recs = [MeasurementRecord(0.0, 0, 0.1, 0.11),
            EstimateRecord(0.0, 0, "ekf", 1.0, 0.1, 0.01, 0.0, 0.02, 1.1, 0.1)]
    m, e = write_estimate_outputs(tmp_path, recs)
    assert m.read_text().splitlines()[1] == "0.0,0,0.1,0.11"
    assert e.read_text().splitlines()[1].startswith("0.0,0,ekf,1.0,0.1,")
    with pytest.raises(TypeError):
        write_estimate_outputs(tmp_path, [object()])


def _args(**kw):
    base = dict(scenario=str(FIG6), runs=5, out=None, seed=None, no_plots=True)
    return argparse.Namespace(**{**base, **kw})


def test_command_runs_and_rejects_bad_input(tmp_path, capsys):
    assert cmd.run(_args(out=str(tmp_path))) == 0
    assert (tmp_path / "montecarlo.csv").exists()
    with pytest.raises(BeaconbotError):
        cmd.run(_args(out=str(tmp_path), runs=0))
    gates = tmp_path / "g.toml"
    gates.write_text('name = "g"\ntask = "heap"\nduration = 5.0\n[[beacons]]\npos = [2.0, 0.0]\n')
    with pytest.raises(BeaconbotError, match="estimate"):
        cmd.run(_args(out=str(tmp_path), scenario=str(gates)))
    assert cmd.main(["montecarlo", str(tmp_path / "missing.toml"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing.toml: file: no such file" in err[0]
