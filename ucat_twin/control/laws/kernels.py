"""The dispatchers the lockstep engine calls for any built-in law: one row layout for all of them
(:mod:`ucat_twin.control.laws.base`: LAW_P_SIZE, LAW_S_SIZE, the law code in p[LP_CODE]).

    law_step_kernel(p, s, t, meas(M_SIZE,), ref(R_SIZE,), tau_out(6,)) -> int
    law_reset_kernel(p, s) -> int

Status: 0 done; 1 the code is not a built-in law's (LAW_PYTHON: a Python-only law, whose
``compute`` the engine calls in Python; tau_out is then left untouched). Each branch is the very
kernel the law's class calls (:func:`~ucat_twin.control.laws.pid.pid_step_kernel`, ...).
"""

from __future__ import annotations

from ucat_twin.core.jit import njit
from ucat_twin.control.laws.base import LAW_OPEN_LOOP, LAW_PID, LAW_SMC, LP_CODE
from ucat_twin.control.laws.open_loop import open_loop_reset_kernel, open_loop_step_kernel
from ucat_twin.control.laws.pid import pid_reset_kernel, pid_step_kernel
from ucat_twin.control.laws.smc import smc_reset_kernel, smc_step_kernel

LAW_OK, LAW_NOT_COMPILED = 0, 1
"""Status codes of the dispatchers."""


@njit
def law_step_kernel(p, s, t, meas, ref, tau_out):
    """One tick of the law whose code is p[LP_CODE]: tau_out (6,), body-frame wrench demand."""
    code = p[LP_CODE]
    if code == LAW_SMC:
        smc_step_kernel(p, s, t, meas, ref, tau_out)
    elif code == LAW_PID:
        pid_step_kernel(p, s, t, meas, ref, tau_out)
    elif code == LAW_OPEN_LOOP:
        open_loop_step_kernel(p, s, t, meas, ref, tau_out)
    else:
        return LAW_NOT_COMPILED
    return LAW_OK


@njit
def law_reset_kernel(p, s):
    """Reset the state of the law whose code is p[LP_CODE] (as its class's ``reset``)."""
    code = p[LP_CODE]
    if code == LAW_SMC:
        smc_reset_kernel(p, s)
    elif code == LAW_PID:
        pid_reset_kernel(p, s)
    elif code == LAW_OPEN_LOOP:
        open_loop_reset_kernel(p, s)
    else:
        return LAW_NOT_COMPILED
    return LAW_OK


__all__ = ["law_step_kernel", "law_reset_kernel", "LAW_OK", "LAW_NOT_COMPILED"]
