"""The paper's findings on any set of runs' metrics: the claims table of :mod:`.claims` scored.

:func:`claims_from_metrics` takes the metrics of the paper's ten runs (``metrics.json`` dicts,
as :func:`ucat_twin.sim.metrics.compute_metrics` makes them, keyed by run name ``nominal_pid``,
..., ``fr_smc``; any subset) and returns one result per claim (:func:`.claims.evaluate_claims`).
:func:`findings_from_metrics` gives the same as flat yes/no verdicts, one per plain claim and
one per band of a banded claim (:func:`.claims.verdict_rows`: id, claim, holds, explanation,
runs), which is what a campaign counts per design point and the sensitivity study per plant."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.report.claims import evaluate_claims, verdict_ids, verdict_rows
from ucat_twin.report.runs import Run, load_runs
from ucat_twin.report.schema import FINDINGS_FIELDS, check_metrics

FINDING_IDS: tuple[str, ...] = verdict_ids()
"""The ids of the flat verdicts, in the claims table's order (a banded claim as ``id@B``)."""


def _checked(metrics: Mapping[str, dict]) -> Mapping[str, dict]:
    if not isinstance(metrics, Mapping):
        raise ConfigError(f"metrics: got {type(metrics).__name__}; allowed: a mapping run name -> metrics dict")
    for name, m in metrics.items():
        check_metrics(m, f"metrics of {name!r}", FINDINGS_FIELDS)
    return metrics


def claims_from_metrics(metrics: Mapping[str, dict]) -> list[dict]:
    """Every claim of the shipped table scored on runs' metrics keyed by run name (other names are
    ignored). ConfigError for a metrics dict whose fields the claims read
    (:data:`~ucat_twin.report.schema.FINDINGS_FIELDS`) break the schema."""
    return evaluate_claims(_checked(metrics))


def findings_from_metrics(metrics: Mapping[str, dict]) -> list[dict]:
    """:func:`claims_from_metrics` as flat yes/no verdicts (ids :data:`FINDING_IDS`)."""
    return verdict_rows(claims_from_metrics(metrics))


def _paper_metrics(runs: Sequence[Run]) -> dict[str, dict]:
    return {r.name: r.metrics for r in runs if r.slot is not None}


def claims_of_runs(runs: Sequence[Run]) -> list[dict]:
    """:func:`claims_from_metrics` of loaded runs (the paper's ten among them)."""
    return claims_from_metrics(_paper_metrics(runs))


def findings_of_runs(runs: Sequence[Run]) -> list[dict]:
    """:func:`findings_from_metrics` of loaded runs."""
    return findings_from_metrics(_paper_metrics(runs))


def findings(run_dirs: Iterable[str | Path]) -> list[dict]:
    """The flat verdicts on the runs in ``run_dirs``; reads only metrics.json (but checks each
    folder holds log.csv too)."""
    return findings_of_runs(load_runs(run_dirs, with_log=False))


def findings_jsonable(obj):
    """``obj`` with non-finite floats as None and numpy scalars as Python ones, for JSON."""
    if isinstance(obj, dict):
        return {k: findings_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [findings_jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.generic):
        return findings_jsonable(obj.item())
    return obj


__all__ = ["FINDING_IDS", "claims_from_metrics", "claims_of_runs", "findings", "findings_from_metrics",
           "findings_jsonable", "findings_of_runs"]
