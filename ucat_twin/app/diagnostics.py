"""Two questions about the twin's results, answered by measurement (``ucat-twin diagnose``).

1. **Why does the PID track better with FR or RL dead than with four fins?** For the five PID runs
   (nominal and each fin dead from t = 0) it measures, from each run's log:

   * per-fin realised amplitudes (mean, 10/50/90 % quantiles) and zero-directions (circular mean);
   * the position error split along the reference path (its tangent) and across it, and the
     sideslip beta = atan2(v, u) (sway is not controlled: ``dofs = x, z, psi``);

   and on the towing rig of :mod:`ucat_twin.plant.rig` (the clamped robot, water flowing past),
   at each run's *operating point* (median amplitude and mean zero-direction per fin, the dead fin
   dead, the run's mean surge speed u0):

   * the surge and sway linear damping d = -(F(v0 + dv) - F(v0 - dv)) / (2 dv), in total (hull
     drag linearised at u0, idle blades held at the zero-directions, flapping blades) and with
     the fins idle at the same zero-directions (the flapping part is the difference);
   * the mean body wrench the fins and water exert at u0 (thrust model and blade fluid forces);

   and the surge loop's Routh margin (Kd + d) Kp - m Ki of Eq. 42 (m = rigid + added mass,
   Table 4's gains; stable iff > 0), nominal against fault. A counterfactual then puts the side
   force alone on the hull (an analysis-only constant body sway force, ``run_case(sway_force=)``):
   the nominal run with each fault's extra rig side force, each fault run with it taken away.

2. **Why does the SMC tilt so much more than the PID in fault runs?** The allocation is asked
   K = M = 0 (roll and pitch are not controlled). From each log it rebuilds three fin wrenches
   through the twin's own geometry (:func:`ucat_twin.plant.mjcf.fin_wrench_matrix`, each mean
   thrust at its hinge point):

   * *allocated*: the allocation of the logged demand (``allocate``, the run's faulty fins);
   * *commanded*: Eq. 32's thrust of the filtered amplitude (Eq. 33) along the filtered
     zero-direction (Eq. 34), dead fins 0; with only one of the two filters applied (the other
     channel taken from the allocation) to split their shares;
   * *realised*: the applied mean thrust along the realised mean angle (the twin's lock-in over
     the last fin cycle);

   whose roll and pitch moments were never asked for, and the quasi-static balance of the mean
   realised moment against the restoring moment B BG sin(angle). Counterfactual laps then test
   the suspects (:data:`COUNTERFACTUALS`) on both nominal models of Eq. 44 (the scenario's
   ``[controller] nominal_model``: ``lab_sim``, the SMC's model before the option existed, and
   ``plant``, the scenario's own parameter set): equal filter rates (gamma_phi = gamma_A = 10, or
   both 3) and a larger amplitude limit (the scenario's ``[controller] a_max`` = pi: less
   saturation). The hinge arms are checked against Eq. 5 on the geometry itself.

The counterfactual filter rates (:func:`build_controller_variant`) and the sway force on the hull
(:func:`run_case`) are **analysis-only options of this module**; ``a_max`` and ``nominal_model``
are scenario values. No shipped default, plant value or gain is changed, and a run with no option
is the shipped run (a test holds them bit-identical). Nothing here was tuned on the results: the
runs are the paper's scenarios, the counterfactuals were chosen from the suspects named before
any of them was run.

Writes ``OUT/diagnostics.md``, ``OUT/diagnostics.json`` and three figures
(``diagnostics_pid_fins.png``, ``diagnostics_pid_sideslip.png``, ``diagnostics_smc_moments.png``).
"""

from __future__ import annotations

import io
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import FIN_NAMES, GRAVITY, FinParams, GuidanceParams, PIDGains
from ucat_twin.core.paramsets import parameter_set
from ucat_twin.core.types import FinCommand

PID_RUNS: tuple[str, ...] = ("nominal_pid", "fr_pid", "rl_pid", "rr_pid", "fl_pid")
SMC_RUNS: tuple[str, ...] = ("nominal_smc", "fr_smc", "rl_smc", "rr_smc", "fl_smc")

BASE, PLANT = "lab_sim model", "plant model"
"""The two nominal models of Eq. 44 (``[controller] nominal_model``): ``lab_sim``, the SMC's model
before the option existed (it believed the Lab sim's robot: the tilting runs of the question), and
``plant``, the scenario's own parameter set (the default)."""

VARIANTS: dict[str, dict] = {
    "": {},
    "gamma_phi = gamma_A = 10": {"gamma_phi": 10.0},
    "gamma_A = gamma_phi = 3": {"gamma_a": 3.0},
    "a_max = pi": {"a_max": math.pi},
}
"""The suspects' counterfactuals, fixed before any was run: each removes one suspect of the tilt
(the filters' different rates, two ways; saturation, by a larger amplitude limit)."""

COUNTERFACTUALS: dict[str, dict] = {
    (model if not v else f"{model}, {v}"): {"nominal_model": key, **opts}
    for model, key in ((BASE, "lab_sim"), (PLANT, "plant")) for v, opts in VARIANTS.items()
}
"""Every SMC case (name -> options of :func:`run_case`): each variant on each nominal model."""


TOW_STEP = 0.005
"""m/s, the rig's speed step +-dv about the operating speed (the rig's own default)."""

SETTLE_CYCLES, AVERAGE_CYCLES = 1, 2
"""Fin cycles (0.5 s each) the rig settles, then averages (whole cycles: the flapping averages out)."""

SKIP_S = 10.0
"""s, the start of a lap left out of the operating-point statistics (the robot leaves rest)."""


# ------------------------------------------------------------------------------ runs
def load(name: str, duration: float | None = None, a_max: float | None = None, nominal_model: str | None = None):
    """The shipped scenario ``name`` (``scenarios/NAME.toml``), optionally shortened and with another
    ``[controller] a_max`` or ``nominal_model`` (all validated as scenario values)."""
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario, scenario_from_dict

    sc = load_scenario(SCENARIO_DIR / f"{name}.toml")
    if a_max is not None or nominal_model is not None:
        data = sc.to_dict()
        if a_max is not None:
            data["controller"]["a_max"] = float(a_max)
        if nominal_model is not None:
            data["controller"]["nominal_model"] = nominal_model
        label = f"{name} (a_max {a_max}, nominal_model {nominal_model})"
        sc = replace(scenario_from_dict(data, source=label), source=sc.source)
    if duration is not None:
        sc = sc.with_overrides(duration=duration)
    return sc


def build_controller_variant(scenario, *, gamma_a: float | None = None, gamma_phi: float | None = None):
    """The scenario's controller, built by :func:`ucat_twin.sim.build.build_controller`, with the
    filter rates of Eqs. 33-34 (1/s, checked as ``FilterParams``) written into its parameter row
    before any run: an analysis-only change (the scenario has no such field). With no option it is
    ``build_controller``'s controller itself."""
    from ucat_twin.control.filters import F_GAMMA_A, F_GAMMA_PHI, CommandFilter
    from ucat_twin.sim.build import build_controller

    ctrl = build_controller(scenario)
    if gamma_a is not None or gamma_phi is not None:
        fp = ctrl.filter_params
        fp = replace(fp, gamma_a=fp.gamma_a if gamma_a is None else float(gamma_a),
                     gamma_phi=fp.gamma_phi if gamma_phi is None else float(gamma_phi))
        CommandFilter(fp)  # validates (gamma dt <= 1)
        ctrl.filters.params[F_GAMMA_A] = fp.gamma_a  # a view of the controller's row
        ctrl.filters.params[F_GAMMA_PHI] = fp.gamma_phi
        ctrl.filters.config = ctrl.filter_params = fp
    return ctrl


