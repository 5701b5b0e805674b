"""The paper's claims on its results, scored from its own words on any set of runs' metrics.

The claims live in one data file shipped with the package, ``ucat_twin/report/claims.toml``:
every claim of Sec. 4.2 (and the conclusion, Sec. 5) with its verbatim quotation, where it stands
(section, figure), the runs it concerns, the evaluator that scores it with the evaluator's
parameters, and the reading (why the evaluator and its parameters say what the words say).
:func:`load_claims` reads and validates it; :func:`evaluate_claims` scores every claim on the
metrics of the paper's ten runs (``metrics.json`` dicts keyed by run name ``nominal_pid``, ...,
``fr_smc``; any subset: a claim whose run is missing is "not run").

The paper prints no RMS number (Fig. 10 survives only as a caption): every claim is words. The
evaluators read the quantities the paper uses, per run from its metrics (:mod:`ucat_twin.sim.metrics`):

``accurate``       every DOF's RMS error (x, y, z, psi as in Fig. 10) at most b times its scale
                   (``[scales]``: the ellipse's smaller half-axis L_y for positions, pi for the
                   heading); ``negate = true`` scores "fails": some DOF beyond b times its scale.
                   A run that stopped early is not accurate (and fails) at every band.
``rms_ratio``      per pair [a, b] the per-DOF RMS ratios a / b, taken together as their geometric
                   mean (``combine = "geomean"``) or each on its own (``"each"``); ``relation``
                   ``lower`` (< 1), ``higher`` (> 1), ``slightly_higher`` (in (1, 1 + band]),
                   ``much_higher`` (>= 1 + band). Every pair must satisfy it. A run that stopped
                   early has an infinite RMS (counted as the worse).
``only_dof``       ``dof``'s ratio run / ref above 1 + band, each of ``others`` within
                   [1 / (1 + band), 1 + band].
``smoothness``     per pair [smoother, rougher] the mean over ``fins`` (a list, or ``"healthy"``:
                   the fins no fault touches in either run) of the command's total variation per
                   second (``signal``: ``zero_direction`` or ``amplitude``); ``relation``
                   ``lower`` (the rougher one's above the smoother one's) or ``much_lower``
                   (at least 1 + band times).
``offset``         the signed mean error of ``dof`` in ``run`` has the sign ``sign``, and both its
                   size and the error's standard deviation about it exceed those of ``ref``.
``turned_to_pi``   the share of ``run``'s ticks with ``fin``'s zero-direction at pi (nearest pi of
                   0, +-pi/2, pi) at least the band, and above ``ref``'s share.
``sign_switches``  ``fin``'s zero-direction sign changes per second higher in ``run`` than in ``ref``.
``worst_case``     ``fault``'s degradation (geometric mean of the per-DOF RMS ratios fault /
                   nominal, for ``controller``) the largest of the four single-fin faults'.
``unscored``       a claim the metrics cannot decide (its reading says why); never evaluated.

Where the words give no number, the claim is *banded*: it is scored at every value of the table's
``[bands] values`` (5 % to 100 %) and its result lists the verdict at each (``holds_at``), never
one chosen threshold. The comparisons smoothness, offset, turned_to_pi and sign_switches read
fields that a run which stopped early holds only for part of a lap: such a claim is not evaluated
(None) then. Metrics without a field an evaluator reads (written by an older version) give None
with the field named.

Result of one claim (:func:`evaluate_claims`): id, title, where, quote, runs, evaluator,
parameters, reading, banded, holds (True / False / None; None for a banded claim), bands and
holds_at (banded claims), numbers, explanation (one line), full_lap.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Callable, Mapping, Sequence

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import FIN_NAMES, GuidanceParams
from ucat_twin.report.paper import LAP_DURATION_S, PAPER_RUNS
from ucat_twin.report.runs import num, rms_of

CLAIMS_FILE = "claims.toml"
"""The claims table, a file of the ``ucat_twin.report`` package."""
DOFS: tuple[str, ...] = ("x", "y", "z", "psi")
"""The degrees of freedom of Fig. 10."""
FAULTS: tuple[str, ...] = ("rr", "rl", "fl", "fr")
"""The paper's four single-fin fault scenarios."""
SIGNALS: tuple[str, ...] = ("zero_direction", "amplitude")


