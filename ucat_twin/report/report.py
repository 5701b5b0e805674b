"""The report: paper-style figures (Figs. 6-11), the RMS table and the paper's five findings, made
from finished run folders (each holding ``metrics.json`` and ``log.csv``, see :mod:`ucat_twin.app.cli`).

Reads runs only; never runs a simulation. Units SI, Fossen frames (earth NED: x north, y east,
z down). Plots:

- x-y paths are map views: **east (y) horizontal, north (x) vertical**, equal scales;
- depth z is plotted with the axis pointing down (surface at the top), as in a side view;
- heading psi: the reference psi_d is unwrapped by the guidance (Eq. 49); the measured psi is
  drawn on the branch nearest psi_d (psi_d - wrap(psi_d - psi)), so the gap between the curves is
  the wrapped heading error of :func:`ucat_twin.sim.metrics.tracking_errors`.

Files written by :func:`make_report` (PNG through matplotlib's Agg canvas, no pyplot state, no
timestamp metadata, so the same runs give byte-identical files; each written atomically):

- ``fig6_paths_pid.png`` / ``fig7_paths_smc.png``: per scenario (nominal, RR, RL, FL, FR) the x-y
  path against the reference, z and psi against time with their references (paper Figs. 6-7);
- ``fig8_fins_pid.png`` / ``fig9_fins_smc.png``: per scenario each fin's zero-direction and
  amplitude, commanded (after the Eq. 33-34 filters) and realised, the failed fin marked
  (Figs. 8-9);
- ``fig10_rms.png``: RMS of x, y, z, psi and of the 3-D position, PID against SMC (Fig. 10);
- ``fig11_xy_errors.png``: x and y tracking errors against time, PID against SMC (Fig. 11);
- ``saturation.png``: fraction of control ticks with a saturated allocation, per run;
- ``rms_table.md`` / ``rms_table.csv``: one row per run;
- ``run_<name>.png``: one figure per run that is not one of the paper's ten;
- ``findings.json`` / ``findings.md``: :func:`findings` of the runs (data / a Markdown list).

Missing scenarios leave empty panels labelled "not run".
"""

from __future__ import annotations

import csv
import io as _io
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
from matplotlib.figure import Figure

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.io import atomic_path, write_json, write_text
from ucat_twin.core.kinematics import wrap_angle
from ucat_twin.core.params import FIN_NAMES, FinParams, GuidanceParams
from ucat_twin.sim.runlog import RunLog

SCENARIOS: tuple[str, ...] = ("nominal", "rr", "rl", "fl", "fr")
"""The paper's five scenarios (Sec. 4.1), in its order: Scenario 1 nominal, 2 RR, 3 RL, 4 FL, 5 FR."""
CONTROLLERS: tuple[str, ...] = ("pid", "smc")
SCENARIO_FAULTY_FIN: dict[str, str | None] = {"nominal": None, "rr": "RR", "rl": "RL", "fl": "FL", "fr": "FR"}
SCENARIO_LABELS: dict[str, str] = {
    "nominal": "Scenario 1: nominal",
    "rr": "Scenario 2: RR fin failed",
    "rl": "Scenario 3: RL fin failed",
    "fl": "Scenario 4: FL fin failed",
    "fr": "Scenario 5: FR fin failed",
}
SCENARIO_SHORT: dict[str, str] = {"nominal": "nominal", "rr": "RR", "rl": "RL", "fl": "FL", "fr": "FR"}
CONTROLLER_LABELS: dict[str, str] = {"pid": "PID", "smc": "SMC", "open_loop": "open loop"}
PAPER_RUNS: tuple[str, ...] = tuple(f"{s}_{c}" for s in SCENARIOS for c in CONTROLLERS)

LAP_DURATION_S: float = 2.0 * math.pi / GuidanceParams().omega_x
"""s, one lap of the Eq. 46-47 ellipse (2 pi / 0.06 = 104.72 s, Table 3)."""

NOMINAL_RMS_POSITION_MAX: float = 0.10
"""m, the 3-D position RMS below which a nominal run "tracks well" (finding 1). Justification:
0.10 m is 18 % of the hull's length (0.56 m, HullParams.size) and 13 % of the ellipse's smaller
half-axis (L_y = 0.75 m, Table 3): the robot stays well inside its own footprint of the path.
At the reference's speed (0.045 to 0.072 m/s, L omega of Table 3) it is a lag of 1.4 to 2.2 s on a
104.7 s lap, the "lags slightly behind ... catches up" the paper describes for Fig. 11."""

RL_HEADING_RATIO_MIN: float = 2.0
"""-, finding 5 ("the RL fault hurts PID's heading badly"): PID's heading RMS with RL failed must be
at least this many times its nominal heading RMS (and above SMC's with RL failed). "Badly" read
as "at least doubled" (Sec. 4.2: with RL failed, PID's tracking "declines significantly" in all
degrees of freedom, the RL fin being the one that turns the robot on this clockwise ellipse)."""

# Figure sizes, inches at DPI (pixels = inches * DPI).
DPI = 100
FIG_SIZE_IN: dict[str, tuple[float, float]] = {
    "paths": (15.0, 17.0),
    "fins": (15.0, 17.0),
    "rms": (17.0, 5.2),
    "xy_errors": (15.0, 15.0),
    "saturation": (10.0, 4.8),
    "run": (16.0, 9.0),
}

_CTRL_COLORS = {"pid": "#1f77b4", "smc": "#d62728"}
_FIN_COLORS = {"FR": "#1f77b4", "RR": "#ff7f0e", "RL": "#2ca02c", "FL": "#9467bd"}
_REF_STYLE = dict(color="black", lw=1.2, ls="--")
_RC = {
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.2,
}


def figure_size_px(kind: str) -> tuple[int, int]:
    """(width, height) in pixels of a report figure kind ("paths", "fins", "rms", "xy_errors",
    "saturation", "run")."""
    try:
        w, h = FIG_SIZE_IN[kind]
    except KeyError:
        raise ConfigError(f"figure kind {kind!r}: unknown; allowed: {', '.join(FIG_SIZE_IN)}") from None
    return int(round(w * DPI)), int(round(h * DPI))


