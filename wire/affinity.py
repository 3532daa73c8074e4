"""Where a run's processes run (AFFINITY): the world and the locomotion board share one CPU.

The two alternate every quantum (README, *Architecture*, Synchronisation): one always waits for the other, so
they never need two CPUs at once. On separate CPUs each hand-over wakes an idle CPU, which on a
virtual machine costs tens of microseconds of both processes' CPU time, 400 times per virtual
second; on one CPU it is a plain switch from the process that blocks to the one it woke. The
other three processes (controller, sonar board, light board) run ahead or on demand and get the
remaining CPUs. Placement changes nothing a run records, only its speed.

`auto` (the default) does this when the launcher may use two CPUs or more; `off` leaves every
process to the kernel. Which CPU the pair gets turns with the launcher's pid, so runs started
side by side (a campaign) do not all put their pairs on the same CPU.
"""
from __future__ import annotations

import os

MODES = ("auto", "off")
PAIR = ("world", "locomotion-board")                    # alternate every quantum: one CPU
AHEAD = ("controller", "sonar-board", "light-board")     # run ahead or on demand: the others


def plan(mode: str, cpus: set[int], salt: int) -> dict[str, set[int]]:
    """{process name: CPUs} for the processes to place; empty when nothing is placed."""
    if mode == "off" or len(cpus) < 2:
        return {}
    order = sorted(cpus)
    pair_cpu = order[salt % len(order)]
    rest = set(order) - {pair_cpu}
    return {name: ({pair_cpu} if name in PAIR else rest) for name in (*PAIR, *AHEAD)}


def allowed_cpus() -> set[int]:
    try:
        return os.sched_getaffinity(0)
    except OSError:
        return set()


def place(pid: int, cpus: set[int]) -> bool:
    """Pin one started process and the processes it has started (the controller's C program,
    CONTROLLER=c, which alternates with it); False when the system refuses (a cgroup, a
    process gone)."""
    try:
        os.sched_setaffinity(pid, cpus)
    except OSError:
        return False
    for child in children(pid):
        try:
            os.sched_setaffinity(child, cpus)
        except OSError:
            pass
    return True


def children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            return [int(c) for c in fh.read().split()]
    except (OSError, ValueError):
        return []