@dataclass(frozen=True)
class Claim:
    """One row of the claims table."""

    id: str
    title: str
    where: str
    quote: str
    runs: tuple[str, ...]
    evaluator: str
    reading: str
    params: dict = field(default_factory=dict)

    @property
    def banded(self) -> bool:
        return EVALUATORS[self.evaluator].banded(self.params)


@dataclass(frozen=True)
class ClaimsTable:
    """The validated claims table: the band values, the scales of ``accurate``, the claims."""

    bands: tuple[float, ...]
    bands_reason: str
    scales: dict
    """DOF -> scale (m or rad) of the ``accurate`` evaluator."""
    scales_reason: str
    claims: tuple[Claim, ...]
    source: str


# -- loading ----------------------------------------------------------------------------------------
def _bad(where: str, field_: str, value, allowed: str):
    shown = repr(value)
    shown = shown if len(shown) <= 60 else shown[:57] + "..."
    return ConfigError(f"{where}: {field_}: got {shown}; allowed: {allowed}")


def _text(where, d, key, *, required=True) -> str:
    v = d.get(key)
    if v is None and not required:
        return ""
    if not isinstance(v, str) or not v.strip():
        raise _bad(where, key, v, "a non-empty string")
    return v


def _names(where, d, key, allowed: Sequence[str], *, nonempty=True) -> tuple[str, ...]:
    v = d.get(key)
    if not isinstance(v, list) or (nonempty and not v) or not all(isinstance(x, str) and x in allowed for x in v) \
            or len(set(v)) != len(v):
        raise _bad(where, key, v, f"a list of distinct names from {', '.join(allowed)}")
    return tuple(v)


def _choice(where, d, key, allowed: Sequence[str]) -> str:
    v = d.get(key)
    if v not in allowed:
        raise _bad(where, key, v, " | ".join(allowed))
    return v


def _pairs(where, d, runs) -> list[list[str]]:
    v = d.get("pairs")
    ok = isinstance(v, list) and v and all(isinstance(p, list) and len(p) == 2 and all(r in runs for r in p)
                                          and p[0] != p[1] for p in v)
    if not ok:
        raise _bad(where, "pairs", v, "a non-empty list of [run, run] pairs of two different runs of the claim's runs")
    return [list(p) for p in v]


def _run(where, d, key, runs) -> str:
    v = d.get(key)
    if v not in runs:
        raise _bad(where, key, v, "one of the claim's runs: " + ", ".join(runs))
    return v


# per evaluator: parameter check (where, raw dict, runs) -> params dict
def _p_accurate(where, d, runs):
    neg = d.get("negate", False)
    if not isinstance(neg, bool):
        raise _bad(where, "negate", neg, "true or false")
    return {"dofs": list(_names(where, d, "dofs", DOFS)), "negate": neg}


def _p_rms_ratio(where, d, runs):
    return {"pairs": _pairs(where, d, runs), "dofs": list(_names(where, d, "dofs", DOFS)),
            "combine": _choice(where, d, "combine", ("geomean", "each")),
            "relation": _choice(where, d, "relation", ("lower", "higher", "slightly_higher", "much_higher"))}


def _p_only_dof(where, d, runs):
    dof = _choice(where, d, "dof", DOFS)
    others = list(_names(where, d, "others", [x for x in DOFS if x != dof]))
    return {"run": _run(where, d, "run", runs), "ref": _run(where, d, "ref", runs), "dof": dof, "others": others}


def _p_smoothness(where, d, runs):
    fins = d.get("fins")
    if fins != "healthy":
        fins = list(_names(where, d, "fins", FIN_NAMES))
    return {"pairs": _pairs(where, d, runs), "signal": _choice(where, d, "signal", SIGNALS), "fins": fins,
            "relation": _choice(where, d, "relation", ("lower", "much_lower"))}


def _p_offset(where, d, runs):
    sign = d.get("sign")
    if sign not in (1, -1) or isinstance(sign, bool):
        raise _bad(where, "sign", sign, "1 or -1")
    return {"run": _run(where, d, "run", runs), "ref": _run(where, d, "ref", runs),
            "dof": _choice(where, d, "dof", DOFS), "sign": sign}


