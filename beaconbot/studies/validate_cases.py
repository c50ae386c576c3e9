"""The validation suite's cases: reading and checking `validation/cases.toml`.

Owns what a case is (`Case`: a name, an open-loop voltage profile u(t) = (u_left,
u_right) in volts, a duration, the expectation "no-slip" or "slip" and its tolerances),
the suite of them (`Suite`), the file reader (`load_cases`, which raises `CaseError`
naming the file and the key) and the profiles' formulas (`voltage_profile`). Running
the cases and comparing the models is `beaconbot.studies.validate`'s.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from beaconbot.config.paths import ROOT
from beaconbot.errors import BeaconbotError

DEFAULT_CASES = ROOT / "validation" / "cases.toml"


class CaseError(BeaconbotError):
    """A validation case file is missing or wrong (names the file, the key and why)."""

    def __init__(self, source: object, key: str, reason: str):
        self.source, self.key, self.reason = str(source), key, reason
        where = self.source if key == "file" else f"{self.source}: {key}"
        super().__init__(f"cases file {where}: {reason}")


@dataclass(frozen=True)
class Tolerance:
    """Largest admissible errors (see cases.toml). None = not checked."""

    position_frac: float | None = None
    heading_deg: float | None = None
    v_frac: float | None = None
    omega_frac: float | None = None
    current_frac: float | None = None
    energy_residual_frac: float | None = None


_PROFILE_KEYS = {
    "ramp": {"left": float, "right": float, "ramp": float},
    "sine": {"mean": list, "amp": list, "freq": float, "phase": list, "ramp": float},
    "chirp": {"mean": float, "amp": float, "f0": float, "f1": float, "ramp": float},
    "random": {"seed": int, "modes": int, "f_lo": float, "f_hi": float, "mean": float,
               "common": float, "differential": float, "ramp": float},
}
_CASE_KEYS = {"name", "description", "profile", "duration", "expect", "tolerance",
              "tolerance_kinematic"}
_TOP_KEYS = {"duration", "sample_dt", "tolerance", "tolerance_kinematic", "case",
             "convergence"}


@dataclass(frozen=True)
class Case:
    """One case of the suite: a voltage profile run open loop for `duration` s."""

    name: str
    description: str
    profile: str
    params: dict
    duration: float
    expect: str                     # "no-slip" or "slip"
    tolerance: Tolerance
    tolerance_kinematic: Tolerance

    def voltage(self) -> Callable[[float], np.ndarray]:
        """u(t) -> (u_left, u_right) in V of this case's profile."""
        return voltage_profile(self.profile, self.params, self.duration)


@dataclass(frozen=True)
class Suite:
    """The cases of one file, the comparison grid step (s) and the convergence settings."""

    source: str
    cases: tuple[Case, ...]
    sample_dt: float
    convergence: dict = field(default_factory=dict)

    def select(self, names) -> "Suite":
        """The suite with only the named cases (all of them for no names)."""
        if not names:
            return self
        known = {c.name for c in self.cases}
        for n in names:
            if n not in known:
                raise CaseError(self.source, f"case {n!r}", f"unknown case (have {sorted(known)})")
        return dataclasses.replace(self, cases=tuple(c for c in self.cases if c.name in names))


