"""The report's figures: the paper's Figs. 6-11, the saturation chart, and one figure per run
outside the paper's ten, drawn from loaded runs (:mod:`ucat_twin.report.runs`).

Units SI, Fossen frames (earth NED: x north, y east, z down). Plots:

- x-y paths are map views: **east (y) horizontal, north (x) vertical**, equal scales;
- depth z is plotted with the axis pointing down (surface at the top), as in a side view;
- heading psi: the reference psi_d is unwrapped by the guidance (Eq. 49); the measured psi is
  drawn on the branch nearest psi_d (psi_d - wrap(psi_d - psi)), so the gap between the curves is
  the wrapped heading error of :func:`ucat_twin.sim.metrics.tracking_errors`.

PNG through matplotlib's Agg canvas, no pyplot state, no timestamp metadata, so the same runs give
byte-identical files. Missing scenarios leave empty panels labelled "not run".
"""

from __future__ import annotations

import io as _io
import math
import re
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.kinematics import wrap_angle
from ucat_twin.core.params import FIN_NAMES, FinParams
from ucat_twin.report.output import write_bytes
from ucat_twin.report.paper import (
    CONTROLLER_LABELS,
    CONTROLLERS,
    SCENARIO_LABELS,
    SCENARIO_SHORT,
    SCENARIOS,
)
from ucat_twin.report.runs import Run, faults_text, num, other_runs, paper_slots, rms_of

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


def _safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "run"


def _new_figure(kind: str) -> Figure:
    return Figure(figsize=FIG_SIZE_IN[kind], dpi=DPI, layout="constrained")


def _png_bytes(fig: Figure) -> bytes:
    buf = _io.BytesIO()
    # No "Software" key: the file depends only on the data and the matplotlib version.
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()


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
        when = f" at t = {num(t):.1f} s" if t is not None else ""
        ax.text(0.02, 0.04, f"run stopped{when}: {run.metrics.get('error_quantity') or 'PhysicsError'}",
                transform=ax.transAxes, fontsize=8, color="#b00000", va="bottom",
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="#b00000", alpha=0.85))


def _fault_lines(ax, run: Run, label: bool = True) -> None:
    """Vertical lines at faults that start after t = 0 (a fault from the start is in the title)."""
    for f in run.faults:
        t = num(f.get("time"))
        if t > 0 and np.isfinite(t):
            ax.axvline(t, color="#b00000", lw=0.9, ls=":")
            if label:
                ax.text(t, 0.98, f" {f.get('fin')} fails", transform=ax.get_xaxis_transform(),
                        color="#b00000", fontsize=7.5, va="top", ha="left")


def _time_limits(ax, run: Run) -> None:
    """Time axis from 0 to the requested duration, so a run that stopped early shows where."""
    t_end = num(run.metrics.get("duration_requested_s"))
    if run.log is not None and len(run.log):
        t_last = float(run.log["t"][-1])
        t_end = t_last if not np.isfinite(t_end) else max(t_end, t_last)
    if np.isfinite(t_end) and t_end > 0:
        ax.set_xlim(0.0, t_end)


