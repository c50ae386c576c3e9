"""beaconbot.kernels: importing beaconbot before numpy pins numpy's and OpenBLAS's kernels
(one level on every x86-64 CPU, so one seed gives the same bytes on each), leaves a
variable the user set alone, and can be switched off. Each case in a fresh interpreter:
the kernels are chosen when numpy and OpenBLAS load."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from beaconbot import kernels

PROBE = """
import json, os, sys
{first}
from beaconbot import kernels
import numpy
feats = numpy._core._multiarray_umath.__cpu_features__
print(json.dumps(dict(state=kernels.STATE, ok=kernels.REPRODUCIBLE,
                      v4=bool(feats.get("X86_V4", False)),
                      core=os.environ.get("OPENBLAS_CORETYPE"),
                      npy=os.environ.get("NPY_DISABLE_CPU_FEATURES"))))
"""


def _probe(env_extra: dict, first: str = "import beaconbot") -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES",
                        "BEACONBOT_NATIVE_KERNELS")}
    env.update(env_extra)
    out = subprocess.run([sys.executable, "-c", PROBE.format(first=first)], env=env,
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_importing_beaconbot_first_pins_the_kernels_where_the_cpu_has_faster_ones():
    got = _probe({})
    flags = kernels._cpu_flags()
    if not kernels.AVX2 <= flags:
        assert got["core"] is None and not got["ok"] and "as found" in got["state"]["numpy"]
        return
    assert got["core"] == kernels.OPENBLAS_CORE and got["ok"]
    if kernels.AVX512 <= flags and kernels._numpy_at_least(2, 4):
        assert got["npy"] == kernels.NUMPY_OFF and not got["v4"]     # AVX-512 code off
    else:
        assert got["npy"] is None


def test_a_variable_the_user_set_is_kept():
    got = _probe({"OPENBLAS_CORETYPE": "Zen"})
    assert got["core"] == "Zen"
    if kernels.AVX2 <= kernels._cpu_flags():
        assert "the user's" in got["state"]["openblas"] and not got["ok"]


def test_native_kernels_on_request_and_where_numpy_came_first():
    native = _probe({"BEACONBOT_NATIVE_KERNELS": "1"})
    assert native["core"] is None and native["npy"] is None and not native["ok"]
    late = _probe({}, first="import numpy")
    assert late["core"] is None and not late["ok"]
    assert "imported before beaconbot" in late["state"]["numpy"]
