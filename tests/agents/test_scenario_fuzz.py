"""Property tests: whatever the loader is fed, it returns a Scenario or raises ScenarioError."""

import tomllib

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.conftest import PAPER
from zenform.agents.errors import ScenarioError
from zenform.agents.scenario import SCHEMA, load_scenario, scenario_from_dict

BASE = tomllib.loads(PAPER.read_text())
# the paper on a generated graph and layout, and a plug-in law's minimal scenario
GENERATED = {**BASE, "graph": {"type": "ring", "n": 4, "leader": [0]}, "followers": {"layout": "random", "seed": 1}}
PLUGIN = {"name": "p", "seed": 1, "time": {"duration": 0.1, "tick": 0.01},
          "graph": {"type": "k_nearest", "n": 5, "k": 2}, "agent": {"class": "m:C", "params": {"a": 1}}}

scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=5),
                                                       st.dictionaries(st.text(max_size=6), inner, max_size=4)),
                      max_leaves=20)
keys = st.sampled_from([(sec, key) for sec, table in SCHEMA.items() for key in table] + [("bogus", "x"), ("", "time")])


def _set(data, sec, key, value):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    if sec == "":
        data[key] = value
    elif isinstance(data.get(sec), dict):
        data[sec][key] = value
    else:
        data[sec] = {key: value}
    return data


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from([BASE, GENERATED, PLUGIN]), st.lists(st.tuples(keys, values), min_size=1, max_size=4))
def test_wrong_types_give_only_scenario_errors(base, changes):
    data = base
    for (sec, key), value in changes:
        if value is None:
            continue
        data = _set(data, sec, key, value)
    try:
        scenario_from_dict(data)
    except ScenarioError as exc:
        assert exc.problems and all(p.key and p.reason for p in exc.problems)


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.sampled_from(list(SCHEMA) + ["x"]), values, max_size=6))
def test_whole_tables_replaced(data):
    try:
        scenario_from_dict(data)
    except ScenarioError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_malformed_toml_text(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "s.toml"
    path.write_text(text)
    try:
        load_scenario(path)
    except ScenarioError:
        pass


names = st.sampled_from(["ring", "k_nearest", "random_geometric", "complete", "circle", "grid", "random", "x"])
small = st.one_of(st.integers(-3, 12), st.floats(-1, 2), st.booleans(), names,
                  st.lists(st.integers(-1, 6), max_size=4))
graph_keys = st.sampled_from([("graph", k) for k in ("type", "n", "k", "radius", "seed", "directed", "leader")]
                             + [("followers", k) for k in ("layout", "scale", "seed")] + [("agent", "class")])


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from([GENERATED, PLUGIN]), st.lists(st.tuples(graph_keys, small), min_size=1, max_size=5))
def test_generator_keys_give_only_scenario_errors(base, changes):
    # values near the valid ones, so the generators themselves run on odd combinations
    data = base
    for (sec, key), value in changes:
        data = _set(data, sec, key, value)
    try:
        sc = scenario_from_dict(data)
    except ScenarioError as exc:
        assert exc.problems and all(p.key and p.reason for p in exc.problems)
    else:
        assert sc.adjacency.shape == (sc.n_followers, sc.n_followers)
        assert sc.leader_weights.shape == (sc.n_followers,)
