"""Output folders that never lose or mix data: checked before anything is simulated, one
run at a time, an earlier run's outputs removed, unique temporary names."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from beaconbot.cli import main
from beaconbot.io.files import OutputFolder, OutputPathError, atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
BEACON = ROOT / "scenarios" / "beacon.toml"


def _short(tmp_path, duration=1.0):
    f = tmp_path / "short.toml"
    f.write_text(BEACON.read_text().replace("duration = 40.0", f"duration = {duration}"))
    return f


@pytest.mark.parametrize("make, words", [
    (lambda d: (d / "file").write_text("x") and d / "file", "not a folder"),
    (lambda d: (d / "file").write_text("x") and d / "file" / "sub", "is a file"),
    (lambda d: os.symlink(d / "nowhere", d / "link") or d / "link", "dangling"),
])
def test_bad_output_folders_are_refused_before_simulating(tmp_path, capsys, make, words):
    out = make(tmp_path)
    assert main(["run", str(_short(tmp_path)), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0] and "--out" in err[0], err


def test_an_unwritable_folder_is_refused_before_simulating(tmp_path, capsys):
    if os.geteuid() == 0:
        pytest.skip("root writes anywhere")
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o500)
    assert main(["run", str(_short(tmp_path)), "--out", str(ro / "out")]) == 2
    assert "not writable" in capsys.readouterr().err


def test_a_second_run_into_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "out"
    with OutputFolder(out, ("summary.json",)):
        with pytest.raises(OutputPathError, match="another beaconbot run"):
            OutputFolder(out, ("summary.json",)).claim()
    OutputFolder(out).claim().release()                      # free again


def test_two_runs_started_together_never_mix_their_bytes(tmp_path):
    out = tmp_path / "out"
    f = _short(tmp_path, 3.0)
    cmd = [sys.executable, "-m", "beaconbot.cli", "-q", "run", str(f), "--out", str(out)]
    procs = [subprocess.Popen(cmd + ["--seed", str(s)], stderr=subprocess.PIPE, text=True)
             for s in (1, 2)]
    codes = [p.wait(timeout=120) for p in procs]
    errs = [p.stderr.read() for p in procs]
    # one wrote, or both did one after the other; a refused one said why (exit 2)
    assert all(c in (0, 1, 2) for c in codes) and (0 in codes or 1 in codes), (codes, errs)
    for c, e in zip(codes, errs):
        if c == 2:
            assert "another beaconbot run" in e and "Traceback" not in e
    seeds = {int(line.split(":")[1].strip(" ,\n")) for line in
             (out / "summary.json").read_text().splitlines() if '"seed"' in line}
    assert len(seeds) == 1                                    # one run's summary
    rows = (out / "estimates.csv").read_text().splitlines()
    assert all(r.count(",") == rows[0].count(",") for r in rows)     # no interleaved lines
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]


def test_a_run_into_a_folder_with_older_outputs_leaves_only_its_own(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    for name in ("map.csv", "episode.mp4", "summary.json"):
        (out / name).write_text("stale")
    (out / "notes.txt").write_text("the user's")
    main(["-q", "run", str(_short(tmp_path)), "--out", str(out)])
    names = {p.name for p in out.iterdir()}
    assert "map.csv" not in names and "episode.mp4" not in names       # not this run's
    assert (out / "summary.json").read_text() != "stale" and "notes.txt" in names


def test_atomic_writes_leave_no_temporary_files(tmp_path):
    p = tmp_path / "a.txt"
    atomic_write_text(p, "hello")
    atomic_write_text(p, "again")
    assert p.read_text() == "again" and os.listdir(tmp_path) == ["a.txt"]
    assert oct(p.stat().st_mode & 0o777) != oct(0o600)      # as open() makes files


def test_exit_status_says_whether_the_task_was_achieved(tmp_path, capsys):
    ok = main(["-q", "run", str(_short(tmp_path, 30.0)), "--out", str(tmp_path / "a")])
    assert ok == 0
    short = main(["-q", "run", str(_short(tmp_path, 1.0)), "--out", str(tmp_path / "b")])
    err = capsys.readouterr().err
    assert short == 1 and "not achieved" in err and "time limit" in err
    assert main(["run", str(_short(tmp_path)), "--out", str(tmp_path / "c"), "--seed", "-3"]) == 2


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("beaconbot: error: "), err
    return err[0]


def test_a_run_beyond_the_machine_is_refused(tmp_path, capsys, monkeypatch):
    """Memory is estimated before the run: 1e7 s (a billion control steps) fits no
    machine; a day at 100 Hz does not fit in 1 GiB free. Nothing is written."""
    out = tmp_path / "out"
    assert main(["run", str(_short(tmp_path, 1e7)), "--out", str(out)]) == 2
    line = _one_line(capsys)
    assert ": duration: the run would keep about" in line and "GiB" in line
    import beaconbot.config.cost as cost
    monkeypatch.setattr(cost, "free_memory", lambda: 2**30)
    assert main(["run", str(_short(tmp_path, 86400.0)), "--out", str(out)]) == 2
    assert "more than this machine can spare (1.0 GiB free)" in _one_line(capsys)
    assert not out.exists()


def test_an_estimate_needs_its_beacons_located(tmp_path, capsys):
    """Task estimate succeeds only on located beacons: a beacon never in view, or one
    100 m away (range unobservable in 2 s), is not achieved."""
    spin = (ROOT / "scenarios" / "fig6-spin.toml").read_text()
    behind = tmp_path / "behind.toml"
    behind.write_text(spin.replace("omega_amplitude = 1.0", "omega_amplitude = 0.0")
                      .replace("pos = [1.25, 0.37]", "pos = [-1.3, 0.0]"))
    far = tmp_path / "far.toml"
    far.write_text(spin.replace("pos = [1.25, 0.37]", "pos = [100.0, 5.0]")
                   .replace("duration = 6.0", "duration = 2.0"))
    assert main(["-q", "run", str(behind), "--out", str(tmp_path / "a")]) == 1
    assert "beacon 0 never estimated" in capsys.readouterr().err
    assert main(["-q", "run", str(far), "--out", str(tmp_path / "b")]) == 1
    assert "of its 100 m range" in capsys.readouterr().err


@pytest.mark.parametrize("argv, flag", [
    (["layouts", "--tasks", "gates", "--n", "1", "--camera", '{"noise": 1}'], "--camera: camera.noise: unknown key"),
    (["layouts", "--tasks", "gates", "--n", "1", "--camera", "[1]"], "--camera: must be a JSON object"),
    (["layouts", "--tasks", "gates", "--n", "1", "--camera", "{"], "--camera: not JSON"),
    (["layouts", "--tasks", "gates", "--seeds", "-3"], "--seeds: must be >= 0"),
    (["layouts", "--tasks", "gates", "--jobs", "0"], "--jobs: must be >= 1"),
    (["montecarlo", "scenarios/fig6-spin.toml", "--duration", "-1", "--engine", "batch"], "--duration"),
    (["montecarlo", "scenarios/fig6-spin.toml", "--runs", "10000000000"], "--runs: at most"),
    (["montecarlo", "scenarios/fig6-spin.toml", "--seed", "-3"], "--seed: must be >= 0"),
    (["run", "scenarios/beacon.toml", "--seed", "-3"], "--seed: must be >= 0"),
])
def test_bad_flags_are_one_line_naming_the_flag(tmp_path, capsys, argv, flag, monkeypatch):
    monkeypatch.chdir(ROOT)
    assert main(argv + ["--out", str(tmp_path / "out")]) == 2
    assert flag in _one_line(capsys)
    assert not (tmp_path / "out").exists()
