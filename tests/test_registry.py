"""The registries (`beaconbot.config.names`): every name resolves to a class of its role,
the scenario loader takes registry names and importable plug-ins and refuses the rest."""

import pytest

from beaconbot.config import names
from beaconbot.config.load import ScenarioError, parse_scenario
from beaconbot.faults.base import Fault
from beaconbot.onboard.estimation.filters import BatchFilter
from beaconbot.onboard.planning.base import Planner
from beaconbot.tasks.base import TaskRules

GATES = open("scenarios/gates.toml").read()


@pytest.mark.parametrize("task", list(names.TASKS))
def test_every_task_names_its_rules_and_planner(task):
    e = names.TASKS[task]
    assert issubclass(names.resolve(e.rules), TaskRules)
    assert issubclass(names.resolve(e.planner), Planner)


def test_every_filter_fault_autopilot_and_associator_resolves():
    for entry in names.FILTERS.values():
        assert issubclass(names.resolve(entry), BatchFilter)
    for entry in names.FAULTS.values():
        cls = names.resolve(entry)
        assert issubclass(cls, Fault) and "build" in vars(cls)
    for entry in names.AUTOPILOTS.values():
        cls = names.resolve(entry)
        assert hasattr(cls, "act") and hasattr(cls, "build")
    for entry in names.ASSOCIATORS.values():
        assert hasattr(names.resolve(entry)(), "associate")


@pytest.mark.parametrize("key, value", [("filter", "beaconbot.onboard.estimation.filters:EKFBatch"),
                                        ("autopilot", "beaconbot.onboard.autopilot:Autopilot"),
                                        ("associator", "gnn"), ("filter", "ukf")])
def test_plugins_and_names_are_accepted(key, value):
    sc = parse_scenario(GATES + f'\n[control]\n{key} = "{value}"\n', "g.toml")
    assert sc.control[key] == value


@pytest.mark.parametrize("value, why", [("kalman9", "must be one of"),
                                        ("no_such_module_xyz:F", "cannot import"),
                                        ("beaconbot.onboard.estimation.filters:Nope", "has no"),
                                        (":Nope", "form")])
def test_bad_names_and_plugins_are_one_line(value, why):
    with pytest.raises(ScenarioError, match=why) as e:
        parse_scenario(GATES + f'\n[control]\nfilter = "{value}"\n', "g.toml")
    assert e.value.line().startswith("g.toml: control.filter:")


def test_the_single_run_adapters_cover_the_registry_filters():
    from beaconbot.onboard.estimation.single import ADAPTERS
    assert set(ADAPTERS) == set(names.FILTERS)
    for name, cls in ADAPTERS.items():
        assert cls.name == name
