"""The claims table (ucat_twin/report/claims.toml) and its evaluators, on synthetic metrics: each
evaluator once where its claim must hold and once where it must not, the band sweep, runs that
are missing or stopped early, metrics of an older version, and a bad table refused in one line."""

from __future__ import annotations

import math

import pytest

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import FIN_NAMES
from ucat_twin.report import claims as cl
from ucat_twin.report.paper import LAP_DURATION_S, PAPER_RUNS

BANDS = [0.05, 0.1, 0.2, 0.5, 1.0]


def metrics(name, rms=(0.05, 0.05, 0.05, 0.1), *, complete=True, faults=(), tv=None, near_pi=None, sign=None,
            mean=None, duration=LAP_DURATION_S):
    """A metrics dict as metrics.json holds it; commands default to 1 rad/s of variation on every fin."""
    x, y, z, psi = rms
    tv = {f: 1.0 for f in FIN_NAMES} | (tv or {})
    return {"scenario": name, "controller": name.rsplit("_", 1)[-1], "complete": complete,
            "faults": [{"fin": f, "kind": "dead", "time": 0.0, "effectiveness": None} for f in faults],
            "rms": {"x": x, "y": y, "z": z, "psi": psi}, "rms_position": math.sqrt(x * x + y * y + z * z),
            "duration_s": duration, "duration_requested_s": duration,
            "mean_error": {"x": 0.0, "y": 0.0, "z": 0.0, "psi": 0.0} | (mean or {}),
            "command_tv_per_s": {"zero_direction": tv, "amplitude": {f: 0.5 for f in FIN_NAMES}},
            "zero_direction_near_pi_fraction": {f: 0.0 for f in FIN_NAMES} | (near_pi or {}),
            "zero_direction_sign_changes_per_s": {f: 0.1 for f in FIN_NAMES} | (sign or {})}


def table(**claim):
    """A claims table of one claim (id "c"), the shipped bands and scales."""
    base = {"id": "c", "title": "t", "where": "w", "quote": "q", "reading": "r"}
    data = {"bands": {"values": BANDS, "reason": "r"},
            "scales": {"position": "l_y", "heading_rad": math.pi, "reason": "r"},
            "claim": [base | claim]}
    return cl.parse_claims(data, "test.toml")


def score(tab, ms):
    return cl.evaluate_claim(tab.claims[0], ms, tab)


# -- the shipped table ------------------------------------------------------------------------------
def test_shipped_table_loads_and_covers_the_papers_claims():
    t = cl.load_claims()
    ids = [c.id for c in t.claims]
    assert len(ids) == len(set(ids)) >= 25
    for need in ("nominal_accurate", "nominal_smc_lower_rms", "nominal_rr_zero_pid_oscillates_more",
                 "rr_pid_depth_offset", "rr_smc_better", "rr_smc_depth_slightly_compromised", "rr_smc_smoother",
                 "rl_pid_all_dofs_decline", "rl_smc_superior", "fl_pid_only_x", "fl_pid_rr_turns_to_pi",
                 "fl_smc_smoother", "fr_pid_fails", "fr_smc_all_dofs_better", "fr_worst_case_smc",
                 "smc_better_under_faults"):
        assert need in ids, need
    assert t.bands == tuple(BANDS)
    assert t.scales == {"x": 0.75, "y": 0.75, "z": 0.75, "psi": math.pi}  # L_y of Table 3, and pi
    for c in t.claims:
        assert c.quote and c.reading and c.where.startswith("Sec.") and set(c.runs) <= set(PAPER_RUNS)
    # the flat verdict ids: a plain claim once, a banded one per band; unscored claims left out
    ids_flat = cl.verdict_ids(t)
    n_banded = sum(c.banded for c in t.claims)
    n_plain = sum(not c.banded and c.evaluator != "unscored" for c in t.claims)
    assert len(ids_flat) == n_plain + len(BANDS) * n_banded
    assert "fl_pid_only_x@20" in ids_flat and "nominal_lag" not in ids_flat


def test_every_shipped_claim_is_not_run_without_metrics_and_decided_with_all_ten():
    res = cl.evaluate_claims({})
    assert all(r["holds"] is None and (not r["banded"] or r["holds_at"] == [None] * 5) for r in res)
    assert all(r["explanation"].startswith("not run: ") for r in res if r["evaluator"] != "unscored")
    ms = {n: metrics(n) for n in PAPER_RUNS}
    res = cl.evaluate_claims(ms)
    scored = [r for r in res if r["evaluator"] != "unscored"]
    assert all((r["holds"] is not None) != r["banded"] for r in scored)
    assert all(all(h is not None for h in r["holds_at"]) for r in scored if r["banded"])
    rows = cl.verdict_rows(res)
    assert [r["id"] for r in rows] == list(cl.verdict_ids())