def run_case(name: str, duration: float | None = None, *, gamma_a: float | None = None,
             gamma_phi: float | None = None, a_max: float | None = None, nominal_model: str | None = None,
             sway_force: float | None = None):
    """One lap (or ``duration`` s) of the shipped scenario ``name`` with the given changes
    (:func:`load`: ``a_max`` and ``nominal_model`` are scenario values; :func:`build_controller_variant`:
    the filter rates; ``sway_force``: an analysis-only constant body
    sway force in N, +starboard, on the twin through ``Twin.set_external_wrench``, a disturbance the
    controller is not told of); returns (scenario, RunResult)."""
    from ucat_twin.sim.build import build_twin
    from ucat_twin.sim.loop import Simulation

    sc = load(name, duration, a_max, nominal_model)
    ctrl = build_controller_variant(sc, gamma_a=gamma_a, gamma_phi=gamma_phi)
    twin = None
    if sway_force is not None:
        twin = build_twin(sc)
        twin.set_external_wrench([0.0, float(sway_force), 0.0, 0.0, 0.0, 0.0])
    return sc, Simulation(sc, twin=twin, controller=ctrl).run()


# ------------------------------------------------------------------------------ log readings
def _cols(log, first: str, n: int = 4) -> np.ndarray:
    from ucat_twin.sim.runlog import COLUMNS

    i = COLUMNS.index(first)
    return log.data[:, i:i + n]


def dead_fins(log) -> tuple[str, ...]:
    """Fins dead (fault code 1) in the log's first row."""
    f = _cols(log, "fault_FR")[0]
    return tuple(n for n, code in zip(FIN_NAMES, f) if code == 1.0)


def circular_mean(angles: np.ndarray, axis: int = 0) -> np.ndarray:
    """Mean direction (rad, in (-pi, pi]) of angles, e.g. unwrapped zero-directions."""
    return np.arctan2(np.sin(angles).mean(axis), np.cos(angles).mean(axis))


def fin_statistics(log, skip_s: float = SKIP_S) -> dict:
    """Per fin (FR, RR, RL, FL), after ``skip_s``: realised amplitude mean and 10/50/90 % quantiles
    (rad), circular mean of the realised zero-direction (rad) and mean applied thrust (N)."""
    t = log["t"]
    k = t >= min(skip_s, t[-1] / 2.0)
    a = _cols(log, "A_real_FR")[k]
    z = _cols(log, "phi_real_FR")[k]
    th = _cols(log, "thrust_FR")[k]
    q = np.percentile(a, [10, 50, 90], axis=0)
    return {"amplitude_mean": a.mean(0).tolist(), "amplitude_p10": q[0].tolist(),
            "amplitude_median": q[1].tolist(), "amplitude_p90": q[2].tolist(),
            "zero_direction_mean": circular_mean(z).tolist(), "thrust_mean": th.mean(0).tolist()}


def track_errors(log, skip_s: float = SKIP_S) -> dict:
    """Position error eta_d - eta in the horizontal plane split along the reference's tangent and
    across it (+ to the right of the direction of travel), sideslip beta = atan2(v, u), and the
    mean surge speed and yaw rate, after ``skip_s``."""
    t = log["t"]
    eta, eta_d, nu = log["eta"], log["eta_d"], log["nu"]
    ex, ey = eta_d[:, 0] - eta[:, 0], eta_d[:, 1] - eta[:, 1]
    tx, ty = np.gradient(eta_d[:, 0]), np.gradient(eta_d[:, 1])
    n = np.hypot(tx, ty)
    n[n == 0.0] = 1.0
    tx, ty = tx / n, ty / n
    along, cross = ex * tx + ey * ty, -ex * ty + ey * tx
    k = t >= min(skip_s, t[-1] / 2.0)
    beta = np.arctan2(nu[:, 1], nu[:, 0])
    rms = lambda x: float(np.sqrt(np.mean(x[k] ** 2)))  # noqa: E731
    return {"along_mean": float(along[k].mean()), "along_rms": rms(along),
            "cross_mean": float(cross[k].mean()), "cross_rms": rms(cross),
            "sideslip_mean": float(beta[k].mean()), "sway_mean": float(nu[k, 1].mean()),
            "surge_mean": float(nu[k, 0].mean()), "yaw_rate_mean": float(nu[k, 5].mean()),
            "rms_x": rms(ex), "rms_y": rms(ey)}


# ------------------------------------------------------------------------------ towing rig at an operating point
def tow_at(amplitudes, zero_directions, dead=(), velocity=(0.0, 0.0, 0.0), *, set_name: str = "derived",
           settle_cycles: int = SETTLE_CYCLES, average_cycles: int = AVERAGE_CYCLES) -> dict:
    """The towing rig of :func:`ucat_twin.plant.rig.towed_wrench` with some fins dead: mean body wrench
    (N, N m, about the CG) the clamped robot exerts with the fins at ``amplitudes`` / ``zero_directions``
    (4,) and the water flowing past at -``velocity`` (body m/s), and the thrust model's share of it
    (``thrust``: Eq. 32's mean thrusts at the hinge points)."""
    from ucat_twin.plant.rig import _cycle_ticks
    from ucat_twin.plant.twin import DEFAULT_ETA0, Twin

    p = parameter_set(set_name)
    tw = Twin(scene=False, clamped=True, hull=p.hull, fin=p.fin, eta0=DEFAULT_ETA0,
              current=-np.asarray(velocity, dtype=float))
    for f in dead:
        tw.inject_fault(f, "dead")
    tw.command(FinCommand(np.asarray(amplitudes, dtype=float), np.asarray(zero_directions, dtype=float)))
    n = _cycle_ticks(tw)
    acc, thr = np.zeros(6), np.zeros(6)
    for k in range((settle_cycles + average_cycles) * n):
        tw.advance()
        if k >= settle_cycles * n:
            acc += tw.rig_wrench_body()
            thr += tw.thrust_wrench_body()
    return {"wrench": acc / (average_cycles * n), "thrust": thr / (average_cycles * n)}


def operating_point_damping(amplitudes, zero_directions, dead=(), surge_speed: float = 0.0, *,
                            set_name: str = "derived", step: float = TOW_STEP) -> dict:
    """Surge and sway linear damping (N s/m) at an operating point (fins at ``amplitudes``,
    ``zero_directions``, ``dead`` fins dead, the robot at ``surge_speed``): total, and with the fins
    idle at the same zero-directions (``*_idle``: hull drag linearised at the speed plus the held
    blades); ``wrench`` is the mean wrench at the operating point itself (6,), ``thrust_wrench`` the
    thrust model's part of it and ``side_force`` (N) the rest of its sway component: the water's
    sideways force on the hull and blades at that point."""
    a = np.asarray(amplitudes, dtype=float).copy()
    z = np.asarray(zero_directions, dtype=float)
    for f in dead:
        a[FIN_NAMES.index(f)] = 0.0
    idle = np.zeros(4)
    out = {}
    for axis, j in (("surge", 0), ("sway", 1)):
        for label, amps in ((axis, a), (f"{axis}_idle", idle)):
            v_plus, v_minus = np.array([surge_speed, 0.0, 0.0]), np.array([surge_speed, 0.0, 0.0])
            v_plus[j] += step
            v_minus[j] -= step
            fp = tow_at(amps, z, dead, v_plus, set_name=set_name)["wrench"][j]
            fm = tow_at(amps, z, dead, v_minus, set_name=set_name)["wrench"][j]
            out[label] = float(-(fp - fm) / (2.0 * step))
    w = tow_at(a, z, dead, (surge_speed, 0.0, 0.0), set_name=set_name)
    out["wrench"] = w["wrench"].tolist()
    out["thrust_wrench"] = w["thrust"].tolist()
    out["side_force"] = float(w["wrench"][1] - w["thrust"][1])
    return out


def surge_routh(d: float, *, set_name: str = "derived", gains: PIDGains = PIDGains()) -> dict:
    """Routh test of Eq. 42's surge loop m s^3 + (Kd + d) s^2 + Kp s + Ki: m (rigid + added, kg), the
    margin (Kd + d) Kp - m Ki (> 0: stable), the d it needs, and the ratio (Kd + d) Kp / (m Ki)."""
    hull = parameter_set(set_name).hull
    m = hull.mass + hull.added_mass[0]
    kp, kd, ki = gains.kp[0], gains.kd[0], gains.ki[0]
    return {"m": m, "d": d, "margin": (kd + d) * kp - m * ki, "d_required": m * ki / kp - kd,
            "ratio": (kd + d) * kp / (m * ki)}


