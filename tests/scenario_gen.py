"""Generated scenarios for the property tests: a TOML writer and hypothesis strategies
that draw valid scenarios of every task across the documented ranges (the loader's own:
beaconbot/config/tables.py and faults_table.py), from the shipped scenarios as bases."""

from __future__ import annotations

import copy
import math
import os
import tomllib
from pathlib import Path

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from beaconbot.config.names import FILTERS, TASKS

ROOT = Path(__file__).resolve().parents[1]
#: the shipped scenario each task's generated ones start from
BASES = {"beacon": "beacon", "gates": "gates", "figure_eight": "figure_eight",
         "snake": "snake", "heap": "heap", "map": "map", "moving_beacon": "moving_beacon",
         "estimate": "fig6-spin"}
BASE_DOCS = {t: tomllib.loads((ROOT / "scenarios" / f"{n}.toml").read_text())
             for t, n in BASES.items()}
#: control rates whose period is a whole number of the model's 1 ms timesteps
CONTROL_RATES = (50.0, 100.0, 125.0, 200.0, 250.0, 500.0)


def episode_settings(env: str, default: int):
    """hypothesis settings for tests that run episodes: `default` examples, the same ones
    every run; the environment variable `env` asks for that many new draws instead."""
    n = int(os.environ.get(env, str(default)))
    return settings(max_examples=n, deadline=None, derandomize=env not in os.environ,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if not isinstance(v, float) or math.isfinite(v) else "nan"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(doc: dict) -> str:
    """TOML text of a scenario document (top-level keys, tables, arrays of tables)."""
    top, tables, arrays = [], [], []
    for k, v in doc.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            arrays.append((k, v))
        else:
            top.append(f"{k} = {_value(v)}")
    out = top
    for k, t in tables:
        out += ["", f"[{k}]"] + [f"{kk} = {_value(vv)}" for kk, vv in t.items()]
    for k, items in arrays:
        for t in items:
            out += ["", f"[[{k}]]"] + [f"{kk} = {_value(vv)}" for kk, vv in t.items()]
    return "\n".join(out) + "\n"


def _maybe(draw, p_key: str, strategy, into: dict) -> None:
    """Set into[p_key] to a draw of strategy, or leave it out (the default)."""
    if draw(st.booleans()):
        into[p_key] = draw(strategy)


@st.composite
def camera_tables(draw, task: str, base: dict) -> dict:
    cam = dict(base)
    cam["rate_hz"] = draw(st.sampled_from([1.0, 2.5, 5.0, 10.0, 30.0]))
    cam["noise_deg"] = draw(st.one_of(st.just(0.0), st.floats(0.0, 5.0)))
    cam["fov_deg"] = draw(st.floats(30.0, 360.0))
    _maybe(draw, "detection_probability", st.floats(0.3, 1.0), cam)
    _maybe(draw, "clutter_rate", st.floats(0.0, 2.0), cam)
    _maybe(draw, "offset_d", st.floats(-0.3, 0.3), cam)
    _maybe(draw, "latency_s", st.floats(0.0, 0.3), cam)
    _maybe(draw, "dropout_probability", st.floats(0.0, 0.5), cam)
    _maybe(draw, "outlier_probability", st.floats(0.0, 0.2), cam)
    if TASKS[task].anonymous:
        _maybe(draw, "identities", st.booleans(), cam)
    return cam


@st.composite
def control_tables(draw) -> dict:
    ctl = {}
    _maybe(draw, "rate_hz", st.sampled_from(CONTROL_RATES), ctl)
    _maybe(draw, "v_max", st.floats(0.05, 2.0), ctl)
    _maybe(draw, "omega_max", st.floats(0.1, 20.0), ctl)
    _maybe(draw, "k_psi", st.floats(0.1, 50.0), ctl)
    _maybe(draw, "accel_max", st.floats(0.05, 20.0), ctl)
    _maybe(draw, "filter", st.sampled_from(sorted(FILTERS)), ctl)
    return ctl


@st.composite
def valid_scenarios(draw, tasks=tuple(BASES), max_duration: float = 3.0) -> dict:
    """A scenario document the loader accepts, of one of `tasks`."""
    task = draw(st.sampled_from(tasks))
    doc = copy.deepcopy(BASE_DOCS[task])
    doc["duration"] = draw(st.floats(0.2, max_duration))
    doc["seed"] = draw(st.integers(0, 2**63 - 1))
    x, y, _ = doc.get("robot", {}).get("start", [0.0, 0.0, 0.0])
    doc["robot"] = {"start": [x, y, draw(st.floats(-2 * math.pi, 2 * math.pi))]}
    doc["camera"] = draw(camera_tables(task, doc.get("camera", {})))
    if doc["camera"].get("identities") is False:
        doc["camera"]["fov_deg"] = min(doc["camera"]["fov_deg"], 180.0)
    doc["control"] = {**doc.get("control", {}), **draw(control_tables())}
    if task == "estimate":
        doc["motion"] = {"mode": "spin",
                         "v": draw(st.floats(-1.0, 1.0)),
                         "omega_amplitude": draw(st.floats(-6.0, 6.0)),
                         "omega_frequency": draw(st.floats(0.0, 20.0))}
        est = doc.setdefault("estimate", {})
        est["prior_sigma_range"] = draw(st.floats(0.01, 100.0))
        est["prior_range"] = draw(st.floats(0.05, 1000.0))
    if draw(st.booleans()):
        T = doc["duration"]
        doc["faults"] = {"drop_bursts": [{"t": draw(st.floats(0.0, 0.9)) * T,
                                          "duration": draw(st.floats(0.05, 1.0)) * T}]}
    return doc
