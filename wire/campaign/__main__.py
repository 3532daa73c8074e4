"""`python -m wire.campaign FILE [--workers N] [--out DIR] [--retry-failed] [--check]`
(`make campaign CAMPAIGN=FILE`): runs a campaign on Dask, writes the table and the report.

FILE is a campaign TOML file or the name of a shipped one (wire/campaigns/). DASK_SCHEDULER
(tcp://host:port) sends the runs to an existing cluster instead of a LocalCluster; WORKERS (or
--workers) sizes the LocalCluster (default: the cores). Exit status: 0 every run has its row,
1 some runs could not finish (timeout, crash, a worker died: column `error`), 2 bad input
(one line on stderr), 130 interrupted (run it again to resume).
"""
from __future__ import annotations

import argparse
import os
import signal
import sys

from wire.campaign.spec import CampaignError, load


def parse(argv):
    ap = argparse.ArgumentParser(prog="python -m wire.campaign", description=__doc__.splitlines()[0])
    ap.add_argument("file", help="campaign TOML file, or a shipped campaign's name")
    ap.add_argument("--workers", default=os.environ.get("WORKERS") or None,
                    help="LocalCluster workers (default: the cores; env WORKERS)")
    ap.add_argument("--out", default=None, help="output directory (default: the file's `out`, "
                                                "or runs/campaigns/<name>)")
    ap.add_argument("--retry-failed", action="store_true",
                    help="run again the runs whose row has an `error` (timeout, crash, worker died)")
    ap.add_argument("--check", action="store_true", help="check the file and list its runs; run nothing")
    return ap.parse_args(argv)


def main(argv=None) -> int:
    from wire.console import survive_closed_output
    survive_closed_output()              # `... | head` must not end a campaign before its report
    a = parse(sys.argv[1:] if argv is None else argv)
    try:
        workers = None
        if a.workers is not None:
            if not str(a.workers).isdigit() or not 1 <= int(a.workers) <= 1024:
                raise CampaignError(f"WORKERS={a.workers!r}: must be an integer in 1..1024")
            workers = int(a.workers)
        scheduler = os.environ.get("DASK_SCHEDULER") or None
        if scheduler and not scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
            raise CampaignError(f"DASK_SCHEDULER={scheduler!r}: expected tcp://host:port")
        campaign = load(a.file, a.out)
    except CampaignError as exc:
        print(f"campaign: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    print(f"campaign {campaign.name}: {len(campaign.runs)} runs ({campaign.runner}), "
          f"output {campaign.out}", file=sys.stderr)
    if a.check:
        for r in campaign.runs:
            print(f"{r.index:5d} {r.short} " + " ".join(f"{k}={v}" for k, v in r.axes.items()))
        return 0
    from wire.campaign import engine, report, table

    def on_term(signum, _frame):        # make's SIGTERM: as Ctrl-C, the rows so far are kept
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, on_term)
    try:
        rows = engine.run(campaign, workers, scheduler, a.retry_failed)
    except CampaignError as exc:
        print(f"campaign: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        rows = [r for r in (engine.existing_rows(campaign.out).get(x.key) for x in campaign.runs) if r]
        _finish(campaign, rows, table, report)
        print(f"\ncampaign: interrupted: {len(campaign.runs) - len(rows)} runs left; run it again to resume",
              file=sys.stderr)
        return 130
    _finish(campaign, rows, table, report)
    return 1 if any(r.get("error") for r in rows) else 0


def _finish(campaign, rows, table, report) -> None:
    if not rows:
        return
    df = table.write(rows, campaign.axis_names, campaign.out)
    page = report.write(df, campaign.axis_names, campaign.out, f"Campaign {campaign.name}",
                        campaign.description)
    print(f"campaign: {campaign.out / 'results.parquet'}, {campaign.out / 'results.csv'}, {page}",
          file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