# ------------------------------------------------------------------------------ fin wrenches
def fin_wrench(force, zero_direction, set_name: str = "derived") -> np.ndarray:
    """(n, 6) body wrench of mean fin forces (n, 4) along zero-directions (n, 4) at the twin's hinge
    points (:func:`ucat_twin.plant.mjcf.fin_wrench_matrix`, the twin's true version of Eq. 5)."""
    from ucat_twin.plant.mjcf import fin_wrench_matrix

    b = fin_wrench_matrix(parameter_set(set_name).fin)
    f, z = np.asarray(force, dtype=float), np.asarray(zero_direction, dtype=float)
    return np.concatenate([f * np.cos(z), f * np.sin(z)], axis=-1) @ b.T


def wrench_chain(log, scenario) -> dict:
    """(n, 6) fin wrenches of a run, rebuilt from its log (module docstring): ``allocated``,
    ``commanded``, ``amplitude_filter_only`` (filtered amplitude, allocated zero-direction),
    ``zero_filter_only`` (allocated amplitude, filtered zero-direction), ``realised_amplitude_only``
    (the applied thrust, i.e. Eq. 32 of the realised amplitude, along the filtered zero-direction),
    ``realised``; and
    ``gross_roll`` / ``gross_pitch`` (n,): the sum over fins of |each fin's allocated moment| (how much
    the allocated fins' roll and pitch moments cancel)."""
    from ucat_twin.control.allocation import allocate, thrust_from_amplitude
    from ucat_twin.plant.mjcf import fin_wrench_matrix

    set_name = scenario.model.parameters
    fin = replace(FinParams(), a_max=scenario.controller.a_max)  # the controller's fin model
    faulty_row = _cols(log, "alloc_faulty_FR")
    dead = _cols(log, "fault_FR") == 1.0
    tau = log["tau"]
    force = np.zeros((len(tau), 4))
    zero = np.zeros((len(tau), 4))
    for pattern in np.unique(faulty_row, axis=0):
        rows = np.all(faulty_row == pattern, axis=1)
        faulty = tuple(n for n, bit in zip(FIN_NAMES, pattern) if bit == 1.0) or None
        res = allocate(tau[rows], faulty, method=scenario.controller.allocation, fin=fin)
        force[rows], zero[rows] = res.force, res.zero_direction
    a_cmd, z_cmd = _cols(log, "A_cmd_FR"), _cols(log, "phi_cmd_FR")
    f_cmd = thrust_from_amplitude(a_cmd, fin) * ~dead
    b = fin_wrench_matrix(parameter_set(set_name).fin)
    per_fin_v = force * np.sin(zero)  # each fin's allocated vertical force -> its roll/pitch moment
    return {
        "allocated": fin_wrench(force, zero, set_name),
        "commanded": fin_wrench(f_cmd, z_cmd, set_name),
        "amplitude_filter_only": fin_wrench(f_cmd, zero, set_name),
        "zero_filter_only": fin_wrench(force * ~dead, z_cmd, set_name),
        "realised_amplitude_only": fin_wrench(_cols(log, "thrust_FR"), z_cmd, set_name),
        "realised": fin_wrench(_cols(log, "thrust_FR"), _cols(log, "phi_real_FR"), set_name),
        "gross_roll": np.abs(per_fin_v * b[3, 4:]).sum(1),
        "gross_pitch": np.abs(per_fin_v * b[4, 4:]).sum(1),
    }


def restoring_moment(set_name: str = "derived", net_buoyancy: float | None = None) -> float:
    """N m, B BG: the restoring moment per unit sin(tilt) (buoyancy B = W + net buoyancy, centre of
    buoyancy BG above the CG)."""
    hull = parameter_set(set_name).hull
    nb = hull.net_buoyancy if net_buoyancy is None else net_buoyancy
    return (hull.mass * GRAVITY + nb) * hull.bg


def tilt_summary(log, scenario, skip_s: float = 1.0) -> dict:
    """Largest |roll| and |pitch| (deg), and per wrench of :func:`wrench_chain` the RMS and mean of
    the roll (K) and pitch (M) moments (N m, after ``skip_s``), the mean gross moments, and the
    quasi-static moment B BG sin(angle) (its mean should match the realised moment's); over the
    healthy fins the mean |rate| of the filtered zero-direction (rad/s), the mean excess of the
    realised amplitude over the filtered command (rad) and the largest realised amplitude."""
    eta = log["eta"]
    t = log["t"]
    k = t >= min(skip_s, t[-1] / 2.0)
    chain = wrench_chain(log, scenario)
    bbg = restoring_moment(scenario.model.parameters, scenario.water.net_buoyancy)
    out = {"max_roll_deg": float(np.degrees(np.abs(eta[:, 3]).max())),
           "max_pitch_deg": float(np.degrees(np.abs(eta[:, 4]).max())),
           "restoring_roll_mean": float(bbg * np.sin(eta[k, 3]).mean()),
           "restoring_pitch_mean": float(bbg * np.sin(eta[k, 4]).mean()),
           "gross_roll_mean": float(chain["gross_roll"][k].mean()),
           "gross_pitch_mean": float(chain["gross_pitch"][k].mean()),
           "saturated": float(log["saturated"][k].mean())}
    healthy = _cols(log, "fault_FR") != 1.0  # (n, 4)
    sweep = np.abs(np.diff(_cols(log, "phi_cmd_FR"), axis=0)) / np.diff(t)[:, None]  # rows 1..n-1
    a_real = _cols(log, "A_real_FR")
    excess = a_real - _cols(log, "A_cmd_FR")
    k1 = k[1:]
    out["zero_sweep_rate"] = float(sweep[k1][healthy[1:][k1]].mean())
    out["amplitude_excess"] = float(excess[k][healthy[k]].mean())
    out["amplitude_real_max"] = float(a_real[k][healthy[k]].max())
    for name in ("allocated", "commanded", "amplitude_filter_only", "zero_filter_only", "realised_amplitude_only",
                 "realised"):
        w = chain[name][k]
        out[f"{name}_K_rms"] = float(np.sqrt(np.mean(w[:, 3] ** 2)))
        out[f"{name}_M_rms"] = float(np.sqrt(np.mean(w[:, 4] ** 2)))
        out[f"{name}_K_mean"] = float(w[:, 3].mean())
        out[f"{name}_M_mean"] = float(w[:, 4].mean())
    return out


def hinge_arm_check() -> dict:
    """The twin's roll and pitch rows of the fin wrench against Eq. 5's, per parameter set: the
    ratio of each fin's roll/pitch moment per unit vertical force to Eq. 5's arm (all equal: a
    uniform scale, so an allocation that asks K = M = 0 gets 0 from any such geometry), and the
    largest |K|, |M| that Eq. 5's zero-moment allocations give on that geometry (random demands)."""
    from ucat_twin.control.allocation import allocate
    from ucat_twin.core.params import AllocationParams
    from ucat_twin.plant.mjcf import fin_wrench_matrix

    ap = AllocationParams()
    rng = np.random.default_rng(0)
    tau = rng.normal(size=(200, 6)) * [2.0, 0.0, 2.0, 0.0, 0.0, 0.3]
    out = {}
    for set_name in ("derived", "lab_sim"):
        b = fin_wrench_matrix(parameter_set(set_name).fin)
        worst = 0.0
        for faulty in (None, "FR", "RR", "RL", "FL"):
            res = allocate(tau, faulty)
            w = fin_wrench(res.force, res.zero_direction, set_name)
            worst = max(worst, float(np.abs(w[:, 3:5]).max()))
        out[set_name] = {"roll_arm_ratio": (np.abs(b[3, 4:]) / ap.m_phi).tolist(),
                         "pitch_arm_ratio": (np.abs(b[4, 4:]) / ap.m_theta).tolist(),
                         "yaw_arm_ratio": (np.abs(b[5, :4]) / ap.m_psi).tolist(),
                         "max_unasked_moment": worst}
    return out