def _number(src, key, v, kind):
    """v checked as `kind` (int, float or a [left, right] list of floats)."""
    if kind is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise CaseError(src, key, f"must be an integer, got {v!r}")
        return v
    if kind is float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise CaseError(src, key, f"must be a finite number, got {v!r}")
        return float(v)
    if kind is list:
        if (not isinstance(v, list) or len(v) != 2
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
            raise CaseError(src, key, f"must be a [left, right] pair of numbers, got {v!r}")
        return [float(x) for x in v]
    raise AssertionError(kind)


def _tolerance(src, where, table, base: Tolerance) -> Tolerance:
    """`base` with the entries of a [tolerance] table (each > 0) replaced."""
    if table is None:
        return base
    if not isinstance(table, dict):
        raise CaseError(src, where, "must be a table")
    names = {f.name for f in dataclasses.fields(Tolerance)}
    out = {}
    for k, v in table.items():
        if k not in names:
            raise CaseError(src, f"{where}.{k}", f"unknown tolerance (known: {sorted(names)})")
        v = _number(src, f"{where}.{k}", v, float)
        if v <= 0:
            raise CaseError(src, f"{where}.{k}", f"must be > 0, got {v!r}")
        out[k] = v
    return dataclasses.replace(base, **out)


def _read_toml(path: Path) -> dict:
    """The parsed cases file; CaseError if it is missing or not TOML."""
    if not path.is_file():
        raise CaseError(path, "file", "not found")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(path, "file", f"not valid TOML ({exc})") from None


def load_cases(path: str | Path | None = None) -> Suite:
    """Read and check a cases file (TOML). Raises CaseError naming the file and key."""
    path = Path(DEFAULT_CASES if path is None else path)
    doc = _read_toml(path)
    src = str(path)
    for k in doc:
        if k not in _TOP_KEYS:
            raise CaseError(src, k, f"unknown key (known: {sorted(_TOP_KEYS)})")
    duration = _number(src, "duration", doc.get("duration", 8.0), float)
    sample_dt = _number(src, "sample_dt", doc.get("sample_dt", 1e-3), float)
    if not (0 < sample_dt <= 0.1):
        raise CaseError(src, "sample_dt", f"must be in (0, 0.1] s, got {sample_dt}")
    tol = _tolerance(src, "tolerance", doc.get("tolerance"), Tolerance())
    tol_k = _tolerance(src, "tolerance_kinematic", doc.get("tolerance_kinematic"), Tolerance())
    raw = doc.get("case", [])
    if not isinstance(raw, list) or not raw:
        raise CaseError(src, "case", "needs at least one [[case]] table")
    cases = [_case(src, n, c, duration, tol, tol_k) for n, c in enumerate(raw)]
    names = [c.name for c in cases]
    if len(set(names)) != len(names):
        raise CaseError(src, "case", "case names must be unique")
    conv = _convergence(src, doc.get("convergence", {}), names)
    return Suite(source=src, cases=tuple(cases), sample_dt=sample_dt, convergence=dict(conv))


def _case(src, n: int, c: dict, duration: float, tol: Tolerance, tol_k: Tolerance) -> Case:
    """The n-th [[case]] table, checked; the file's duration and tolerances as defaults."""
    name = c.get("name")
    if not isinstance(name, str) or not name:
        raise CaseError(src, f"case[{n}].name", "missing or not a string")
    where = f"case {name!r}"
    prof = c.get("profile")
    if prof not in _PROFILE_KEYS:
        raise CaseError(src, f"{where}.profile", f"unknown profile {prof!r} "
                                                 f"(known: {sorted(_PROFILE_KEYS)})")
    params = _profile_params(src, where, c, prof)
    dur = _number(src, f"{where}.duration", c.get("duration", duration), float)
    if not (0 < dur <= 60):
        raise CaseError(src, f"{where}.duration", f"must be in (0, 60] s, got {dur}")
    expect = c.get("expect", "no-slip")
    if expect not in ("no-slip", "slip"):
        raise CaseError(src, f"{where}.expect", f"must be 'no-slip' or 'slip', got {expect!r}")
    return Case(name=name, description=str(c.get("description", "")), profile=prof,
                params=params, duration=dur, expect=expect,
                tolerance=_tolerance(src, f"{where}.tolerance", c.get("tolerance"), tol),
                tolerance_kinematic=_tolerance(src, f"{where}.tolerance_kinematic",
                                               c.get("tolerance_kinematic"), tol_k))


def _profile_params(src, where: str, c: dict, prof: str) -> dict:
    """The profile's keys of a case table, checked, with the defaults filled in (ramp:
    0 s for profile "ramp", else 1 s; phase [0, 0] for "sine")."""
    keys = _PROFILE_KEYS[prof]
    params = {}
    for k, v in c.items():
        if k in _CASE_KEYS:
            continue
        if k not in keys:
            raise CaseError(src, f"{where}.{k}", f"unknown key for profile {prof!r} "
                                                 f"(known: {sorted(keys)})")
        params[k] = _number(src, f"{where}.{k}", v, keys[k])
    params.setdefault("ramp", 0.0 if prof == "ramp" else 1.0)
    missing = set(keys) - set(params) - {"phase"}
    if missing:
        raise CaseError(src, f"{where}", f"missing keys {sorted(missing)}")
    if prof == "sine":
        params.setdefault("phase", [0.0, 0.0])
    if params["ramp"] < 0:
        raise CaseError(src, f"{where}.ramp", "must be >= 0")
    if prof == "random" and not (0 < params["f_lo"] <= params["f_hi"]) or \
            prof == "random" and params["modes"] < 1:
        raise CaseError(src, where, "random profile needs modes >= 1 and 0 < f_lo <= f_hi")
    return params


def _convergence(src, conv: dict, names: list[str]) -> dict:
    """The [convergence] table, its keys and case names checked."""
    if conv:
        for k in conv:
            if k not in ("cases", "timesteps", "timeconsts"):
                raise CaseError(src, f"convergence.{k}", "unknown key")
        for n in conv.get("cases", []):
            if n not in names:
                raise CaseError(src, "convergence.cases", f"unknown case {n!r}")
    return conv


def voltage_profile(profile: str, q: dict, duration: float) -> Callable[[float], np.ndarray]:
    """u(t) -> array (u_left, u_right) in V for one profile (formulas in cases.toml)."""
    ramp = q["ramp"]

    def env(t):
        return 1.0 if ramp <= 0 else min(max(t / ramp, 0.0), 1.0)

    if profile == "ramp":
        side = np.array([q["left"], q["right"]])
        return lambda t: env(t) * side
    if profile == "sine":
        mean, amp, ph = np.array(q["mean"]), np.array(q["amp"]), np.array(q["phase"])
        w = 2 * math.pi * q["freq"]
        return lambda t: env(t) * (mean + amp * np.sin(w * t + ph))
    if profile == "chirp":
        f0, f1, mean, amp = q["f0"], q["f1"], q["mean"], q["amp"]

        def u(t):
            s = amp * math.sin(2 * math.pi * (f0 * t + (f1 - f0) * t * t / (2 * duration)))
            return env(t) * np.array([mean - s, mean + s])
        return u
    if profile == "random":
        return _random_profile(q, env)
    raise CaseError("<profile>", "profile", f"unknown profile {profile!r}")


def _random_profile(q: dict, env) -> Callable[[float], np.ndarray]:
    """Profile "random": common and differential sums of `modes` sines each, frequencies,
    weights and phases drawn from the case's seed (in that order), times the envelope."""
    rng = np.random.default_rng(q["seed"])
    comps = []
    for amp in (q["common"], q["differential"]):
        f = rng.uniform(q["f_lo"], q["f_hi"], q["modes"])
        a = rng.uniform(0.5, 1.0, q["modes"])
        ph = rng.uniform(0, 2 * math.pi, q["modes"])
        comps.append((2 * math.pi * f, amp * a / a.sum(), ph))

    def u(t):
        c, d = (float(np.sum(a * np.sin(w * t + p))) for w, a, p in comps)
        return env(t) * np.array([q["mean"] + c - d, q["mean"] + c + d])
    return u
