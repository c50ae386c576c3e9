"""beaconbot: the Zenkevich-Nazarova beacon-navigating robot on MuJoCo.

The Python API (docs/architecture.md): `run_episode(scenario, ...)` runs one episode and
returns its record; `Episode(scenario, ...)` steps one yourself; `make_env(scenario, ...)`
is the same episode as a dm_env environment through dm_control; `load_scenario(path)`
reads and checks a scenario file. Imported on first use, so `import beaconbot` is cheap.

Importing beaconbot first pins numpy's and OpenBLAS's kernels to one level on every x86-64
CPU, so that one seed gives the same bytes on any of them (`beaconbot.kernels`).
"""

from __future__ import annotations

from beaconbot import kernels as _kernels

_kernels.pin()

_API = {"run_episode": "beaconbot.episode.loop", "Episode": "beaconbot.episode.loop",
        "make_env": "beaconbot.episode.env", "load_scenario": "beaconbot.config.load"}

__all__ = sorted(_API)


def __getattr__(name: str):
    if name in _API:
        import importlib
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'beaconbot' has no attribute {name!r}")
