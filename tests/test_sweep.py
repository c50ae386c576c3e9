"""beaconbot sweep: a SPEC expands into runs, the table holds every run's inputs, and the
same SPEC gives the same table (in this process and on the process pool)."""

import csv
import io
import sys
from pathlib import Path

import pytest

from beaconbot.cli import main
from beaconbot.studies import sweep

BASE = "../scenarios/fig6-spin.toml"


def _spec(tmp_path, body, name="spec.toml"):
    (tmp_path / "scenarios").mkdir(exist_ok=True)
    (tmp_path / "scenarios" / "fig6-spin.toml").write_text(
        open("scenarios/fig6-spin.toml").read())
    d = tmp_path / "sweeps"
    d.mkdir(exist_ok=True)
    p = d / name
    p.write_text(body)
    return p


GRID = f'''base = "{BASE}"
seeds = [3, 4]
[grid]
"camera.noise_deg" = [0.3, 2.0]
duration = [0.8]
'''


def test_grid_expands_and_is_deterministic(tmp_path):
    spec = sweep.load_spec(_spec(tmp_path, GRID))
    assert len(spec.points) == 4
    assert [(p.seed, dict(p.params)["camera.noise_deg"]) for p in spec.points] == [
        (3, 0.3), (4, 0.3), (3, 2.0), (4, 2.0)]
    a = sweep.table_csv([r["row"] for r in sweep.run_sweep(spec, workers=1, lanes=1)])
    b = sweep.table_csv([r["row"] for r in sweep.run_sweep(spec, workers=2)])
    c = sweep.table_csv([r["row"] for r in sweep.run_sweep(spec, workers=1)])
    assert a == b == c            # one at a time, in batches over processes, in one batch
    rows = list(csv.DictReader(io.StringIO(a)))
    assert [r["run"] for r in rows] == ["0", "1", "2", "3"]
    assert {r["camera.noise_deg"] for r in rows} == {"0.3", "2.0"}
    assert all(r["simulated_time"] == "0.8" for r in rows)
    errs = [float(r["final_error_ukf_b0"]) for r in rows]
    assert len(set(errs)) == 4                       # seeds and noise change the run
    assert {"final_error_paper_b0", "final_error_mpekf_b0"} <= set(rows[0])


def test_random_sample_is_reproducible_and_in_range(tmp_path):
    body = f'''base = "{BASE}"
replicates = 1
[random]
n = 5
seed = 7
"camera.noise_deg" = {{ uniform = [0.2, 0.9] }}
"control.k_psi" = {{ loguniform = [1.0, 6.0] }}
"camera.fov_deg" = {{ choice = [60.0, 90.0] }}
'''
    s1 = sweep.load_spec(_spec(tmp_path, body))
    s2 = sweep.load_spec(_spec(tmp_path, body))
    assert s1.points == s2.points and len(s1.points) == 5
    for p in s1.points:
        v = dict(p.params)
        assert 0.2 <= v["camera.noise_deg"] <= 0.9 and 1 <= v["control.k_psi"] <= 6
        assert v["camera.fov_deg"] in (60.0, 90.0)
    assert len({dict(p.params)["camera.noise_deg"] for p in s1.points}) == 5


def test_cli_writes_table_and_bad_values_are_one_line(tmp_path, capsys):
    spec = _spec(tmp_path, GRID.replace("[0.3, 2.0]", "[0.5]").replace("[3, 4]", "[1]"))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "1"]) == 0
    text = (tmp_path / "o" / "sweep.csv").read_text()
    assert text.splitlines()[0].startswith("run,seed,camera.noise_deg,duration,success")
    assert (tmp_path / "o" / "sweep.json").is_file()
    bad = _spec(tmp_path, GRID.replace("[0.3, 2.0]", "[-1.0]"), "bad.toml")
    capsys.readouterr()
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "noise_deg" in err[0]
    unk = _spec(tmp_path, GRID + "colour = 1\n", "unk.toml")
    assert main(["sweep", str(unk), "--out", str(tmp_path / "o3")]) == 2


def test_ray_missing_is_a_clear_error(tmp_path, monkeypatch):
    # ray is an optional extra; without it --ray must say so (its absence is simulated:
    # the test set-up installs ray, so that the next test runs)
    monkeypatch.setitem(sys.modules, "ray", None)      # `import ray` raises ImportError
    spec = sweep.load_spec(_spec(tmp_path, GRID))
    with pytest.raises(sweep.SweepError, match="ray is not installed"):
        sweep.run_sweep(spec, ray_address="auto")


def test_ray_local_instance_gives_the_process_pool_table(tmp_path):
    """The optional Ray path (`beaconbot sweep SPEC --ray local`) on a local instance:
    the same table as the process pool. Skipped where ray is not installed
    (pip install -e '.[ray]')."""
    ray = pytest.importorskip("ray")
    spec = sweep.load_spec(_spec(tmp_path, GRID))
    pool = sweep.table_csv([r["row"] for r in sweep.run_sweep(spec, workers=2)])
    try:
        ray_table = sweep.table_csv([r["row"] for r in sweep.run_sweep(spec, ray_address="local")])
    finally:
        ray.shutdown()
    assert ray_table == pool


def test_the_shipped_sweep_spec_loads():
    """The SPEC the help text's example names exists and is valid."""
    spec = sweep.load_spec(Path("scenarios/sweeps/noise.toml"))
    assert len(spec.points) == 12