# -- accurate ------------------------------------------------------------------------------------------
def test_accurate_holds_from_the_band_its_largest_error_allows():
    t = table(runs=["nominal_pid", "nominal_smc"], evaluator="accurate", dofs=["x", "y", "z", "psi"])
    # largest error / scale: z 0.12 m of 0.75 m = 0.16 (psi 0.3 rad of pi = 0.095)
    ms = {"nominal_pid": metrics("nominal_pid", (0.05, 0.05, 0.12, 0.3)), "nominal_smc": metrics("nominal_smc")}
    r = score(t, ms)
    assert r["holds_at"] == [False, False, True, True, True]
    assert r["numbers"]["largest_rms_over_scale"] == pytest.approx(0.16)
    assert "holds at bands 20-100 %" in r["explanation"]


def test_accurate_fails_at_every_band_for_a_large_error_or_a_stopped_run():
    t = table(runs=["nominal_pid"], evaluator="accurate", dofs=["x", "psi"])
    assert score(t, {"nominal_pid": metrics("nominal_pid", (0.9, 0.0, 0.0, 0.1))})["holds_at"] == [False] * 5
    stopped = metrics("nominal_pid", (0.01, 0.01, 0.01, 0.01), complete=False)
    assert score(t, {"nominal_pid": stopped})["holds_at"] == [False] * 5
    neg = table(runs=["fr_pid"], evaluator="accurate", dofs=["x", "psi"], negate=True)
    assert score(neg, {"fr_pid": metrics("fr_pid", (0.3, 0.0, 0.0, 0.1))})["holds_at"] == [True, True, True, False,
                                                                                         False]
    assert score(neg, {"fr_pid": metrics("fr_pid", complete=False)})["holds_at"] == [True] * 5


# -- rms_ratio -----------------------------------------------------------------------------------------
def test_rms_ratio_lower_by_geometric_mean_and_each():
    geo = table(runs=["rr_pid", "rr_smc"], evaluator="rms_ratio", pairs=[["rr_smc", "rr_pid"]],
                dofs=["x", "y", "z", "psi"], combine="geomean", relation="lower")
    each = table(runs=["rr_pid", "rr_smc"], evaluator="rms_ratio", pairs=[["rr_smc", "rr_pid"]],
                 dofs=["x", "y", "z", "psi"], combine="each", relation="lower")
    # SMC halves x, y, z but doubles psi: geometric mean 2^(-1/2) < 1, not every DOF lower
    ms = {"rr_pid": metrics("rr_pid", (0.1, 0.1, 0.1, 0.1)), "rr_smc": metrics("rr_smc", (0.05, 0.05, 0.05, 0.2))}
    r = score(geo, ms)
    assert r["holds"] is True and r["numbers"]["rr_smc/rr_pid_geomean"] == pytest.approx(2 ** -0.5)
    assert score(each, ms)["holds"] is False
    ms["rr_smc"] = metrics("rr_smc", (0.2, 0.2, 0.2, 0.05))
    assert score(geo, ms)["holds"] is False
    # a stopped SMC run is the worse one, a stopped PID run the worse one too
    ms["rr_smc"] = metrics("rr_smc", (0.01, 0.01, 0.01, 0.01), complete=False)
    assert score(geo, ms)["holds"] is False
    ms = {"rr_pid": metrics("rr_pid", complete=False), "rr_smc": metrics("rr_smc")}
    assert score(geo, ms)["holds"] is True and score(each, ms)["holds"] is True


def test_rms_ratio_slightly_and_much_higher_over_the_bands():
    slight = table(runs=["nominal_pid", "rr_pid"], evaluator="rms_ratio", pairs=[["rr_pid", "nominal_pid"]],
                   dofs=["x", "y", "z", "psi"], combine="geomean", relation="slightly_higher")
    much = table(runs=["nominal_pid", "rl_pid"], evaluator="rms_ratio", pairs=[["rl_pid", "nominal_pid"]],
                 dofs=["x", "y", "z", "psi"], combine="each", relation="much_higher")
    nom = metrics("nominal_pid", (0.1, 0.1, 0.1, 0.1))
    r = score(slight, {"nominal_pid": nom, "rr_pid": metrics("rr_pid", (0.13, 0.13, 0.13, 0.13))})  # +30 %
    assert r["holds_at"] == [False, False, False, True, True]
    r = score(slight, {"nominal_pid": nom, "rr_pid": metrics("rr_pid", (0.09, 0.09, 0.09, 0.09))})  # better
    assert r["holds_at"] == [False] * 5
    # every DOF at least 1.6 x nominal: significant up to the 50 % band; psi only 1.04 x: nowhere
    r = score(much, {"nominal_pid": nom, "rl_pid": metrics("rl_pid", (0.16, 0.2, 0.3, 0.4))})
    assert r["holds_at"] == [True, True, True, True, False]
    r = score(much, {"nominal_pid": nom, "rl_pid": metrics("rl_pid", (0.16, 0.2, 0.3, 0.104))})
    assert r["holds_at"] == [False] * 5


