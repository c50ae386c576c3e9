"""Mutated scenario files, as a careless or a hostile user writes them, through
`beaconbot run`: each either runs (exit 0 or 1) or is refused with exit 2, exactly one
line on stderr, and nothing written -- never a traceback, never a hang. The mutations
are the classes found by fuzzing: values out of range or of the wrong type, huge
numbers and integers of hundreds of digits, deep nesting, control characters in keys and
names, lines of spaces, truncation, stray bytes, and files that are not scenario files
(a FIFO, a link to a device, a folder, a huge file)."""

from __future__ import annotations

import contextlib
import io
import os
import signal
from pathlib import Path

import pytest
from hypothesis import event, given
from hypothesis import strategies as st

from scenario_gen import episode_settings

from beaconbot.cli import main

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(p for p in (ROOT / "scenarios").glob("*.toml") if not p.stem.startswith("soak"))
#: a hang guard, not a timing target: a refusal takes milliseconds
HANG_S = 60


def _short(text: str) -> str:
    """The scenario made short, so a mutant that still loads runs for a moment only."""
    lines = [("duration = 1.0" if ln.startswith("duration") else ln) for ln in text.splitlines()]
    return "\n".join(lines) + "\n"


TEXTS = {p.stem: _short(p.read_text()) for p in SHIPPED}


def _on_alarm(signum, frame):
    raise TimeoutError("beaconbot run did not return: a hang")


def _cli(path: Path, out: Path) -> tuple[int, str]:
    err = io.StringIO()
    old = signal.signal(signal.SIGALRM, _on_alarm)
    signal.alarm(HANG_S)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main(["-q", "run", str(path), "--out", str(out)])
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    return rc, err.getvalue()


def _check(rc: int, err: str, out: Path) -> None:
    assert rc in (0, 1, 2), (rc, err)
    assert "Traceback" not in err, err
    if rc == 2:
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("beaconbot: error: "), err
        assert not out.exists(), "a refused run wrote its folder"


NUMBERS = st.sampled_from(["-1", "0", "-0.0", "1e300", "-1e300", "1e-300", "nan", "inf",
                           "-inf", "9" * 300, "-" + "9" * 300, "0x7fffffffffffffff",
                           "true", '"5"', "[]", "{}", "[1, 2, 3]", "1979-05-27"])
WEIRD = st.sampled_from(["\x1b[31mred\x1b[0m", "a\rb", "tab\there", "\x00", "é" * 3,
                         " " * 3000, "[" * 1000 + "]" * 1000, "{a = " * 200 + "1" + "}" * 200,
                         "[[beacons]]", "[camera]\nrate_hz = 5.0", "x.y.z = 1", '"\\u0000" = 1'])


@st.composite
def mutants(draw) -> str:
    text = TEXTS[draw(st.sampled_from(sorted(TEXTS)))]
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(lines) - 1))
        kind = draw(st.sampled_from(["value", "delete", "insert", "key", "truncate", "bytes"]))
        line = lines[i]
        if kind == "value" and "=" in line:
            lines[i] = line.split("=", 1)[0] + "= " + draw(st.one_of(NUMBERS, WEIRD.map(repr)))
        elif kind == "delete":
            del lines[i]
        elif kind == "insert":
            lines.insert(i, draw(WEIRD))
        elif kind == "key" and "=" in line:
            lines[i] = draw(WEIRD).replace("\n", "") + " =" + line.split("=", 1)[1]
        elif kind == "truncate":
            lines = lines[:i] + [line[:len(line) // 2]]
        elif kind == "bytes":
            lines[i] = line + draw(st.text(max_size=5))
        if not lines:
            lines = [""]
    return "\n".join(lines) + "\n"


#: 150 mutants in the suite (the same every time); BEACONBOT_FUZZ_EXAMPLES=N draws N new
@episode_settings("BEACONBOT_FUZZ_EXAMPLES", 150)
@given(mutants())
def test_a_mutated_file_runs_or_is_refused_in_one_line(tmp_path_factory, text):
    tmp = tmp_path_factory.mktemp("fuzz")
    f = tmp / "m.toml"
    f.write_bytes(text.encode("utf-8", "surrogatepass"))
    rc, err = _cli(f, tmp / "out")
    event(f"exit {rc}")
    _check(rc, err, tmp / "out")


def _fifo(tmp: Path) -> Path:
    p = tmp / "fifo.toml"
    os.mkfifo(p)
    return p


def _link_to_dev_zero(tmp: Path) -> Path:
    p = tmp / "zero.toml"
    p.symlink_to("/dev/zero")
    return p


def _huge(tmp: Path) -> Path:
    p = tmp / "huge.toml"
    with open(p, "wb") as f:
        f.truncate(64 * 2**20)          # sparse: 64 MiB of zero bytes
    return p


def _folder(tmp: Path) -> Path:
    p = tmp / "folder.toml"
    p.mkdir()
    return p


def _binary(tmp: Path) -> Path:
    p = tmp / "binary.toml"
    p.write_bytes(bytes(range(256)) * 4)
    return p


def _deep(tmp: Path) -> Path:
    p = tmp / "deep.toml"
    p.write_text(TEXTS["gates"] + "x = " + "[" * 5000 + "]" * 5000 + "\n")
    return p


def _spaces_header(tmp: Path) -> Path:
    p = tmp / "spaces.toml"
    p.write_text(TEXTS["gates"].replace("[camera]", "[camera" + " " * 3000 + "]", 1)
                 .replace("rate_hz = 5.0", "rate_hz = -5.0", 1))
    return p


@pytest.mark.parametrize("make", [_fifo, _link_to_dev_zero, _huge, _folder, _binary, _deep,
                                  _spaces_header], ids=lambda f: f.__name__.strip("_"))
def test_a_file_that_is_not_a_scenario_is_refused_in_one_line(make, tmp_path):
    rc, err = _cli(make(tmp_path), tmp_path / "out")
    assert rc == 2, err
    _check(rc, err, tmp_path / "out")
