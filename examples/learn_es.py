"""Proof that the Gymnasium vector env learns: evolution strategies over a linear policy, in NumPy.

Trains a linear policy over features of the observation, squashed by tanh: for each controlled
DOF d (surge, heave, yaw; wrench actions) ``a_d = tanh(k_d e_d + c_d e_d' + w_d . faulty + b_d)``
with e_d the body-frame error (observation 0, 2, 3), e_d' its rate (the reference's velocity
minus the robot's: observation 12 - 6, 14 - 8, 15 - 11), both over 0.1 m (rad, per s), and the
four allocation-faulty flags (observation 20-23): 3 x 7 = 21 parameters. The few-parameter
form is chosen for the few-minute budget on two shared cores (a full 3 x 24 map learned too
slowly in a first try); it is still linear in the observation. Evolution strategies with
antithetic sampling (Salimans et al. 2017: centred-rank fitness, Adam steps) on
``ucat_twin/FinTrack-v0``'s vector env, one candidate per sub-env of one lockstep Engine batch,
on one core:

1. nominal: every candidate flies TRAIN_S seconds of the lap with all fins healthy;
2. random faults: starting from the nominal policy, every candidate flies the five cases of the
   env's "single_dead" distribution (nominal, FR, RR, RL, FL dead from t = 0; the fault-tolerant
   allocation on), its fitness the mean.

Then both policies fly the whole lap in the five cases, and their RMS is printed beside the
paper's PID and SMC on the ten runs (the shipped scenarios, run here on the same engine). The
settings below were fixed before any run and are not tuned on the fault runs.

    python examples/learn_es.py [--out renders] [--quick]

writes ``learning.json``, ``learning.md`` and ``learning.png`` (the learning curves) to --out.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from ucat_twin.core.params import FIN_NAMES
from ucat_twin.envs import FinTrackVecEnv

ERR_SCALE = 0.1
"""m, rad (and per s): a feature of 1 is a 0.1 m or 0.1 rad error (rate), so a gain of 1 gives the
full action at that error."""
N_PARAM = 21
PAIRS, SIGMA, LR, GENERATIONS, FAULT_GENERATIONS, TRAIN_S = 8, 0.2, 0.1, 20, 10, 10.0
CASES = [None] + list(FIN_NAMES)
"""The five cases: nominal, then each fin dead from t = 0 (the paper's ten runs are these x PID/SMC)."""


def policy_actions(theta: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """Actions (n, 3) of the n policies theta (n, 21): per DOF [k, c, w (4), b] (module docstring)."""
    e = obs[:, [0, 2, 3]] / ERR_SCALE
    de = (obs[:, [12, 14, 15]] - obs[:, [6, 8, 11]]) / ERR_SCALE
    th = theta.reshape(-1, 3, 7)
    z = th[:, :, 0] * e + th[:, :, 1] * de + np.einsum("ndf,nf->nd", th[:, :, 2:6], obs[:, 20:24]) + th[:, :, 6]
    return np.tanh(z)


def rollout(env: FinTrackVecEnv, theta: np.ndarray, seed: int, cases=None) -> np.ndarray:
    """Mean reward per step of each sub-env's policy over one episode (all truncate together)."""
    n = env.num_envs
    if cases is None:
        obs, _ = env.reset(seed=seed)
    else:
        for case in sorted(set(cases), key=str):
            mask = np.array([c == case for c in cases])
            faults = [] if case is None else [{"fin": case, "kind": "dead"}]
            obs, _ = env.reset(seed=seed, options={"faults": faults, "reset_mask": mask})
    total, alive = np.zeros(n), np.ones(n, dtype=bool)
    steps = 0
    while True:
        obs, r, term, trunc, _ = env.step(policy_actions(theta, obs))
        total += np.where(alive, r, 0.0)
        steps += 1
        total[alive & term] -= 1.0 * (env.core.episode_ticks - steps)  # a crash costs 1 per remaining step
        alive &= ~(term | trunc)
        if not alive.any():
            return total / env.core.episode_ticks


class Adam:
    def __init__(self, n: int, lr: float):
        self.m, self.v, self.k, self.lr = np.zeros(n), np.zeros(n), 0, lr

    def step(self, g: np.ndarray) -> np.ndarray:
        self.k += 1
        self.m = 0.9 * self.m + 0.1 * g
        self.v = 0.999 * self.v + 0.001 * g * g
        mh, vh = self.m / (1 - 0.9 ** self.k), self.v / (1 - 0.999 ** self.k)
        return self.lr * mh / (np.sqrt(vh) + 1e-8)


def centred_ranks(x: np.ndarray) -> np.ndarray:
    r = np.empty(len(x))
    r[np.argsort(x)] = np.arange(len(x))
    return r / (len(x) - 1) - 0.5


def train(theta: np.ndarray, generations: int, faults: bool, rng: np.random.Generator, log) -> tuple[np.ndarray, list]:
    n_cases = len(CASES) if faults else 1
    env = FinTrackVecEnv(2 * PAIRS * n_cases, episode_s=TRAIN_S)
    cases = [c for c in CASES for _ in range(2 * PAIRS)] if faults else None
    opt = Adam(theta.size, LR)
    curve = []
    for g in range(generations):
        eps = rng.standard_normal((PAIRS, theta.size))
        cand = theta + SIGMA * np.vstack([eps, -eps])  # (2 PAIRS, size)
        fit = rollout(env, np.tile(cand, (n_cases, 1)), seed=g, cases=cases).reshape(n_cases, 2 * PAIRS).mean(axis=0)
        ranks = centred_ranks(fit)
        grad = ((ranks[:PAIRS] - ranks[PAIRS:]) @ eps) / (2 * PAIRS * SIGMA)
        theta = theta + opt.step(grad)
        curve.append({"generation": g + 1, "mean_candidate_reward": float(fit.mean()), "best_candidate_reward": float(fit.max())})
        log(f"  generation {g + 1:3d}: candidates' mean {fit.mean():9.4f}, best {fit.max():9.4f} per step")
    env.close()
    return theta, curve


def evaluate(theta: np.ndarray) -> dict:
    """The policy over the whole lap in the five cases: RMS per DOF and of the position (the
    engine's metrics, as the paper's runs are measured)."""
    env = FinTrackVecEnv(len(CASES))
    obs = None
    for i, case in enumerate(CASES):
        mask = np.arange(len(CASES)) == i
        obs, _ = env.reset(seed=0, options={"faults": [] if case is None else [{"fin": case, "kind": "dead"}],
                                            "reset_mask": mask})
    theta_n = np.tile(theta, (len(CASES), 1))
    done = np.zeros(len(CASES), dtype=bool)
    out = {}
    while not done.all():
        obs, r, term, trunc, _ = env.step(policy_actions(theta_n, obs))
        for i in np.flatnonzero((term | trunc) & ~done):
            m = env.metrics(int(i))
            out[CASES[i] or "nominal"] = {"rms": m["rms"], "rms_position": m["rms_position"],
                                          "saturation_fraction": m["saturation_fraction"],
                                          "complete": bool(trunc[i]), "duration_s": float(env.core.K[i] * env.core.T)}
        done |= term | trunc
    return out


def paper_controllers() -> dict:
    """PID and SMC on the ten runs (the shipped scenarios), on one lockstep Engine."""
    from ucat_twin.sim.engine import Engine
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

    names = [f"{c}_{law}" for c in ["nominal"] + [f.lower() for f in FIN_NAMES] for law in ("pid", "smc")]
    eng = Engine([load_scenario(SCENARIO_DIR / f"{n}.toml") for n in names], log="none")
    eng.run()
    out = {}
    for i, n in enumerate(names):
        m = eng.metrics(i)
        case, law = n.rsplit("_", 1)
        out.setdefault(law, {})["nominal" if case == "nominal" else case.upper()] = {
            "rms": m["rms"], "rms_position": m["rms_position"], "saturation_fraction": m["saturation_fraction"]}
    return out


def markdown(res: dict) -> str:
    lines = ["<!-- written by `python examples/learn_es.py`; regenerate it rather than edit it -->",
             f"**Command:** `{res['command']}`, run {res['when']}, {res['wall_s']:.0f} s wall on one core.", "",
             f"Evolution strategies over a linear policy ({res['settings']['parameters']} parameters; "
             f"{res['settings']['pairs']} antithetic pairs, sigma {res['settings']['sigma']}, Adam step "
             f"{res['settings']['lr']}; training episodes of {res['settings']['train_s']:.0f} s).", "",
             "| generation | nominal: candidates' mean reward per step | random faults: candidates' mean reward per step |", "|---:|---:|---:|"]
    nom, flt = res["curve_nominal"], res["curve_faults"]
    for k in range(max(len(nom), len(flt))):
        a = f"{nom[k]['mean_candidate_reward']:.4f}" if k < len(nom) else ""
        b = f"{flt[k]['mean_candidate_reward']:.4f}" if k < len(flt) else ""
        lines.append(f"| {k + 1} | {a} | {b} |")
    lines += ["", "RMS position [m] over the whole lap (RMS psi [rad] in brackets); PID and SMC: the shipped "
              "scenarios on the same engine.", "",
              "| case | ES nominal policy | ES random-fault policy | PID | SMC |", "|---|---:|---:|---:|---:|"]
    for case in ["nominal"] + list(FIN_NAMES):
        cells = []
        for src in (res["es_nominal"], res["es_faults"], res["paper"]["pid"], res["paper"]["smc"]):
            m = src[case]
            cells.append(f"{m['rms_position']:.4f} ({m['rms']['psi']:.4f})" + ("" if m.get("complete", True) else " crashed"))
        lines.append(f"| {case if case == 'nominal' else case + ' dead'} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="renders", help="folder for learning.json/.md/.png (default renders)")
    ap.add_argument("--quick", action="store_true", help="3 + 2 generations (a smoke test)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    log = lambda s: print(s, flush=True)  # noqa: E731
    rng = np.random.default_rng(2023)
    gens, fgens = (3, 2) if args.quick else (GENERATIONS, FAULT_GENERATIONS)
    theta = np.zeros(N_PARAM)
    log(f"nominal training: {gens} generations of {2 * PAIRS} candidates, {TRAIN_S:.0f} s episodes")
    theta_nom, curve_nom = train(theta, gens, False, rng, log)
    log(f"random-fault training (from the nominal policy): {fgens} generations of {2 * PAIRS} candidates x 5 cases")
    theta_flt, curve_flt = train(theta_nom.copy(), fgens, True, rng, log)
    log("evaluation over the whole lap (five cases), and PID/SMC on the ten runs")
    res = {"command": "python examples/learn_es.py" + (" --quick" if args.quick else ""),
           "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
           "settings": {"parameters": int(theta.size), "pairs": PAIRS, "sigma": SIGMA, "lr": LR, "train_s": TRAIN_S,
                        "generations": gens, "fault_generations": fgens, "err_scale": ERR_SCALE},
           "curve_nominal": curve_nom, "curve_faults": curve_flt,
           "es_nominal": evaluate(theta_nom), "es_faults": evaluate(theta_flt), "paper": paper_controllers(),
           "theta_nominal": theta_nom.tolist(), "theta_faults": theta_flt.tolist()}
    res["wall_s"] = time.perf_counter() - t0
    md = markdown(res)
    print(md)
    (out / "learning.json").write_text(json.dumps(res, indent=1) + "\n")
    (out / "learning.md").write_text(md)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3.2), dpi=110)
        ax.plot([c["generation"] for c in curve_nom], [c["mean_candidate_reward"] for c in curve_nom], label="nominal")
        ax.plot([len(curve_nom) + c["generation"] for c in curve_flt], [c["mean_candidate_reward"] for c in curve_flt],
                label="random faults (five cases)")
        ax.set_xlabel("generation")
        ax.set_ylabel("candidates' mean reward per step")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "learning.png")
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
