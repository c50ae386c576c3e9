"""README's examples run exactly as written.

Every fenced block that follows a `<!-- runnable -->` line is run here: a `bash` block as
one script (`set -e`: each command must exit 0) with the installed console scripts on the
PATH, a `python` block as one program; both in a fresh folder where `scenarios/` is the
repository's, so relative paths and `out/...` mean what they mean in a checkout."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MARK = "<!-- runnable -->"
BLOCK = re.compile(r"^" + re.escape(MARK) + r"\s*\n```(bash|python)\n(.*?)^```", re.M | re.S)


def runnable_blocks(text: str) -> list[tuple[str, str, int]]:
    """(language, body, line number) of each fenced block marked runnable."""
    return [(m.group(1), m.group(2), text.count("\n", 0, m.start()) + 2)
            for m in BLOCK.finditer(text)]


BLOCKS = runnable_blocks(README.read_text())


def test_readme_marks_commands_and_code_as_runnable():
    """Both kinds are marked (the test below cannot pass on an empty list), and every
    mark is followed by a block this test understands."""
    text = README.read_text()
    assert {lang for lang, _, _ in BLOCKS} == {"bash", "python"}
    assert text.count(MARK) == len(BLOCKS)


def _folder(tmp_path: Path) -> Path:
    (tmp_path / "scenarios").symlink_to(ROOT / "scenarios")
    return tmp_path


@pytest.mark.parametrize("lang,body,line", BLOCKS, ids=[f"README.md:{b[2]}" for b in BLOCKS])
def test_readme_block_runs_as_written(tmp_path, lang, body, line):
    cwd = _folder(tmp_path)
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"),
               PATH=str(Path(sys.executable).parent) + os.pathsep + os.environ["PATH"])
    if lang == "bash":
        cmd = ["bash", "-e", "-o", "pipefail", "-c", body]
    else:
        (cwd / "example.py").write_text(body)
        cmd = [sys.executable, "example.py"]
    p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, f"README.md:{line} exited {p.returncode}:\n{p.stderr[-3000:]}"
