"""docs/outputs.md lists every column of every CSV in the code's order (the page cannot
drift from the writers)."""

import re
from pathlib import Path

import pytest

from beaconbot.commands.layouts import COLUMNS as LAYOUT_COLUMNS
from beaconbot.episode.record import TRAJECTORY_COLUMNS
from beaconbot.io.estimate_csv import ESTIMATE_COLUMNS, MEASUREMENT_COLUMNS
from beaconbot.studies.montecarlo import CSV_COLUMNS

DOC = Path(__file__).resolve().parents[1] / "docs" / "outputs.md"


def _table_after(heading: str) -> list[str]:
    """The first column of the table under the `### heading...` line."""
    text = DOC.read_text()
    start = text.index(f"### `{heading}`")
    rows = []
    for line in text[start:].splitlines()[1:]:
        if line.startswith("#"):
            break
        m = re.match(r"\| `([^`]+)` \|", line)
        if m:
            rows.append(m.group(1))
    return rows


@pytest.mark.parametrize("name,columns", [
    ("trajectory.csv", TRAJECTORY_COLUMNS), ("measurements.csv", MEASUREMENT_COLUMNS),
    ("estimates.csv", ESTIMATE_COLUMNS), ("montecarlo.csv", CSV_COLUMNS),
    ("layouts.csv", LAYOUT_COLUMNS), ("map.csv", ("beacon", "x", "y", "p11", "p12", "p22")),
])
def test_every_column_is_documented_in_order(name, columns):
    assert _table_after(name) == list(columns)


def test_map_csv_header_is_the_documented_one(tmp_path):
    """map.csv's header as the writer writes it."""
    import inspect

    from beaconbot.io import outputs
    assert '"beacon,x,y,p11,p12,p22"' in inspect.getsource(outputs)


def test_summary_keys_are_documented(tmp_path):
    from beaconbot.cli import main
    import json
    sc = Path(__file__).resolve().parents[1] / "scenarios" / "beacon.toml"
    main(["-q", "run", str(sc), "--out", str(tmp_path / "b")])
    keys = json.loads((tmp_path / "b" / "summary.json").read_text())
    text = DOC.read_text()
    missing = [k for k in keys if f"`{k}`" not in text]
    assert not missing, missing