def _p_fin_compare(where, d, runs):
    return {"run": _run(where, d, "run", runs), "ref": _run(where, d, "ref", runs),
            "fin": _choice(where, d, "fin", FIN_NAMES)}


def _p_worst_case(where, d, runs):
    ctrl = _choice(where, d, "controller", ("pid", "smc"))
    fault = _choice(where, d, "fault", FAULTS)
    need = [f"{s}_{ctrl}" for s in ("nominal",) + FAULTS]
    if sorted(runs) != sorted(need):
        raise _bad(where, "runs", list(runs), "the controller's five runs " + ", ".join(need))
    return {"controller": ctrl, "fault": fault}


def _p_none(where, d, runs):
    return {}


_COMMON_KEYS = ("id", "title", "where", "quote", "runs", "evaluator", "reading")


def _claim(where: str, d, seen: set) -> Claim:
    if not isinstance(d, dict):
        raise _bad(where, "claim", d, "a table")
    cid = _text(where, d, "id")
    if not cid.replace("_", "").isalnum() or not cid[0].isalpha() or cid in seen:
        raise _bad(where, "id", cid, "a new name of letters, digits and _ starting with a letter")
    seen.add(cid)
    where = f"{where} {cid}"
    ev = _choice(where, d, "evaluator", tuple(EVALUATORS))
    runs = _names(where, d, "runs", PAPER_RUNS)
    spec = EVALUATORS[ev]
    params = spec.params(where, d, runs)
    extra = sorted(set(d) - set(_COMMON_KEYS) - set(spec.keys))
    if extra:
        raise _bad(where, extra[0], d[extra[0]], f"the keys of a claim ({', '.join(_COMMON_KEYS)}) and of "
                   f"evaluator {ev} ({', '.join(spec.keys) or 'none'})")
    return Claim(id=cid, title=_text(where, d, "title"), where=_text(where, d, "where"), quote=_text(where, d, "quote"),
                 runs=runs, evaluator=ev, reading=_text(where, d, "reading"), params=params)


def parse_claims(data: Mapping, source: str = CLAIMS_FILE) -> ClaimsTable:
    """A :class:`ClaimsTable` from the parsed TOML ``data``; ConfigError (one line naming the file,
    the claim, the field, the value and what is allowed) for anything the evaluators cannot use."""
    if not isinstance(data, Mapping):
        raise _bad(source, "file", data, "a table")
    bands = data.get("bands") or {}
    values = bands.get("values") if isinstance(bands, Mapping) else None
    if not (isinstance(values, list) and values
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v <= 10 for v in values)
            and list(values) == sorted(set(values))):
        raise _bad(source, "bands.values", values, "increasing numbers in (0, 10]")
    scales = data.get("scales") or {}
    pos = scales.get("position") if isinstance(scales, Mapping) else None
    guid = GuidanceParams()
    if pos not in ("l_x", "l_y"):
        raise _bad(source, "scales.position", pos, "l_x | l_y (Table 3's half-axes)")
    head = scales.get("heading_rad")
    if not (isinstance(head, (int, float)) and not isinstance(head, bool) and 0 < head <= math.pi):
        raise _bad(source, "scales.heading_rad", head, "a number in (0, pi]")
    length = float(getattr(guid, pos))
    claims_raw = data.get("claim")
    if not isinstance(claims_raw, list) or not claims_raw:
        raise _bad(source, "claim", claims_raw, "a non-empty array of [[claim]] tables")
    seen: set = set()
    claims = tuple(_claim(f"{source}: claim", d, seen) for d in claims_raw)
    return ClaimsTable(bands=tuple(float(v) for v in values), bands_reason=_text(source, bands, "reason"),
                       scales={"x": length, "y": length, "z": length, "psi": float(head)},
                       scales_reason=_text(source, scales, "reason"), claims=claims, source=source)