def _psi_on_ref_branch(psi: np.ndarray, psi_d: np.ndarray) -> np.ndarray:
    """psi drawn on the 2-pi branch nearest psi_d: psi_d - wrap(psi_d - psi) (NaN where the last
    row of a diverged run is not finite, drawn as a gap)."""
    with np.errstate(invalid="ignore"):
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
        tf = num(f.get("time"))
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
        ax.text(0.99, 0.97, "failed: " + faults_text(run.faults), transform=ax.transAxes, ha="right",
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
        ax_z.set_title(f"depth z (RMS {rms_of(m, 'z'):.3f} m)")
        ax_psi.set_title(f"heading psi (RMS {rms_of(m, 'psi'):.3f} rad)")
        ax_p.text(0.02, 0.98, f"position RMS {rms_of(m, 'position'):.3f} m", transform=ax_p.transAxes,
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
                v = rms_of(run.metrics, key)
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
                        label=f"{CONTROLLER_LABELS[ctrl]} (RMS {rms_of(run.metrics, name):.3f} m"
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
            ends = [num(slots[(scen, c)].metrics.get("duration_requested_s")) for c in drawn]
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
    """Fraction of control ticks whose allocation saturated, per run (it shapes the results:
    docs/paper-map.md, saturation); the paper's ten grouped by scenario, other runs after them."""
    fig = _new_figure("saturation")
    ax = fig.subplots()
    slots = paper_slots(runs)
    others = other_runs(runs)
    labels = [SCENARIO_SHORT[s] for s in SCENARIOS] + [r.name for r in others]
    xs = np.arange(len(labels))
    width = 0.38
    for j, ctrl in enumerate(CONTROLLERS):
        for i, scen in enumerate(SCENARIOS):
            run = slots.get((scen, ctrl))
            x = xs[i] + (j - 0.5) * width
            v = num(run.metrics.get("saturation_fraction")) if run is not None else float("nan")
            if run is None or not np.isfinite(v):
                ax.text(x, 0.01, "not run" if run is None else "no data", rotation=90, ha="center",
                        va="bottom", fontsize=7, color="0.45")
                continue
            bars = ax.bar(x, v, width, color=_CTRL_COLORS[ctrl], edgecolor="white" if run.complete else "black",
                          hatch=None if run.complete else "//")
            ax.bar_label(bars, labels=[f"{100 * v:.0f}%"], padding=2, fontsize=8)
    for k, r in enumerate(others):
        v = num(r.metrics.get("saturation_fraction"))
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
    fig.suptitle(f"{run.name} ({clabel}; faults: {faults_text(run.faults)}): position RMS "
                 f"{rms_of(m, 'position'):.3f} m, psi RMS {rms_of(m, 'psi'):.3f} rad, saturated "
                 f"{100 * num(m.get('saturation_fraction')):.0f} %", fontsize=12)
    if not _has_rows(run):
        for ax in axes.flat:
            _not_run(ax, "no data logged")
        return fig
    color = _CTRL_COLORS.get(run.controller, "#333333")
    _panel_path(axes[0, 0], run, color, clabel)
    axes[0, 0].set_title("x-y path (east horizontal, north vertical)")
    axes[0, 0].legend(loc="lower right", fontsize=7.5, framealpha=0.85)
    _panel_z(axes[0, 1], run, color, clabel)
    axes[0, 1].set_title(f"depth z (RMS {rms_of(m, 'z'):.3f} m)")
    axes[0, 1].legend(loc="lower right", fontsize=7.5)
    _panel_psi(axes[0, 2], run, color, clabel)
    axes[0, 2].set_title(f"heading psi (RMS {rms_of(m, 'psi'):.3f} rad)")
    axes[0, 2].legend(loc="lower right", fontsize=7.5)
    ax = axes[1, 0]
    log = run.log
    for k, name, c in ((0, "x", "#1f77b4"), (1, "y", "#ff7f0e")):
        ax.plot(log["t"], log["eta_d"][:, k] - log["eta"][:, k], color=c,
                label=f"{name}_d - {name} (RMS {rms_of(m, name):.3f} m)")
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


# -- by name --------------------------------------------------------------------------------------
FIGURES: tuple[str, ...] = (
    "fig6_paths_pid.png", "fig7_paths_smc.png", "fig8_fins_pid.png", "fig9_fins_smc.png",
    "fig10_rms.png", "fig11_xy_errors.png", "saturation.png",
)
"""The figures every report holds (plus one ``run_<name>.png`` per run outside the paper's ten)."""


def _build_figure(name: str, runs: Sequence[Run]) -> Figure:
    slots = paper_slots(runs)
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
    for r in other_runs(runs):
        if name == run_figure_name(r):
            return figure_run(r)
    raise ConfigError(f"figure name {name!r}: unknown for these runs; allowed: {', '.join(figure_names(runs))}")


def run_figure_name(run: Run) -> str:
    """``run_<name>.png``, the figure file of a run outside the paper's ten."""
    return f"run_{_safe_name(run.name)}.png"


def figure_names(runs: Sequence[Run]) -> list[str]:
    """The figure files of a report on ``runs``: FIGURES, then one per run outside the paper's ten.
    ConfigError when two such runs' names map to the same file name."""
    names = list(FIGURES)
    for r in other_runs(runs):
        name = run_figure_name(r)
        if name in names:
            raise ConfigError(f"run_dirs: scenario {r.name!r} would be drawn into {name!r}, the file of another "
                              "run or figure; give the scenarios names that differ in letters, digits, '_', '.', '-'")
        names.append(name)
    return names


def figure_png(name: str, runs: Sequence[Run]) -> bytes:
    """One report figure (a name of :func:`figure_names`) of loaded runs, as PNG bytes."""
    import matplotlib

    with matplotlib.rc_context():
        matplotlib.rcdefaults()  # a user's matplotlibrc/style does not change the report
        matplotlib.rcParams.update(_RC)
        return _png_bytes(_build_figure(name, runs))


def write_figure(name: str, runs: Sequence[Run], out_dir: str | Path) -> Path:
    """Draw one report figure (a name of :func:`figure_names`) of loaded runs
    (:func:`~ucat_twin.report.runs.load_runs`) and write it atomically into ``out_dir``
    (:func:`~ucat_twin.report.output.write_bytes`); returns its path."""
    png = figure_png(name, runs)
    return write_bytes(Path(out_dir) / name, png)


__all__ = ["DPI", "FIGURES", "FIG_SIZE_IN", "figure_fins", "figure_names", "figure_paths", "figure_png",
           "figure_rms", "figure_run", "figure_saturation", "figure_size_px", "figure_xy_errors",
           "run_figure_name", "write_figure"]
