"""``ucat-twin tune pid|smc``: the paper's tuning protocol as a command.

The paper: "The gains for the PID and SM controllers were determined through a process of
iterative testing and adjustment to achieve optimal performance in the nominal case ... the same
set of parameters were used for all other scenarios without further modification" (Sec. 4.1).
This module does the same on the twin: it tunes one controller's gains on the **nominal lap only**
and writes them to a gains file that scenarios ``base`` on, so that every fault run uses them
frozen. Everything below (objective, box, optimizer, budget split) was fixed in this file before
the first tuning run and is the same for both controllers; none of it was chosen by looking at a
fault run or at the paper's findings.

What is tuned (:data:`TUNED_DOFS`, :data:`GAIN_NAMES`)
    the nine gains of the paper's controlled degrees of freedom x (surge), z (heave) and psi (yaw):
    Eq. 42's Kp, Ki, Kd (PID) or Eq. 44's K, alpha, A (SMC), per DOF.

The box (:data:`BOX_DECADES`)
    each gain g in [g0 / 10, g0 x 10] around its value g0 in Table 4 (PID) or Table 5 (SMC),
    searched in log space: the optimizer moves u in [-1, 1] and g = g0 10^u. Table 4/5's gains
    themselves (u = 0) are a member of the first generation, so the result is never worse than
    the paper's gains on the lap it was tuned on.

The objective (:func:`lap_cost`), in metres, of one nominal lap's metrics::

    J = sqrt((rms_x^2 + rms_y^2 + rms_z^2 + (L rms_psi)^2) / 4) + W sat
    L = HEADING_LENGTH_M = 0.28 m      half the hull's length (HullParams.size[0] / 2): a heading
                                       error of 1 rad moves the bow and stern by about L
    W = SATURATION_WEIGHT_M = 0.1 m    sat = the fraction of control ticks with saturated fins: a
                                       lap saturated throughout costs 0.1 m, i.e. 10 % more
                                       saturated ticks must buy at least 1 cm of RMS
    a lap that does not complete (the state diverged) or has a non-finite RMS costs
    DIVERGED_COST_M = 10 m, more than any completed lap in the pool can cost (its errors are
    bounded by the pool's 5.2 m diagonal, its saturation term by 0.1 m).

The RMS terms are Fig. 10's per-DOF errors over the lap (ucat_twin.sim.metrics): x, y, z in m,
psi in rad converted to metres by L. The cross-track y is controlled only through the heading
(Eq. 49) but it is part of the path the lap must follow, so it is in the objective.

The optimizer (:data:`OPTIMIZER`)
    ``scipy.optimize.differential_evolution`` (strategy best1bin, mutation dithered in [0.5, 1),
    recombination 0.7: SciPy's defaults) with ``vectorized=True`` and ``updating="deferred"``:
    each generation's whole population is one lockstep engine batch
    (:class:`ucat_twin.sim.engine.Engine`, ``log="none"``). The first generation is a Latin
    hypercube over the box drawn from the seed, with Table 4/5 as member 0. No polishing (a
    gradient polish would run laps one at a time), ``tol = 0`` (the whole budget is spent). The
    budget of N laps is split into a population of P = min(36, max(5, N // 2)) members (36 = 4
    per tuned gain) and N // P generations: N // P x P laps in all. Same seed, same gains, bit for
    bit (the engine is deterministic and a batch gives each sim its result alone).
"""

from __future__ import annotations

import inspect
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import DOF_NAMES, HullParams, PIDGains, SMCGains

