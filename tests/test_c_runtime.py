"""The C runtime's kernel is controller/kernel.py's: the same little task sets, written once in C
(tests/c_programs/kernel_sets.c, on the runtime, spoken to over the controller process protocol)
and once in Python (on controller.kernel.Kernel), make the same cycles (direction, port, value)
at the same virtual times, quantum after quantum, for two quantum sizes (one that puts the
quantum's end inside a task's I/O). Covered: priorities and delays, OSTimeDlyHMSM's 2.x tick
formula, preemption by a tick inside a run of I/O / a CPU burst / a busy-wait poll, a new task
that outranks its creator running at once, main delaying before OSInit, a task returning."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from controller.blackboard import Blackboard
from controller.kernel import Kernel
from wire.config import RunConfig
from wire.events import EventSink

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None and not os.environ.get("CI"),
                                reason="needs gcc: apt-get install gcc make")

SOURCE = Path(__file__).resolve().parent / "c_programs" / "kernel_sets.c"


def read_value(port: int, t: int) -> int:
    """What every read returns in both worlds: a function of its time (the poll ends)."""
    return (t // 1000 + port) & 0xFF


class Recorder:
    """The port space of both kernels: every cycle logged as (dir, port, value, t_ns)."""

    def __init__(self):
        self.cycles: list[tuple] = []
        self.events = EventSink()
        self.bb = Blackboard()
        self.bb.report = self.events

    def inportb(self, port: int, t: int) -> int:
        value = read_value(port, t)
        self.cycles.append(("in", port, value, t))
        return value

    def outportb(self, port: int, value: int, t: int) -> None:
        self.cycles.append(("out", port, value, t))

    def outportb_burst(self, cycles) -> None:
        for port, value, t in cycles:
            self.outportb(port, value, t)


@pytest.fixture(scope="module")
def exe():
    from wire import cprogram
    return cprogram.build(str(SOURCE))


def run_c(exe: str, task_set: str, until_ns: int, quantum_ns: int):
    from wire.ctlprogram import ProgramLink
    host = Recorder()
    cfg = RunConfig(controller="c", program_exe=exe, watchdog_s=20)
    link = ProgramLink(host, cfg, {"set": task_set, "out_dir": None}, io_cycle_ns=1000)
    t = 0
    while t < until_ns:
        t += quantum_ns
        link.run_until(t)
    link.close()
    assert link.failed is None, link.failed
    return host.cycles, [e for e in host.events.events if e.get("wire") == "kernel"]


# ---------------------------------------------------------------------- the Python twins
def py_main(task_set: str):
    def main(k):
        k.outportb(0x330, 1)
        k.OSTimeDlyHMSM(0, 0, 0, 50)
        k.outportb(0x330, 2)
        for task, prio, data in SETS[task_set](k):
            k.OSTaskCreateExt(task, prio, task.__name__, data)
    return main


def set_prio(k):
    def Ticker(i):
        for n in range(10):
            k.outportb(0x300 + i, n)
            k.OSTimeDly(i)
    return [(Ticker, 7, 3), (Ticker, 5, 1), (Ticker, 6, 2)]


HMSM = [(0, 0, 0, 1), (0, 0, 0, 2), (0, 0, 0, 3), (0, 0, 0, 4), (0, 0, 0, 5), (0, 0, 0, 7),
        (0, 0, 0, 10), (0, 0, 0, 333), (0, 0, 0, 500), (0, 0, 1, 0), (0, 0, 0, 0), (0, 0, 0, 999),
        (0, 0, 2, 2)]


def set_hmsm(k):
    def Hmsm(_):
        for h, m, s, ms in HMSM:
            k.outportb(0x310, k.OSTimeGet() & 0xFF)
            k.OSTimeDlyHMSM(h, m, s, ms)
            k.outportb(0x311, k.OSTimeGet() & 0xFF)
    return [(Hmsm, 10, None)]


def set_preempt(k):
    def Flood(_):
        for i in range(30000):
            k.outportb(0x300, i & 0xFF)

    def Waker(_):
        for n in range(6):
            k.OSTimeDly(1)
            k.outportb(0x301, n)

    def Burner(_):
        for n in range(4):
            k.burn(100000 * 60)
            k.outportb(0x302, n)
            k.OSTimeDly(2)

    def Poller(_):
        for n in range(5):
            while (k.inportb(0x30A) & 0x05) != 0:
                pass
            k.outportb(0x303, n)
            k.OSTimeDly(3)
    return [(Flood, 20, None), (Waker, 10, None), (Burner, 15, None), (Poller, 12, None)]


def set_create(k):
    def High(_):
        k.outportb(0x321, 1)
        k.OSTimeDly(1)
        k.outportb(0x321, 2)

    def Low(_):
        k.outportb(0x323, 1)

    def Creator(_):
        k.outportb(0x320, 1)
        k.OSTaskCreateExt(High, 10, "High")
        k.outportb(0x320, 2)
        k.OSTaskCreateExt(Low, 30, "Low")
        k.outportb(0x320, 3)
        k.OSTimeDly(2)
        k.outportb(0x320, 4)
    return [(Creator, 20, None)]


SETS = {"prio": set_prio, "hmsm": set_hmsm, "preempt": set_preempt, "create": set_create}


def run_py(task_set: str, until_ns: int, quantum_ns: int):
    rec = Recorder()
    k = Kernel(rec, tick_hz=200, io_cycle_ns=1000, events=rec.events)
    k.start(py_main(task_set))
    t = 0
    while t < until_ns:
        t += quantum_ns
        k.run_until(t)
    return rec.cycles, [e for e in rec.events.events if e.get("wire") == "kernel"]


CASES = [("prio", 400_000_000), ("hmsm", 5_200_000_000), ("preempt", 200_000_000),
         ("create", 100_000_000)]


@pytest.mark.parametrize("quantum_ns", [5_000_000, 1_700_300])
@pytest.mark.parametrize("task_set,until_ns", CASES)
def test_same_cycles_at_the_same_times(exe, task_set, until_ns, quantum_ns):
    c_cycles, c_events = run_c(exe, task_set, until_ns, quantum_ns)
    py_cycles, py_events = run_py(task_set, until_ns, quantum_ns)
    assert len(c_cycles) >= 9
    for i, (a, b) in enumerate(zip(c_cycles, py_cycles)):
        assert a == b, f"cycle {i}: C {a} != Python {b} (before: {c_cycles[max(0, i - 3):i]})"
    assert len(c_cycles) == len(py_cycles)
    # task returns are reported alike (name from the C symbol, priority, virtual time)
    strip = [{k: e[k] for k in ("what", "task", "prio", "t")} for e in py_events]
    assert [{k: e[k] for k in ("what", "task", "prio", "t")} for e in c_events] == strip


def test_the_sets_show_what_they_test(exe):
    """The comparison would be empty if the sets did not do what they are for."""
    cycles, events = run_c(exe, "preempt", 200_000_000, 5_000_000)
    flood = [c for c in cycles if c[1] == 0x300]
    waker = [c for c in cycles if c[1] == 0x301]
    assert len(flood) == 30000 and len(waker) == 6
    # the tick at 55 ms (main's 50 ms delay, then 1 tick) wakes Waker inside Flood's I/O
    inside = [w for w in waker if flood[0][3] < w[3] < flood[-1][3]]
    assert inside, "no tick preempted the flood"
    # at the tick's own cycle, except where a CPU burst held it (processed at the burst's end)
    assert sum(w[3] % 5_000_000 == 0 for w in inside) >= 3
    hmsm, _ = run_c(exe, "hmsm", 5_200_000_000, 5_000_000)
    before = [c[2] for c in hmsm if c[1] == 0x310]
    after = [c[2] for c in hmsm if c[1] == 0x311]
    ticks = [(a - b) & 0xFF for a, b in zip(after, before)]
    # (ms + 500 // 200) * 200 // 1000 : 1 ms -> 0 ticks, 3 ms -> 1, 333 ms -> 67, 1 s -> 200 ...
    assert ticks[:10] == [0, 0, 1, 1, 1, 1, 2, 67, 100, 200]
    assert ticks[10] == 0 and ticks[11] == 200 and ticks[12] == (400 + 0) & 0xFF
    assert {e["task"] for e in events} >= {"Waker", "Burner", "Poller", "Flood"}


def test_duplicate_priority_is_refused_as_microc_does(exe):
    cycles, events = run_c(exe, "duplicate", 100_000_000, 5_000_000)
    assert [c[2] for c in cycles if c[1] == 0x331] == [40]                  # OS_PRIO_EXIST
    assert [e["what"] for e in events] == ["prio-exist", "task-returned"]
