"""What a campaign shows: robustness maps (PNG) and a markdown summary, from its store.

Which maps are drawn depends on the axes the campaign varies:

- ``robustness_fault_time.png``: with fault_fin and fault_time axes: the 3-D position RMS (m)
  over fault time x failing fin, one panel per controller (PID, SMC);
- ``robustness_current.png``: with current_speed and current_direction_deg axes: the position RMS
  over direction x speed, one panel per controller and fault case (fault_fin values);
- ``findings_fraction.png``: when the bases hold the paper's ten runs: for each verdict of the
  paper's claims (one per plain claim, one per band of a banded claim), the fraction of design
  points (e.g. sampled plants) in which it holds, with a Wilson 95% interval. The verdicts are the
  report's own (``findings_from_metrics``, the claims table) evaluated on the ten runs of each point;
- ``summary.md``: counts, throughput, per-base statistics, worst samples, the claims table.

A cell that holds several samples (other axes varied too) shows their mean. A run that stopped
on a divergence has no meaningful RMS: it is drawn as a crossed grey cell and counted apart.
Only rows of the campaign's current design are used (a store may hold rows of an earlier
``--samples`` quick look of a Latin hypercube, which are left alone).
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from ucat_twin.core.io import atomic_path, write_text
from ucat_twin.core.params import FIN_NAMES
from ucat_twin.sim.scenario import PAPER_SCENARIOS

FAULT_TIME_PNG = "robustness_fault_time.png"
CURRENT_PNG = "robustness_current.png"
FINDINGS_PNG = "findings_fraction.png"
SUMMARY_MD = "summary.md"
MAX_CATEGORIES = 24
"""an axis with more distinct values than this is binned into BINS equal bins on a map."""
BINS = 12
Z95 = 1.959963984540054
"""the 97.5% quantile of the standard normal: a two-sided 95% interval."""


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (Wilson 1927); (nan, nan) for n = 0."""
    if n <= 0:
        return float("nan"), float("nan")
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def paper_findings(metrics_by_name: dict[str, dict]) -> list[dict]:
    """The claims' flat verdicts on one set of runs keyed by scenario name: the report layer's
    ``findings_from_metrics`` (one implementation for single runs and campaigns)."""
    from ucat_twin.report import findings_from_metrics

    return findings_from_metrics(metrics_by_name)


# --------------------------------------------------------------------------- data


def design_rows(campaign, store, samples: int | None = None) -> list[dict]:
    keys = {t.key for t in campaign.tasks(samples)}
    return [r for r in store.rows() if r["key"] in keys]


def _value(row: dict) -> float:
    """The position RMS of a finished run; nan for a run that stopped early or did not run."""
    if row["state"] != "done" or not row["complete"] or row["rms_position"] is None:
        return float("nan")
    return float(row["rms_position"])


def _categories(values) -> tuple[list, list[str], callable]:
    """(categories, labels, index of a value): exact values, or BINS equal bins of a wide axis."""
    uniq = sorted(set(values), key=lambda v: (isinstance(v, str), v))
    if len(uniq) <= MAX_CATEGORIES or isinstance(uniq[0], str):
        return uniq, [f"{v:g}" if isinstance(v, float) else str(v) for v in uniq], uniq.index
    lo, hi = float(min(uniq)), float(max(uniq))
    edges = np.linspace(lo, hi, BINS + 1)
    centres = 0.5 * (edges[:-1] + edges[1:])

    def index(v):
        return int(min(np.searchsorted(edges, v, side="right") - 1, BINS - 1))

    return list(centres), [f"{c:.3g}" for c in centres], index


def _grid(rows, xkey, ykey, xcats=None, ycats=None):
    """Mean value per (y, x) cell, the count of stopped runs per cell, and the axis labels."""
    xs, xl, xi = xcats or _categories([r["params"][xkey] for r in rows])
    ys, yl, yi = ycats or _categories([r["params"][ykey] for r in rows])
    total = np.zeros((len(ys), len(xs)))
    count = np.zeros((len(ys), len(xs)))
    stopped = np.zeros((len(ys), len(xs)), dtype=int)
    for r in rows:
        j, i = xi(r["params"][xkey]), yi(r["params"][ykey])
        v = _value(r)
        if math.isfinite(v):
            total[i, j] += v
            count[i, j] += 1
        elif r["state"] == "done":
            stopped[i, j] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return mean, stopped, xl, yl