CONTROLLERS = ("pid", "smc")
"""The tunable controllers."""
TUNED_DOFS = ("x", "z", "psi")
"""The paper's controlled degrees of freedom (Sec. 4.1): the gains of these are tuned."""
GAIN_NAMES = {"pid": ("kp", "ki", "kd"), "smc": ("k", "alpha", "a")}
"""Per controller, the gain tables tuned (Eq. 42's Kp, Ki, Kd; Eq. 44's K, alpha, A)."""
TABLE = {"pid": PIDGains(), "smc": SMCGains()}
"""The centres of the box: Table 4 (PID) and Table 5 (SMC), per DOF x, y, z, phi, theta, psi."""
TABLE_NAME = {"pid": "Table 4", "smc": "Table 5"}
BOX_DECADES = 1.0
"""Half-width of the box in decades: each gain in [g0 10^-1, g0 10^1]."""
HEADING_LENGTH_M = HullParams().size[0] / 2.0
"""m per rad: the heading error's weight in the objective, half the hull's length (0.28 m)."""
SATURATION_WEIGHT_M = 0.1
"""m per unit saturated fraction: the saturation penalty's weight."""
DIVERGED_COST_M = 10.0
"""m: the cost of a lap that diverged or has a non-finite RMS (above any completed lap's)."""
POPULATION_MAX = 4 * len(TUNED_DOFS) * 3
"""Members per generation (36 = 4 per tuned gain) when the budget allows at least two generations."""
POPULATION_MIN = 5
"""The smallest population differential evolution takes; also the smallest budget."""
OPTIMIZER = {"strategy": "best1bin", "mutation": (0.5, 1.0), "recombination": 0.7, "tol": 0.0, "atol": 0.0,
             "polish": False, "updating": "deferred", "vectorized": True}
"""The keyword arguments of scipy.optimize.differential_evolution (besides the box, the
generations, the first generation and the random generator)."""
DEFAULT_SCENARIO = {"pid": "nominal_pid", "smc": "nominal_smc"}
"""The nominal lap each controller is tuned on."""


def _dof_index(dof: str) -> int:
    return DOF_NAMES.index(dof)


@dataclass(frozen=True)
class GainSpace:
    """The box of one controller: gain names ``kp.x``, ... (tables in GAIN_NAMES order, DOFs in
    TUNED_DOFS order), their Table values and the map u in [-1, 1]^n -> gains g0 10^(BOX_DECADES u)."""

    controller: str

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"{g}.{d}" for g in GAIN_NAMES[self.controller] for d in TUNED_DOFS)

    @property
    def centre(self) -> np.ndarray:
        table = TABLE[self.controller]
        return np.array([float(getattr(table, g)[_dof_index(d)])
                         for g in GAIN_NAMES[self.controller] for d in TUNED_DOFS])

    @property
    def low(self) -> np.ndarray:
        return self.centre * 10.0 ** -BOX_DECADES

    @property
    def high(self) -> np.ndarray:
        return self.centre * 10.0 ** BOX_DECADES

    @property
    def size(self) -> int:
        return len(self.names)

    def gains(self, u) -> np.ndarray:
        """The gains (n,) of one point u (n,) of the search space [-1, 1]^n."""
        return self.centre * 10.0 ** (BOX_DECADES * np.asarray(u, dtype=float))

    def tables(self, g) -> dict[str, dict[str, float]]:
        """The gains (n,) as scenario tables: {"kp": {"x": ..., "z": ..., "psi": ...}, ...}."""
        g = [float(v) for v in g]
        k = len(TUNED_DOFS)
        return {name: dict(zip(TUNED_DOFS, g[j * k:(j + 1) * k])) for j, name in enumerate(GAIN_NAMES[self.controller])}


def lap_cost(metrics: dict) -> float:
    """The objective J of one nominal lap's metrics (module docstring), m."""
    if not metrics.get("complete"):
        return DIVERGED_COST_M
    r = metrics.get("rms") or {}
    try:
        terms = [float(r["x"]), float(r["y"]), float(r["z"]), HEADING_LENGTH_M * float(r["psi"])]
        sat = float(metrics["saturation_fraction"])
    except (KeyError, TypeError, ValueError):
        return DIVERGED_COST_M
    if not all(math.isfinite(v) for v in terms + [sat]):
        return DIVERGED_COST_M
    return math.sqrt(sum(v * v for v in terms) / len(terms)) + SATURATION_WEIGHT_M * sat


