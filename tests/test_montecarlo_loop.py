"""`beaconbot montecarlo --engine batch`: closed-loop episodes on the batch engine, one CSV
row per episode that `run_episode` reproduces, a summary, and one-line errors."""

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from beaconbot.cli import main
from beaconbot.config.load import load_scenario
from beaconbot.episode.loop import run_episode
from beaconbot.studies import montecarlo_loop
from beaconbot.tasks import rules_for
from beaconbot.studies.montecarlo_loop import episode_columns

ROOT = Path(__file__).resolve().parents[1]
BEACON = ROOT / "scenarios" / "beacon.toml"
FIG6 = ROOT / "scenarios" / "fig6-spin.toml"


def _rows(path):
    with (path / "episodes.csv").open() as fh:
        return list(csv.DictReader(fh))


def test_batch_engine_writes_episodes_and_summary(tmp_path, monkeypatch):
    monkeypatch.setattr(montecarlo_loop, "CHUNK", 2)          # two batches: 2 + 1 episodes
    out = tmp_path / "mc"
    rc = main(["-q", "montecarlo", str(BEACON), "--engine", "batch", "--runs", "3",
               "--duration", "5", "--seed", "7", "--out", str(out)])
    rows = _rows(out)
    assert list(rows[0]) == list(episode_columns(3))
    assert [int(r["seed"]) for r in rows] == [7, 8, 9]
    s = json.loads((out / "summary.json").read_text())
    assert rc == (0 if s["success"] == s["runs"] else 1)      # as `run`: 1 if one fell short
    assert s["engine"] == "batch" and s["runs"] == 3 and s["duration_s"] == 5.0
    assert s["seeds"] == {"first": 7, "last": 9, "rule": "episode i uses seed first + i"}
    assert 0.0 <= s["success_rate"] <= 1.0 and s["physics_steps"] > 0
    assert sum(s["stop_reasons"].values()) == 3
    # a row is an episode that run_episode reproduces (its layout, start and seed)
    sc = rules_for(load_scenario(BEACON)).random_episode(8)
    sc = dataclasses.replace(sc, duration=5.0)
    r = rows[1]
    assert float(r["beacon_2_y"]) == sc.beacons[2].pos[1]
    assert float(r["start_heading"]) == sc.robot.start[2]
    rec = run_episode(sc)
    summ = rec.summary()
    assert r["success"] == ("true" if summ["success"] else "false")
    assert float(r["simulated_time"]) == summ["simulated_time"]
    assert int(r["touches"]) == sum(e["kind"] == "touch" for e in summ["events"])
    assert [float(r[k]) for k in ("final_x", "final_y", "final_heading")] == list(rec.traj[-1, 1:4])


def test_scenario_layout_and_estimator_default_unchanged(tmp_path):
    out = tmp_path / "fixed"
    assert main(["-q", "montecarlo", str(BEACON), "--engine", "batch", "--layout", "scenario",
                 "--runs", "2", "--duration", "1", "--out", str(out)]) == 1   # 1 s: not done
    rows = _rows(out)
    sc = load_scenario(BEACON)
    for r in rows:
        assert [float(r[f"beacon_{i}_{c}"]) for i in range(3) for c in "xy"] == \
            list(np.ravel([b.pos for b in sc.beacons]))
    # the default engine is still the estimator Monte Carlo
    est = tmp_path / "est"
    assert main(["-q", "montecarlo", str(FIG6), "--runs", "4", "--no-plots",
                 "--out", str(est)]) == 0
    assert (est / "montecarlo.csv").exists() and not (est / "episodes.csv").exists()


@pytest.mark.parametrize("task", ["gates", "snake", "heap", "figure_eight", "estimate"])
def test_every_task_runs_on_the_batch_engine(tmp_path, task):
    f = {"estimate": FIG6}.get(task, ROOT / "scenarios" / f"{task}.toml")
    out = tmp_path / task
    rc = main(["-q", "montecarlo", str(f), "--engine", "batch", "--runs", "3",
               "--duration", "3", "--out", str(out)])
    rows = _rows(out)
    assert rc == (0 if all(r["success"] == "true" for r in rows) else 1)
    assert [int(r["seed"]) for r in rows] == [load_scenario(f).seed + i for i in range(3)]
    s = json.loads((out / "summary.json").read_text())
    assert s["task"] == task and s["runs"] == 3 and s["batch_engine"] == ["lanes"]
    # each row is the episode run_episode gives for its layout and seed
    sc = dataclasses.replace(rules_for(load_scenario(f)).random_episode(int(rows[2]["seed"])),
                             duration=3.0)
    summ = run_episode(sc, filters=()).summary()
    assert float(rows[2]["simulated_time"]) == summ["simulated_time"]
    assert rows[2]["stop_reason"] == summ["stop_reason"]


@pytest.mark.parametrize("argv, words", [
    (["montecarlo", str(ROOT / "scenarios" / "moving_beacon.toml"), "--engine", "batch",
      "--runs", "2"], "--layout scenario"),
    (["montecarlo", str(BEACON), "--engine", "batch", "--duration", "0"], "--duration"),
    (["montecarlo", str(BEACON), "--engine", "batch", "--threads", "-1"], "--threads"),
    (["montecarlo", str(FIG6), "--layout", "random"], "--layout"),
    (["montecarlo", str(BEACON)], "--engine batch"),
    (["montecarlo", str(BEACON), "--engine", "batch", "--runs", "0"], "--runs"),
])
def test_bad_input_is_one_line_and_status_2(tmp_path, capsys, argv, words):
    assert main(argv + ["--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