def load_claims(path: str | Path | None = None) -> ClaimsTable:
    """The claims table: the shipped ``claims.toml`` (``path`` None) or the file at ``path``."""
    try:
        if path is None:
            text = resources.files("ucat_twin.report").joinpath(CLAIMS_FILE).read_text(encoding="utf-8")
            source = CLAIMS_FILE
        else:
            text = Path(path).read_text(encoding="utf-8")
            source = str(path)
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path or CLAIMS_FILE}: not readable ({err})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{source}: not valid TOML ({err})") from None
    return parse_claims(data, source)


# -- quantities ---------------------------------------------------------------------------------------
class _Undecided(Exception):
    """A claim that cannot be decided on these metrics (its explanation is the message)."""


def _complete(m: dict) -> bool:
    return bool(m.get("complete", False))


def _rms(m: dict, dof: str) -> float:
    """RMS of one DOF for comparisons: a run that stopped early counts as infinitely bad."""
    if not _complete(m):
        return math.inf
    return rms_of(m, dof)


def _ratio(a: float, b: float) -> float:
    if math.isnan(a) or math.isnan(b):
        return math.nan
    if math.isinf(a) and math.isinf(b):
        return math.nan
    if b == 0.0:
        return math.inf if a > 0 else math.nan
    return a / b


def _geomean(values: Sequence[float]) -> float:
    if any(math.isnan(v) for v in values):
        return math.nan
    if any(math.isinf(v) for v in values):
        return math.nan if any(v == 0.0 for v in values) else math.inf
    if any(v == 0.0 for v in values):
        return 0.0
    return math.exp(sum(math.log(v) for v in values) / len(values))


def _field(m: dict, name: str, *keys):
    v = m.get(name)
    for k in keys:
        v = v.get(k) if isinstance(v, Mapping) else None
    if v is None:
        what = ".".join((name,) + keys)
        raise _Undecided(f"metrics of {m.get('scenario', '?')} lack {what} (an older version wrote them)")
    return num(v)


def _need_complete(ms: Mapping[str, dict], names: Sequence[str]) -> None:
    stopped = [n for n in names if not _complete(ms[n])]
    if stopped:
        raise _Undecided(f"{', '.join(stopped)} stopped early: its commands cover part of a lap only")


def _faulty_fins(m: dict) -> set:
    return {f.get("fin") for f in (m.get("faults") or []) if isinstance(f, Mapping)}


def _fmt(v: float, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:.{digits}g}"


# -- evaluators ---------------------------------------------------------------------------------------
# Each returns (verdict, numbers, explanation): verdict a bool (plain claim) or a function
# band -> bool (banded claim).
def _ev_accurate(p, ms, table):
    worst, where_, nums = -math.inf, "", {}
    for n in p["_runs"]:
        for d in p["dofs"]:
            r = _rms(ms[n], d)
            e = r / table.scales[d]
            nums[f"{n}_rms_{d}"] = r
            if math.isnan(e):
                raise _Undecided(f"{n}: no RMS of {d}")
            if e > worst:
                worst, where_ = e, f"{n} {d} {_fmt(r)} of scale {_fmt(table.scales[d])}"
    nums["largest_rms_over_scale"] = worst
    expl = f"largest RMS / scale {_fmt(worst)} ({where_})"
    if p["negate"]:
        return (lambda b: worst > b), nums, expl
    return (lambda b: worst <= b), nums, expl


def _ratios_of_pair(ms, a, b, dofs):
    return {d: _ratio(_rms(ms[a], d), _rms(ms[b], d)) for d in dofs}


def _relation(rel: str) -> Callable:
    return {"lower": lambda v, b: v < 1.0, "higher": lambda v, b: v > 1.0,
            "slightly_higher": lambda v, b: 1.0 < v <= 1.0 + b, "much_higher": lambda v, b: v >= 1.0 + b}[rel]