# -- reading runs ---------------------------------------------------------------------------------
@dataclass
class Run:
    """A finished run as read from its folder."""

    folder: Path
    metrics: dict
    log: RunLog | None = None

    @property
    def name(self) -> str:
        return str(self.metrics.get("scenario") or self.folder.name)

    @property
    def controller(self) -> str:
        return str(self.metrics.get("controller") or "")

    @property
    def complete(self) -> bool:
        return bool(self.metrics.get("complete", False))

    @property
    def faults(self) -> list[dict]:
        return list(self.metrics.get("faults") or [])

    @property
    def slot(self) -> tuple[str, str] | None:
        """(scenario, controller) when this is one of the paper's ten runs, else None."""
        name = self.name
        if name not in PAPER_RUNS:
            return None
        scen, ctrl = name.rsplit("_", 1)
        if self.controller and self.controller != ctrl:
            return None
        return scen, ctrl


def load_run(folder: str | Path, *, with_log: bool = True) -> Run:
    """Read a run folder; ConfigError if it lacks metrics.json or log.csv or they are unreadable."""
    folder = Path(folder)
    missing = [f for f in ("metrics.json", "log.csv") if not (folder / f).is_file()]
    if missing:
        raise ConfigError(
            f"run folder {str(folder)!r}: missing {' and '.join(missing)}; a run folder holds "
            "metrics.json and log.csv (written by 'ucat-twin run' or 'ucat-twin render')"
        )
    try:
        metrics = json.loads((folder / "metrics.json").read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(f"run folder {str(folder)!r}: metrics.json is not readable JSON ({err})") from None
    if not isinstance(metrics, dict):
        raise ConfigError(
            f"run folder {str(folder)!r}: metrics.json holds a {type(metrics).__name__}, expected an object"
        )
    log = None
    if with_log:
        try:
            log = RunLog.read_csv(folder / "log.csv")
        except (OSError, ValueError) as err:
            raise ConfigError(f"run folder {str(folder)!r}: log.csv is not a ucat-twin run log ({err})") from None
    return Run(folder, metrics, log)


def load_runs(run_dirs: Iterable[str | Path], *, with_log: bool = True) -> list[Run]:
    """Read every run folder; ConfigError for an empty list, a bad folder, or two folders holding
    the same scenario name (the report would not know which one to show)."""
    dirs = [Path(d) for d in run_dirs]
    if not dirs:
        raise ConfigError("run_dirs: empty list; give at least one run folder (metrics.json + log.csv)")
    runs = [load_run(d, with_log=with_log) for d in dirs]
    seen: dict[str, Path] = {}
    for r in runs:
        if r.name in seen:
            raise ConfigError(
                f"run_dirs: scenario {r.name!r} appears twice ({str(seen[r.name])!r} and {str(r.folder)!r}); "
                "give one folder per scenario"
            )
        seen[r.name] = r.folder
    return runs


def _paper_slots(runs: Sequence[Run]) -> dict[tuple[str, str], Run]:
    return {r.slot: r for r in runs if r.slot is not None}


def _other_runs(runs: Sequence[Run]) -> list[Run]:
    return sorted((r for r in runs if r.slot is None), key=lambda r: r.name)


# -- small helpers --------------------------------------------------------------------------------
def _num(v) -> float:
    """A metrics number, NaN for None or anything not a finite-or-infinite number."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _rms(m: dict, key: str) -> float:
    if key == "position":
        return _num(m.get("rms_position"))
    return _num((m.get("rms") or {}).get(key))


def _faults_text(faults: list[dict]) -> str:
    parts = []
    for f in faults:
        t = _num(f.get("time"))
        kind = f.get("kind", "?")
        if kind == "partial" and f.get("effectiveness") is not None:
            kind = f"partial {100 * _num(f['effectiveness']):.0f}%"
        parts.append(f"{f.get('fin', '?')} {kind} at {t:g} s")
    return ", ".join(parts) if parts else "none"


def _safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "run"


def _new_figure(kind: str) -> Figure:
    return Figure(figsize=FIG_SIZE_IN[kind], dpi=DPI, layout="constrained")


def _save(fig: Figure, path: Path) -> Path:
    with atomic_path(path) as tmp:
        # No "Software" key: the file depends only on the data and the matplotlib version.
        fig.savefig(tmp, format="png", dpi=DPI, metadata={"Software": None})
    return path


def _not_run(ax, text: str = "not run") -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=12, color="0.45")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.grid(False)


def _has_rows(run: Run | None) -> bool:
    return run is not None and run.log is not None and len(run.log) > 0


def _incomplete_note(ax, run: Run) -> None:
    if not run.complete:
        t = run.metrics.get("error_time_s")
        when = f" at t = {_num(t):.1f} s" if t is not None else ""
        ax.text(0.02, 0.04, f"run stopped{when}: {run.metrics.get('error_quantity') or 'PhysicsError'}",
                transform=ax.transAxes, fontsize=8, color="#b00000", va="bottom",
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="#b00000", alpha=0.85))


def _fault_lines(ax, run: Run, label: bool = True) -> None:
    """Vertical lines at faults that start after t = 0 (a fault from the start is in the title)."""
    for f in run.faults:
        t = _num(f.get("time"))
        if t > 0 and np.isfinite(t):
            ax.axvline(t, color="#b00000", lw=0.9, ls=":")
            if label:
                ax.text(t, 0.98, f" {f.get('fin')} fails", transform=ax.get_xaxis_transform(),
                        color="#b00000", fontsize=7.5, va="top", ha="left")


def _time_limits(ax, run: Run) -> None:
    """Time axis from 0 to the requested duration, so a run that stopped early shows where."""
    t_end = _num(run.metrics.get("duration_requested_s"))
    if run.log is not None and len(run.log):
        t_last = float(run.log["t"][-1])
        t_end = t_last if not np.isfinite(t_end) else max(t_end, t_last)
    if np.isfinite(t_end) and t_end > 0:
        ax.set_xlim(0.0, t_end)


def _psi_on_ref_branch(psi: np.ndarray, psi_d: np.ndarray) -> np.ndarray:
    """psi drawn on the 2-pi branch nearest psi_d: psi_d - wrap(psi_d - psi)."""
    return psi_d - wrap_angle(psi_d - psi)


# -- panels ---------------------------------------------------------------------------------------
def _panel_path(ax, run: Run, color: str, label: str) -> None:
    log = run.log
    eta, eta_d = log["eta"], log["eta_d"]
    ax.plot(eta_d[:, 1], eta_d[:, 0], label="reference", **_REF_STYLE)
    ax.plot(eta[:, 1], eta[:, 0], color=color, label=label)
    ax.plot(eta[0, 1], eta[0, 0], "o", color=color, ms=5, label="start")
    t = log["t"]
    for f in run.faults:
        tf = _num(f.get("time"))
        if tf > 0 and np.isfinite(tf) and tf <= t[-1]:
            i = int(np.searchsorted(t, tf))
            i = min(i, len(t) - 1)
            ax.plot(eta[i, 1], eta[i, 0], "x", color="#b00000", ms=8, mew=2, label=f"{f.get('fin')} fails")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("y, east [m]")
    ax.set_ylabel("x, north [m]")


def _panel_z(ax, run: Run, color: str, label: str) -> None:
    log = run.log
    t = log["t"]
    ax.plot(t, log["eta_d"][:, 2], label="z_d", **_REF_STYLE)
    ax.plot(t, log["eta"][:, 2], color=color, label=label)
    if not ax.yaxis_inverted():
        ax.invert_yaxis()
    ax.set_xlabel("t [s]")
    ax.set_ylabel("z, depth (down) [m]")
    _fault_lines(ax, run)
    _time_limits(ax, run)


def _panel_psi(ax, run: Run, color: str, label: str) -> None:
    log = run.log
    t = log["t"]
    psi_d = log["eta_d"][:, 5]
    ax.plot(t, psi_d, label="psi_d", **_REF_STYLE)
    ax.plot(t, _psi_on_ref_branch(log["eta"][:, 5], psi_d), color=color, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("psi [rad]")
    _fault_lines(ax, run)
    _time_limits(ax, run)


def _failed_fins(run: Run) -> list[str]:
    out = []
    for f in run.faults:
        if f.get("fin") in FIN_NAMES and f.get("fin") not in out:
            out.append(f["fin"])
    return out


def _fin_handles() -> list:
    from matplotlib.lines import Line2D

    return [Line2D([], [], color=_FIN_COLORS[f], lw=1.4) for f in FIN_NAMES] + [
        Line2D([], [], color="0.3", lw=1.0, ls=":")]


def _panel_fins(ax, run: Run, which: str, legend: bool) -> None:
    """which: "zero_direction" or "amplitude"; commanded solid, realised dotted."""
    log = run.log
    t = log["t"]
    cmd, real = log[f"{which}_cmd"], log[f"{which}_real"]
    failed = _failed_fins(run)
    for i, fin in enumerate(FIN_NAMES):
        c = _FIN_COLORS[fin]
        is_failed = fin in failed
        lab = f"{fin} (FAILED)" if is_failed else fin
        ax.plot(t, cmd[:, i], color=c, lw=2.2 if is_failed else 1.1, label=lab)
        ax.plot(t, real[:, i], color=c, lw=0.9, ls=":", alpha=0.9)
    ax.set_xlabel("t [s]")
    if which == "zero_direction":
        ax.set_ylabel("zero-direction phi [rad]")
        ax.set_ylim(-math.pi - 0.3, math.pi + 1.1)  # headroom for the failed-fin note
        ax.set_yticks([-math.pi, -math.pi / 2, 0, math.pi / 2, math.pi],
                      ["-pi", "-pi/2", "0", "pi/2", "pi"])
    else:
        ax.set_ylabel("amplitude A [rad]")
        finite = np.concatenate([cmd[np.isfinite(cmd)], real[np.isfinite(real)]])
        top = max(FinParams().a_max, float(np.max(np.abs(finite), initial=0.0)))
        ax.set_ylim(-0.05, 1.3 * top)  # headroom for the failed-fin note
    if failed:
        ax.text(0.99, 0.97, "failed: " + _faults_text(run.faults), transform=ax.transAxes, ha="right",
                va="top", fontsize=8, color="#b00000",
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="#b00000", alpha=0.85))
    _fault_lines(ax, run, label=False)
    _time_limits(ax, run)
    if legend:
        ax.legend(loc="lower left", ncol=4, fontsize=7.5, framealpha=0.85)


# -- figures --------------------------------------------------------------------------------------
def figure_paths(slots: dict[tuple[str, str], Run], controller: str) -> Figure:
    """Figs. 6-7: one row per scenario: x-y path, z(t), psi(t), each against its reference."""
    fig = _new_figure("paths")
    axes = fig.subplots(len(SCENARIOS), 3, gridspec_kw={"width_ratios": [1.0, 1.4, 1.4]})
    color = _CTRL_COLORS.get(controller, "#333333")
    clabel = CONTROLLER_LABELS.get(controller, controller)
    fig.suptitle(f"Trajectory tracking, {clabel} (paper Fig. {6 if controller == 'pid' else 7}); "
                 "path: east horizontal, north vertical", fontsize=12)
    for row, scen in enumerate(SCENARIOS):
        run = slots.get((scen, controller))
        ax_p, ax_z, ax_psi = axes[row]
        title = SCENARIO_LABELS[scen]
        if not _has_rows(run):
            for ax, what in ((ax_p, "x-y path"), (ax_z, "depth z"), (ax_psi, "heading psi")):
                ax.set_title(f"{title}: {what}")
                _not_run(ax, "not run" if run is None else "no data logged")
            continue
        _panel_path(ax_p, run, color, clabel)
        _panel_z(ax_z, run, color, clabel)
        _panel_psi(ax_psi, run, color, clabel)
        m = run.metrics
        ax_p.set_title(f"{title}: x-y path")
        ax_z.set_title(f"depth z (RMS {_rms(m, 'z'):.3f} m)")
        ax_psi.set_title(f"heading psi (RMS {_rms(m, 'psi'):.3f} rad)")
        ax_p.text(0.02, 0.98, f"position RMS {_rms(m, 'position'):.3f} m", transform=ax_p.transAxes,
                  va="top", fontsize=8, bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="0.6", alpha=0.85))
        if row == 0 or not any(_has_rows(slots.get((s, controller))) for s in SCENARIOS[:row]):
            ax_p.legend(loc="lower right", fontsize=7.5, framealpha=0.85)
            ax_z.legend(loc="lower right", fontsize=7.5, framealpha=0.85)
            ax_psi.legend(loc="lower right", fontsize=7.5, framealpha=0.85)
        for ax in (ax_p, ax_z, ax_psi):
            _incomplete_note(ax, run)
    return fig


def figure_fins(slots: dict[tuple[str, str], Run], controller: str) -> Figure:
    """Figs. 8-9: one row per scenario: each fin's zero-direction and amplitude against time,
    commanded (filtered, solid) and realised (dotted); the failed fin is marked."""
    fig = _new_figure("fins")
    axes = fig.subplots(len(SCENARIOS), 2)
    clabel = CONTROLLER_LABELS.get(controller, controller)
    fig.suptitle(f"Fin zero-directions and amplitudes, {clabel} (paper Fig. {8 if controller == 'pid' else 9}); "
                 "the failed fin's line is drawn thick", fontsize=12)
    fig.legend(_fin_handles(), [f"{f} commanded (filtered)" for f in FIN_NAMES] + ["realised (dotted)"],
               loc="outside lower center", ncol=5, fontsize=9)
    for row, scen in enumerate(SCENARIOS):
        run = slots.get((scen, controller))
        ax_phi, ax_a = axes[row]
        title = SCENARIO_LABELS[scen]
        ax_phi.set_title(f"{title}: zero-directions")
        ax_a.set_title(f"{title}: amplitudes")
        if not _has_rows(run):
            for ax in (ax_phi, ax_a):
                _not_run(ax, "not run" if run is None else "no data logged")
            continue
        _panel_fins(ax_phi, run, "zero_direction", legend=False)
        _panel_fins(ax_a, run, "amplitude", legend=False)
        for ax in (ax_phi, ax_a):
            _incomplete_note(ax, run)
    return fig


_RMS_PANELS = (("x", "x [m]"), ("y", "y [m]"), ("z", "z [m]"), ("psi", "psi [rad]"), ("position", "3-D position [m]"))


def figure_rms(slots: dict[tuple[str, str], Run]) -> Figure:
    """Fig. 10: RMS of x, y, z, psi and the 3-D position, PID against SMC, per scenario."""
    fig = _new_figure("rms")
    axes = fig.subplots(1, len(_RMS_PANELS))
    fig.suptitle("RMS tracking errors over the run, PID against SMC (paper Fig. 10); "
                 "hatched: run stopped early", fontsize=12)
    xs = np.arange(len(SCENARIOS))
    width = 0.38
    for ax, (key, ylabel) in zip(axes, _RMS_PANELS):
        top = 0.0
        for j, ctrl in enumerate(CONTROLLERS):
            for i, scen in enumerate(SCENARIOS):
                run = slots.get((scen, ctrl))
                x = xs[i] + (j - 0.5) * width
                if run is None:
                    ax.text(x, 0.0, "not run", rotation=90, ha="center", va="bottom", fontsize=7, color="0.45")
                    continue
                v = _rms(run.metrics, key)
                if not np.isfinite(v):
                    ax.text(x, 0.0, "no data", rotation=90, ha="center", va="bottom", fontsize=7, color="0.45")
                    continue
                bars = ax.bar(x, v, width, color=_CTRL_COLORS[ctrl], hatch=None if run.complete else "//",
                              edgecolor="white" if run.complete else "black")
                ax.bar_label(bars, fmt="%.3f", rotation=90, padding=2, fontsize=7)
                top = max(top, v)
        ax.set_xticks(xs, [SCENARIO_SHORT[s] for s in SCENARIOS])
        ax.set_title(f"RMS {ylabel.split(' [')[0]}")
        ax.set_ylabel(ylabel)
        ax.set_ylim(0.0, top * 1.25 if top > 0 else 1.0)
        ax.grid(True, axis="y", alpha=0.3)
        ax.grid(False, axis="x")
    handles = [_bar_handle(c) for c in CONTROLLERS]
    axes[0].legend(handles, [CONTROLLER_LABELS[c] for c in CONTROLLERS], loc="upper left")
    return fig


def _bar_handle(ctrl: str):
    from matplotlib.patches import Patch

    return Patch(facecolor=_CTRL_COLORS[ctrl], edgecolor="white")


def figure_xy_errors(slots: dict[tuple[str, str], Run]) -> Figure:
    """Fig. 11: x and y tracking errors (x_d - x, y_d - y) against time, PID against SMC."""
    fig = _new_figure("xy_errors")
    axes = fig.subplots(len(SCENARIOS), 2, sharex=True)
    fig.suptitle("Tracking errors of x and y (reference minus position), PID against SMC (paper Fig. 11)",
                 fontsize=12)
    for row, scen in enumerate(SCENARIOS):
        for col, (k, name) in enumerate(((0, "x"), (1, "y"))):
            ax = axes[row, col]
            ax.set_title(f"{SCENARIO_LABELS[scen]}: error in {name}")
            drawn = []
            for ctrl in CONTROLLERS:
                run = slots.get((scen, ctrl))
                if not _has_rows(run):
                    continue
                log = run.log
                e = log["eta_d"][:, k] - log["eta"][:, k]
                ax.plot(log["t"], e, color=_CTRL_COLORS[ctrl],
                        label=f"{CONTROLLER_LABELS[ctrl]} (RMS {_rms(run.metrics, name):.3f} m"
                        + ("" if run.complete else ", stopped") + ")")
                drawn.append(ctrl)
            if not drawn:
                _not_run(ax)
                continue
            missing = [CONTROLLER_LABELS[c] for c in CONTROLLERS if c not in drawn]
            if missing:
                ax.text(0.99, 0.97, f"{', '.join(missing)} not run", transform=ax.transAxes, ha="right",
                        va="top", fontsize=9, color="0.45")
            ax.axhline(0.0, color="black", lw=0.6)
            ends = [_num(slots[(scen, c)].metrics.get("duration_requested_s")) for c in drawn]
            ends += [float(slots[(scen, c)].log["t"][-1]) for c in drawn]
            ax.set_xlim(0.0, max(v for v in ends if np.isfinite(v)) or 1.0)
            ax.set_ylabel(f"{name}_d - {name} [m]")
            ax.legend(loc="best", fontsize=7.5, framealpha=0.85)
            if row == len(SCENARIOS) - 1:
                ax.set_xlabel("t [s]")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    return fig


def figure_saturation(runs: Sequence[Run]) -> Figure:
    """Fraction of control ticks whose allocation saturated, per run (paper_notes.md: it shapes the
    results); the paper's ten grouped by scenario, other runs after them."""
    fig = _new_figure("saturation")
    ax = fig.subplots()
    slots = _paper_slots(runs)
    others = _other_runs(runs)
    labels = [SCENARIO_SHORT[s] for s in SCENARIOS] + [r.name for r in others]
    xs = np.arange(len(labels))
    width = 0.38
    for j, ctrl in enumerate(CONTROLLERS):
        for i, scen in enumerate(SCENARIOS):
            run = slots.get((scen, ctrl))
            x = xs[i] + (j - 0.5) * width
            v = _num(run.metrics.get("saturation_fraction")) if run is not None else float("nan")
            if run is None or not np.isfinite(v):
                ax.text(x, 0.01, "not run" if run is None else "no data", rotation=90, ha="center",
                        va="bottom", fontsize=7, color="0.45")
                continue
            bars = ax.bar(x, v, width, color=_CTRL_COLORS[ctrl], edgecolor="white" if run.complete else "black",
                          hatch=None if run.complete else "//")
            ax.bar_label(bars, labels=[f"{100 * v:.0f}%"], padding=2, fontsize=8)
    for k, r in enumerate(others):
        v = _num(r.metrics.get("saturation_fraction"))
        x = xs[len(SCENARIOS) + k]
        if not np.isfinite(v):
            ax.text(x, 0.01, "no data", rotation=90, ha="center", va="bottom", fontsize=7, color="0.45")
            continue
        bars = ax.bar(x, v, width, color=_CTRL_COLORS.get(r.controller, "0.5"),
                      edgecolor="white" if r.complete else "black", hatch=None if r.complete else "//")
        ax.bar_label(bars, labels=[f"{100 * v:.0f}%"], padding=2, fontsize=8)
    ax.set_xticks(xs, labels, rotation=0 if not others else 30, ha="center" if not others else "right")
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel("fraction of ticks saturated")
    ax.set_title("Allocation saturation: fraction of control ticks whose demand exceeded what the fins can give "
                 "(forces scaled down); hatched: stopped early", fontsize=9.5)
    ax.grid(True, axis="y", alpha=0.3)
    ax.grid(False, axis="x")
    ax.legend([_bar_handle(c) for c in CONTROLLERS], [CONTROLLER_LABELS[c] for c in CONTROLLERS],
              loc="upper left")
    return fig


def figure_run(run: Run) -> Figure:
    """One run on its own (runs outside the paper's ten): path, z, psi, x/y errors, fins."""
    fig = _new_figure("run")
    axes = fig.subplots(2, 3)
    clabel = CONTROLLER_LABELS.get(run.controller, run.controller or "?")
    m = run.metrics
    fig.suptitle(f"{run.name} ({clabel}; faults: {_faults_text(run.faults)}): position RMS "
                 f"{_rms(m, 'position'):.3f} m, psi RMS {_rms(m, 'psi'):.3f} rad, saturated "
                 f"{100 * _num(m.get('saturation_fraction')):.0f} %", fontsize=12)
    if not _has_rows(run):
        for ax in axes.flat:
            _not_run(ax, "no data logged")
        return fig
    color = _CTRL_COLORS.get(run.controller, "#333333")
    _panel_path(axes[0, 0], run, color, clabel)
    axes[0, 0].set_title("x-y path (east horizontal, north vertical)")
    axes[0, 0].legend(loc="lower right", fontsize=7.5, framealpha=0.85)
    _panel_z(axes[0, 1], run, color, clabel)
    axes[0, 1].set_title(f"depth z (RMS {_rms(m, 'z'):.3f} m)")
    axes[0, 1].legend(loc="lower right", fontsize=7.5)
    _panel_psi(axes[0, 2], run, color, clabel)
    axes[0, 2].set_title(f"heading psi (RMS {_rms(m, 'psi'):.3f} rad)")
    axes[0, 2].legend(loc="lower right", fontsize=7.5)
    ax = axes[1, 0]
    log = run.log
    for k, name, c in ((0, "x", "#1f77b4"), (1, "y", "#ff7f0e")):
        ax.plot(log["t"], log["eta_d"][:, k] - log["eta"][:, k], color=c,
                label=f"{name}_d - {name} (RMS {_rms(m, name):.3f} m)")
    ax.axhline(0.0, color="black", lw=0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("error [m]")
    ax.set_title("x and y tracking errors")
    ax.legend(loc="best", fontsize=7.5)
    _fault_lines(ax, run)
    _time_limits(ax, run)
    _panel_fins(axes[1, 1], run, "zero_direction", legend=True)
    axes[1, 1].set_title("fin zero-directions (solid commanded, dotted realised)")
    _panel_fins(axes[1, 2], run, "amplitude", legend=False)
    axes[1, 2].set_title("fin amplitudes (solid commanded, dotted realised)")
    for ax in axes.flat:
        _incomplete_note(ax, run)
    return fig


# -- the table ------------------------------------------------------------------------------------
TABLE_COLUMNS: tuple[str, ...] = (
    "run", "scenario", "controller", "faults", "rms_x_m", "rms_y_m", "rms_z_m", "rms_psi_rad",
    "rms_position_m", "saturation_fraction", "duration_s", "detected", "complete",
)


def _ordered(runs: Sequence[Run]) -> list[Run]:
    slots = _paper_slots(runs)
    paper = [slots[(s, c)] for s in SCENARIOS for c in CONTROLLERS if (s, c) in slots]
    return paper + _other_runs(runs)


def table_rows(runs: Sequence[Run]) -> list[dict]:
    """One dict per run (TABLE_COLUMNS), the paper's ten first in Fig. 10's order, then the others
    by name. Numbers are the metrics' own floats (None where the metrics have none)."""
    rows = []
    for r in _ordered(runs):
        m = r.metrics
        rms = m.get("rms") or {}
        det = m.get("detected") or {}
        rows.append({
            "run": r.name,
            "scenario": SCENARIO_SHORT[r.slot[0]] if r.slot else "other",
            "controller": r.controller,
            "faults": _faults_text(r.faults),
            "rms_x_m": rms.get("x"),
            "rms_y_m": rms.get("y"),
            "rms_z_m": rms.get("z"),
            "rms_psi_rad": rms.get("psi"),
            "rms_position_m": m.get("rms_position"),
            "saturation_fraction": m.get("saturation_fraction"),
            "duration_s": m.get("duration_s"),
            "detected": ", ".join(f"{k} at {_num(v):g} s" for k, v in sorted(det.items())) if det else "",
            "complete": bool(m.get("complete", False)),
        })
    return rows


def _csv_cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)  # round-trips exactly
    return str(v)


def table_csv(rows: Sequence[dict]) -> str:
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(TABLE_COLUMNS)
    for row in rows:
        w.writerow([_csv_cell(row[c]) for c in TABLE_COLUMNS])
    return buf.getvalue()


def _md_num(v, digits: int) -> str:
    f = _num(v)
    return "-" if not np.isfinite(f) else f"{f:.{digits}f}"


def table_markdown(rows: Sequence[dict]) -> str:
    """The RMS table as Markdown: m and rad to 4 decimals, saturation in percent."""
    head = ("| run | scenario | controller | faults | RMS x [m] | RMS y [m] | RMS z [m] | RMS psi [rad] "
            "| RMS position [m] | saturated [%] | duration [s] | complete |")
    lines = [head, "|" + "---|" * 4 + "---:|" * 8]
    for r in rows:
        sat = _num(r["saturation_fraction"])
        cells = [
            r["run"], r["scenario"], CONTROLLER_LABELS.get(r["controller"], r["controller"]), r["faults"],
            _md_num(r["rms_x_m"], 4), _md_num(r["rms_y_m"], 4), _md_num(r["rms_z_m"], 4),
            _md_num(r["rms_psi_rad"], 4), _md_num(r["rms_position_m"], 4),
            "-" if not np.isfinite(sat) else f"{100 * sat:.1f}", _md_num(r["duration_s"], 2),
            "yes" if r["complete"] else "**no**",
        ]
        lines.append("| " + " | ".join(str(c).replace("|", "/") for c in cells) + " |")
    return "\n".join(lines) + "\n"


# -- findings -------------------------------------------------------------------------------------
def _score(m: dict | None, key: str) -> float:
    """An RMS for comparisons: a run that stopped early counts as infinitely bad."""
    if m is None:
        return float("nan")
    if not m.get("complete", False):
        return float("inf")
    return _rms(m, key)


def _lap_note(ms: dict[str, dict]) -> tuple[bool, str]:
    short = [n for n, m in ms.items()
             if _num(m.get("duration_requested_s", m.get("duration_s"))) < LAP_DURATION_S - 0.05]
    if short:
        return False, f" (note: {', '.join(short)} shorter than one {LAP_DURATION_S:.2f} s lap)"
    return True, ""


def _stopped_note(ms: dict[str, dict]) -> str:
    stopped = [n for n, m in ms.items() if not m.get("complete", False)]
    return f" ({', '.join(stopped)} stopped early: counted as worst)" if stopped else ""


def _missing(metrics: dict[str, dict], names: Sequence[str]) -> list[str]:
    return [n for n in names if n not in metrics]


def _finding(fid: str, claim: str, holds, numbers: dict, explanation: str, runs: Sequence[str]) -> dict:
    return {"id": fid, "claim": claim, "holds": holds, "numbers": numbers, "explanation": explanation,
            "runs": list(runs)}


def _f(v: float, unit: str = "m") -> str:
    if v == float("inf"):
        return "stopped early"
    return "nan" if not np.isfinite(v) else f"{v:.3f} {unit}"


def findings_from_metrics(metrics: dict[str, dict], *, nominal_threshold: float = NOMINAL_RMS_POSITION_MAX,
                          heading_ratio: float = RL_HEADING_RATIO_MIN) -> list[dict]:
    """The paper's five findings (Sec. 4.2) evaluated on runs' metrics, keyed by run name
    ("nominal_pid", ..., "fr_smc"). Each result: id, claim, holds (True/False, None when a run it
    needs is missing or cannot decide it), numbers (m, rad), explanation (one line), runs."""
    if not (isinstance(nominal_threshold, (int, float)) and 0 < nominal_threshold < float("inf")):
        raise ConfigError(f"nominal_threshold: {nominal_threshold!r}; allowed: a number > 0 (m)")
    if not (isinstance(heading_ratio, (int, float)) and 1 <= heading_ratio < float("inf")):
        raise ConfigError(f"heading_ratio: {heading_ratio!r}; allowed: a number >= 1")
    out = []

    # 1. Both controllers track well in the nominal case.
    names = ["nominal_pid", "nominal_smc"]
    claim = "Both controllers track the ellipse well in the nominal case."
    miss = _missing(metrics, names)
    nums = {"threshold_m": nominal_threshold}
    if miss:
        out.append(_finding("nominal_tracking", claim, None, nums, f"not run: {', '.join(miss)}", names))
    else:
        ms = {n: metrics[n] for n in names}
        vals = {n: _score(ms[n], "position") for n in names}
        nums.update({f"{n}_rms_position_m": _rms(ms[n], "position") for n in names})
        full, lap = _lap_note(ms)
        nums["full_lap"] = full
        holds = all(v < nominal_threshold for v in vals.values())
        expl = (f"position RMS PID {_f(vals['nominal_pid'])}, SMC {_f(vals['nominal_smc'])}; "
                + ("both" if holds else "not both") + f" below {nominal_threshold:.2f} m" + lap)
        out.append(_finding("nominal_tracking", claim, holds, nums, expl, names))

    # 2. SMC tracks better than PID under every fault.
    faults = [s for s in SCENARIOS if s != "nominal"]
    names = [f"{s}_{c}" for s in faults for c in CONTROLLERS]
    claim = "SMC tracks better than PID (lower 3-D position RMS) under every single-fin fault."
    miss = _missing(metrics, names)
    if miss:
        nums = {f"{n}_rms_position_m": _rms(metrics[n], "position") for n in names if n in metrics}
        out.append(_finding("smc_better_under_faults", claim, None, nums, f"not run: {', '.join(miss)}", names))
    else:
        ms = {n: metrics[n] for n in names}
        nums = {f"{n}_rms_position_m": _rms(ms[n], "position") for n in names}
        worse = []
        for s in faults:
            p, q = _score(ms[f"{s}_pid"], "position"), _score(ms[f"{s}_smc"], "position")
            nums[f"{s}_smc_minus_pid_m"] = q - p if np.isfinite(p) and np.isfinite(q) else None
            if not q < p:
                worse.append(f"{SCENARIO_SHORT[s]} (SMC {_f(q)} vs PID {_f(p)})")
        full, lap = _lap_note(ms)
        nums["full_lap"] = full
        holds = not worse
        if holds:
            expl = "SMC below PID in all four: " + ", ".join(
                f"{SCENARIO_SHORT[s]} {_f(_score(ms[f'{s}_smc'], 'position'))} "
                f"vs {_f(_score(ms[f'{s}_pid'], 'position'))}" for s in faults)
        else:
            expl = "SMC not better in " + "; ".join(worse)
        out.append(_finding("smc_better_under_faults", claim, holds, nums, expl + _stopped_note(ms) + lap, names))

    # 3. The FR fault is the hardest for PID.
    names = [f"{s}_pid" for s in SCENARIOS]
    claim = "The FR fault is the hardest case for PID (largest 3-D position RMS of its five runs)."
    miss = _missing(metrics, names)
    if miss:
        nums = {f"{n}_rms_position_m": _rms(metrics[n], "position") for n in names if n in metrics}
        out.append(_finding("fr_hardest_for_pid", claim, None, nums, f"not run: {', '.join(miss)}", names))
    else:
        ms = {n: metrics[n] for n in names}
        nums = {f"{n}_rms_position_m": _rms(ms[n], "position") for n in names}
        vals = {s: _score(ms[f"{s}_pid"], "position") for s in SCENARIOS}
        fr = vals["fr"]
        others = {s: v for s, v in vals.items() if s != "fr"}
        holds = all(fr > v for v in others.values())
        worst_other = max(others, key=lambda s: (others[s], s))
        nums["hardest"] = max(vals, key=lambda s: (vals[s], s == "fr"))
        full, lap = _lap_note(ms)
        nums["full_lap"] = full
        expl = (f"PID position RMS with FR failed {_f(fr)}; next worst {SCENARIO_SHORT[worst_other]} "
                f"{_f(others[worst_other])}" + ("" if holds else f"; hardest is {SCENARIO_SHORT[nums['hardest']]}")
                + _stopped_note(ms) + lap)
        out.append(_finding("fr_hardest_for_pid", claim, holds, nums, expl, names))

    # 4. The FL fault mainly degrades x (the paper says it of the PID runs, Fig. 10).
    names = ["nominal_pid", "fl_pid"]
    claim = "The FL fault mainly degrades x: with PID, x's RMS grows more than y's and z's over nominal."
    miss = _missing(metrics, names)
    if miss:
        out.append(_finding("fl_degrades_x", claim, None, {}, f"not run: {', '.join(miss)}", names))
    else:
        ms = {n: metrics[n] for n in names}
        nums = {}
        deltas = {}
        for ctrl in CONTROLLERS:
            a, b = metrics.get(f"nominal_{ctrl}"), metrics.get(f"fl_{ctrl}")
            if a is None or b is None:
                continue
            for k in ("x", "y", "z"):
                d = _rms(b, k) - _rms(a, k)
                nums[f"{ctrl}_delta_rms_{k}_m"] = d
                if ctrl == "pid":
                    deltas[k] = d
        stopped = [n for n in names if not ms[n].get("complete", False)]
        full, lap = _lap_note(ms)
        nums["full_lap"] = full
        if stopped:
            out.append(_finding("fl_degrades_x", claim, None, nums,
                                f"cannot compare: {', '.join(stopped)} stopped early" + lap, names))
        else:
            dx, dy, dz = deltas["x"], deltas["y"], deltas["z"]
            holds = bool(dx > 0 and dx > dy and dx > dz)
            expl = (f"PID RMS change FL - nominal: x {dx:+.3f} m, y {dy:+.3f} m, z {dz:+.3f} m; "
                    + ("x grows most" if holds else "x does not grow most") + lap)
            out.append(_finding("fl_degrades_x", claim, holds, nums, expl, names))

    # 5. The RL fault hurts PID's heading badly.
    names = ["nominal_pid", "rl_pid", "rl_smc"]
    claim = (f"The RL fault hurts PID's heading badly: psi RMS at least {heading_ratio:g} x nominal PID's "
             "and above SMC's with RL failed.")
    miss = _missing(metrics, names)
    if miss:
        nums = {f"{n}_rms_psi_rad": _rms(metrics[n], "psi") for n in names if n in metrics}
        out.append(_finding("rl_hurts_pid_heading", claim, None, nums, f"not run: {', '.join(miss)}", names))
    else:
        ms = {n: metrics[n] for n in names}
        nums = {f"{n}_rms_psi_rad": _rms(ms[n], "psi") for n in names}
        nom, rl, smc = (_score(ms[n], "psi") for n in names)
        ratio = rl / nom if nom > 0 else float("inf")
        nums["ratio_to_nominal"] = ratio if np.isfinite(ratio) else None
        nums["ratio_min"] = heading_ratio
        holds = bool(ratio >= heading_ratio and rl > smc)
        full, lap = _lap_note(ms)
        nums["full_lap"] = full
        expl = (f"PID psi RMS with RL failed {_f(rl, 'rad')} = {ratio:.1f} x nominal {_f(nom, 'rad')}; "
                f"SMC with RL failed {_f(smc, 'rad')}" + _stopped_note(ms) + lap)
        out.append(_finding("rl_hurts_pid_heading", claim, holds, nums, expl, names))
    return out


def findings_markdown(found: Sequence[dict]) -> str:
    """The findings as a Markdown list: claim, verdict (reproduced / not reproduced / not evaluated)
    and the one-line explanation with its numbers."""
    verdict = {True: "**reproduced**", False: "**not reproduced**", None: "*not evaluated*"}
    lines = [f"{i}. {f['claim']} {verdict[f['holds']]}: {f['explanation']}." for i, f in enumerate(found, 1)]
    return "\n".join(lines) + "\n"


def findings(run_dirs: Iterable[str | Path], **kwargs) -> list[dict]:
    """The paper's five findings on the runs in ``run_dirs`` (see :func:`findings_from_metrics`);
    reads only metrics.json (but checks each folder holds log.csv too)."""
    runs = load_runs(run_dirs, with_log=False)
    return findings_from_metrics({r.name: r.metrics for r in runs if r.slot is not None}, **kwargs)


# -- the whole report -----------------------------------------------------------------------------
FIGURES: tuple[str, ...] = (
    "fig6_paths_pid.png", "fig7_paths_smc.png", "fig8_fins_pid.png", "fig9_fins_smc.png",
    "fig10_rms.png", "fig11_xy_errors.png", "saturation.png",
)
"""The figures every report holds (plus one ``run_<name>.png`` per run outside the paper's ten)."""


def _build_figure(name: str, runs: Sequence[Run]) -> Figure:
    slots = _paper_slots(runs)
    builders = {
        "fig6_paths_pid.png": lambda: figure_paths(slots, "pid"),
        "fig7_paths_smc.png": lambda: figure_paths(slots, "smc"),
        "fig8_fins_pid.png": lambda: figure_fins(slots, "pid"),
        "fig9_fins_smc.png": lambda: figure_fins(slots, "smc"),
        "fig10_rms.png": lambda: figure_rms(slots),
        "fig11_xy_errors.png": lambda: figure_xy_errors(slots),
        "saturation.png": lambda: figure_saturation(runs),
    }
    if name in builders:
        return builders[name]()
    for r in _other_runs(runs):
        if name == f"run_{_safe_name(r.name)}.png":
            return figure_run(r)
    allowed = list(FIGURES) + [f"run_{_safe_name(r.name)}.png" for r in _other_runs(runs)]
    raise ConfigError(f"figure name {name!r}: unknown for these runs; allowed: {', '.join(allowed)}")


def write_figure(name: str, runs: Sequence[Run], out_dir: str | Path) -> Path:
    """Draw one report figure (a name of FIGURES or ``run_<name>.png``) of loaded runs
    (:func:`load_runs`) and write it atomically into ``out_dir``; returns its path."""
    import matplotlib

    out = Path(out_dir)
    with matplotlib.rc_context():
        matplotlib.rcdefaults()  # a user's matplotlibrc/style does not change the report
        matplotlib.rcParams.update(_RC)
        return _save(_build_figure(name, runs), out / name)


def make_report(run_dirs: Sequence[str | Path], out_dir: str | Path) -> list[Path]:
    """Write the figures, the RMS table and findings.json for the runs in ``run_dirs`` into
    ``out_dir``; returns the files written. ConfigError for a folder without metrics.json/log.csv
    (raised before anything is written)."""
    runs = load_runs(run_dirs, with_log=True)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = list(FIGURES) + [f"run_{_safe_name(r.name)}.png" for r in _other_runs(runs)]
    written = [write_figure(name, runs, out) for name in names]
    rows = table_rows(runs)
    write_text(out / "rms_table.md", table_markdown(rows))
    written.append(out / "rms_table.md")
    write_text(out / "rms_table.csv", table_csv(rows))
    written.append(out / "rms_table.csv")
    found = findings_from_metrics({r.name: r.metrics for r in runs if r.slot is not None})
    write_json(out / "findings.json", _jsonable(found))
    written.append(out / "findings.json")
    write_text(out / "findings.md", findings_markdown(found))
    written.append(out / "findings.md")
    return written


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    return obj


__all__ = [
    "SCENARIOS", "CONTROLLERS", "PAPER_RUNS", "LAP_DURATION_S", "NOMINAL_RMS_POSITION_MAX",
    "RL_HEADING_RATIO_MIN", "TABLE_COLUMNS", "Run", "load_run", "load_runs", "figure_size_px",
    "figure_paths", "figure_fins", "figure_rms", "figure_xy_errors", "figure_saturation", "figure_run",
    "table_rows", "table_csv", "table_markdown", "findings_from_metrics", "findings", "findings_markdown", "FIGURES", "write_figure",
    "make_report",
]