# ------------------------------------------------------------------------------ the study
def study(duration: float | None = None, *, pid_runs=PID_RUNS, smc_runs=SMC_RUNS,
          counterfactuals=tuple(COUNTERFACTUALS), progress=None) -> dict:
    """Every measurement of the module docstring: the PID runs and the SMC runs under each
    counterfactual of :data:`COUNTERFACTUALS` (``duration``: s per run, default one lap). A subset of
    runs (each list with its nominal run and at least one fault run; the counterfactuals with
    :data:`BASE`) makes a shorter study of the same kind (tests)."""
    for kind, runs, nominal in (("pid_runs", pid_runs, "nominal_pid"), ("smc_runs", smc_runs, "nominal_smc")):
        allowed = PID_RUNS if kind == "pid_runs" else SMC_RUNS
        if nominal not in runs or len(runs) < 2 or any(r not in allowed for r in runs):
            raise ConfigError(f"{kind}={tuple(runs)!r} is invalid; allowed: {nominal!r} and at least one fault run "
                              f"of {', '.join(allowed)}")
    if BASE not in counterfactuals or any(c not in COUNTERFACTUALS for c in counterfactuals):
        raise ConfigError(f"counterfactuals={tuple(counterfactuals)!r} is invalid; allowed: {BASE!r} and any of "
                          f"{', '.join(repr(c) for c in COUNTERFACTUALS)}")
    out: dict = {"pid": {}, "smc": {}, "hinge_arms": hinge_arm_check(), "duration": duration}
    logs: dict = {}
    for name in pid_runs:
        sc, res = run_case(name, duration)
        log = res.log
        dead = dead_fins(log)
        fs = fin_statistics(log)
        te = track_errors(log)
        rig = operating_point_damping(fs["amplitude_median"], fs["zero_direction_mean"], dead, te["surge_mean"],
                                      set_name=sc.model.parameters)
        out["pid"][name] = {"dead": list(dead), "rms_position": res.metrics["rms_position"],
                            "rms": res.metrics["rms"], "fins": fs, "track": te, "rig": rig,
                            "routh": surge_routh(rig["surge"], set_name=sc.model.parameters),
                            "routh_idle": surge_routh(rig["surge_idle"], set_name=sc.model.parameters),
                            "tilt": tilt_summary(log, sc),
                            "thrust_side_mean": float(wrench_chain(log, sc)["realised"][:, 1].mean())}
        logs[("pid", name)] = log
        if progress:
            progress(name)
    # the side force alone: the nominal run with each fault's extra side force (rig, operating points),
    # and each fault run with it taken away
    y_nom = out["pid"]["nominal_pid"]["rig"]["side_force"]
    out["pid_side_force"] = {}
    for name in pid_runs[1:]:
        dy = out["pid"][name]["rig"]["side_force"] - y_nom
        row = {"delta_y": dy}
        for label, run, force in (("nominal_plus", "nominal_pid", dy), ("fault_minus", name, -dy)):
            _, res = run_case(run, duration, sway_force=force)
            row[label] = {"rms_position": res.metrics["rms_position"], "track": track_errors(res.log)}
        out["pid_side_force"][name] = row
        if progress:
            progress(f"{name} (side force)")
    for cf in counterfactuals:
        opts = COUNTERFACTUALS[cf]
        for name in smc_runs:
            sc, res = run_case(name, duration, **opts)
            out["smc"].setdefault(cf, {})[name] = {"rms_position": res.metrics["rms_position"],
                                                   "complete": res.complete, "tilt": tilt_summary(res.log, sc)}
            if cf == BASE:
                logs[("smc", name)] = (res.log, sc)
            if progress:
                progress(f"{name} ({cf})")
    out["_logs"] = logs
    return out


# ------------------------------------------------------------------------------ figures
def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return buf.getvalue()


def figure_pid_fins(res: dict) -> bytes:
    """Per PID run: each fin's realised amplitude (10-90 % bar, median dot) and, beside, the rig's
    surge damping at the operating point against the Routh requirement."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [1.6, 1]})
    names = list(res["pid"])
    for j, f in enumerate(FIN_NAMES):
        x = np.arange(len(names)) + (j - 1.5) * 0.18
        r = [res["pid"][n]["fins"] for n in names]
        med = np.array([q["amplitude_median"][j] for q in r])
        lo = med - np.array([q["amplitude_p10"][j] for q in r])
        hi = np.array([q["amplitude_p90"][j] for q in r]) - med
        ax.errorbar(x, med, yerr=[lo, hi], fmt="o", capsize=3, label=f)
    ax.set_xticks(range(len(names)), names)
    ax.set_ylabel("realised amplitude [rad] (median, 10-90 %)")
    ax.set_title("PID: fin amplitudes per run")
    ax.legend(ncol=4, fontsize=8)
    d = [res["pid"][n]["rig"]["surge"] for n in names]
    di = [res["pid"][n]["rig"]["surge_idle"] for n in names]
    x = np.arange(len(names))
    bx.bar(x - 0.2, di, 0.4, label="fins idle at the zero-directions")
    bx.bar(x + 0.2, d, 0.4, label="fins flapping (operating point)")
    bx.axhline(res["pid"][names[0]]["routh"]["d_required"], color="k", ls="--", label="Routh needs d >")
    bx.set_xticks(x, [n.replace("_pid", "") for n in names])
    bx.set_ylabel("surge linear damping at u0 [N s/m]")
    bx.set_title("towing rig at each run's operating point")
    bx.legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)


def figure_pid_sideslip(res: dict) -> bytes:
    """Per PID run: cross-track mean against sideslip, and the fins' mean side force on the rig."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    names = list(res["pid"])
    look = GuidanceParams().lookahead_distance
    for j, n in enumerate(names):
        tr = res["pid"][n]["track"]
        ax.plot(np.degrees(tr["sideslip_mean"]), tr["cross_mean"], "o")
        ax.annotate(n, (np.degrees(tr["sideslip_mean"]), tr["cross_mean"]), fontsize=8,
                    xytext=(6, 10 if j % 2 else -14), textcoords="offset points")
    b = np.linspace(-0.15, 0.5, 50)
    ax.plot(np.degrees(b), -look * np.tan(b), "k--", lw=1, label=f"-L tan(beta), L = {look} m")
    ax.set_xlabel("mean sideslip beta = atan2(v, u) [deg]")
    ax.set_ylabel("mean cross-track error [m]")
    ax.set_title("PID: cross-track offset follows the sideslip")
    ax.legend(fontsize=8)
    x = np.arange(len(names))
    yw = [res["pid"][n]["rig"]["side_force"] for n in names]
    yt = [res["pid"][n]["thrust_side_mean"] for n in names]
    bx.bar(x - 0.2, yw, 0.4, label="water on hull and blades (rig, operating point)")
    bx.bar(x + 0.2, yt, 0.4, label="thrust model, mean over the run")
    m = parameter_set("derived").hull
    cent = [-(m.mass + m.added_mass[0]) * res["pid"][n]["track"]["surge_mean"] * res["pid"][n]["track"]["yaw_rate_mean"]
            for n in names]
    bx.plot(x, cent, "k_", ms=20, mew=2, label="-(m + m_u) u r (turn)")
    bx.axhline(0, color="k", lw=0.5)
    bx.set_xticks(x, [n.replace("_pid", "") for n in names])
    bx.set_ylabel("mean sway force at the operating point [N]")
    bx.set_title("side force of the fins at u0 (towing rig)")
    bx.legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)


