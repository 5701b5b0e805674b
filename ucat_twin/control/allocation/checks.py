"""Validation of the allocation's arguments (one-line ConfigErrors).

Part of :mod:`ucat_twin.control.allocation` (its docstring describes the layouts and kernels)."""

from __future__ import annotations

import functools
import math

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import AllocationParams, FIN_NAMES, FinParams, WaterParams, thrust_constant
from ucat_twin.control.allocation.layout import DEFAULT_PRIORITIES, WRENCH_NAMES


# --------------------------------------------------------------------------------------------
# Validation


def _check_allocation_params(params: AllocationParams) -> None:
    if not isinstance(params, AllocationParams):
        raise ConfigError(f"params must be an AllocationParams, got {type(params).__name__}")
    _check_allocation_params_cached(params)


@functools.lru_cache(maxsize=64)
def _check_allocation_params_cached(params: AllocationParams) -> None:
    if not (math.isfinite(params.psi_f) and 0.0 < params.psi_f < math.pi / 2):
        raise ConfigError(f"AllocationParams.psi_f = {params.psi_f!r} rad; allowed: 0 < psi_f < pi/2")
    for name in ("m_phi", "m_theta", "m_psi"):
        v = getattr(params, name)
        if not (math.isfinite(v) and v > 0.0):
            raise ConfigError(f"AllocationParams.{name} = {v!r} m; allowed: a finite value > 0")
    if not (math.isfinite(params.zero_force_tol) and 0.0 <= params.zero_force_tol <= 1e-3):
        raise ConfigError(
            f"AllocationParams.zero_force_tol = {params.zero_force_tol!r}; allowed: 0 <= tol <= 1e-3"
        )
    if not (isinstance(params.polygon_sides, int) and params.polygon_sides >= 8):
        raise ConfigError(
            f"AllocationParams.polygon_sides = {params.polygon_sides!r}; allowed: an integer >= 8"
        )


@functools.lru_cache(maxsize=64)
def _fin_model(fin: FinParams, water: WaterParams) -> tuple[float, float, float]:
    """(thrust constant K, a_max, f_max), validated."""
    if not isinstance(fin, FinParams):
        raise ConfigError(f"fin must be a FinParams, got {type(fin).__name__}")
    if not isinstance(water, WaterParams):
        raise ConfigError(f"water must be a WaterParams, got {type(water).__name__}")
    for name in ("c_d", "s_f", "r_c", "omega"):
        v = getattr(fin, name)
        if not (math.isfinite(v) and v > 0.0):
            raise ConfigError(f"FinParams.{name} = {v!r}; allowed: a finite value > 0")
    if not (math.isfinite(water.density) and water.density > 0.0):
        raise ConfigError(f"WaterParams.density = {water.density!r} kg/m^3; allowed: a finite value > 0")
    if not (math.isfinite(fin.a_max) and 0.0 < fin.a_max <= math.pi):
        raise ConfigError(f"FinParams.a_max = {fin.a_max!r} rad; allowed: 0 < a_max <= pi")
    k = thrust_constant(fin, water)
    return k, float(fin.a_max), 2.0 * k * math.sin(0.5 * fin.a_max) ** 2


def _as_float_array(x, name: str, last: int | None = None) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be numeric, got {x!r}") from None
    if last is not None and (a.ndim == 0 or a.shape[-1] != last):
        raise ConfigError(f"{name} must have shape ({last},) or (..., {last}), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = a[~np.isfinite(a)].ravel()[0]
        raise ConfigError(f"{name} must be finite, got a value {bad!r}; allowed: finite numbers")
    return a


def _parse_faulty(faulty) -> tuple[int, ...]:
    """Sorted fin indices of the faulty fins (0, 1 or 2 of them)."""
    if faulty is None:
        return ()
    names = (faulty,) if isinstance(faulty, str) else tuple(faulty)
    idx = []
    for n in names:
        if not isinstance(n, str) or n not in FIN_NAMES:
            raise ConfigError(f"faulty fin {n!r} unknown; allowed: {', '.join(FIN_NAMES)}")
        i = FIN_NAMES.index(n)
        if i in idx:
            raise ConfigError(f"faulty = {faulty!r} names fin {n!r} twice; allowed: distinct fins")
        idx.append(i)
    if len(idx) > 2:
        raise ConfigError(f"faulty = {faulty!r} names {len(idx)} fins; allowed: at most 2")
    return tuple(sorted(idx))


def _parse_priorities(priorities, method: str) -> tuple[tuple[int, ...], ...]:
    """Levels of wrench indices, highest priority first; unlisted DOFs form a last level."""
    if priorities is None:
        priorities = DEFAULT_PRIORITIES[method]
    if isinstance(priorities, str):
        priorities = (priorities,)
    levels: list[tuple[int, ...]] = []
    seen: set[int] = set()
    for level in priorities:
        names = (level,) if isinstance(level, str) else tuple(level)
        if not names:
            raise ConfigError(f"priorities = {priorities!r} has an empty level; allowed: names of {WRENCH_NAMES}")
        lv = []
        for n in names:
            if n not in WRENCH_NAMES:
                raise ConfigError(f"priorities: unknown degree of freedom {n!r}; allowed: {', '.join(WRENCH_NAMES)}")
            j = WRENCH_NAMES.index(n)
            if j in seen:
                raise ConfigError(f"priorities: {n!r} listed twice in {priorities!r}; allowed: each at most once")
            seen.add(j)
            lv.append(j)
        levels.append(tuple(lv))
    rest = tuple(j for j in range(6) if j not in seen)
    if rest:
        levels.append(rest)
    return tuple(levels)


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a