def _ev_rms_ratio(p, ms, table):
    values, nums, parts = [], {}, []
    for a, b in p["pairs"]:
        r = _ratios_of_pair(ms, a, b, p["dofs"])
        for d, v in r.items():
            nums[f"{a}/{b}_{d}"] = v
        if p["combine"] == "geomean":
            g = _geomean(list(r.values()))
            nums[f"{a}/{b}_geomean"] = g
            values.append(g)
            parts.append(f"{a}/{b} {_fmt(g)} (" + ", ".join(f"{d} {_fmt(v)}" for d, v in r.items()) + ")")
        else:
            values.extend(r.values())
            parts.append(f"{a}/{b} " + ", ".join(f"{d} {_fmt(v)}" for d, v in r.items()))
    if any(math.isnan(v) for v in values):
        raise _Undecided("an RMS ratio is undefined (" + "; ".join(parts) + ")")
    test = _relation(p["relation"])
    what = "geometric mean of the RMS ratios" if p["combine"] == "geomean" else "RMS ratios"
    expl = f"{what}: " + "; ".join(parts)
    if p["relation"] in ("slightly_higher", "much_higher"):
        return (lambda b: all(test(v, b) for v in values)), nums, expl
    return all(test(v, 0.0) for v in values), nums, expl


def _ev_only_dof(p, ms, table):
    r = _ratios_of_pair(ms, p["run"], p["ref"], [p["dof"]] + p["others"])
    if any(math.isnan(v) for v in r.values()):
        raise _Undecided("an RMS ratio is undefined")
    nums = {f"ratio_{d}": v for d, v in r.items()}
    x = r[p["dof"]]
    others = [r[d] for d in p["others"]]
    expl = f"RMS ratios {p['run']}/{p['ref']}: " + ", ".join(f"{d} {_fmt(v)}" for d, v in r.items())
    return (lambda b: x > 1.0 + b and all(1.0 / (1.0 + b) <= v <= 1.0 + b for v in others)), nums, expl


def _ev_smoothness(p, ms, table):
    nums, parts, ratios = {}, [], []
    for smooth, rough in p["pairs"]:
        _need_complete(ms, (smooth, rough))
        fins = p["fins"]
        if fins == "healthy":
            bad = _faulty_fins(ms[smooth]) | _faulty_fins(ms[rough])
            fins = [f for f in FIN_NAMES if f not in bad]
        vals = {}
        for n in (smooth, rough):
            vals[n] = sum(_field(ms[n], "command_tv_per_s", p["signal"], f) for f in fins) / len(fins)
            nums[f"{n}_tv_per_s"] = vals[n]
        ratio = _ratio(vals[rough], vals[smooth])
        if math.isnan(ratio):
            raise _Undecided(f"no total variation to compare ({rough} {_fmt(vals[rough])}, "
                             f"{smooth} {_fmt(vals[smooth])})")
        nums[f"{rough}/{smooth}"] = ratio
        ratios.append(ratio)
        parts.append(f"{p['signal'].replace('_', '-')} total variation per s (mean of {', '.join(fins)}) "
                     f"{rough} {_fmt(vals[rough])} rad/s, {smooth} {_fmt(vals[smooth])} rad/s, ratio {_fmt(ratio)}")
    expl = "; ".join(parts)
    if p["relation"] == "much_lower":
        return (lambda b: all(r >= 1.0 + b for r in ratios)), nums, expl
    return all(r > 1.0 for r in ratios), nums, expl


def _ev_offset(p, ms, table):
    run, ref, d = p["run"], p["ref"], p["dof"]
    _need_complete(ms, (run, ref))
    out = {}
    for n in (run, ref):
        mean = _field(ms[n], "mean_error", d)
        rms = _rms(ms[n], d)
        out[n] = (mean, math.sqrt(max(rms * rms - mean * mean, 0.0)))
    (m1, s1), (m0, s0) = out[run], out[ref]
    nums = {f"{run}_mean_error_{d}": m1, f"{run}_std_error_{d}": s1, f"{ref}_mean_error_{d}": m0,
            f"{ref}_std_error_{d}": s0}
    holds = bool(p["sign"] * m1 > 0 and abs(m1) > abs(m0) and s1 > s0)
    expl = (f"{d} error mean {_fmt(m1)} / std {_fmt(s1)} in {run} against {_fmt(m0)} / {_fmt(s0)} in {ref} "
            f"(sign wanted {'+' if p['sign'] > 0 else '-'})")
    return holds, nums, expl


