"""scenario_fields(): every key of the scenario format, defined once, listed with unit, default,
allowed values and doc; the list is what the loader accepts and says."""

from __future__ import annotations

import json
import math
import re

import pytest

from ucat_twin.core.errors import ScenarioError
from ucat_twin.sim.scenario import FieldInfo, scenario_fields, scenario_from_dict

FIELDS = list(scenario_fields())
BY_KEY = {f.key: f for f in FIELDS}
_MSG_RE = re.compile(r"^(?P<file>.+?): (?P<field>\S+): (?P<problem>.+) \(got (?P<got>.+); allowed (?P<allowed>.+)\)$")


def _nest(key: str, value) -> dict:
    """{"a": {"b": value}} from "a.b" (a scenario dict with one key set)."""
    out: dict = {"name": "f"}
    parts = key.split(".")
    d = out
    for p in parts[:-1]:
        d = d.setdefault(p, {})
    d[parts[-1]] = value
    return out


def test_every_record_is_complete_and_keys_are_unique():
    assert len(BY_KEY) == len(FIELDS)
    for f in FIELDS:
        assert isinstance(f, FieldInfo)
        assert f.doc and f.allowed, f
        json.dumps(f.default)
    # the fields of the controller's model and gains are listed too
    for key in ("controller.nominal_model", "controller.nominal_scale.mass_x", "controller.nominal_scale.damping_psi",
                "controller.pid.kp", "controller.pid.ki", "controller.pid.kd", "controller.smc.k",
                "controller.smc.alpha", "controller.smc.a", "controller.a_max", "sensors.position_rate",
                "faults[].effectiveness", "base", "render.camera", "scene.kind"):
        assert key in BY_KEY, key
    assert BY_KEY["controller.a_max"].unit == "rad" and BY_KEY["controller.pid.kp"].default["x"] == 1.15


def test_the_defaults_are_the_loaders():
    d = scenario_from_dict({"name": "d"}).to_dict()
    d["controller"]["pid"] = scenario_from_dict({"name": "d", "controller": {"type": "pid"}}).to_dict()["controller"]["pid"]
    checked = 0
    for f in FIELDS:
        if f.default is None or f.key.startswith("faults[]") or f.key in ("name",):
            continue
        parts = f.key.split(".")
        if parts[:2] == ["controller", "nominal_scale"]:
            assert f.default == 1.0 and parts[2] not in d["controller"]["nominal_scale"]
            continue
        v = d
        for p in parts:
            v = v[p]
        assert v == f.default, f.key
        checked += 1
    assert checked >= 25


def test_every_listed_key_is_accepted_and_an_unlisted_one_refused():
    for f in FIELDS:
        if f.key.startswith("faults[]") or f.key in ("name", "base") or f.default is None:
            continue
        data = _nest(f.key, f.default)
        if f.key.startswith("controller.pid."):
            data["controller"]["type"] = "pid"
        scenario_from_dict(data)  # no ScenarioError: the loader knows the key and takes its default
    for bogus in ("controller.bogus", "sim.bogus", "controller.nominal_scale.bogus", "controller.smc.bogus"):
        with pytest.raises(ScenarioError, match=re.escape(bogus)):
            scenario_from_dict(_nest(bogus, 1.0))


CHOICE_KEYS = [f.key for f in FIELDS if " | " in f.allowed and not f.key.startswith("faults[]")]
BOUNDED_KEYS = [f.key for f in FIELDS
                if not f.key.startswith("faults[]") and re.fullmatch(r"[\[(][^,]+, [^,]+[\])]", f.allowed)]


@pytest.mark.parametrize("key", CHOICE_KEYS)
def test_a_word_outside_the_vocabulary_gets_the_listed_allowed_text(key):
    data = _nest(key, "no_such_word")
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(data)
    m = _MSG_RE.match(str(exc.value))
    assert m and m["field"] == key and m["allowed"] == BY_KEY[key].allowed, str(exc.value)


@pytest.mark.parametrize("key", BOUNDED_KEYS)
def test_a_number_outside_the_bounds_gets_the_listed_allowed_text(key):
    assert len(BOUNDED_KEYS) >= 17
    hi = float(BY_KEY[key].allowed.split(", ")[1][:-1])
    data = _nest(key, hi * 2.0 + 1.0)
    if key == "sim.control_period":
        data["sim"]["timestep"] = 0.001
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(data)
    m = _MSG_RE.match(str(exc.value))
    assert m and m["field"] == key and m["allowed"] == BY_KEY[key].allowed, str(exc.value)
    assert math.isfinite(hi)
