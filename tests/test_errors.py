"""Every error a user can cause pickles to the same line (worker processes send them to
the parent, which prints them)."""

from __future__ import annotations

import importlib
import pickle
import pkgutil

import pytest

import beaconbot
from beaconbot.errors import BeaconbotError


def _all_error_classes():
    for m in pkgutil.walk_packages(beaconbot.__path__, "beaconbot."):
        if m.name.startswith(("beaconbot.studies.validate_report",)):
            continue
        importlib.import_module(m.name)
    seen, todo = [], [BeaconbotError]
    while todo:
        c = todo.pop()
        seen.append(c)
        todo += c.__subclasses__()
    return sorted(set(seen), key=lambda c: c.__qualname__)


#: constructor arguments of the errors whose signature is not (message,)
ARGS = {"ScenarioError": ("a.toml", "camera.rate_hz", "must be > 0"),
        "ParameterError": ("k_t", -1.0, "must be > 0"),
        "ModelError": ("robot.xml", "does not compile"),
        "CaseError": ("cases.toml", "cases[0].name", "missing")}


@pytest.mark.parametrize("cls", _all_error_classes(), ids=lambda c: c.__name__)
def test_every_error_pickles_to_the_same_line(cls):
    err = cls(*ARGS.get(cls.__name__, ("something is wrong\nhere",)))
    if cls.__name__ == "ScenarioError":     # a line number found after it was raised
        err.lineno = 7
        err.args = (err.line(),)
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is cls
    assert back.line() == err.line() and str(back) == str(err)


def test_a_workers_scenario_error_reaches_the_parent():
    from concurrent.futures import ProcessPoolExecutor

    from beaconbot.config.load import parse_scenario
    with ProcessPoolExecutor(1) as pool:
        with pytest.raises(BeaconbotError) as got:
            pool.submit(parse_scenario, 'name = "x"\ntask = "beacon"\nduration = -1\n',
                        "w.toml").result()
    assert got.value.line() == "w.toml: duration: must be > 0, got -1 (line 3)"
