"""The command line: the main job runs, bad input is one line and exit status 2."""

import subprocess
import sys
from importlib.metadata import version

import pytest

from beaconbot.cli import main


def test_demo_runs_the_main_job(tmp_path, capsys):
    """README's first command: reference models, validation suite, one episode."""
    assert main(["demo", "--out", str(tmp_path), "--no-video"]) == 0
    out = capsys.readouterr().out
    assert "from the compiled MJCF" in out and "no wheel inertia" in out
    assert (tmp_path / "reference.png").stat().st_size > 1000
    assert (tmp_path / "validation" / "report.md").is_file()
    assert (tmp_path / "validation" / "results.json").is_file()
    assert (tmp_path / "episode" / "summary.json").is_file()
    assert (tmp_path / "episode" / "episode.rrd").stat().st_size > 0
    assert "where things are" in out


def test_missing_model_is_one_line_and_status_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "beaconbot.cli", "demo", "--model",
                        str(tmp_path / "nope.xml"), "--out", str(tmp_path)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "nope.xml" in lines[0]
    assert "Traceback" not in r.stderr


def test_help_lists_examples():
    r = subprocess.run([sys.executable, "-m", "beaconbot.cli", "--help"], capture_output=True,
                       text=True)
    assert r.returncode == 0 and "examples:" in r.stdout


def test_version_names_the_installed_package(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"beaconbot {version('beaconbot')}"


def test_run_of_an_estimate_scenario_prints_each_filters_final_error(tmp_path, capsys):
    from pathlib import Path
    fig6 = Path(__file__).resolve().parents[1] / "scenarios" / "fig6-spin.toml"
    assert main(["run", str(fig6), "--out", str(tmp_path / "f6")]) == 0
    out = capsys.readouterr().out
    assert "final estimate error per beacon (% of its true range):" in out
    lines = [x.strip() for x in out.splitlines() if x.startswith("  ")]
    assert any(x.startswith("mpekf (drives): 0: ") and x.endswith(" %") for x in lines)
    assert {x.split(":")[0].split()[0] for x in lines} >= {"paper", "ekf", "ukf", "mpekf"}