def _norm(arrays):
    from matplotlib.colors import LogNorm, Normalize

    vals = np.concatenate([a[np.isfinite(a)].ravel() for a in arrays] + [np.zeros(0)])
    vals = vals[vals > 0]
    if vals.size == 0:
        return Normalize(0, 1)
    lo, hi = float(vals.min()), float(vals.max())
    if hi <= lo * 1.5:
        return Normalize(lo * 0.9, hi * 1.1)
    return LogNorm(lo, hi)


def _heatmap(ax, mean, stopped, xl, yl, norm, cmap):
    ax.imshow(np.ma.masked_invalid(mean), origin="lower", aspect="auto", norm=norm, cmap=cmap,
              interpolation="nearest")
    ny, nx = mean.shape
    for i in range(ny):
        for j in range(nx):
            if stopped[i, j] and not np.isfinite(mean[i, j]):
                ax.add_patch(_cross(j, i))
            elif nx * ny <= 120 and np.isfinite(mean[i, j]):
                v = mean[i, j]
                rgb = cmap(norm(v))[:3]
                ax.text(j, i, f"{v:.2f}", ha="center", va="center", fontsize=6.5,
                        color="black" if sum(rgb) > 1.6 else "white")
    step = max(1, nx // 12)
    ax.set_xticks(range(0, nx, step))
    ax.set_xticklabels(xl[::step], fontsize=7)
    ax.set_yticks(range(ny))
    ax.set_yticklabels(yl, fontsize=7)


def _cross(j, i):
    from matplotlib.patches import Rectangle

    return Rectangle((j - 0.5, i - 0.5), 1, 1, facecolor="0.75", edgecolor="0.3", hatch="xx", lw=0.5)


def _figure(nrows, ncols, w=4.2, h=3.0):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w * ncols + 1.2, h * nrows + 0.8), dpi=130, layout="constrained")
    axs = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axs


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def _controllers(rows) -> list[str]:
    order = {"pid": 0, "smc": 1}
    return sorted({r["controller"] for r in rows}, key=lambda c: (order.get(c, 9), c))


# --------------------------------------------------------------------------- the maps


def fault_time_map(rows, path: Path, title: str) -> Path:
    import matplotlib

    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="white")
    rows = [r for r in rows if r["params"].get("fault_fin") in FIN_NAMES]
    ctrls = _controllers(rows)
    fins = [f for f in FIN_NAMES if any(r["params"]["fault_fin"] == f for r in rows)]
    ycats = (fins, fins, fins.index)
    grids = {c: _grid([r for r in rows if r["controller"] == c], "fault_time", "fault_fin", ycats=ycats)
             for c in ctrls}
    norm = _norm([g[0] for g in grids.values()])
    fig, axs = _figure(1, len(ctrls), w=5.0)
    for ax, c in zip(axs[0], ctrls):
        mean, stopped, xl, yl = grids[c]
        _heatmap(ax, mean, stopped, xl, yl, norm, cmap)
        ax.set_title(f"{c.upper()}: position RMS (m) by fault", fontsize=9)
        ax.set_xlabel("time the fin dies (s)", fontsize=8)
        ax.set_ylabel("failed fin", fontsize=8)
    fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap), ax=axs[0].tolist(),
                 label="3-D position RMS over the run (m)")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def current_map(rows, path: Path, title: str) -> Path:
    import matplotlib

    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="white")
    ctrls = _controllers(rows)
    cases = (sorted({r["params"]["fault_fin"] for r in rows},
                    key=lambda f: (f != "none", FIN_NAMES.index(f) if f in FIN_NAMES else -1))
             if rows and "fault_fin" in rows[0]["params"] else [None])
    xcats = _categories([r["params"]["current_direction_deg"] for r in rows])
    # with no current the direction does not matter: the one run at speed 0 (kept once in the
    # design, since every direction gives the same scenario) fills the whole speed-0 row
    rows = [dict(r, params=dict(r["params"], current_direction_deg=d)) if r["params"]["current_speed"] == 0.0 else r
            for r in rows for d in (xcats[0] if r["params"]["current_speed"] == 0.0 else [None])]
    ycats = _categories([r["params"]["current_speed"] for r in rows])
    grids = {}
    for case in cases:
        for c in ctrls:
            sub = [r for r in rows if r["controller"] == c and (case is None or r["params"]["fault_fin"] == case)]
            grids[case, c] = _grid(sub, "current_direction_deg", "current_speed", xcats, ycats)
    norm = _norm([g[0] for g in grids.values()])
    fig, axs = _figure(len(cases), len(ctrls), w=4.4, h=2.4)
    for i, case in enumerate(cases):
        for j, c in enumerate(ctrls):
            ax = axs[i][j]
            mean, stopped, xl, yl = grids[case, c]
            _heatmap(ax, mean, stopped, xl, yl, norm, cmap)
            fault = "no fault" if case in (None, "none") else f"{case} dead"
            ax.set_title(f"{c.upper()}, {fault}", fontsize=9)
            ax.set_ylabel("current (m/s)", fontsize=8)
            if i == len(cases) - 1:
                ax.set_xlabel("current toward (deg from north, clockwise)", fontsize=8)
    fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap), ax=axs.ravel().tolist(),
                 label="3-D position RMS over the run (m)", shrink=0.6)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def findings_by_point(rows) -> tuple[list[dict], int]:
    """For each design point holding all ten paper runs: the claims' verdicts. Returns (list of
    {point, findings}, number of points missing a run)."""
    groups: dict[str, dict[str, dict]] = defaultdict(dict)
    points: dict[str, dict] = {}
    for r in rows:
        if r["state"] == "done" and r["metrics"] is not None:
            groups[r["params_json"]][r["base"]] = r["metrics"]
            points[r["params_json"]] = r["params"]
    all_points = {r["params_json"] for r in rows}
    out = []
    for pj, ms in groups.items():
        if all(n in ms for n in PAPER_SCENARIOS):
            out.append({"point": points[pj], "findings": paper_findings(ms)})
    return out, len(all_points) - len(out)


