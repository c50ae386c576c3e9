"""The golden digests: every shipped scenario (its own seed and three more), every fault
path, the batch engine and the estimator Monte Carlo give the bytes recorded in
tests/golden/digests.json (see tests/golden/capture.py, which also regenerates them).

Bit-identity is a property of one build of numpy, scipy and MuJoCo, with numpy's and
OpenBLAS's kernels pinned (`beaconbot.kernels`: the same bytes on x86-64 CPUs with AVX-512
and without): on other versions than those the digests were taken on, or where the kernels
are not pinned, the comparison is skipped with the reason."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from beaconbot import kernels

sys.path.insert(0, str(Path(__file__).parent / "golden"))
import capture  # noqa: E402

DIGESTS = json.loads(capture.DIGESTS.read_text())


@pytest.mark.parametrize("group", capture.DEFAULT_GROUPS)
def test_outputs_are_byte_identical_to_the_golden_digests(group, tmp_path):
    if not kernels.REPRODUCIBLE:
        pytest.skip(f"numpy's and OpenBLAS's kernels not pinned: {kernels.STATE}")
    if DIGESTS["versions"] != capture.versions():
        pytest.skip(f"digests taken on {DIGESTS['versions']}, this is {capture.versions()}")
    got = capture.GROUPS[group](tmp_path)
    want = DIGESTS["groups"][group]
    if group == "paths" and "pixels" not in got:
        want = {k: v for k, v in want.items() if k != "pixels"}     # no EGL here
    diff = sorted(k for k in set(want) | set(got) if want.get(k) != got.get(k))
    assert not diff, f"{len(diff)} case(s) changed: {', '.join(diff)}"
