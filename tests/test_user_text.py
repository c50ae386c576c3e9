"""What users read speaks of the project only: README, docs, scenario and model comments,
help texts and docstrings name no tracker issues, no working notes and no links outside
the repository, and every repository path they name exists."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TEXT_GLOBS = ("README.md", "docs/**/*.md", "scenarios/**/*.toml", "models/**/*.xml",
              "models/**/*.md", "validation/**/*.toml", "validation/**/*.md",
              "beaconbot/**/*.py", "examples/**/*.py", "examples/**/*.toml")
#: what is not the project's: issue numbers, the working notes, links outside it (an
#: address on this machine, where the live viewer is served, is not a link out)
FOREIGN = re.compile(r"\bissues? #?\d+|\bthe issue\b|stack-facts|redesign-notes|style-anchors|"
                     r"shared/(paper|design|notes)|"
                     r"https?://(?!(?:localhost|127\.0\.0\.1|\{host\})[:/])", re.IGNORECASE)
#: repository paths named in prose
PATH = re.compile(r"(?<![\w/.])((?:beaconbot|docs|scenarios|tests|models|validation|examples)"
                  r"/[\w./-]*\w)")


def _files():
    seen = set()
    for g in TEXT_GLOBS:
        for p in sorted(ROOT.glob(g)):
            if p.is_file() and p not in seen and ".venv" not in p.parts:
                seen.add(p)
                yield p


FILES = list(_files())


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_user_text_names_only_the_project(path):
    bad = [f"{n}: {m.group(0)}" for n, line in enumerate(path.read_text().splitlines(), 1)
           for m in [FOREIGN.search(line)] if m]
    assert not bad, "; ".join(bad)


@pytest.mark.parametrize("path", [p for p in FILES if p.suffix in (".md", ".toml")],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_paths_named_in_prose_exist(path):
    missing = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        for m in PATH.finditer(line):
            name = m.group(1).split("::")[0]
            if not (ROOT / name).exists() and not (path.parent / name).exists():
                missing.append(f"{n}: {name}")
    assert not missing, "; ".join(missing)