def figure_smc_moments(res: dict) -> bytes:
    """Left: RMS unasked roll and pitch moment along the chain (allocated -> filtered -> realised) per
    SMC run and the PID fault runs; right: largest tilt per counterfactual."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.8))
    stages = ("allocated", "amplitude_filter_only", "zero_filter_only", "commanded", "realised_amplitude_only",
              "realised")
    runs = [("smc", n) for n in res["smc"][BASE]] + [("pid", n) for n in res["pid"]]
    x = np.arange(len(runs))
    for j, st in enumerate(stages):
        v = []
        for kind, n in runs:
            t = res["smc"][BASE][n]["tilt"] if kind == "smc" else res["pid"][n]["tilt"]
            v.append(math.hypot(t[f"{st}_K_rms"], t[f"{st}_M_rms"]))
        ax.bar(x + (j - 2.5) * 0.14, v, 0.14, label=st.replace("_", " "))
    ax.set_xticks(x, [n for _, n in runs], rotation=45, fontsize=8)
    ax.set_ylabel("RMS of the unasked (K, M) [N m]")
    ax.set_title("roll/pitch moments of the fins (asked: 0)")
    ax.legend(fontsize=7)
    cfs = list(res["smc"])
    runs2 = list(res["smc"][BASE])
    x = np.arange(len(runs2))
    for j, cf in enumerate(cfs):
        v = [max(res["smc"][cf][n]["tilt"]["max_roll_deg"], res["smc"][cf][n]["tilt"]["max_pitch_deg"]) for n in runs2]
        w = 0.84 / len(cfs)
        bx.bar(x + (j - (len(cfs) - 1) / 2) * w, v, w, label=cf)
    bx.set_xticks(x, runs2, fontsize=8)
    bx.set_ylabel("largest |roll| or |pitch| [deg]")
    bx.set_title("SMC: counterfactual laps")
    bx.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    return _png(fig)


# ------------------------------------------------------------------------------ the summary
def _f(x: float, nd: int = 3) -> str:
    return f"{x:.{nd}f}"


def _sway_prediction(r: dict, hull) -> float:
    """m/s, the steady sway v = (Y - (m + m_u) u r) / d_v of a turning robot (Fossen's sway equation at
    steady state, diagonal added mass: C_RB + C_A give (m + m_u) u r) with the rig's side force Y and
    sway damping d_v at the operating point."""
    tr, rg = r["track"], r["rig"]
    return (rg["side_force"] - (hull.mass + hull.added_mass[0]) * tr["surge_mean"] * tr["yaw_rate_mean"]) / rg["sway"]


def summary_markdown(res: dict) -> str:
    """renders/diagnostics.md: the two questions, the measured tables and what they say. Every number
    is read from ``res``; every comparison in the text is made here, on those numbers."""
    pid, smc = res["pid"], res["smc"]
    hull = parameter_set("derived").hull
    look = GuidanceParams().lookahead_distance
    lap = "one lap each" if res["duration"] is None else f"{res['duration']:g} s each (a short check, not a lap)"
    L = []
    add = L.append
    add("<!-- generated by `ucat-twin diagnose` (ucat_twin/app/diagnostics.py); do not edit -->")
    add(f"Runs: the shipped scenarios on their `derived` plant, {lap}; operating-point statistics leave out the "
        f"first {SKIP_S:g} s.")
    add("")
    add("## 1. Why the PID tracks better with FR or RL dead")
    add("")
    add("| run | position RMS [m] | along-track RMS / mean [m] | cross-track RMS / mean [m] | sideslip [deg] | "
        "fin amplitude median FR, RR, RL, FL [rad] | surge d at u0: idle / flapping [N s/m] | Routh ratio "
        "(Kd + d) Kp / (m Ki) | side force: water (rig) / thrust (run mean) [N] | sway v: rig estimate / run [m/s] |")
    add("|---|---:|---:|---:|---:|---|---:|---:|---:|---:|")
    for n, r in pid.items():
        tr, rg, fs = r["track"], r["rig"], r["fins"]
        amps = ", ".join(_f(a, 2) for a in fs["amplitude_median"])
        add(f"| {n} | {_f(r['rms_position'])} | {_f(tr['along_rms'])} / {tr['along_mean']:+.3f} | "
            f"{_f(tr['cross_rms'])} / {tr['cross_mean']:+.3f} | {math.degrees(tr['sideslip_mean']):+.1f} | "
            f"{amps} | {_f(rg['surge_idle'], 2)} / {_f(rg['surge'], 2)} | {_f(r['routh']['ratio'], 2)} | "
            f"{rg['side_force']:+.3f} / {r['thrust_side_mean']:+.3f} | {_sway_prediction(r, hull):+.4f} / "
            f"{tr['sway_mean']:+.4f} |")
    add("")
    nom = pid["nominal_pid"]
    good = [n for n in ("fr_pid", "rl_pid") if n in pid]
    bad = [n for n in ("rr_pid", "fl_pid") if n in pid]
    faults = good + bad

    def healthy_mean(r):
        a = [x for f, x in zip(FIN_NAMES, r["fins"]["amplitude_mean"]) if f not in r["dead"]]
        return sum(a) / len(a)
    dflap = [r["rig"]["surge"] - r["rig"]["surge_idle"] for r in pid.values()]
    ds = [r["rig"]["surge"] for r in pid.values()]
    req = nom["routh"]["d_required"]
    all_pass = all(r["routh"]["margin"] > 0 for r in pid.values())
    nominal_best = nom["routh"]["ratio"] >= max(pid[n]["routh"]["ratio"] for n in faults)
    add("**Amplitudes and blade damping.** The PID's fins stay small: the mean amplitude of the working fins is "
        f"{healthy_mean(nom):.3f} rad with four fins and {min(healthy_mean(pid[n]) for n in faults):.3f}-"
        f"{max(healthy_mean(pid[n]) for n in faults):.3f} rad with one dead (the dead fin's share goes to the "
        "other three). On the towing rig at each run's operating point (median amplitude and mean zero-direction "
        "per fin, the run's mean surge speed u0) the flapping adds "
        f"{min(dflap):.2f}-{max(dflap):.2f} N s/m of surge damping; most of the {min(ds):.2f}-{max(ds):.2f} N s/m "
        "is the hull's quadratic drag linearised at u0 and the blades held at their zero-directions across the flow "
        "(the *idle* column: the same fins not flapping).")
    add("")
    add(f"**Routh.** The surge loop needs d > {req:.2f} N s/m (m = {nom['routh']['m']:.2f} kg with added mass, "
        f"Table 4's gains). At the operating points it has {min(ds):.2f} N s/m or more, so "
        + ("it passes in every run, nominal included" if all_pass else "it fails in at least one run")
        + f" (ratio {min(r['routh']['ratio'] for r in pid.values()):.2f}-{max(r['routh']['ratio'] for r in pid.values()):.2f}: "
        + ", ".join(f"{n} {r['routh']['ratio']:.2f}" for n, r in pid.items()) + "). "
        + ("The nominal run has the largest margin: the surge loop's margin does not explain why the FR and RL "
           "runs track better. Nor does the along-track error: "
           f"{nom['track']['along_rms']:.3f} m nominal against "
           + ", ".join(f"{pid[n]['track']['along_rms']:.3f} m ({n})" for n in good) + "."
           if nominal_best else "The fault runs have the larger margin."))
    add("")
    add("![PID: fin amplitudes and the rig's surge damping at each operating point](diagnostics_pid_fins.png)")
    add("")
    cent = (hull.mass + hull.added_mass[0]) * abs(nom["track"]["surge_mean"] * nom["track"]["yaw_rate_mean"])
    pred = {n: _sway_prediction(r, hull) for n, r in pid.items()}
    meas = {n: r["track"]["sway_mean"] for n, r in pid.items()}
    same_sign = all(np.sign(pred[n]) == np.sign(meas[n]) for n in pid)
    grouped = (all(pred[n] < pred["nominal_pid"] and meas[n] < meas["nominal_pid"] for n in good)
               and all(pred[n] > pred["nominal_pid"] and meas[n] > meas["nominal_pid"] for n in bad))
    ratios = [pred[n] / meas[n] for n in pid if meas[n] != 0.0]
    add("**What explains it: the cross-track offset, set by the sideslip.** The error that falls with FR or RL "
        f"dead is the one across the path: RMS {nom['track']['cross_rms']:.3f} m nominal, "
        + ", ".join(f"{pid[n]['track']['cross_rms']:.3f} m ({n})" for n in good)
        + f" (along the path {nom['track']['along_rms']:.3f} m nominal, "
        + ", ".join(f"{pid[n]['track']['along_rms']:.3f} m ({n})" for n in good) + ")"
        + ("; with RR or FL dead both grow (across " + ", ".join(f"{pid[n]['track']['cross_rms']:.3f}" for n in bad)
           + " m, along " + ", ".join(f"{pid[n]['track']['along_rms']:.3f}" for n in bad) + " m)" if bad else "")
        + ". "
        "Sway is not controlled (`dofs = x, z, psi`). On the ellipse the robot turns (mean r "
        f"{nom['track']['yaw_rate_mean']:+.3f} rad/s at u = {nom['track']['surge_mean']:.3f} m/s), which takes a "
        f"side force (m + m_u) u r = {cent:.3f} N that nothing asks for: the robot skids outward, and a "
        "line-of-sight heading loop with a sideslip beta settles on a cross-track offset of about -L tan(beta) "
        f"(look-ahead L = {look} m; `diagnostics_pid_sideslip.png`). Mean sideslip and cross-track offset: nominal "
        f"{math.degrees(nom['track']['sideslip_mean']):+.1f} deg, {nom['track']['cross_mean']:+.3f} m; "
        + "; ".join(f"{n} {math.degrees(pid[n]['track']['sideslip_mean']):+.1f} deg, {pid[n]['track']['cross_mean']:+.3f} m"
                    for n in faults) + ".")
    add("")
    add("The side force that sets the skid comes from the water on the fins' blades, not from the thrust: the "
        "allocation asks Y = 0 and the runs' mean thrust side force is "
        + ", ".join(f"{pid[n]['thrust_side_mean']:+.3f}" for n in pid)
        + " N, while at each operating point the rig measures a sideways force of the water (the rig's wrench "
        "less the thrust model's) of " + ", ".join(f"{pid[n]['rig']['side_force']:+.3f} N ({n})" for n in pid)
        + " (blades held at their zero-directions and flapping, the dead one hanging free). With four fins the "
        "zero-directions are nearly mirror-symmetric (mean FR, RR, RL, FL: "
        + ", ".join(f"{z:+.2f}" for z in nom["fins"]["zero_direction_mean"])
        + f" rad) and the side forces nearly cancel ({nom['rig']['side_force']:+.3f} N); with a dead fin the "
        "fault-tolerant allocation (Table 2) holds the other three at zero-directions that are not, and the "
        "blades push sideways. "
        + ("With FR or RL dead the push is to port, against the outward skid of a turn to port, so the robot skids "
           "less (or slightly the other way); with RR or FL dead it is to starboard and the skid grows. "
           if good and bad and all(pid[n]["rig"]["side_force"] < 0 for n in good)
           and all(pid[n]["rig"]["side_force"] > 0 for n in bad)
           else "")
        + "Fossen's steady sway equation with the water's side force and the rig's sway damping, v = (Y - (m + m_u) u r) / d_v, "
        "gives the sway speeds in the last column: "
        + (("the sign of the runs' own mean sway in all five runs" if same_sign else
            "not the sign of the runs' own mean sway in every run")
           + (", FR and RL below nominal and RR and FL above it, as in the runs" if grouped and good and bad else "")
           + f", at {min(ratios):.1f}-{max(ratios):.1f} times their size (the level, non-turning rig leaves out "
           "how the turn itself and the robot's rocking change the blades' flow, so it speaks for the direction"
           + (" and the grouping" if grouped and good and bad else "") + ", not the size)."))
    add("")
    add("![PID: cross-track offset against sideslip; the fins' side force on the rig](diagnostics_pid_sideslip.png)")
    add("")
    sf = res.get("pid_side_force", {})
    if sf:
        add("**The side force alone, by counterfactual.** A constant body sway force dY on the hull (a disturbance "
            "the controller is not told of): the nominal run with each fault's extra side force of the water on "
            "the rig, dY = Y(fault) - Y(nominal), and each fault run with it taken away (-dY).")
        add("")
        add("| fault | dY [N] | nominal + dY: position RMS, cross-track RMS / mean [m], sideslip [deg] | "
            "the fault run as shipped | fault run - dY |")
        add("|---|---:|---|---|---|")
        cell = lambda r, tr: (f"{r:.3f}, {tr['cross_rms']:.3f} / {tr['cross_mean']:+.3f}, "  # noqa: E731
                              f"{math.degrees(tr['sideslip_mean']):+.1f}")
        for n, row in sf.items():
            add(f"| {n} | {row['delta_y']:+.3f} | {cell(row['nominal_plus']['rms_position'], row['nominal_plus']['track'])} | "
                f"{cell(pid[n]['rms_position'], pid[n]['track'])} | "
                f"{cell(row['fault_minus']['rms_position'], row['fault_minus']['track'])} |")
        add("")
        b0 = nom["track"]["sideslip_mean"]
        same = {n: (np.sign(row["nominal_plus"]["track"]["sideslip_mean"] - b0)
                    == np.sign(pid[n]["track"]["sideslip_mean"] - b0)
                    and np.sign(row["fault_minus"]["track"]["sideslip_mean"] - pid[n]["track"]["sideslip_mean"])
                    == -np.sign(pid[n]["track"]["sideslip_mean"] - b0)) for n, row in sf.items()}
        gain = {n: (row["nominal_plus"]["track"]["sideslip_mean"] - b0) / row["delta_y"] for n, row in sf.items()}
        eff = {n: (pid[n]["track"]["sideslip_mean"] - b0) / gain[n] for n in sf}
        past = all(np.sign(row["fault_minus"]["track"]["sideslip_mean"] - b0)
                   == -np.sign(pid[n]["track"]["sideslip_mean"] - b0) for n, row in sf.items())
        moved = [abs(pid[n]["track"]["cross_mean"] - nom["track"]["cross_mean"]) for n in sf]
        add(("In every fault the side force moves the sideslip the way the fault does: added to the nominal run "
             "it pushes the skid towards the fault run's, taken from the fault run it pushes it back "
             + ("past the nominal one. " if past else "towards the nominal one. ")
             if all(same.values()) else
             "The side force moves the sideslip the way the fault does in " + ", ".join(n for n in sf if same[n])
             + " but not in " + ", ".join(n for n in sf if not same[n]) + ". ")
            + ("The rig's dY is larger than the effective one, though" if all(abs(sf[n]["delta_y"]) > abs(eff[n]) for n in sf)
               else "The rig's dY is not the effective one, though")
            + ": the nominal run's sideslip moves by "
            + ", ".join(f"{math.degrees(gain[n]):+.0f}" for n in sf) + " deg per newton of side force, so the fault "
            "runs' own change of sideslip corresponds to an effective side force of "
            + ", ".join(f"{eff[n]:+.3f} N ({n})" for n in sf)
            + ", against the rig's " + ", ".join(f"{sf[n]['delta_y']:+.3f}" for n in sf)
            + " N (the level, steady rig is not the rocking, turning robot: it gives the direction, not the size). "
            f"So {min(abs(v) for v in eff.values()):.2f}-{max(abs(v) for v in eff.values()):.2f} N of side force, "
            "which nothing controls, moves the PID's mean cross-track offset by "
            f"{min(moved):.3f}-{max(moved):.3f} m.")
        add("")
    add("So the ranking of the PID's fault runs is decided by which way a dead fin tips the blades' side force on "
        "an uncontrolled sway axis, not by the surge loop: the twin's blade model (a separated-flow normal-force "
        "plate in MuJoCo's fluid model) at the fault-tolerant allocation's zero-directions. The paper controls "
        "sway only through the heading (Eq. 49) and says nothing of sideslip or of the blades' side force.")
    add("")
    add("## 2. Why the SMC tilts in fault runs and the PID does not")
    add("")
    add("Roll and pitch moments K, M (N m, RMS over the run) of the fins, rebuilt from each log through the twin's "
        "geometry; the allocation is asked K = M = 0. *A filter only*: Eq. 33's amplitude with the allocated "
        "zero-direction; *phi filter only*: the allocated amplitude with Eq. 34's zero-direction; *commanded*: both "
        "filters, as sent to the fins; *realised A*: the applied thrust (Eq. 32 of the amplitude the twin reads "
        "from the fin's motion over the last cycle) along the commanded zero-direction; *realised*: the applied "
        "thrust along the realised mean angle. *Sweep*: mean |rate| of the commanded zero-direction of the "
        "working fins; *A excess*: mean realised minus commanded amplitude of the working fins.")
    add("")
    add("| run | max roll / pitch [deg] | saturated | allocated | A filter only | phi filter only | commanded | "
        "realised A | realised | mean realised K, M | mean B BG sin(angle) | sweep [rad/s] | A excess [rad] |")
    add("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    rows = ([(f"{n} ({BASE})", smc[BASE][n]["tilt"]) for n in smc[BASE]]
            + [(f"{n} ({PLANT})", smc[PLANT][n]["tilt"]) for n in smc.get(PLANT, {})]
            + [(n, pid[n]["tilt"]) for n in pid])
    for n, t in rows:
        km = lambda s: f"{t[s + '_K_rms']:.3f}, {t[s + '_M_rms']:.3f}"  # noqa: E731
        add(f"| {n} | {t['max_roll_deg']:.1f} / {t['max_pitch_deg']:.1f} | {t['saturated']:.2f} | "
            f"{km('allocated')} | {km('amplitude_filter_only')} | {km('zero_filter_only')} | {km('commanded')} | "
            f"{km('realised_amplitude_only')} | {km('realised')} | {t['realised_K_mean']:+.3f}, "
            f"{t['realised_M_mean']:+.3f} | {t['restoring_roll_mean']:+.3f}, {t['restoring_pitch_mean']:+.3f} | "
            f"{t['zero_sweep_rate']:.2f} | {t['amplitude_excess']:+.3f} |")
    add("")
    add("Counterfactual laps of the SMC, each removing one suspect (chosen before any was run). Per cell: largest "
        "|roll| / |pitch| [deg]; RMS commanded -> realised unasked moment, hypot(K, M) [N m]; position RMS [m]; "
        "saturated fraction.")
    add("")
    runs2 = list(smc[BASE])
    add("| counterfactual | " + " | ".join(runs2) + " |")
    add("|---|" + "---|" * len(runs2))
    hyp = lambda t, s: math.hypot(t[f"{s}_K_rms"], t[f"{s}_M_rms"])  # noqa: E731
    for cf, rr in smc.items():
        cells = []
        for n in runs2:
            t = rr[n]["tilt"]
            cells.append(f"{t['max_roll_deg']:.0f} / {t['max_pitch_deg']:.0f}; {hyp(t, 'commanded'):.2f} -> "
                         f"{hyp(t, 'realised'):.2f}; {rr[n]['rms_position']:.3f}; {t['saturated']:.2f}")
        add(f"| {cf} | " + " | ".join(cells) + " |")
    add("")
    add("![SMC: unasked roll/pitch moments along the chain; largest tilt per counterfactual]"
        "(diagnostics_smc_moments.png)")
    add("")
    fr = [n for n in runs2 if n != "nominal_smc"]
    ship = smc[BASE]

    def mean_of(cf, f):
        return float(np.mean([f(smc[cf][n]["tilt"]) for n in fr]))

    def worst(cf):
        return max(max(smc[cf][n]["tilt"]["max_roll_deg"], smc[cf][n]["tilt"]["max_pitch_deg"]) for n in fr)
    m_alloc = mean_of(BASE, lambda t: hyp(t, "allocated"))
    m_cmd = mean_of(BASE, lambda t: hyp(t, "commanded"))
    m_a = mean_of(BASE, lambda t: hyp(t, "amplitude_filter_only"))
    m_z = mean_of(BASE, lambda t: hyp(t, "zero_filter_only"))
    m_ra = mean_of(BASE, lambda t: hyp(t, "realised_amplitude_only"))
    m_real = mean_of(BASE, lambda t: hyp(t, "realised"))
    pid_f = [n for n in faults]
    ratios, all_same_sign = [], True
    for model in (BASE, PLANT):
        for n in (x for x in smc.get(model, {}) if x != "nominal_smc"):
            t = smc[model][n]["tilt"]
            for axis in ("roll", "pitch"):
                real, rest = t[f"realised_{'K' if axis == 'roll' else 'M'}_mean"], t[f"restoring_{axis}_mean"]
                if abs(rest) > 0.05:  # N m: a tilt of about a degree or more on average
                    all_same_sign &= (real * rest) > 0
                    ratios.append(real / rest)
    add(f"**Where the unasked moments come from** (means over the {len(fr)} SMC fault runs with the {BASE}, the "
        "table above; the plant model's are in the list below). The allocation's own "
        f"roll and pitch moments are zero to round-off ({m_alloc:.1e} N m). The command filters make "
        f"{m_cmd:.2f} N m of them: the zero-direction filter alone {m_z:.2f}, the amplitude filter alone {m_a:.2f}. "
        f"The fins' response then takes it to {m_real:.2f} N m, and most of that step is the amplitude the "
        f"twin reads from the fin's motion ({m_ra:.2f} N m with the realised amplitude and the commanded "
        "zero-direction). The twin's thrust is Eq. 32 of the amplitude that a lock-in over the last fin cycle "
        "reads from the hinge angle: it lags the command by about half a cycle, and it reads a zero-direction "
        "that moves during the cycle as extra oscillation, so the working fins' realised amplitude exceeds the "
        "command on average (a pure lag would not) by "
        + ", ".join(f"{ship[n]['tilt']['amplitude_excess']:+.3f} rad ({n})" for n in fr)
        + " (largest " + ", ".join(f"{ship[n]['tilt']['amplitude_real_max']:.2f}" for n in fr)
        + f" rad, against a_max = {FinParams().a_max} rad), and Eq. 32's 1 - cos A turns that into thrust nobody "
        "allocated. The SMC's commanded zero-directions sweep at "
        + ", ".join(f"{ship[n]['tilt']['zero_sweep_rate']:.2f}" for n in fr)
        + " rad/s in the fault runs, the PID's at " + ", ".join(f"{pid[n]['tilt']['zero_sweep_rate']:.2f}" for n in pid_f)
        + " rad/s. "
        + (f"In every SMC fault run (both models) the mean realised moment has the sign of the mean restoring "
           f"moment of the tilt, B BG sin(angle) with B BG = {restoring_moment():.2f} N m, and "
           f"{min(ratios) * 100:.0f}-{max(ratios) * 100:.0f} % of its size (two columns of the table; the rest, not "
           "measured here, is the water's force on the blades and on the dead fin, outside the thrust model): the "
           "unasked thrust moment carries the tilt, in the direction it goes and for much of its size."
           if ratios and all_same_sign else
           "The mean realised moment and the restoring moment of the tilt (two columns of the table) do not agree "
           "in sign in every SMC fault run: the thrust model's moment is not the whole story.") )
    if "nominal_smc" in ship:
        t = ship["nominal_smc"]["tilt"]
        L[-1] += (f" The nominal SMC saturates {t['saturated']:.2f} of the time and its commanded zero-directions "
                  f"sweep at {t['zero_sweep_rate']:.2f} rad/s, yet its commanded and realised moments stay at "
                  f"{hyp(t, 'commanded'):.2f} and {hyp(t, 'realised'):.2f} N m, although the amplitude filter "
                  f"alone would leave {hyp(t, 'amplitude_filter_only'):.2f} N m: the two filters' errors cancel "
                  "there. Our reading (not measured separately): the four-fin Heaviside allocation moves the fins "
                  "in mirror-symmetric pairs, whose errors cancel in roll and pitch; with one fin eliminated "
                  "(Eqs. 35-39, Table 2) the three left have unequal commands and their errors do not cancel.")
    add("")
    add("**The suspects, by counterfactual** (means over the fault runs; each variant against its own model's "
        "runs):")
    add("")
    for model in (BASE, PLANT):
        if model not in smc:
            continue
        b_cmd = mean_of(model, lambda t: hyp(t, "commanded"))
        b_real = mean_of(model, lambda t: hyp(t, "realised"))
        add(f"- {model}" + (" (the SMC's model before `[controller] nominal_model` existed)" if model == BASE
                            else " (Eq. 44 with the plant's own M, C, D, g: the default `[controller] nominal_model`)")
            + f": worst tilt {worst(model):.0f} deg; "
            f"unasked moment commanded {b_cmd:.2f} -> realised {b_real:.2f} N m; saturated "
            f"{mean_of(model, lambda t: t['saturated']):.2f} of the time; zero-direction sweep "
            f"{mean_of(model, lambda t: t['zero_sweep_rate']):.2f} rad/s.")
        for cf in smc:
            if not cf.startswith(model + ", "):
                continue
            c_cmd = mean_of(cf, lambda t: hyp(t, "commanded"))
            c_real = mean_of(cf, lambda t: hyp(t, "realised"))
            add(f"    - {cf[len(model) + 2:]}: worst tilt {worst(cf):.0f} deg; commanded {c_cmd:.2f} "
                f"({(c_cmd / b_cmd - 1) * 100:+.0f} %) -> realised {c_real:.2f} N m "
                f"({(c_real / b_real - 1) * 100:+.0f} %); saturated {mean_of(cf, lambda t: t['saturated']):.2f}; "
                f"sweep {mean_of(cf, lambda t: t['zero_sweep_rate']):.2f} rad/s.")
    ha = res["hinge_arms"]
    add(f"- hinge arms (on the geometry, no run needed): each fin's roll and pitch moment per newton of vertical "
        f"force is Eq. 5's arm times {min(ha['derived']['roll_arm_ratio']):.3f} and "
        f"{min(ha['derived']['pitch_arm_ratio']):.3f} on `derived`, {min(ha['lab_sim']['roll_arm_ratio']):.3f} and "
        f"{min(ha['lab_sim']['pitch_arm_ratio']):.3f} on `lab_sim`, the same for all four fins. A common scale "
        "cannot turn an allocation that asks K = M = 0 into a moment: the largest unasked moment of Eq. 5's "
        f"allocations on either geometry is {max(ha['derived']['max_unasked_moment'], ha['lab_sim']['max_unasked_moment']):.1e} "
        f"N m. The arms scale the yaw moment only ({min(ha['derived']['yaw_arm_ratio']):.3f} of Eq. 5's on `derived`).")
    add("")
    plant_cf, amax_cf, plant_amax = PLANT, f"{BASE}, a_max = pi", f"{PLANT}, a_max = pi"
    fast_cf, slow_cf = f"{BASE}, gamma_phi = gamma_A = 10", f"{BASE}, gamma_A = gamma_phi = 3"
    ok = {cf: worst(cf) for cf in smc if cf != BASE} or {BASE: worst(BASE)}
    best_cf = min(ok, key=ok.get)
    add("**What decides it.** "
        + (f"No single suspect removes the tilt: the smallest worst tilt of the counterfactuals is {ok[best_cf]:.0f} deg "
           f"({best_cf}), against {worst(BASE):.0f} deg with the {BASE}. "
           if ok[best_cf] > 0.5 * worst(BASE) else
           f"{best_cf} brings the worst tilt down to {ok[best_cf]:.0f} deg from {worst(BASE):.0f} deg. ")
        + (f"Saturation is not the cause: with the plant's own model the SMC saturates "
           f"{mean_of(plant_cf, lambda t: t['saturated']):.2f} of the time instead of "
           f"{mean_of(BASE, lambda t: t['saturated']):.2f} and the worst tilt is {worst(plant_cf):.0f} deg; "
           if plant_cf in smc and worst(plant_cf) > 0.5 * worst(BASE) else "")
        + (f"with the plant's model and a_max = pi it saturates only {mean_of(plant_amax, lambda t: t['saturated']):.2f} "
           f"of the time and the worst tilt is {worst(plant_amax):.0f} deg; "
           if plant_amax in smc and worst(plant_amax) > 0.5 * worst(BASE) else "")
        + (f"a larger a_max ({amax_cf}) lets the fins give more unasked moment and the worst tilt grows to "
           f"{worst(amax_cf):.0f} deg. " if amax_cf in smc and worst(amax_cf) > worst(BASE) else "")
        + "The hinge arms cannot make a roll or pitch moment (above). What the runs point at is the chain between "
        "the allocation and the thrust, and how fast the SMC's fault-tolerant commands move through it: (1) the "
        "paper's filters, Eqs. 33-34, smooth amplitude and zero-direction separately (in polar form); no such "
        "filter keeps the allocation's linear constraints K = M = 0 unless the fins move in step, which column "
        "elimination's unequal three-fin commands do not"
        + (f" (equal rates help only partly: {slow_cf} changes the commanded moment by "
           f"{(mean_of(slow_cf, lambda t: hyp(t, 'commanded')) / m_cmd - 1) * 100:+.0f} %, {fast_cf} by "
           f"{(mean_of(fast_cf, lambda t: hyp(t, 'commanded')) / m_cmd - 1) * 100:+.0f} %, which also makes the "
           "zero-directions sweep faster)" if slow_cf in smc and fast_cf in smc else "")
        + "; (2) the twin's thrust model reads the amplitude from the "
        "fin's motion over the last cycle (a modelling choice: Eq. 32 and Table 1 give the thrust of a fin "
        "oscillating about a fixed zero-direction, and say nothing of one that turns within a cycle), which turns a "
        f"sweeping zero-direction into extra thrust ({m_cmd:.2f} -> {m_real:.2f} N m"
        + (f"; with {fast_cf} the commanded moment changes by "
           f"{(mean_of(fast_cf, lambda t: hyp(t, 'commanded')) / m_cmd - 1) * 100:+.0f} % while the sweep goes from "
           f"{mean_of(BASE, lambda t: t['zero_sweep_rate']):.2f} to "
           f"{mean_of(fast_cf, lambda t: t['zero_sweep_rate']):.2f} rad/s and the realised moment from "
           f"{m_real:.2f} to {mean_of(fast_cf, lambda t: hyp(t, 'realised')):.2f} N m" if fast_cf in smc else "")
        + "). Roll and pitch are held "
        f"only by B BG = {restoring_moment():.2f} N m per unit sin(tilt) (BG = {hull.bg} m, the Lab sim's estimate), "
        "so about a newton-metre of unasked moment is tens of degrees. The PID's commands are small and slow "
        f"(sweep {min(pid[n]['tilt']['zero_sweep_rate'] for n in pid):.2f}-"
        f"{max(pid[n]['tilt']['zero_sweep_rate'] for n in pid):.2f} rad/s, never saturated), and the same chain "
        f"leaves it at most {max(hyp(pid[n]['tilt'], 'realised') for n in pid):.3f} N m.")
    return "\n".join(L) + "\n"


def public_json(res: dict) -> dict:
    """The study's results without the logs (for diagnostics.json)."""
    return {k: v for k, v in res.items() if not k.startswith("_")}


