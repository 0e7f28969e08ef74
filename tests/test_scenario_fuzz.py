"""Property-based test: random mutations of the shipped scenarios never crash the loader.

Each mutated document is either accepted or rejected with a ScenarioError (exit code 2
on the command line) whose message names the source, a key and what is allowed.
"""

from __future__ import annotations

import math

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pendulum3d.cosim.scenario import ScenarioError, load_scenario
from pendulum3d.cosim.scenario.schema import TOP_LEVEL

from .conftest import SCENARIOS

DOCUMENTS = [yaml.safe_load(path.read_text()) for path in sorted(SCENARIOS.glob("*.yaml"))]

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, 0.008, 0.001, 0.0085, 2.0, -1.0, math.pi]),
    st.text(max_size=12),
    st.sampled_from(
        [
            "image",
            "geometric",
            "ramp_circle",
            "regulation",
            "robust_tracking",
            "state_feedback",
            "jacobi",
            "gauss-seidel",
            "1.72",
            "",
            "nan",
        ]
    ),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=3),
        st.dictionaries(st.text(max_size=8), inner, max_size=3),
    ),
    max_leaves=6,
)
keys = st.one_of(
    st.sampled_from(
        [
            *TOP_LEVEL,
            "window_start",
            "initial",
            "psi_deg",
            "vartheta",
            "x",
            "period",
            "delay",
            "mode",
            "noise_px",
            "kind",
            "radius",
            "omega",
            "omega_rate",
            "design",
            "R_diag",
            "fmu",
            "l",
            "alpha_deg",
            "V_limit",
            "K[1,1]",
            "stop_tme",
        ]
    ),
    st.text(max_size=10),
)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*prefix, key))


@st.composite
def mutated_documents(draw):
    document = yaml.safe_load(yaml.safe_dump(draw(st.sampled_from(DOCUMENTS))))
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(document))
        path = draw(st.sampled_from(paths))
        action = draw(st.sampled_from(["replace", "delete", "add", "rename"]))
        if not path:
            if action == "replace":
                document = draw(values)
                if not isinstance(document, dict):
                    return document
            continue
        parent = document
        for key in path[:-1]:
            parent = parent[key]
        last = path[-1]
        if action == "replace":
            parent[last] = draw(values)
        elif action == "delete":
            del parent[last]
        elif action == "add" and isinstance(parent[last], dict):
            parent[last][draw(keys)] = draw(values)
        elif action == "rename":
            parent[draw(keys)] = parent.pop(last)
    return document


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_documents())
def test_mutated_scenarios_are_accepted_or_rejected_cleanly(document):
    if not isinstance(document, dict):
        return  # the CLI rejects a non-mapping file before load_scenario (test_scenario.py)
    try:
        scenario = load_scenario(document)
    except ScenarioError as error:
        message = str(error)
        assert message.startswith("<scenario>: ") or message.startswith("command line: ")
        assert " is not allowed: " in message and "\n" not in message
        return
    assert scenario.stop_time > 0 and scenario.step > 0
    assert math.isfinite(scenario.stop_time)
