"""The suite's hypothesis profile: every property test draws the same examples on every
run (derandomize), so the suite's verdict is a property of the code, not of the draw.
`HYPOTHESIS_PROFILE=explore` draws new examples (and more of them) for a search."""

import os

import beaconbot  # noqa: F401  (first of all: it pins numpy's kernels, beaconbot.kernels)
from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None)
settings.register_profile("explore", max_examples=500, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
