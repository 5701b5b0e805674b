"""``ucat-twin campaign``: the command's body (the parser lives in ucat_twin.app.cli).

Bad input (campaign file, a sample that is not a valid scenario, options) raises ConfigError,
which the CLI prints as one line with exit code 2, before anything is written.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ucat_twin.core.errors import ConfigError

DEFAULT_OUT = Path("runs") / "campaigns"
EXIT_OK, EXIT_FAILURE = 0, 1


def run(args, out=None) -> int:
    out = sys.stdout if out is None else out
    from ucat_twin.campaign.driver import run_campaign
    from ucat_twin.campaign.spec import load_campaign, resolve_campaign_path
    from ucat_twin.campaign.store import CSV_FILE, Store

    # (--samples and --workers are bounded by the parser: one bound, one message)
    if args.workers is not None and args.scheduler is not None:
        raise ConfigError("--workers: only for the local cluster, not with --scheduler")
    if args.scheduler is not None:
        from ucat_twin.campaign.driver import check_scheduler_address

        check_scheduler_address(args.scheduler)  # scheme, host, port: before anything else
    camp = load_campaign(resolve_campaign_path(args.campaign), samples=args.samples)
    folder = Path(args.out) if args.out is not None else DEFAULT_OUT / camp.name
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"--out {str(folder)!r}: not a folder")
    timeout = getattr(args, "connect_timeout", None)
    res = run_campaign(camp, folder, samples=args.samples, workers=args.workers, scheduler=args.scheduler,
                       **({} if timeout is None else {"connect_timeout": timeout}))
    st = Store.read(folder)
    try:
        keys = {t.key for t in camp.tasks(args.samples)}
        rows = [r for r in st.rows() if r["key"] in keys]
        n_done = sum(r["state"] == "done" for r in rows)
        n_div = sum(r["state"] == "done" and not r["complete"] for r in rows)
        n_err = sum(r["state"] == "error" for r in rows)
        print(f"{camp.name}: {res.planned} samples: {n_done} done ({n_div} stopped on divergence), {n_err} errors; "
              + (f"this run: {res.ran} samples in {res.wall_s:.1f} s wall = {res.throughput:.1f} simulated s per "
                 f"wall s on {res.workers} workers" if res.ran else "nothing left to run") + f" -> {st.path}", file=out)
        for r in rows:
            if r["state"] == "error":
                print(f"error: sample {r['sample_index']} ({r['base']}): {r['error']}", file=sys.stderr)
        if args.export == "csv":
            print(f"wrote {st.export_csv(folder / CSV_FILE)}", file=out)
        if args.report:
            from ucat_twin.campaign.maps import make_campaign_report

            for w in make_campaign_report(camp, folder, samples=args.samples):
                print(f"wrote {w}", file=out)
    finally:
        st.close()
    return EXIT_OK if n_err == 0 else EXIT_FAILURE


def report_folder(folder: Path, out_dir: Path | None = None, out=None) -> int:
    """``ucat-twin report CAMPAIGN_DIR``: the campaign report of a campaign folder (into the folder,
    or ``out_dir``), from the campaign file named in its store, which must be unchanged."""
    from ucat_twin.campaign.maps import make_campaign_report
    from ucat_twin.campaign.spec import load_campaign
    from ucat_twin.campaign.store import Store

    out = sys.stdout if out is None else out
    st = Store.read(Path(folder))
    try:
        meta = st.meta()
        st.rows()  # every row parses (a damaged row: one line, before anything is written)
    finally:
        st.close()
    camp = load_campaign(meta["source"])
    if camp.design_hash != meta.get("design_hash"):
        raise ConfigError(f"{folder}: its campaign's design has changed since the campaign ran (the file "
                          f"{meta['source']} or its base scenarios: design {meta['design_hash'][:12]}, now "
                          f"{camp.design_hash[:12]})")
    for w in make_campaign_report(camp, Path(folder), out_dir=out_dir):
        print(f"wrote {w}", file=out)
    return EXIT_OK


__all__ = ["DEFAULT_OUT", "report_folder", "run"]