def _ev_turned_to_pi(p, ms, table):
    run, ref, fin = p["run"], p["ref"], p["fin"]
    _need_complete(ms, (run, ref))
    s1 = _field(ms[run], "zero_direction_near_pi_fraction", fin)
    s0 = _field(ms[ref], "zero_direction_near_pi_fraction", fin)
    nums = {f"{run}_share_at_pi": s1, f"{ref}_share_at_pi": s0}
    expl = f"{fin} zero-direction at pi on {_fmt(s1)} of {run}'s lap, {_fmt(s0)} of {ref}'s"
    return (lambda b: s1 >= b and s1 > s0), nums, expl


def _ev_sign_switches(p, ms, table):
    run, ref, fin = p["run"], p["ref"], p["fin"]
    _need_complete(ms, (run, ref))
    r1 = _field(ms[run], "zero_direction_sign_changes_per_s", fin)
    r0 = _field(ms[ref], "zero_direction_sign_changes_per_s", fin)
    nums = {f"{run}_sign_changes_per_s": r1, f"{ref}_sign_changes_per_s": r0}
    return bool(r1 > r0), nums, f"{fin} zero-direction sign changes per s: {run} {_fmt(r1)}, {ref} {_fmt(r0)}"


def _ev_worst_case(p, ms, table):
    c = p["controller"]
    nom = f"nominal_{c}"
    if not _complete(ms[nom]):
        raise _Undecided(f"{nom} stopped early: no nominal lap to compare with")
    deg = {}
    for s in FAULTS:
        deg[s] = _geomean(list(_ratios_of_pair(ms, f"{s}_{c}", nom, DOFS).values()))
    if any(math.isnan(v) for v in deg.values()):
        raise _Undecided("an RMS ratio is undefined")
    f = p["fault"]
    holds = all(deg[f] > v for s, v in deg.items() if s != f)
    nums = {f"{s}_degradation": v for s, v in deg.items()}
    expl = f"{c.upper()} degradation against nominal (geometric mean of RMS ratios): " + ", ".join(
        f"{s.upper()} {_fmt(v)}" for s, v in deg.items())
    return holds, nums, expl


def _ev_unscored(p, ms, table):
    raise _Undecided("not scored: the metrics cannot decide it (see the reading)")


@dataclass(frozen=True)
class EvaluatorSpec:
    keys: tuple[str, ...]
    params: Callable
    evaluate: Callable
    banded: Callable = lambda params: False


EVALUATORS: dict[str, EvaluatorSpec] = {
    "accurate": EvaluatorSpec(("dofs", "negate"), _p_accurate, _ev_accurate, lambda p: True),
    "rms_ratio": EvaluatorSpec(("pairs", "dofs", "combine", "relation"), _p_rms_ratio, _ev_rms_ratio,
                               lambda p: p["relation"] in ("slightly_higher", "much_higher")),
    "only_dof": EvaluatorSpec(("run", "ref", "dof", "others"), _p_only_dof, _ev_only_dof, lambda p: True),
    "smoothness": EvaluatorSpec(("pairs", "signal", "fins", "relation"), _p_smoothness, _ev_smoothness,
                                lambda p: p["relation"] == "much_lower"),
    "offset": EvaluatorSpec(("run", "ref", "dof", "sign"), _p_offset, _ev_offset),
    "turned_to_pi": EvaluatorSpec(("run", "ref", "fin"), _p_fin_compare, _ev_turned_to_pi, lambda p: True),
    "sign_switches": EvaluatorSpec(("run", "ref", "fin"), _p_fin_compare, _ev_sign_switches),
    "worst_case": EvaluatorSpec(("controller", "fault"), _p_worst_case, _ev_worst_case),
    "unscored": EvaluatorSpec((), _p_none, _ev_unscored),
}
"""Evaluator name -> its parameter keys, parameter check, scoring function and whether it is banded."""


# -- scoring --------------------------------------------------------------------------------------------
def _lap_note(ms: Mapping[str, dict]) -> tuple[bool, str]:
    short = [n for n, m in ms.items()
             if num(m.get("duration_requested_s", m.get("duration_s"))) < LAP_DURATION_S - 0.05]
    if short:
        return False, f" (note: {', '.join(short)} shorter than one {LAP_DURATION_S:.2f} s lap)"
    return True, ""