# -- only_dof ------------------------------------------------------------------------------------------
def test_only_dof_holds_on_the_window_of_bands_between_the_others_and_x():
    t = table(runs=["nominal_pid", "fl_pid"], evaluator="only_dof", run="fl_pid", ref="nominal_pid", dof="x",
              others=["y", "z", "psi"])
    nom = metrics("nominal_pid", (0.1, 0.1, 0.1, 0.1))
    # x 1.8 x nominal, the others within 15 %: affected only x for bands 20 % and 50 %
    r = score(t, {"nominal_pid": nom, "fl_pid": metrics("fl_pid", (0.18, 0.115, 0.09, 0.1))})
    assert r["holds_at"] == [False, False, True, True, False]
    # y grows as much as x: never only x
    r = score(t, {"nominal_pid": nom, "fl_pid": metrics("fl_pid", (0.18, 0.18, 0.1, 0.1))})
    assert r["holds_at"] == [False] * 5


# -- smoothness ------------------------------------------------------------------------------------------
def test_smoothness_over_the_healthy_fins():
    t = table(runs=["rr_pid", "rr_smc"], evaluator="smoothness", pairs=[["rr_smc", "rr_pid"]],
              signal="zero_direction", fins="healthy", relation="much_lower")
    # PID's healthy fins vary 3 rad/s, SMC's 1.2: ratio 2.5; RR (dead in both) is left out
    ms = {"rr_pid": metrics("rr_pid", faults=["RR"], tv={"FR": 3.0, "RL": 3.0, "FL": 3.0, "RR": 0.0}),
          "rr_smc": metrics("rr_smc", faults=["RR"], tv={"FR": 1.2, "RL": 1.2, "FL": 1.2, "RR": 50.0})}
    r = score(t, ms)
    assert r["holds_at"] == [True] * 5 and r["numbers"]["rr_pid/rr_smc"] == pytest.approx(2.5)
    ms["rr_smc"] = metrics("rr_smc", faults=["RR"], tv={"FR": 3.3, "RL": 3.3, "FL": 3.3})
    assert score(t, ms)["holds_at"] == [False] * 5
    ms["rr_smc"] = metrics("rr_smc", faults=["RR"], tv={"FR": 1.2}, complete=False)
    r = score(t, ms)
    assert r["holds_at"] == [None] * 5 and "stopped early" in r["explanation"]


def test_smoothness_of_one_fin_lower():
    t = table(runs=["nominal_pid", "nominal_smc"], evaluator="smoothness", pairs=[["nominal_smc", "nominal_pid"]],
              signal="zero_direction", fins=["RR"], relation="lower")
    ms = {"nominal_pid": metrics("nominal_pid", tv={"RR": 2.0}), "nominal_smc": metrics("nominal_smc", tv={"RR": 1.9})}
    assert score(t, ms)["holds"] is True
    ms["nominal_smc"] = metrics("nominal_smc", tv={"RR": 2.0, "FR": 0.0})  # equal on RR: not reduced
    assert score(t, ms)["holds"] is False


# -- offset, turned_to_pi, sign_switches, worst_case ------------------------------------------------------
def test_offset_needs_the_sign_and_a_larger_mean_and_spread():
    t = table(runs=["nominal_pid", "rr_pid"], evaluator="offset", run="rr_pid", ref="nominal_pid", dof="z", sign=1)
    nom = metrics("nominal_pid", (0.1, 0.1, 0.02, 0.1), mean={"z": 0.0})
    # RR: mean +0.06 m, RMS 0.1 m: spread sqrt(0.01 - 0.0036) = 0.08 m against 0.02 m
    ms = {"nominal_pid": nom, "rr_pid": metrics("rr_pid", (0.1, 0.1, 0.1, 0.1), mean={"z": 0.06})}
    r = score(t, ms)
    assert r["holds"] is True and r["numbers"]["rr_pid_std_error_z"] == pytest.approx(0.08)
    ms["rr_pid"] = metrics("rr_pid", (0.1, 0.1, 0.1, 0.1), mean={"z": -0.06})  # below the reference: wrong sign
    assert score(t, ms)["holds"] is False
    ms["rr_pid"] = metrics("rr_pid", (0.1, 0.1, 0.06, 0.1), mean={"z": 0.06})  # a pure offset, no oscillation
    assert score(t, ms)["holds"] is False


