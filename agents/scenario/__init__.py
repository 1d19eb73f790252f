"""Scenarios: the one import for loading a TOML scenario and the types it builds.

The room reads a scenario file into frozen dataclasses (``spec``) and validates every key at
once (``load`` and ``reader``; ``graph``, ``faults`` and ``deploy`` for their tables), raising
one ``ScenarioError`` with every problem. Precedence, in one place: ``--set`` overrides >
the scenario file > the defaults (the paper's Table 3 gains and Section 5 model). It imports
only the mathematics beside it (``zenform.agents``), never the runtime or the CLI.
docs/scenarios.md.
"""

from __future__ import annotations

from zenform.agents.errors import Problem, ScenarioError
from zenform.agents.formation import SHAPES
from zenform.agents.leader import TRAJECTORIES
from zenform.agents.scenario.deploy import DEPLOY_KEYS, check_hosts, check_place
from zenform.agents.scenario.faults import (
    BURST_KEYS,
    FAULT_KEYS,
    LINK_KEYS,
    NO_FAULTS,
    BurstSpec,
    FaultsSpec,
    LinkSpec,
    OutageSpec,
)
from zenform.agents.scenario.load import apply_overrides, build, load_scenario, parse_override, scenario_from_dict
from zenform.agents.scenario.reader import SCHEMA, _Reader
from zenform.agents.scenario.spec import (
    COMPENSATIONS,
    INTEGRATORS,
    LAWS,
    PREDICTORS,
    SIGNS,
    AgentSpec,
    ControllerSpec,
    FollowersSpec,
    FormationSpec,
    LeaderSpec,
    PaperTables,
    Scenario,
    ScenarioLike,
    TimeSpec,
    TriggerSpec,
)

__all__ = [
    "AgentSpec", "BURST_KEYS", "BurstSpec", "COMPENSATIONS", "ControllerSpec", "DEPLOY_KEYS", "FAULT_KEYS",
    "FaultsSpec", "FollowersSpec", "FormationSpec", "INTEGRATORS", "LAWS", "LINK_KEYS", "LeaderSpec", "LinkSpec",
    "NO_FAULTS", "OutageSpec", "PREDICTORS", "PaperTables", "Problem", "SCHEMA", "SHAPES", "SIGNS", "Scenario",
    "ScenarioError", "ScenarioLike", "TRAJECTORIES", "TimeSpec", "TriggerSpec", "_Reader", "apply_overrides",
    "build", "check_hosts", "check_place", "load_scenario", "parse_override", "scenario_from_dict",
]
