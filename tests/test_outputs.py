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
