"""beaconbot bench: figures are ratios of references measured in the same run; bench.json
records the machine. Sizes are tiny; no timed assertions."""

import json
import math

import pytest

from beaconbot.cli import main
from beaconbot.studies import bench


def test_figures_are_ratios_with_targets():
    sec = {
        "physics": dict(steps_per_s=2000.0, timestep_s=0.001, peak_rss_mib=120.0,
                        baseline_rss_mib=100.0),
        "geometric": dict(sim_per_wall=60.0, physics_limit_sim_per_wall=150.0, scenario="x",
                          sim_s=10.0, stop_reason="completed"),
        "montecarlo": dict(runs_per_s=500.0, target_runs_per_s=10000 / 30, runs=10, scenario="s",
                           filters=["ukf"], projected_10000_s=20.0, closed_loop_runs_per_s=5.0),
        "batch": dict(n=8, one_by_one=8, batch_steps_per_s=90.0, bare_batch_steps_per_s=100.0,
                      one_by_one_steps_per_s=40.0, bare_physics_steps_per_s=50.0,
                      max_abs_difference=0.0),
    }
    figs = {f["name"]: f for f in bench.figures(sec)}
    assert figs["bare_physics"]["ratio"] == pytest.approx(2.0)
    g = figs["closed_loop_geometric"]
    assert g["ratio"] == pytest.approx(0.4) and g["meets_target"] is False
    assert figs["closed_loop_geometric_realtime"]["meets_target"] is True
    assert figs["montecarlo_estimator"]["meets_target"] is True
    assert figs["batch_closed_loop_vs_bare_batch"]["ratio"] == pytest.approx(0.9)
    assert figs["batch_closed_loop_vs_bare_batch"]["meets_target"] is True
    assert figs["batch_closed_loop_vs_one_by_one"]["meets_target"] is False
    assert figs["peak_memory_physics"]["ratio"] == pytest.approx(1.2)
    for f in figs.values():
        assert f["unit"] and f["reference"]["unit"] and f["reference"]["name"]


def test_quick_bench_writes_bench_json(tmp_path):
    doc = bench.run_bench(tmp_path, quick=True, sections=["physics", "geometric"],
                          isolate=False)
    on_disk = json.loads((tmp_path / "bench.json").read_text())
    assert on_disk["figures"] == json.loads(json.dumps(doc["figures"]))
    m = on_disk["machine"]
    assert m["cores"] >= 1 and m["cpu_model"] and m["mujoco"].startswith("4.")
    assert on_disk["versions"]["numpy"] == m["numpy"]
    figs = {f["name"]: f for f in on_disk["figures"]}
    g = on_disk["sections"]["geometric"]
    assert g["sim_s"] > 0 and g["wall_s"] > 0
    # the ratio is the figure over its own reference, both stored
    f = figs["closed_loop_geometric"]
    assert f["ratio"] == pytest.approx(f["value"] / f["reference"]["value"])
    assert f["reference"]["value"] == pytest.approx(
        g["reference"]["steps_per_s"] * g["reference"]["timestep_s"])
    assert 0 < f["ratio"] < 1.5       # the loop cannot beat bare physics by much
    assert g["profile"] and all(math.isfinite(p["own_s"]) for p in g["profile"])
    assert "closed_loop_geometric" in bench.table(on_disk)


def test_section_runs_in_its_own_process():
    out = bench.run_section("physics", bench.BenchConfig.quick())
    assert out["steps_per_s"] > 0 and out["peak_rss_mib"] >= out["baseline_rss_mib"] > 0


def test_bad_section_is_one_line_status_2(tmp_path, capsys):
    assert main(["bench", "--out", str(tmp_path), "--only", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope" in err[0]


def test_scale_figures_show_growth_against_arena_growth():
    rows = [dict(beacons=n, sim_per_wall=s, physics_limit_sim_per_wall=100.0, step_ms=ms,
                 sim_s=10.0) for n, s, ms in [(5, 40.0, 0.5), (50, 30.0, 0.7), (500, 12.0, 2.3)]]
    rows[2].update(growth_vs_previous=2.3 / 0.7 / 10, cost_ratio_vs_previous=2.3 / 0.7,
                   size_ratio_vs_previous=10.0)
    sec = {"beacons": dict(rows=rows),
           "startup": dict(first_step_s=1.5, interpreter_s=0.05, scenario="x.toml",
                           heavy_imported=["scipy"])}
    figs = {f["name"]: f for f in bench.figures(sec)}
    assert figs["heap_500_beacons_cost_growth"]["ratio"] == pytest.approx(2.3 / 7)
    assert figs["heap_500_beacons_cost_growth"]["meets_target"] is True
    assert figs["heap_500_beacons_realtime"]["meets_target"] is True
    assert figs["heap_5_beacons_vs_bare_physics"]["ratio"] == pytest.approx(0.4)
    assert figs["startup_to_first_step"]["ratio"] == pytest.approx(30.0)


def test_scale_sections_measure_what_they_name(tmp_path):
    from beaconbot.studies import bench_scale
    out = bench_scale.beacons(sizes=(5, 20, 40), sim_s=0.2, min_steps=200)
    assert [r["beacons"] for r in out["rows"]] == [5, 20, 40]
    for r in out["rows"]:
        assert r["control_steps"] > 0 and r["sim_per_wall"] > 0
        assert r["physics_limit_sim_per_wall"] > 0
    assert out["rows"][2]["growth_vs_previous"] is not None
    arena = bench_scale.heap_arena(300, tmp_path / "h.toml")
    from beaconbot.config.load import load_scenario
    assert len(load_scenario(arena).beacons) == 300


def test_layouts_section_compares_the_two_ways_on_the_same_results():
    from beaconbot.studies import bench_scale
    out = bench_scale.layouts(1, tasks="gates,heap")
    assert out["episodes"] == 2 and out["same_results"] is True
    assert out["speedup"] == pytest.approx(out["wall_s"]["one_at_a_time"]
                                           / out["wall_s"]["batched"])
    f = {f["name"]: f for f in bench.figures({"layouts": out})}["layouts_batched_vs_one_at_a_time"]
    assert f["ratio"] == out["speedup"] and "target" in f


def test_outputs_section_times_the_run_with_and_without_its_workers(tmp_path):
    """The outputs section's figures, at toy sizes: every variant timed in each round
    (with every output, without the recording, every output in the run's own process,
    the loop alone), and the output workers switched back on after."""
    from beaconbot.cli import main
    from beaconbot.io.outputs import EpisodeWriter
    from beaconbot.studies import bench_outputs

    out = bench_outputs.speed(3.0, 1.0, 1, tmp_path, main)
    for key in ("fraction_of_physics", "fraction_of_physics_without_recording",
                "fraction_of_physics_in_one_process", "loop_fraction_of_physics"):
        # (a difference of two short runs: finite, its sign left to the machine's noise)
        assert math.isfinite(out[key]), key
    assert {"one_wall", "one_cpu"} <= set(out["per_round"][0])
    assert EpisodeWriter.TRAJECTORY_ASIDE and EpisodeWriter.RECORDING_ASIDE
    names = {f["name"] for f in bench.figures({"outputs": out})}
    assert {"run_with_outputs_vs_bare_physics", "run_in_one_process_vs_bare_physics"} <= names