def evaluate_claim(claim: Claim, metrics: Mapping[str, dict], table: ClaimsTable) -> dict:
    """One claim on the runs' metrics (module docstring: the result's fields)."""
    res = {"id": claim.id, "title": claim.title, "where": claim.where, "quote": claim.quote, "runs": list(claim.runs),
           "evaluator": claim.evaluator, "parameters": dict(claim.params), "reading": claim.reading,
           "banded": claim.banded, "holds": None, "numbers": {}, "full_lap": None}
    if claim.banded:
        res["bands"] = list(table.bands)
        res["holds_at"] = [None] * len(table.bands)
    present = {n: metrics[n] for n in claim.runs if n in metrics}
    missing = [n for n in claim.runs if n not in metrics]
    if claim.evaluator == "unscored":
        res["explanation"] = " ".join(claim.reading.split())
        return res
    if missing:
        res["explanation"] = f"not run: {', '.join(missing)}"
        return res
    res["full_lap"], lap = _lap_note(present)
    try:
        verdict, numbers, expl = EVALUATORS[claim.evaluator].evaluate({**claim.params, "_runs": claim.runs},
                                                                       present, table)
    except _Undecided as err:
        res["explanation"] = str(err) + lap
        return res
    res["numbers"] = numbers
    if claim.banded:
        res["holds_at"] = [bool(verdict(b)) for b in table.bands]
        expl += "; " + band_summary(table.bands, res["holds_at"])
    else:
        res["holds"] = bool(verdict)
    res["explanation"] = expl + lap
    return res


def evaluate_claims(metrics: Mapping[str, dict], table: ClaimsTable | None = None) -> list[dict]:
    """Every claim of ``table`` (default: the shipped one) on runs' metrics keyed by run name."""
    table = table if table is not None else shipped_claims()
    if not isinstance(metrics, Mapping):
        raise ConfigError(f"metrics: got {type(metrics).__name__}; allowed: a mapping run name -> metrics dict")
    return [evaluate_claim(c, metrics, table) for c in table.claims]


def band_label(b: float) -> str:
    return f"{100 * b:g} %"


def band_summary(bands: Sequence[float], holds_at: Sequence[bool | None]) -> str:
    """"holds at bands 20-100 %", "holds at no band", "holds at every band", "holds at 5 %, 50-100 %",
    "not evaluated"."""
    if all(h is None for h in holds_at):
        return "not evaluated"
    idx = [i for i, h in enumerate(holds_at) if h]
    if not idx:
        return "holds at no band"
    if len(idx) == len(bands):
        return "holds at every band"
    runs, start = [], idx[0]
    for a, b in zip(idx, idx[1:] + [None]):
        if b != a + 1:
            runs.append((start, a))
            start = b
    parts = [f"{100 * bands[s]:g}" + (f"-{100 * bands[e]:g}" if e > s else "") for s, e in runs]
    return ("holds at band " if len(idx) == 1 else "holds at bands ") + ", ".join(parts) + " %"


def verdict_text(res: dict) -> str:
    """A result's verdict in a few words: holds / does not hold / the band summary / not scored /
    not evaluated."""
    if res["evaluator"] == "unscored":
        return "not scored"
    if res["banded"]:
        return band_summary(res["bands"], res["holds_at"])
    return {True: "holds", False: "does not hold", None: "not evaluated"}[res["holds"]]


# -- flat verdicts (campaigns, sensitivity) ----------------------------------------------------------------
def verdict_rows(results: Sequence[dict]) -> list[dict]:
    """The results as one entry per yes/no verdict: a plain claim once (``id``), a banded claim once
    per band (``id@B``, B the band in %); unscored claims left out. Entries: id, claim (title),
    holds, explanation, runs."""
    out = []
    for r in results:
        if r["evaluator"] == "unscored":
            continue
        if r["banded"]:
            for b, h in zip(r["bands"], r["holds_at"]):
                out.append({"id": f"{r['id']}@{100 * b:g}", "claim": f"{r['title']} (band {band_label(b)})",
                            "holds": h, "explanation": r["explanation"], "runs": r["runs"]})
        else:
            out.append({"id": r["id"], "claim": r["title"], "holds": r["holds"], "explanation": r["explanation"],
                        "runs": r["runs"]})
    return out


