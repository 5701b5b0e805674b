"""The thrust model (Eq. 32 and its inverse) and Eq. 5's wrench of fin forces.

Part of :mod:`ucat_twin.control.allocation` (its docstring describes the layouts and kernels)."""

from __future__ import annotations


import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import AllocationParams, FinParams, WaterParams
from ucat_twin.control.allocation.checks import _as_float_array, _fin_model
from ucat_twin.control.allocation.kernels import _amplitude_loop, _thrust_loop, _wrench_loop
from ucat_twin.control.allocation.matrices import _row_scale


def thrust_from_amplitude(A, fin: FinParams = FinParams(), water: WaterParams = WaterParams()) -> np.ndarray:
    """Mean thrust (N) of a fin flapping with amplitude A (rad): the drag model that Eq. 32
    inverts, f = 2 C_d rho S_f (r_c omega)^2 (1 - cos A), evaluated as K 2 sin^2(A / 2) (same
    value, no cancellation for small A). Even in A; meaningful for 0 <= A <= pi. Not clipped:
    this is the model, the allocation never commands more than a_max."""
    k, _, _ = _fin_model(fin, water)
    a = _as_float_array(A, "A")
    flat = np.ascontiguousarray(a).reshape(-1)
    out = np.empty_like(flat)
    _thrust_loop(flat, k, out)
    return out.reshape(a.shape)


def amplitude_from_thrust(f, fin: FinParams = FinParams(), water: WaterParams = WaterParams()) -> np.ndarray:
    """Eq. 32: A = arccos(1 - f / (2 C_d rho S_f (r_c omega)^2)), in [0, a_max].

    Evaluated as A = 2 arcsin(sqrt(f / (2 K))), the same function without arccos's loss of
    precision near f = 0 (round trip exact to ~1e-16 rad). f is clipped to [0, max_thrust()]
    first, so the amplitude never leaves [0, a_max]. The allocation kernels' Eq. 32."""
    k, a_max, f_max = _fin_model(fin, water)
    ff = _as_float_array(f, "f")
    flat = np.ascontiguousarray(ff).reshape(-1)
    out = np.empty_like(flat)
    _amplitude_loop(flat, k, a_max, f_max, out)
    return out.reshape(ff.shape)


def max_thrust(fin: FinParams = FinParams(), water: WaterParams = WaterParams()) -> float:
    """N, the thrust of one fin at A = a_max (about 9.23 N with Table 1 and a_max = 1.2 rad)."""
    return _fin_model(fin, water)[2]


# --------------------------------------------------------------------------------------------
# Eq. 5


def wrench_from_fins(force, zero_direction, params: AllocationParams = AllocationParams()) -> np.ndarray:
    """Eq. 5, (..., 6): the body wrench [X, Y, Z, K, M, N] of fin forces f_i (N) along
    zero-directions phi_i (rad), via H = f cos(phi), V = f sin(phi) and Eq. 6 (wrench_kernel)."""
    f = _as_float_array(force, "force", 4)
    phi = _as_float_array(zero_direction, "zero_direction", 4)
    try:
        shape = np.broadcast_shapes(f.shape[:-1], phi.shape[:-1])
    except ValueError:
        raise ConfigError(f"force shape {f.shape} does not broadcast with zero_direction shape {phi.shape}") from None
    fb = np.ascontiguousarray(np.broadcast_to(f, shape + (4,))).reshape(-1, 4)
    pb = np.ascontiguousarray(np.broadcast_to(phi, shape + (4,))).reshape(-1, 4)
    out = np.empty((fb.shape[0], 6))
    _wrench_loop(fb, pb, _row_scale(params), out)
    return out.reshape(shape + (6,))
