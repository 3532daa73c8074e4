"""Running a campaign on Dask: the cluster, the runs as tasks, progress, rows, resume, the table.

The cluster is a `distributed.LocalCluster` on this machine (one worker process per core, one
thread each: a run is already five processes) unless `DASK_SCHEDULER=tcp://host:port` names an
existing scheduler. Each run is one task (`worker.execute`), keyed by the run's input hash; the
client writes each row to `<out>/rows/<key>.json` as it arrives, so an interrupted campaign loses
at most the runs that were running, and a campaign started again skips every run that has a row.
A task whose worker died (`KilledWorker`) or that raised is a failed row with the reason. The
table is sorted by the runs' place in the file, so it does not depend on which finished first.
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import os
import sys
import time
from pathlib import Path

from wire.campaign.spec import Campaign, CampaignError
from wire.campaign.worker import execute, failed_row

PROGRESS_EVERY_S = 2.0
# A local cluster: a run whose worker dies is not retried on another (it may kill that one too);
# one task per worker thread at a time, so a dying worker takes only its own run with it.
LOCAL_DASK_CONFIG = {"distributed.scheduler.allowed-failures": 0,
                     "distributed.scheduler.worker-saturation": 1.0,
                     "distributed.admin.system-monitor.gil.enabled": False}


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


class Progress:
    """One line: done, failed, running, left, ETA; rewritten in place on a terminal."""

    def __init__(self, total: int, skipped: int, stream=sys.stderr):
        self.total, self.skipped, self.stream = total, skipped, stream
        self.done = self.failed = self.running = 0
        self.t0 = time.monotonic()
        self.last = 0.0
        self.tty = stream.isatty()
        self.waiting = False          # the cluster has no worker thread

    def line(self) -> str:
        finished = self.done + self.failed
        left = self.total - self.skipped - finished
        elapsed = time.monotonic() - self.t0
        eta = "?"
        if finished and left:
            eta = _duration(elapsed / finished * left)
        elif not left:
            eta = "0 s"
        skipped = f", {self.skipped} already done" if self.skipped else ""
        if self.waiting:
            skipped += "; waiting for a worker"
        return (f"campaign: {finished + self.skipped}/{self.total} runs: {self.done} done, "
                f"{self.failed} failed, {self.running} running{skipped}; elapsed {_duration(elapsed)}, "
                f"ETA {eta}")

    def show(self, force: bool = False, final: bool = False) -> None:
        """On a terminal every PROGRESS_EVERY_S and at each finished run; in a log (not a tty)
        every 30 s, at most every 5 s however many runs finish, and at the end."""
        now = time.monotonic()
        gap = now - self.last
        if not final and (gap < (PROGRESS_EVERY_S if self.tty else 30.0) if not force else
                          not self.tty and gap < 5.0):
            return
        self.last = now
        if self.tty:
            self.stream.write("\r" + self.line().ljust(100))
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def end(self) -> None:
        self.show(final=True)
        if self.tty:
            self.stream.write("\n")


def _duration(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s} s"


def rows_dir(out: Path) -> Path:
    return out / "rows"


def existing_rows(out: Path) -> dict[str, dict]:
    """Rows of earlier sessions of this campaign, by full key."""
    rows = {}
    d = rows_dir(out)
    if d.is_dir():
        for p in d.glob("*.json"):
            try:
                row = json.loads(p.read_text())
            except (OSError, ValueError):
                continue                    # a row cut short by a crash: the run is done again
            rows[p.stem] = row
    return rows


def save_row(out: Path, key: str, row: dict) -> None:
    d = rows_dir(out)
    d.mkdir(parents=True, exist_ok=True)
    tmp = d / f".{key}.tmp"
    tmp.write_text(json.dumps(row, indent=1, default=_plain) + "\n")
    os.replace(tmp, d / f"{key}.json")


def _plain(v):
    return v.item() if hasattr(v, "item") else repr(v)


def open_client(workers: int | None, scheduler: str | None):
    """(client, cluster or None): an existing scheduler, or a LocalCluster of `workers`."""
    import dask
    from distributed import Client, LocalCluster
    if scheduler:
        return Client(scheduler, timeout=30), None
    with dask.config.set(LOCAL_DASK_CONFIG):
        cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1,
                               processes=True, dashboard_address="127.0.0.1:0", host="127.0.0.1",
                               silence_logs=40)
        return Client(cluster), cluster


def run(campaign: Campaign, workers: int | None = None, scheduler: str | None = None,
        retry_failed: bool = False, progress_stream=sys.stderr, client=None) -> list[dict]:
    """Every run of the campaign that has no row yet -> rows; all rows, in the file's order."""
    out = campaign.out
    out.mkdir(parents=True, exist_ok=True)
    with _lock(out):
        return _run_locked(campaign, workers, scheduler, retry_failed, progress_stream, client)