def plan(budget: int) -> tuple[int, int]:
    """(population, generations) of a budget of laps (module docstring)."""
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < POPULATION_MIN:
        raise ConfigError(f"budget = {budget!r} is invalid; allowed: an integer >= {POPULATION_MIN} (nominal laps)")
    pop = min(POPULATION_MAX, max(POPULATION_MIN, int(budget) // 2))
    return pop, int(budget) // pop


def check_scenario(scenario, controller: str) -> None:
    """Refuse what is not a nominal lap of ``controller``: a scenario with faults (the fault runs
    are never evaluated while tuning), another controller type, or controlled DOFs other than
    the tuned ones."""
    where = scenario.source if scenario.source is not None else scenario.name
    if controller not in CONTROLLERS:
        raise ConfigError(f"tune: controller {controller!r} cannot be tuned; allowed: {', '.join(CONTROLLERS)}")
    if scenario.faults:
        fins = ", ".join(f"{f.fin} {f.kind}" for f in scenario.faults)
        raise ConfigError(f"{where}: faults: tuning runs the nominal lap only (got {len(scenario.faults)} "
                          f"fault(s): {fins}; allowed: none)")
    if scenario.controller.type != controller:
        raise ConfigError(f"{where}: controller.type: the scenario's controller is {scenario.controller.type!r}, "
                          f"tuning {controller!r} (allowed: a scenario with controller.type = {controller!r})")
    if tuple(scenario.controller.dofs) != TUNED_DOFS:
        raise ConfigError(f"{where}: controller.dofs: tuning needs the paper's controlled DOFs "
                          f"(got {list(scenario.controller.dofs)}; allowed: {list(TUNED_DOFS)})")


# -- evaluation: one lockstep batch per generation ------------------------------------------------
def candidate(scenario, controller: str, g):
    """``scenario`` with the tuned gains ``g`` (n,) in its gain table (``[controller.pid]`` or
    ``[controller.smc]``, ucat_twin.sim.scenario): the scenario's own gains with the tuned DOFs'
    entries replaced, exactly as a file basing on the gains file gets them."""
    import dataclasses

    space = GainSpace(controller)
    own = scenario.controller.gains
    values = {f.name: list(getattr(own, f.name)) for f in dataclasses.fields(own)}
    for name, per_dof in space.tables(g).items():
        for dof, v in per_dof.items():
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f"gain {name}.{dof} = {v!r} is invalid; allowed: a finite number > 0")
            values[name][_dof_index(dof)] = v
    gains = type(own)(**{k: tuple(v) for k, v in values.items()})
    return dataclasses.replace(scenario, controller=dataclasses.replace(scenario.controller, gains=gains))


def evaluate(scenario, controller: str, gains, *, threads: int = 1, check=None) -> list[dict]:
    """The metrics of one nominal lap per row of ``gains`` (S, n), all S laps one lockstep engine
    batch (``log="none"``); ``check`` is called between stretches of ticks (signals). A scenario
    with faults is refused here too (:func:`check_scenario`): the tuner cannot evaluate a fault run."""
    from ucat_twin.sim.engine import Engine

    check_scenario(scenario, controller)
    gains = np.atleast_2d(np.asarray(gains, dtype=float))
    scenarios = [candidate(scenario, controller, g) for g in gains]
    engine = Engine(scenarios, log="none", nthread=max(1, min(int(threads), len(gains))))
    n = int(engine.n_ticks.max())
    while engine.tick_count < n and engine.active.any():
        engine.run_until(min(n, engine.tick_count + CHECK_TICKS))
        if check is not None:
            check()
    return [engine.metrics(i) for i in range(len(gains))]


CHECK_TICKS = 500
"""Ticks an evaluation batch runs between signal checks (5 s of the lap at the default period)."""


# -- the tuner --------------------------------------------------------------------------------
@dataclass
class TuneResult:
    controller: str
    scenario: object
    budget: int
    seed: int
    population: int
    generations: int
    evaluations: int
    gains: np.ndarray
    cost: float
    metrics: dict
    table_cost: float
    table_metrics: dict
    history: list[float] = field(default_factory=list)
    """best cost after each generation."""

    @property
    def space(self) -> GainSpace:
        return GainSpace(self.controller)


def _latin_hypercube(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    """n points of [-1, 1]^d, one in each of n strata per axis (a Latin hypercube)."""
    u = np.empty((n, d))
    for j in range(d):
        u[:, j] = (rng.permutation(n) + rng.random(n)) / n
    return 2.0 * u - 1.0


def tune(controller: str, scenario, *, budget: int, seed: int = 0, threads: int = 1, progress=None,
         check=None) -> TuneResult:
    """Tune ``controller``'s gains on the nominal lap ``scenario`` (module docstring). ``progress``:
    a tqdm-like bar updated by laps; ``check``: called between stretches of ticks (signals)."""
    from scipy.optimize import differential_evolution

    check_scenario(scenario, controller)
    pop, gens = plan(budget)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**63:
        raise ConfigError(f"seed = {seed!r} is invalid; allowed: an integer in [0, 2^63 - 1]")
    space = GainSpace(controller)
    rng = np.random.default_rng(int(seed))
    init = _latin_hypercube(rng, pop, space.size)
    init[0] = 0.0  # Table 4/5 itself
    history: list[float] = []
    seen = {"n": 0}

    def func(u):  # u (n, S): one generation, one engine batch
        members = np.asarray(u, dtype=float).T
        ms = evaluate(scenario, controller, [space.gains(x) for x in members], threads=threads, check=check)
        costs = np.array([lap_cost(m) for m in ms])
        seen["n"] += len(members)
        history.append(float(min(costs.min(), history[-1] if history else math.inf)))
        if progress is not None:
            progress.set_postfix_str(f"best {history[-1]:.4f} m", refresh=False)
            progress.update(len(members))
        return costs

    kwargs = dict(OPTIMIZER, maxiter=gens - 1, init=init)
    params = inspect.signature(differential_evolution).parameters
    kwargs["rng" if "rng" in params else "seed"] = rng
    res = differential_evolution(func, [(-1.0, 1.0)] * space.size, **kwargs)
    best = space.gains(res.x)
    # the best gains and Table 4/5 run again, alone: the reported cost must be the lap's own
    (m_best,) = evaluate(scenario, controller, [best], check=check)
    (m_table,) = evaluate(scenario, controller, [space.centre], check=check)
    cost = lap_cost(m_best)
    if cost != float(res.fun):
        raise RuntimeError(f"tune: the best gains cost {cost!r} m alone but {float(res.fun)!r} m in their batch")
    return TuneResult(controller=controller, scenario=scenario, budget=int(budget), seed=int(seed), population=pop,
                      generations=gens, evaluations=seen["n"], gains=best, cost=cost, metrics=m_best,
                      table_cost=lap_cost(m_table), table_metrics=m_table, history=history)


# -- the gains file ---------------------------------------------------------------------------
def _num(v: float) -> str:
    """A float as TOML, exactly (the shortest repr that reads back to the same double)."""
    text = repr(float(v))
    if not math.isfinite(float(v)):
        raise ConfigError(f"gain {v!r} is not finite")
    return text


def _rms_text(m: dict) -> str:
    r = m.get("rms") or {}

    def f(v):
        return "nan" if v is None else f"{v:.4f}"

    return (f"rms x {f(r.get('x'))} m, y {f(r.get('y'))} m, z {f(r.get('z'))} m, psi {f(r.get('psi'))} rad, "
            f"position {f(m.get('rms_position'))} m, saturated {100 * (m.get('saturation_fraction') or 0):.1f}%")


def gains_toml(result: TuneResult, command: str | None = None) -> str:
    """The gains file: a header comment (objective, box, optimizer, budget, seed, best cost, the
    nominal RMS it reached, code version) and the ``[controller.<type>]`` table."""
    from ucat_twin.campaign.runner import code_version

    c = result.controller
    sc = result.scenario
    space = result.space
    model = getattr(sc.controller, "nominal_model", None) if c == "smc" else None
    lines = [
        f"# Gains of the {c.upper()} tuned by `ucat-twin tune {c}` on the nominal lap only (the paper's protocol,",
        "# Sec. 4.1: tune in the nominal case, then run every other scenario with the same gains).",
        f"# lap: scenario {sc.name}, {sc.duration:g} s, plant parameters {sc.model.parameters}"
        + (f", the SMC's model of Eq. 1: {model}" if model is not None else ""),
        "# objective: J = sqrt((rms_x^2 + rms_y^2 + rms_z^2 + (L rms_psi)^2) / 4) + W sat, in m;",
        f"#   L = {HEADING_LENGTH_M:g} m (half the hull length), W = {SATURATION_WEIGHT_M:g} m, sat = fraction of "
        f"ticks saturated; a diverged lap costs {DIVERGED_COST_M:g} m",
        f"# box: each gain in [{TABLE_NAME[c]} / 10, {TABLE_NAME[c]} x 10], searched in log10 space",
        f"# optimizer: scipy.optimize.differential_evolution (best1bin, mutation 0.5-1, recombination 0.7, "
        f"vectorized), population {result.population}, {result.generations} generations, "
        f"{result.evaluations} laps (budget {result.budget}), seed {result.seed}",
        f"# best cost: {result.cost!r} m ({_rms_text(result.metrics)})",
        f"# {TABLE_NAME[c]}'s gains on the same lap: cost {result.table_cost!r} m ({_rms_text(result.table_metrics)})",
        f"# code version: {code_version()}",
    ]
    if command:
        lines.append(f"# command: {command}")
    lines += ["", "[controller]", f'type = "{c}"']
    if model is not None:  # Eq. 44 scales K and alpha by M: the gains belong with the model they were tuned with
        lines.append(f'nominal_model = "{model}"')
    lines += ["", f"[controller.{c}]"]
    for name, per_dof in space.tables(result.gains).items():
        body = ", ".join(f"{d} = {_num(v)}" for d, v in per_dof.items())
        lines.append(f"{name} = {{ {body} }}")
    return "\n".join(lines) + "\n"


def check_out(path: Path) -> Path:
    """Refuse an --out that cannot become the gains file, before anything runs; nothing is left
    on disk (a probe file in the nearest existing folder is created and removed)."""
    import os
    import tempfile

    if path.suffix != ".toml":
        raise ConfigError(f"--out {str(path)!r}: a gains file must end in .toml")
    try:
        if path.is_dir():
            raise ConfigError(f"--out {str(path)!r}: is a folder (allowed: a .toml file path)")
        folder = path.parent if str(path.parent) else Path(".")
        while not folder.exists() and folder != folder.parent:
            folder = folder.parent
        if not folder.is_dir():
            raise ConfigError(f"--out {str(path)!r}: cannot write ({str(folder)!r} is not a folder)")
        fd, probe = tempfile.mkstemp(prefix=".tune-probe.", suffix=".tmp", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise ConfigError(f"--out {str(path)!r}: cannot write ({err.strerror or err})") from None
    return path


def write_gains(path: Path, text: str) -> None:
    from ucat_twin.core.io import write_text

    write_text(path, text)


def run_cli(controller: str, scenario, *, budget: int, seed: int, out: Path, threads: int, command: str | None = None,
            check=None, stream=sys.stderr) -> TuneResult:
    """The command (ucat_twin.app.cli's ``tune``) once its scenario is loaded: check every input,
    tune with a progress bar on ``stream``, write ``out``. ``check`` raises a signal received."""
    from tqdm import tqdm

    from ucat_twin.campaign.runner import code_version

    if controller not in CONTROLLERS:
        raise ConfigError(f"tune: controller {controller!r} cannot be tuned; allowed: {', '.join(CONTROLLERS)}")
    pop, gens = plan(budget)
    check_scenario(scenario, controller)
    check_out(out)
    code_version()  # taken now (and cached): the code that runs, even if the checkout changes meanwhile
    with tqdm(total=pop * gens, desc=f"tune {controller}", unit="lap", leave=False, disable=None, file=stream) as bar:
        result = tune(controller, scenario, budget=budget, seed=seed, threads=threads, progress=bar, check=check)
    if check is not None:
        check()
    write_gains(out, gains_toml(result, command))
    return result


__all__ = ["CONTROLLERS", "TUNED_DOFS", "GAIN_NAMES", "BOX_DECADES", "HEADING_LENGTH_M", "SATURATION_WEIGHT_M",
           "DIVERGED_COST_M", "POPULATION_MAX", "POPULATION_MIN", "OPTIMIZER", "GainSpace", "TuneResult",
           "lap_cost", "plan", "check_scenario", "evaluate", "tune", "gains_toml", "check_out", "write_gains",
           "run_cli"]
