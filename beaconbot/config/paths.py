"""Where the project's files are: the checkout's top-level folders (the package is
installed in editable mode from the checkout, `./bb`)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MODELS_DIR = ROOT / "models"
SCENARIOS_DIR = ROOT / "scenarios"
VALIDATION_DIR = ROOT / "validation"
DOCS_DIR = ROOT / "docs"
