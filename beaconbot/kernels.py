"""The numeric kernels of numpy and OpenBLAS, pinned so that one seed gives the same bytes
on every x86-64 CPU.

numpy picks the SIMD code of its math functions (sin, cos, arctan2, ...) when it is
imported, by the CPU it finds, and OpenBLAS picks its matrix kernels the same way (with
fused multiply-adds or without, sums in another order). The last bit of a number then
depends on the CPU, and a closed loop carries a last-bit difference into another
trajectory. Measured on one build (numpy 2.4.6, scipy 1.17.1, MuJoCo 4.0.1): the golden
digests (tests/golden) taken on an AMD EPYC without AVX-512 all differed on an Intel
Xeon with AVX-512, and all matched there with numpy's AVX-512 code switched off and
OpenBLAS on its AVX2 kernels (MuJoCo and the C library's math gave the same bits on both).

So `pin()`, run when `beaconbot` is imported and before it imports numpy, asks for that
AVX2 level on any x86-64 Linux CPU with AVX2 and FMA: `OPENBLAS_CORETYPE=Haswell`, and
on a CPU with AVX-512 `NPY_DISABLE_CPU_FEATURES=X86_V4` (numpy 2.4's name for its
AVX-512 code; an older numpy keeps its own). The cost, measured on that Xeon: none seen
in a closed-loop run (`beaconbot run` of fig6-spin, 300 s less 30 s: 131-147 us a control
step pinned, 141-145 native), whose arrays are a few rows; about 13 % on a Monte Carlo's
large arrays (`beaconbot montecarlo` of fig6-spin, 10,000 runs: 14.5-15.3 s pinned,
13.0-13.2 s native).

A variable the user set is left as it is; `BEACONBOT_NATIVE_KERNELS=1` skips the pin (each
CPU's fastest kernels, and its own last bits). Where numpy was imported before beaconbot
the pin cannot act: `STATE` says what was done, and `REPRODUCIBLE` whether the kernels are
the pinned ones (tests/test_golden.py skips its byte comparison where they are not).
"""

from __future__ import annotations

import os
import platform
import sys

#: numpy's AVX-512 code (numpy >= 2.4 names it X86_V4; what needs it goes with it)
NUMPY_OFF = "X86_V4"
#: OpenBLAS's AVX2 + FMA kernels
OPENBLAS_CORE = "Haswell"
#: the CPU flags each setting needs (Linux /proc/cpuinfo names)
AVX2 = {"avx2", "fma"}
AVX512 = {"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"}

#: what `pin` did, by library ("numpy", "openblas"): a short reason
STATE: dict[str, str] = {}
#: the kernels are the pinned ones (or the CPU has no faster ones to leave out)
REPRODUCIBLE = False


def _cpu_flags() -> set[str]:
    """The CPU's flags (/proc/cpuinfo, Linux x86-64), empty elsewhere."""
    if sys.platform != "linux" or platform.machine() not in ("x86_64", "AMD64"):
        return set()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def _numpy_at_least(major: int, minor: int) -> bool:
    from importlib.metadata import PackageNotFoundError, version
    try:
        parts = version("numpy").split(".")[:2]
        return (int(parts[0]), int(parts[1])) >= (major, minor)
    except (PackageNotFoundError, ValueError):
        return False


def pin() -> None:
    """Set the two variables (see the module docstring) unless the user did, or numpy is
    loaded already, or BEACONBOT_NATIVE_KERNELS is set."""
    global REPRODUCIBLE
    if STATE:
        return
    if os.environ.get("BEACONBOT_NATIVE_KERNELS", "") not in ("", "0"):
        STATE.update(numpy="native (BEACONBOT_NATIVE_KERNELS)", openblas="native")
        return
    if "numpy" in sys.modules:
        STATE.update(numpy="not pinned: numpy was imported before beaconbot",
                     openblas="not pinned: numpy was imported before beaconbot")
        return
    flags = _cpu_flags()
    if not AVX2 <= flags:
        STATE.update(numpy="as found (not an x86-64 Linux CPU with AVX2 and FMA)",
                     openblas="as found")
        return
    STATE["openblas"] = _setdefault("OPENBLAS_CORETYPE", OPENBLAS_CORE)
    if not AVX512 <= flags:
        STATE["numpy"] = "as found (no AVX-512)"
    elif _numpy_at_least(2, 4):
        STATE["numpy"] = _setdefault("NPY_DISABLE_CPU_FEATURES", NUMPY_OFF)
    else:
        STATE["numpy"] = "as found (numpy before 2.4 names its AVX-512 code otherwise)"
    REPRODUCIBLE = (os.environ.get("OPENBLAS_CORETYPE") == OPENBLAS_CORE
                    and (not AVX512 <= flags
                         or os.environ.get("NPY_DISABLE_CPU_FEATURES") == NUMPY_OFF))


def _setdefault(name: str, value: str) -> str:
    if name in os.environ:
        return f"{name}={os.environ[name]} (the user's)"
    os.environ[name] = value
    return f"{name}={value}"


__all__ = ["pin", "STATE", "REPRODUCIBLE"]