def write_outputs(res: dict, out: Path) -> list[Path]:
    """Draw every file in memory, then write them (atomically) into ``out``."""
    from ucat_twin.core.io import json_text
    from ucat_twin.report.output import write_bytes, write_text

    files = {
        "diagnostics_pid_fins.png": figure_pid_fins(res),
        "diagnostics_pid_sideslip.png": figure_pid_sideslip(res),
        "diagnostics_smc_moments.png": figure_smc_moments(res),
    }
    md = summary_markdown(res)
    js = json_text(public_json(res))
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_bytes(out / name, data) for name, data in files.items()]
    paths.append(write_text(out / "diagnostics.json", js))
    paths.append(write_text(out / "diagnostics.md", md))
    return paths


def check_duration(duration: float | None) -> None:
    """Every scenario of the study accepts ``duration`` (loaded and validated now, nothing run): a
    bad value is the scenario loader's one-line error (ScenarioError, exit 2 from the CLI)."""
    for name in PID_RUNS + SMC_RUNS:
        load(name, duration)


def run_cli(out: Path, duration: float | None = None) -> int:
    """``ucat-twin diagnose``: the study, then its files in ``out``; one line per run on stderr."""
    import sys

    def progress(label):
        print(f"diagnose: {label}", file=sys.stderr, flush=True)

    res = study(duration, progress=progress)
    for p in write_outputs(res, Path(out)):
        print(p)
    return 0


__all__ = ["PID_RUNS", "SMC_RUNS", "COUNTERFACTUALS", "load", "build_controller_variant", "run_case",
           "dead_fins", "circular_mean", "fin_statistics", "track_errors", "tow_at", "operating_point_damping",
           "surge_routh", "fin_wrench", "wrench_chain", "restoring_moment", "tilt_summary", "hinge_arm_check",
           "study", "summary_markdown", "write_outputs", "check_duration", "run_cli"]