def findings_table(per_point: list[dict]) -> list[dict]:
    """Per verdict: id, claim, points where it holds / is evaluated, fraction, Wilson 95% interval."""
    table = []
    if not per_point:
        return table
    for i, f0 in enumerate(per_point[0]["findings"]):
        verdicts = [p["findings"][i]["holds"] for p in per_point]
        n = sum(v is not None for v in verdicts)
        k = sum(v is True for v in verdicts)
        lo, hi = wilson_interval(k, n)
        table.append({"id": f0["id"], "claim": f0["claim"], "holds": k, "evaluated": n,
                      "fraction": k / n if n else float("nan"), "ci95": (lo, hi)})
    return table


def findings_map(table: list[dict], path: Path, title: str) -> Path:
    fig, axs = _figure(1, 1, w=7.5, h=max(3.2, 0.6 + 0.16 * len(table)))
    ax = axs[0][0]
    y = np.arange(len(table))[::-1]
    frac = np.array([t["fraction"] for t in table])
    lo = np.array([t["ci95"][0] for t in table])
    hi = np.array([t["ci95"][1] for t in table])
    ax.barh(y, frac, color="tab:blue", alpha=0.75)
    ok = np.isfinite(frac)
    ax.errorbar(frac[ok], y[ok], xerr=[np.clip(frac - lo, 0, 1)[ok], np.clip(hi - frac, 0, 1)[ok]], fmt="none",
                ecolor="black", capsize=3)
    ax.set_yticks(y)
    ax.set_yticklabels([f"{t['id']} ({t['holds']}/{t['evaluated']})" for t in table], fontsize=6)
    ax.set_xlim(0, 1)
    ax.set_xlabel("fraction of design points in which the verdict holds (whiskers: Wilson 95% interval)",
                  fontsize=8)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


# --------------------------------------------------------------------------- the summary


def _fmt(v, digits=3) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}f}"


