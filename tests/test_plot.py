"""beaconbot plot: the figures of a finished run, read back from its folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from beaconbot.cli import main
from beaconbot.io import figures
from beaconbot.io.run_files import RunData

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    f = d / "gates.toml"
    f.write_text((ROOT / "scenarios" / "gates.toml").read_text().replace(
        "duration = 60.0", "duration = 12.0"))
    main(["-q", "run", str(f), "--out", str(d / "out")])
    return d / "out"


def test_plot_writes_the_figures_of_a_run(run_dir, tmp_path, capsys):
    assert main(["plot", str(run_dir), "--out", str(tmp_path / "fig")]) == 0
    out = capsys.readouterr().out.split()
    assert [Path(p).name for p in out] == ["map.png", "signals.png", "estimation.png"]
    for p in out:
        w, h = Image.open(p).size
        assert w >= 900 and h >= 600, (p, w, h)


def test_the_folder_gives_back_what_the_run_drew(run_dir):
    run = RunData.load(run_dir)
    assert run.name == "gates" and len(run.beacons) == 6 and not run.notes
    np.testing.assert_allclose(run.beacons[0], [2.0, 0.3], atol=1e-6)
    assert run.touched.tolist() == [True, False, False, True, False, False]   # by 12 s
    assert run.lit_ever.all()                             # the last stage lit at 11.2 s
    assert run.hull is not None and run.hull.shape == (5, 2)
    assert run.crlb and all(np.isfinite(v).all() and len(t) == len(v)
                            for t, v in run.crlb.values())
    assert len(run.estimates) > 50 and run.traj.shape[1] == 10


def test_a_blown_up_covariance_does_not_stretch_the_map(run_dir, tmp_path):
    run = RunData.load(run_dir)
    t = run.estimates[-1][0]
    run.estimates.append((t, 0, "mpekf", 3.0, 0.1, 8e17, 1e15, 4e17, 3.0, 0.1))
    (x0, x1), (y0, y1) = figures.map_limits(run)
    (bx0, by0), (bx1, by1) = run.box()
    assert x1 - x0 < 10 and y1 - y0 < 10                   # not +-2e9 m
    assert x0 <= bx0 and x1 >= bx1
    assert figures.map_figure(run, tmp_path / "m.png").stat().st_size > 10_000


def test_without_a_recording_it_says_what_it_leaves_out(run_dir, tmp_path, capsys):
    d = tmp_path / "bare"
    d.mkdir()
    for name in ("summary.json", "trajectory.csv", "estimates.csv"):
        (d / name).write_bytes((run_dir / name).read_bytes())
    assert main(["plot", str(d), "--out", str(tmp_path / "f")]) == 0
    assert "no beacons" in capsys.readouterr().err


@pytest.mark.parametrize("argv, words", [
    (["plot", "/nonexistent/run", "--out", "x"], "no such folder"),
    (["plot", str(ROOT / "scenarios"), "--out", "x"], "no summary.json"),
    (["plot", str(ROOT), "--out", "x", "--dpi", "5"], "--dpi"),
])
def test_bad_input_is_one_line(argv, words, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
