"""The `[faults]` table of a scenario file (docs/robustness.md), checked into a
`beaconbot.config.schema.FaultsConfig`: camera blackouts (`drop_bursts` at given times,
or random ones at `drop_burst_rate` per s lasting `drop_burst_s`), `beacon_off`,
`slip_patches`, `saturation` and `stuck_wheel`. Times are seconds within the episode's
duration, distances metres.

The entries are checked in the order they are listed here, so that the first problem
of a file is always the one reported.
"""

from __future__ import annotations

from typing import Any

from beaconbot.config.arena import FIELD_SIZE
from beaconbot.config.checker import _Checker, _tname
from beaconbot.config.schema import WHEELS, FaultsConfig, SlipPatch

_FAULT_KEYS = ("drop_bursts", "drop_burst_rate", "drop_burst_s", "beacon_off",
               "slip_patches", "saturation", "stuck_wheel")


def _faults(c: _Checker, t: Any, n_beacons: int, duration: float) -> FaultsConfig:
    """The [faults] table of a scenario with `n_beacons` beacons, `duration` s long."""
    t = c.table(t, "faults")
    c.keys(t, "faults", _FAULT_KEYS)
    kw: dict[str, Any] = {}
    kw["drop_bursts"] = _drop_bursts(c, t, duration)
    if "drop_burst_rate" in t:
        kw["drop_burst_rate"] = c.number(t["drop_burst_rate"], "faults.drop_burst_rate",
                                         nonneg=True, hi=10.0)
    if "drop_burst_s" in t:
        kw["drop_burst_s"] = c.number(t["drop_burst_s"], "faults.drop_burst_s", positive=True,
                                      hi=60.0)
    kw["beacon_off"] = _beacon_off(c, t, n_beacons, duration)
    kw["slip_patches"] = _slip_patches(c, t)
    if "saturation" in t:
        kw.update(_saturation(c, t["saturation"], duration))
    if "stuck_wheel" in t:
        kw.update(_stuck_wheel(c, t["stuck_wheel"], duration))
    return FaultsConfig(**kw)


def _entries(c: _Checker, t: dict, key: str, fields: tuple[str, ...]) -> list[tuple[str, dict]]:
    """The list of tables at faults.<key>, each with exactly `fields` (all required):
    [(its dotted key, the table)]."""
    lst = t.get(key, [])
    if not isinstance(lst, list):
        c.fail(f"faults.{key}", f"must be a list of tables, e.g. [{{{fields[0]} = ...}}], "
                                f"got {_tname(lst)}")
    out = []
    for i, e in enumerate(lst):
        k = f"faults.{key}[{i}]"
        e = c.table(e, k)
        c.keys(e, k, fields)
        for f in fields:
            if f not in e:
                c.fail(f"{k}.{f}", "missing (required)")
        out.append((k, e))
    return out


def _time(c: _Checker, v: Any, key: str, duration: float) -> float:
    """A time within the episode: 0 <= t <= duration (s)."""
    return c.number(v, key, nonneg=True, hi=duration)


def _drop_bursts(c: _Checker, t: dict, duration: float) -> tuple:
    """faults.drop_bursts: ((start t, length), ...) of camera blackouts (s)."""
    bursts = []
    for k, e in _entries(c, t, "drop_bursts", ("t", "duration")):
        bursts.append((_time(c, e["t"], f"{k}.t", duration),
                       c.number(e["duration"], f"{k}.duration", positive=True, hi=duration)))
    return tuple(bursts)


def _beacon_off(c: _Checker, t: dict, n_beacons: int, duration: float) -> tuple:
    """faults.beacon_off: ((beacon index, t), ...), each beacon switched off once."""
    off = []
    for k, e in _entries(c, t, "beacon_off", ("beacon", "t")):
        i = c.integer(e["beacon"], f"{k}.beacon", lo=0)
        if i >= n_beacons:
            c.fail(f"{k}.beacon", f"index {i} out of range: there are {n_beacons} beacons "
                                  f"(0..{n_beacons - 1})")
        if any(j == i for j, _ in off):
            c.fail(f"{k}.beacon", f"beacon {i} is switched off twice")
        off.append((i, _time(c, e["t"], f"{k}.t", duration)))
    return tuple(off)


def _slip_patches(c: _Checker, t: dict) -> tuple[SlipPatch, ...]:
    """faults.slip_patches: floor rectangles (min, max corners, m) of lower friction."""
    patches = []
    for k, e in _entries(c, t, "slip_patches", ("min", "max", "friction")):
        lo = c.vector(e["min"], f"{k}.min", 2)
        hi = c.vector(e["max"], f"{k}.max", 2)
        for a in range(2):
            if not lo[a] < hi[a]:
                c.fail(f"{k}.max", f"must be > min in x and y, got min {list(lo)} max {list(hi)}")
            if hi[a] - lo[a] > FIELD_SIZE or max(abs(lo[a]), abs(hi[a])) > 1000.0:
                c.fail(f"{k}.max", f"the patch must fit in the field (sides <= {FIELD_SIZE:g} m)")
        mu = c.number(e["friction"], f"{k}.friction", lo=0.0, lo_open=True, hi=2.0)
        patches.append(SlipPatch(lo[0], lo[1], hi[0], hi[1], mu))
    return tuple(patches)


def _saturation(c: _Checker, s: Any, duration: float) -> dict:
    """faults.saturation: the motors' voltage limit u_max (V) from time t (s, default 0)."""
    s = c.table(s, "faults.saturation")
    c.keys(s, "faults.saturation", ("u_max", "t"))
    if "u_max" not in s:
        c.fail("faults.saturation.u_max", "missing (required)")
    return dict(u_max=c.number(s["u_max"], "faults.saturation.u_max", lo=0.0, lo_open=True,
                               hi=24.0),
                u_max_t=_time(c, s.get("t", 0.0), "faults.saturation.t", duration))


def _stuck_wheel(c: _Checker, s: Any, duration: float) -> dict:
    """faults.stuck_wheel: which wheel locks, from time t (s, default 0)."""
    s = c.table(s, "faults.stuck_wheel")
    c.keys(s, "faults.stuck_wheel", ("wheel", "t"))
    if "wheel" not in s:
        c.fail("faults.stuck_wheel.wheel", "missing (required)")
    return dict(stuck_wheel=c.string(s["wheel"], "faults.stuck_wheel.wheel", WHEELS),
                stuck_t=_time(c, s.get("t", 0.0), "faults.stuck_wheel.t", duration))
