"""Property-based fuzz of the scenario loader: any TOML text, any mutated shipped file and any
dict either loads into a Scenario or raises ScenarioError with a one-line message; never another
exception. Bounded and derandomized so that CI is deterministic."""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ucat_twin.core.errors import ScenarioError
from ucat_twin.sim.scenario import SCENARIO_DIR, _TABLES, _FAULT_KEYS, _TOP_KEYS, Scenario, load_scenario, scenario_from_dict

FUZZ = settings(max_examples=200, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

SHIPPED = sorted(SCENARIO_DIR.glob("*.toml"))
SHIPPED_TEXT = [p.read_text(encoding="utf-8") for p in SHIPPED]
NOMINAL = load_scenario(SCENARIO_DIR / "nominal_smc.toml").to_dict()

# the vocabulary the loader knows, so that random documents often get past the first check
WORDS = list(_TOP_KEYS) + list(_TABLES) + ["faults"] + [k for ks in _TABLES.values() for k in ks] + \
    list(_FAULT_KEYS) + ["FR", "RR", "RL", "FL", "dead", "stuck", "partial", "pid", "smc", "open_loop",
                         "heaviside", "los", "paper", "known", "detector", "chase", "top", "x", "z", "psi"]

scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, 2, 3, 5, 10, 0.0, 0.002, 0.01, 0.5, 1.2, 3.2, 30.0, 104.72, 540, 960, -1]),
    st.sampled_from(WORDS),
    st.text(max_size=12),
)
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=7),
                                                         st.dictionaries(st.sampled_from(WORDS), inner, max_size=4)),
                      max_leaves=12)
python_oddities = st.one_of(st.none(), st.just(object()), st.just({1, 2}), st.just(b"bytes"),
                            st.tuples(st.floats(), st.floats(), st.floats()), st.just(10**5000))


def _assert_loads_or_scenario_error(fn, *args, **kwargs) -> None:
    try:
        out = fn(*args, **kwargs)
    except ScenarioError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg and "\r" not in msg, repr(msg)
        assert ": " in msg
        return
    assert isinstance(out, Scenario)
    # a scenario that loads is really valid: finite, in range, and serialisable
    assert math.isfinite(out.duration) and out.duration > 0
    assert out.sim.substeps >= 1
    assert all(0 <= f.time < out.duration for f in out.faults)
    json.dumps(out.to_dict())


# ----------------------------------------------------------------------------- text


def _load_text(text: str) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "fuzz.toml"
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        _assert_loads_or_scenario_error(load_scenario, path)


@FUZZ
@given(st.text(max_size=300))
def test_any_text(text):
    _load_text(text)


@FUZZ
@given(st.binary(max_size=300))
def test_any_bytes(raw):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "fuzz.toml"
        path.write_bytes(raw)
        _assert_loads_or_scenario_error(load_scenario, path)


@st.composite
def mutated_shipped(draw):
    text = draw(st.sampled_from(SHIPPED_TEXT))
    for _ in range(draw(st.integers(1, 4))):
        pos = draw(st.integers(0, len(text)))
        op = draw(st.sampled_from(["delete", "insert", "replace", "duplicate_line"]))
        piece = draw(st.one_of(st.sampled_from(['"', "=", "[", "]", "\n", "-", "#", "0", ".", "e9", "nan",
                                                ",", "[[faults]]\n", "true", "'"] + WORDS),
                               st.text(max_size=4)))
        if op == "delete":
            text = text[:pos] + text[pos + draw(st.integers(1, 8)):]
        elif op == "insert":
            text = text[:pos] + piece + text[pos:]
        elif op == "replace":
            text = text[:pos] + piece + text[pos + len(piece):]
        else:
            lines = text.splitlines(keepends=True)
            if lines:
                i = draw(st.integers(0, len(lines) - 1))
                lines.insert(i, lines[i])
                text = "".join(lines)
    return text


@FUZZ
@given(mutated_shipped())
def test_mutated_shipped_files(text):
    # a mutated child keeps its base (nominal_*.toml) reachable: write it beside the real files
    with tempfile.TemporaryDirectory(dir=None) as d:
        path = Path(d) / "fuzz.toml"
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        for base in ("nominal_pid.toml", "nominal_smc.toml"):
            (Path(d) / base).write_text((SCENARIO_DIR / base).read_text())
        _assert_loads_or_scenario_error(load_scenario, path)


# ----------------------------------------------------------------------------- dicts


@FUZZ
@given(st.dictionaries(st.one_of(st.sampled_from(WORDS), st.text(max_size=6), st.integers()),
                       st.one_of(values, python_oddities), max_size=8))
def test_any_dict(data):
    _assert_loads_or_scenario_error(scenario_from_dict, data)


@st.composite
def perturbed_nominal(draw):
    """The nominal scenario's dict with one to three fields replaced, deleted or added."""
    data = json.loads(json.dumps(NOMINAL))
    data["faults"] = draw(st.lists(st.fixed_dictionaries(
        {"fin": st.sampled_from(["FR", "RR", "RL", "FL"]), "kind": st.sampled_from(["dead", "stuck", "partial"])},
        optional={"time": st.floats(-1, 200), "effectiveness": st.floats(-0.5, 1.5)}), max_size=4))
    for _ in range(draw(st.integers(1, 3))):
        table = draw(st.sampled_from(list(_TABLES) + ["<top>"]))
        if table == "<top>":
            key = draw(st.sampled_from(list(_TOP_KEYS) + ["faults"]))
            target = data
        else:
            key = draw(st.sampled_from(_TABLES[table] + ("bogus",)))
            target = data.setdefault(table, {})
        if draw(st.booleans()):
            target[key] = draw(st.one_of(values, python_oddities))
        else:
            target.pop(key, None)
    return data


@FUZZ
@given(perturbed_nominal())
def test_perturbed_nominal_dict(data):
    _assert_loads_or_scenario_error(scenario_from_dict, data, source="fuzz", base_dir=SCENARIO_DIR)


@FUZZ
@given(st.one_of(values, python_oddities))
def test_not_a_dict(data):
    _assert_loads_or_scenario_error(scenario_from_dict, data)