def test_turned_to_pi_share_against_the_band_and_the_nominal_lap():
    t = table(runs=["nominal_pid", "fl_pid"], evaluator="turned_to_pi", run="fl_pid", ref="nominal_pid", fin="RR")
    ms = {"nominal_pid": metrics("nominal_pid", near_pi={"RR": 0.02}),
          "fl_pid": metrics("fl_pid", faults=["FL"], near_pi={"RR": 0.3})}
    assert score(t, ms)["holds_at"] == [True, True, True, False, False]
    ms["nominal_pid"] = metrics("nominal_pid", near_pi={"RR": 0.4})  # at pi in the nominal lap already
    assert score(t, ms)["holds_at"] == [False] * 5


def test_sign_switches_more_than_the_reference():
    t = table(runs=["nominal_pid", "fr_pid"], evaluator="sign_switches", run="fr_pid", ref="nominal_pid", fin="FL")
    ms = {"nominal_pid": metrics("nominal_pid", sign={"FL": 0.05}), "fr_pid": metrics("fr_pid", sign={"FL": 0.4})}
    assert score(t, ms)["holds"] is True
    ms["fr_pid"] = metrics("fr_pid", sign={"FL": 0.05})
    assert score(t, ms)["holds"] is False


def test_worst_case_is_the_largest_degradation():
    runs = [f"{s}_smc" for s in ("nominal", "rr", "rl", "fl", "fr")]
    t = table(runs=runs, evaluator="worst_case", controller="smc", fault="fr")
    ms = {n: metrics(n, (0.1, 0.1, 0.1, 0.1)) for n in runs}
    ms["fr_smc"] = metrics("fr_smc", (0.3, 0.2, 0.1, 0.1))
    ms["rl_smc"] = metrics("rl_smc", (0.2, 0.2, 0.1, 0.1))
    assert score(t, ms)["holds"] is True
    ms["rl_smc"] = metrics("rl_smc", complete=False)  # a stopped RL lap is worse than any finished one
    assert score(t, ms)["holds"] is False
    with pytest.raises(ConfigError, match="the controller's five runs"):
        table(runs=runs[:4], evaluator="worst_case", controller="smc", fault="fr")


# -- what cannot be decided, and a bad table ----------------------------------------------------------------
def test_missing_runs_old_metrics_and_short_runs():
    t = table(runs=["nominal_pid", "fl_pid"], evaluator="turned_to_pi", run="fl_pid", ref="nominal_pid", fin="RR")
    r = score(t, {"nominal_pid": metrics("nominal_pid")})
    assert r["holds_at"] == [None] * 5 and r["explanation"] == "not run: fl_pid"
    old = metrics("fl_pid")
    del old["zero_direction_near_pi_fraction"]
    r = score(t, {"nominal_pid": metrics("nominal_pid"), "fl_pid": old})
    assert r["holds_at"] == [None] * 5 and "lack zero_direction_near_pi_fraction.RR" in r["explanation"]
    short = table(runs=["nominal_pid"], evaluator="accurate", dofs=["x"])
    r = score(short, {"nominal_pid": metrics("nominal_pid", duration=2.0)})
    assert r["full_lap"] is False and "shorter than one" in r["explanation"]


@pytest.mark.parametrize("claim, match", [
    ({"runs": ["nominal_pid"], "evaluator": "magic"}, "evaluator: got 'magic'"),
    ({"runs": ["nominal_pid"], "evaluator": "accurate", "dofs": ["x", "w"]}, "dofs: got"),
    ({"runs": ["nominal_pid", "rr_pid"], "evaluator": "rms_ratio", "pairs": [["rr_pid", "fr_pid"]], "dofs": ["x"],
      "combine": "geomean", "relation": "lower"}, "pairs: got"),
    ({"runs": ["nominal_pid", "rr_pid"], "evaluator": "rms_ratio", "pairs": [["rr_pid", "nominal_pid"]],
      "dofs": ["x"], "combine": "geomean", "relation": "somewhat"}, "relation: got 'somewhat'"),
    ({"runs": ["nominal_pid"], "evaluator": "accurate", "dofs": ["x"], "threshold": 0.1}, "threshold: got 0.1"),
    ({"runs": ["nominal_pid", "rr_pid"], "evaluator": "offset", "run": "rr_pid", "ref": "nominal_pid", "dof": "z",
      "sign": 2}, "sign: got 2"),
])
def test_a_bad_claim_is_refused_in_one_line(claim, match):
    with pytest.raises(ConfigError, match=match) as err:
        table(**claim)
    assert "\n" not in str(err.value) and str(err.value).startswith("test.toml: claim c: ")


def test_band_summary_words():
    assert cl.band_summary(BANDS, [False, True, True, False, True]) == "holds at bands 10-20, 100 %"
    assert cl.band_summary(BANDS, [False] * 5) == "holds at no band"
    assert cl.band_summary(BANDS, [True] * 5) == "holds at every band"
    assert cl.band_summary(BANDS, [None] * 5) == "not evaluated"
    assert cl.band_summary(BANDS, [False, False, True, False, False]) == "holds at band 20 %"