def summary_markdown(campaign, rows, store, table, missing_points, figures) -> str:
    n = len(rows)
    done = [r for r in rows if r["state"] == "done"]
    stopped = [r for r in done if not r["complete"]]
    errors = [r for r in rows if r["state"] == "error"]
    planned = len(campaign.tasks())
    lines = [f"# Campaign {campaign.name}", ""]
    if campaign.description:
        lines += [campaign.description, ""]
    versions = sorted({r["code_version"] for r in rows if r["code_version"]})
    src = Path(campaign.source).resolve()
    repo = Path(__file__).resolve().parents[2]
    shown = src.relative_to(repo) if src.is_relative_to(repo) else src
    lines += [f"- file: `{shown}` (sha256 {campaign.file_hash[:12]}), code {', '.join(versions) or '-'}",
              f"- design: {campaign.sampling}, axes {', '.join(campaign.axis_names) or 'none'}; bases "
              f"{', '.join(campaign.base_names)}",
              f"- samples: {n} in this report (the full design has {planned}); {len(done)} done, of which "
              f"{len(stopped)} stopped on a divergence; {len(errors)} could not run"]
    inv = [i for i in store.invocations() if i.get("wall_s")]
    if inv:
        sim = sum(i["simulated_s"] or 0.0 for i in inv)
        wall = sum(i["wall_s"] for i in inv)
        lines.append(f"- throughput: {sim:.0f} simulated s in {wall:.0f} s of driver wall time = "
                     f"{sim / wall:.1f} simulated s per wall s ({len(inv)} invocation(s), "
                     f"{', '.join(str(i['cluster']) for i in inv)})")
    lines += ["", "## Position RMS per base scenario (m, finished runs)", "",
              "| base | samples | stopped | median | 90th pct | max | worst sample |", "|---|---|---|---|---|---|---|"]
    for b in campaign.base_names:
        rs = [r for r in done if r["base"] == b]
        vals = [(_value(r), r) for r in rs if math.isfinite(_value(r))]
        arr = np.array([v for v, _ in vals]) if vals else np.array([np.nan])
        worst_row = max(vals, key=lambda t: t[0])[1] if vals else None
        worst = worst_row["params"] if worst_row else {}
        wtxt = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in worst.items())
        if len(worst) > 4:  # many axes (a plant): the row's index in the CSV
            wtxt = f"sample {worst_row['sample_index']}"
        lines.append(f"| {b} | {len(rs)} | {sum(not r['complete'] for r in rs)} | {_fmt(float(np.median(arr)))} | "
                     f"{_fmt(float(np.percentile(arr, 90)))} | {_fmt(float(np.max(arr)))} | {wtxt or '-'} |")
    if table:
        lines += ["", "## The paper's claims across the design points", "",
                  "| claim | holds in | fraction | Wilson 95% interval |", "|---|---|---|---|"]
        for t in table:
            lines.append(f"| {t['claim']} | {t['holds']}/{t['evaluated']} | {_fmt(t['fraction'], 2)} | "
                         f"[{_fmt(t['ci95'][0], 2)}, {_fmt(t['ci95'][1], 2)}] |")
        if missing_points:
            lines.append(f"\n{missing_points} design point(s) lack one of the ten runs and are not counted.")
    if errors:
        lines += ["", "## Samples that could not run", ""]
        lines += [f"- sample {r['sample_index']} ({r['base']}): {r['error']}" for r in errors[:20]]
    if figures:
        lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures]
    return "\n".join(lines) + "\n"


def make_campaign_report(campaign, folder: Path, samples: int | None = None,
                         out_dir: Path | None = None) -> list[Path]:
    """Write the maps that the campaign's axes allow and summary.md, from the store in ``folder``,
    into ``out_dir`` (default ``folder``)."""
    from ucat_twin.campaign.store import Store

    store = Store.read(Path(folder))
    folder = Path(out_dir) if out_dir is not None else Path(folder)
    try:
        rows = design_rows(campaign, store, samples)
        names = set(campaign.axis_names)
        figures = []
        if {"fault_fin", "fault_time"} <= names and any(r["params"].get("fault_fin") in FIN_NAMES for r in rows):
            figures.append(fault_time_map(rows, folder / FAULT_TIME_PNG, f"{campaign.name}: a fin dies mid-lap"))
        if {"current_speed", "current_direction_deg"} <= names and rows:
            figures.append(current_map(rows, folder / CURRENT_PNG, f"{campaign.name}: steady current"))
        table, missing = [], 0
        if set(PAPER_SCENARIOS) <= set(campaign.base_names):
            per_point, missing = findings_by_point(rows)
            table = findings_table(per_point)
            if table:
                figures.append(findings_map(table, folder / FINDINGS_PNG,
                                            f"{campaign.name}: the paper's claims over {len(per_point)} points"))
        write_text(folder / SUMMARY_MD, summary_markdown(campaign, rows, store, table, missing, figures))
    finally:
        store.close()
    return figures + [folder / SUMMARY_MD]


__all__ = ["CURRENT_PNG", "FAULT_TIME_PNG", "FINDINGS_PNG", "SUMMARY_MD", "findings_by_point", "findings_table",
           "make_campaign_report", "paper_findings", "wilson_interval"]
