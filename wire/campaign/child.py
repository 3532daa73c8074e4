"""One campaign run, as the Dask task's child: `python -m wire.campaign.child RUNNER VAR=value ...`.

It first asks Linux to SIGTERM it when its parent (the Dask worker) dies, so a killed worker
leaves no run behind; then `processes` execs `python -m wire.sim` (the launcher in this same
process, which keeps that request across exec; its five processes end with it), `inprocess` runs
`wire.inproc.run_inprocess` into the same OUT (one process; summary.json the same but for the
process list). Exit status as wire.sim's.
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys

PR_SET_PDEATHSIG = 1


def die_with_parent(parent: int) -> None:
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:          # the parent died before the prctl
        sys.exit(1)


def in_process(argv: list[str]) -> int:
    from wire.config import ConfigError, from_variables
    from wire.inproc import run_inprocess
    from wire.rundir import RunDirError, prepare
    from wire.sim import BadInput, parse_argv
    try:
        cfg = from_variables(parse_argv(argv))
        out = prepare(__import__("pathlib").Path(cfg.out_dir), False, socket=False)
    except (BadInput, ConfigError, RunDirError) as exc:
        print(f"campaign: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    fields = {k: v for k, v in cfg.to_dict().items()
              if k not in ("mission", "room", "seed", "until_s", "out_dir")}
    for k in ("start", "target"):
        if fields.get(k) is not None:
            fields[k] = tuple(fields[k])
    s = run_inprocess(cfg.mission, cfg.room, seed=cfg.seed, until_s=cfg.until_s, out_dir=out, **fields)
    return 0 if s["outcome"] in ("success", "until") else 1


def main(argv: list[str]) -> int:
    runner, parent, args = argv[0], int(argv[1]), argv[2:]
    die_with_parent(parent)
    if runner == "inprocess":
        return in_process(args)
    os.execv(sys.executable, [sys.executable, "-m", "wire.sim", *args])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
