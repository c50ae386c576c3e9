"""`beaconbot montecarlo` on every valid estimate scenario: statistics defined (or refused
up front with one line), strict JSON, and a noise-free camera in every kinematic study."""

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from beaconbot.config.load import scenario_from_dict
from beaconbot.errors import BeaconbotError
from beaconbot.studies.kinematic import run_estimate_scenario
from beaconbot.studies.montecarlo import (
    nees_defined,
    run_montecarlo,
    statistics,
    write_outputs,
)


def _scenario(*, r, b, fov, amp, freq, v=0.0, d=0.2, noise=0.5, rate=5.0, duration=2.0,
              mode="spin", filters=None):
    doc = {"name": "sweep", "task": "estimate", "duration": duration, "seed": 3,
           "camera": {"rate_hz": rate, "noise_deg": noise, "fov_deg": fov, "offset_d": d},
           "beacons": [{"pos": [r * math.cos(b), r * math.sin(b)]}],
           "motion": {"mode": mode, "v": v, "omega_amplitude": amp, "omega_frequency": freq}}
    if filters:
        doc["estimate"] = {"filters": filters}
    return scenario_from_dict(doc)


def _strict(text: str):
    def bad(c):
        raise ValueError(f"not strict JSON: {c}")
    return json.loads(text, parse_constant=bad)


@settings(max_examples=30, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(r=st.floats(0.3, 8.0), b=st.floats(-math.pi, math.pi),
       fov=st.sampled_from([5.0, 60.0, 90.0, 179.0, 180.0, 181.0, 270.0, 360.0]),
       amp=st.floats(-20.0, 20.0), freq=st.floats(0.0, 100.0),
       v=st.sampled_from([0.0, 0.0, 0.4, -1.5]), d=st.floats(-1.0, 1.0),
       noise=st.sampled_from([0.0, 0.01, 0.5, 10.0]))
def test_statistics_are_defined_for_every_valid_scenario(tmp_path_factory, r, b, fov, amp,
                                                         freq, v, d, noise):
    """Spin rates, fields of view, ranges (and camera offsets, speeds, noise) across their
    documented ranges: the Monte Carlo of every filter runs, or is refused before anything
    is simulated with one line naming the key; its CSV and strict-JSON summary follow."""
    try:
        sc = _scenario(r=r, b=b, fov=fov, amp=amp, freq=freq, v=v, d=d, noise=noise)
    except BeaconbotError:
        return                                    # the loader refuses it: not valid
    out = tmp_path_factory.mktemp("mc")
    try:
        with np.errstate(all="ignore"):
            res = run_montecarlo(sc, 4)
    except BeaconbotError as e:
        assert "beacons[0].pos" in str(e) and "\n" not in str(e)
        return
    summary = write_outputs(res, out, plots=False)
    s = _strict((out / "summary.json").read_text())
    assert s["runs"] == 4 and set(s["filters"]) == set(sc.estimate.filters) | {"_crlb"}
    assert summary["best_filter"] in sc.estimate.filters
    for row in statistics(res):
        assert 0 <= row["nees_runs"] <= 4
        if row["nees_runs"]:
            assert np.isfinite(row["nees"]) and row["nees"] >= 0
            assert row["nees_lo"] < row["nees_hi"]
        else:
            assert math.isnan(row["nees"])
        assert np.isfinite(row["crlb"])


def test_undefined_covariances_are_left_out_of_the_nees_not_a_crash():
    """A run whose filter has not started (NaN estimate) or whose covariance collapsed
    (singular, or indefinite by rounding) has no NEES at that frame; the others count."""
    means = np.zeros((4, 1, 1, 2))
    means[1] = np.nan
    covs = np.broadcast_to(np.eye(2), (4, 1, 1, 2, 2)).copy()
    covs[2, 0, 0] = [[1.0, 1.0], [1.0, 1.0]]       # singular
    covs[3, 0, 0] = [[1.0, 2.0], [2.0, 1.0]]       # indefinite
    safe, ok = nees_defined(means, covs)
    assert ok[:, 0, 0].tolist() == [True, False, False, False]
    assert np.all(np.linalg.det(safe) > 0)


def test_a_beacon_at_the_camera_is_refused_up_front():
    sc = _scenario(r=1.0, b=math.pi, fov=360.0, amp=1.0, freq=3.5, d=1.0)
    with pytest.raises(BeaconbotError, match=r"beacons\[0\]\.pos: the camera"):
        run_montecarlo(sc, 2)


@pytest.mark.filterwarnings("error")   # no divide-by-zero on the way
def test_noise_free_camera_in_every_study(tmp_path):
    """noise_deg = 0: the Monte Carlo (spin and active motion), the kinematic episode and
    the bound run with the estimators' floor (SIGMA_FLOOR), without a numpy warning, and
    converge on the truth."""
    for mode in ("spin", "active"):
        sc = _scenario(r=1.3, b=0.3, fov=90.0, amp=1.0, freq=3.5, noise=0.0, duration=4.0,
                       mode=mode)
        res = run_montecarlo(sc, 3)
        rows = [x for x in statistics(res) if x["t"] == res.times[-1]]
        assert all(np.isfinite(x["crlb"]) and x["crlb"] > 0 for x in rows)
        for name in ("mpekf", "mle"):
            (row,) = [x for x in rows if x["filter"] == name]
            assert row["rmse"] < 0.01, (mode, name, row["rmse"])
        s = run_estimate_scenario(sc, tmp_path / mode)
        final = {f["beacon"]: f for f in s["final"]["mle"]}
        assert final[0]["error_m"] < 0.01
