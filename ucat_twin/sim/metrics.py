"""Metrics of a run, from its log: RMS tracking errors as in the paper's Fig. 10 and friends."""

from __future__ import annotations

import numpy as np

from ucat_twin.core.kinematics import wrap_angle
from ucat_twin.core.params import FIN_NAMES


def rms(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def tracking_errors(log) -> dict[str, np.ndarray]:
    """eta_d - eta per tracked coordinate (m, rad; the heading error wrapped to [-pi, pi))."""
    eta, eta_d = log["eta"], log["eta_d"]
    e = eta_d - eta
    return {"x": e[:, 0], "y": e[:, 1], "z": e[:, 2], "psi": wrap_angle(e[:, 5])}


def compute_metrics(log, scenario, error=None) -> dict:
    """metrics.json content: RMS over the run (m, rad) as in Fig. 10, the 3-D position RMS,
    saturation fraction, depth range, detection times; ``complete`` is False when the run stopped
    on a PhysicsError (whose message is kept)."""
    n = len(log)
    out: dict = {
        "scenario": scenario.name,
        "controller": scenario.controller.type,
        "faults": [
            {"fin": f.fin, "kind": f.kind, "time": f.time, "effectiveness": f.effectiveness}
            for f in scenario.faults
        ],
        "seed": scenario.seed,
        "parameters": getattr(getattr(scenario, "model", None), "parameters", None),  # the plant parameter set
        "complete": error is None,
        "ticks": n,
        "duration_s": float(log["t"][-1]) if n else 0.0,
        "duration_requested_s": float(scenario.duration),
    }
    if error is not None:
        out["error"] = str(error)
        out["error_time_s"] = getattr(error, "t", None)
        out["error_quantity"] = getattr(error, "quantity", None)
    if n == 0:
        out["rms"] = {k: None for k in ("x", "y", "z", "psi")}
        out["rms_position"] = None
        return out
    finite = np.all(np.isfinite(log.data), axis=1)
    errs = tracking_errors(log)
    errs = {k: v[finite] for k, v in errs.items()}
    out["rms"] = {k: rms(v) for k, v in errs.items()}
    out["rms_position"] = float(np.sqrt(np.mean(errs["x"] ** 2 + errs["y"] ** 2 + errs["z"] ** 2)))
    out["max_abs_error"] = {k: float(np.max(np.abs(v))) for k, v in errs.items()}
    sat_col = log["saturated"][finite]
    out["saturation_fraction"] = float(np.mean(sat_col))
    out["mean_scale"] = float(np.mean(log["scale"][finite]))
    z = log["eta"][finite][:, 2]
    out["depth_min_m"] = float(np.min(z))
    out["depth_max_m"] = float(np.max(z))
    thrust = log["thrust"][finite]
    out["mean_thrust_N"] = {f: float(np.mean(thrust[:, i])) for i, f in enumerate(FIN_NAMES)}
    return out