@contextlib.contextmanager
def _lock(out: Path):
    """One campaign at a time in an output directory (two would run the same runs twice)."""
    fd = os.open(out / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise CampaignError(f"{out}: another campaign is running in this directory") from None
        yield
    finally:
        os.close(fd)


def _run_locked(campaign, workers, scheduler, retry_failed, progress_stream, client) -> list[dict]:
    out = campaign.out
    have = existing_rows(out)
    if retry_failed:
        have = {k: r for k, r in have.items() if not r.get("error")}
    todo = [r for r in campaign.runs if r.key not in have]
    prog = Progress(len(campaign.runs), len(campaign.runs) - len(todo), progress_stream)
    rows = {k: have[k] for k in (r.key for r in campaign.runs) if k in have}
    if todo:
        own = client is None
        if own:
            client, cluster = open_client(workers, scheduler)
        try:
            rows.update(_submit_all(client, campaign, todo, prog))
        finally:
            if own:
                client.close()
                if cluster is not None:
                    cluster.close()
    prog.end()
    return [rows[r.key] for r in campaign.runs if r.key in rows]


def _submit_all(client, campaign: Campaign, todo, prog: Progress) -> dict:
    """Keeps one task per worker thread in flight (the cluster's threads, counted again each
    round as workers come and go), so a worker that dies takes only its own run with it and the
    rest wait here, not in a worker's queue."""
    from distributed import wait
    by_key, rows = {}, {}
    queue = list(reversed(todo))
    pending = set()
    finished = False
    try:
        while queue or pending:
            slots = _threads(client) - len(pending)
            while queue and slots > 0:
                r = queue.pop()
                f = client.submit(execute, r.to_dict(), str(campaign.out), campaign.runner,
                                  campaign.timeout_s, key=f"campaign-run-{r.key}", pure=False, retries=0)
                by_key[f.key] = r
                pending.add(f)
                slots -= 1
            prog.running = len(pending)
            prog.show(force=finished)
            finished = False
            if not pending:                # a cluster with no worker (yet): wait for one
                prog.waiting = True
                prog.show()
                time.sleep(PROGRESS_EVERY_S / 4)
                continue
            prog.waiting = False
            try:
                done, pending = wait(pending, timeout=PROGRESS_EVERY_S, return_when="FIRST_COMPLETED")
            except TimeoutError:           # none finished in this interval: show progress anyway
                done = set()
            for f in done:
                r = by_key.pop(f.key)
                row = _row_of(f, r)
                f.release()
                save_row(campaign.out, r.key, row)
                rows[r.key] = row
                if row.get("error"):
                    prog.failed += 1
                else:
                    prog.done += 1
            finished = finished or bool(done)
    except KeyboardInterrupt:
        client.cancel(list(pending))
        raise
    prog.running = 0
    return rows


def _threads(client) -> int:
    try:
        return sum(client.nthreads().values())
    except Exception:
        return 0


def _row_of(future, r) -> dict:
    from distributed import KilledWorker
    try:
        return future.result()
    except KilledWorker as exc:
        return failed_row(r.to_dict(), "worker-died",
                          f"worker died while running it ({type(exc).__name__}: {_first(exc)})")
    except Exception as exc:            # the task itself failed: still a row, never a lost campaign
        return failed_row(r.to_dict(), "task-failed", f"campaign task raised {type(exc).__name__}: {_first(exc)}")


def _first(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text[:300]