def verdict_ids(table: ClaimsTable | None = None) -> tuple[str, ...]:
    """The ids of :func:`verdict_rows` for ``table`` (default the shipped one), in order."""
    table = table if table is not None else shipped_claims()
    ids = []
    for c in table.claims:
        if c.evaluator == "unscored":
            continue
        ids += [f"{c.id}@{100 * b:g}" for b in table.bands] if c.banded else [c.id]
    return tuple(ids)


_SHIPPED: list[ClaimsTable] = []


def shipped_claims() -> ClaimsTable:
    """The shipped claims table (read once)."""
    if not _SHIPPED:
        _SHIPPED.append(load_claims())
    return _SHIPPED[0]


# -- Markdown ----------------------------------------------------------------------------------------------
def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _mark(h) -> str:
    return {True: "✓", False: "✗", None: "-"}[h]


def claims_markdown(results: Sequence[dict], table: ClaimsTable | None = None) -> str:
    """The verdict table (one row per claim) and the band table (one row per banded claim, one
    column per band), for the docs to include."""
    table = table if table is not None else shipped_claims()
    lines = ["| claim | where | verdict |", "|---|---|---|"]
    for r in results:
        lines.append(f"| {_cell(r['title'])} | {_cell(r['where'])} | {verdict_text(r)} |")
    banded = [r for r in results if r["banded"]]
    if banded:
        lines += ["", "How the banded verdicts move with the band (✓ holds, ✗ does not, - not evaluated):", "",
                  "| claim | " + " | ".join(band_label(b) for b in table.bands) + " |",
                  "|---|" + "---|" * len(table.bands)]
        for r in banded:
            lines.append(f"| {_cell(r['title'])} | " + " | ".join(_mark(h) for h in r["holds_at"]) + " |")
    return "\n".join(lines) + "\n"


def findings_markdown(results: Sequence[dict], table: ClaimsTable | None = None) -> str:
    """Every claim in full: title, quotation, where, reading, verdict and the numbers behind it."""
    table = table if table is not None else shipped_claims()
    n_scored = [r for r in results if r["evaluator"] != "unscored"]
    plain = [r for r in n_scored if not r["banded"]]
    lines = ["# The paper's claims, scored", "",
             f"{len(results)} claims of the paper's Sec. 4.2 and 5; {sum(r['holds'] is True for r in plain)} of the "
             f"{len(plain)} without a band hold, {sum(r['holds'] is False for r in plain)} do not, "
             f"{sum(r['holds'] is None for r in plain)} could not be evaluated; "
             f"{len(n_scored) - len(plain)} claims are scored over the bands "
             + ", ".join(band_label(b) for b in table.bands) + ".", "",
             f"Bands: {' '.join(table.bands_reason.split())}", "",
             f"Scales of \"accurately\": {' '.join(table.scales_reason.split())}", ""]
    for i, r in enumerate(results, 1):
        lines += [f"## {i}. {r['title']}: {verdict_text(r)}", "", f"> {r['quote']}", "",
                  f"- where: {r['where']}; runs: {', '.join(r['runs'])}",
                  f"- reading ({r['evaluator']}): {' '.join(r['reading'].split())}",
                  f"- result: {r['explanation']}", ""]
    return "\n".join(lines)


def results_jsonable(results: Sequence[dict], table: ClaimsTable | None = None) -> dict:
    """The results with the table's bands and scales, for findings.json."""
    table = table if table is not None else shipped_claims()
    return {"bands": list(table.bands), "bands_reason": " ".join(table.bands_reason.split()),
            "scales": dict(table.scales), "scales_reason": " ".join(table.scales_reason.split()),
            "claims": list(results)}


__all__ = ["CLAIMS_FILE", "Claim", "ClaimsTable", "DOFS", "EVALUATORS", "band_label", "band_summary",
           "claims_markdown", "evaluate_claim", "evaluate_claims", "findings_markdown", "load_claims", "parse_claims",
           "results_jsonable", "shipped_claims", "verdict_ids", "verdict_rows", "verdict_text"]
