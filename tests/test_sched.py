"""wire.sched.Scheduler against the reference it replaced (below, as it was at 77ed2cd), on random
programs of schedule / schedule_at / cancel / run_until / run_before whose callbacks schedule and
cancel in turn: the same events fire in the same order at the same `now`, handles are equal, and
`next_time` agrees after every step."""
import heapq
import itertools
import random

import pytest

from wire.sched import Scheduler


class ReferenceScheduler:
    """The Scheduler before the hot-path rewrite (run_before added the obvious way)."""

    def __init__(self, start_ns: int = 0):
        self.now = start_ns
        self._queue = []
        self._seq = itertools.count()
        self._cancelled = set()
        self.next_seq = 0

    def schedule(self, delay_ns, callback):
        return self.schedule_at(self.now + max(0, int(delay_ns)), callback)

    def schedule_at(self, t_ns, callback):
        seq = next(self._seq)
        self.next_seq = seq + 1
        heapq.heappush(self._queue, (max(int(t_ns), self.now), seq, callback))
        return seq

    def cancel(self, handle):
        if handle is not None:
            self._cancelled.add(handle)

    def next_time(self):
        while self._queue and self._queue[0][1] in self._cancelled:
            self._cancelled.discard(heapq.heappop(self._queue)[1])
        return self._queue[0][0] if self._queue else None

    def run_until(self, t_ns, seq=None):
        while True:
            nxt = self.next_time()
            if nxt is None or nxt > t_ns or (seq is not None and nxt == t_ns
                                             and self._queue[0][1] >= seq):
                break
            when, _, callback = heapq.heappop(self._queue)
            self.now = when
            callback()
        if t_ns > self.now:
            self.now = t_ns

    def run_before(self, t_ns, seq):
        self.run_until(t_ns, seq)


def run_program(sched, seed: int) -> list:
    """A random program on `sched`; returns everything it observed."""
    rng, seen, handles = random.Random(seed), [], []

    def callback(name):
        def fire():
            seen.append(("fire", name, sched.now))
            if rng.random() < 0.3:                       # a callback schedules more
                handles.append(sched.schedule(rng.choice([0, 0, 1, 5, 40]), callback(name + "'")))
            if handles and rng.random() < 0.2:
                sched.cancel(rng.choice(handles))
        return fire

    for step in range(400):
        op = rng.random()
        if op < 0.35:
            delay = rng.choice([0, 1, 3, 10, 10, 50, 2.7])
            handles.append(sched.schedule(delay, callback(str(step))))
        elif op < 0.55:     # at a time maybe passed, maybe a float
            t = sched.now + rng.choice([-20, 0, 0, 7, 30, 30, 12.9])
            handles.append(sched.schedule_at(t, callback(str(step))))
        elif op < 0.65 and handles:
            sched.cancel(rng.choice(handles + [None]))
        elif op < 0.8:
            sched.run_until(sched.now + rng.choice([-5, 0, 1, 10, 30]))
        else:
            sched.run_before(sched.now + rng.choice([0, 5, 10, 30]),
                             sched.next_seq - rng.choice([0, 0, 1, 3, 10]))
        seen.append(("step", step, sched.now, sched.next_time(), handles[-1:]))
    return seen


@pytest.mark.parametrize("seed", range(8))
def test_scheduler_fires_what_the_reference_fires(seed):
    got, ref = run_program(Scheduler(), seed), run_program(ReferenceScheduler(), seed)
    assert sum(s[0] == "fire" for s in ref) > 100
    assert got == ref


def test_run_before_keeps_an_outside_event_in_its_place():
    s, fired = Scheduler(), []
    s.schedule_at(10, lambda: fired.append("old"))           # scheduled before the mark
    mark = s.next_seq
    s.schedule_at(10, lambda: fired.append("new"))           # scheduled after it
    s.schedule_at(9, lambda: fired.append("early"))
    s.run_before(10, mark)
    assert fired == ["early", "old"] and s.now == 10
    s.run_until(10)
    assert fired == ["early", "old", "new"]


def test_heap_head_bounds_the_next_event():
    s = Scheduler()
    s.cancel(s.schedule_at(5, lambda: None))
    s.schedule_at(8, lambda: None)
    assert s.heap[0][0] == 5 and s.next_time() == 8 and s.heap[0][0] == 8
