"""Virtual time inside one process: an integer-nanosecond clock and a one-shot event queue.

Every chip in a process is given the process's `Scheduler`; it never reads a wall clock.
Events fire in (time, insertion order), so equal inputs give equal runs.

`heap` is the pending queue itself, read-only for a host's hot loop: `heap[0][0]` is a lower
bound of the next event's time (the head may be a cancelled event), so while it is above a
cycle's time `run_until` would fire nothing and the host may set `now` itself.
"""
from __future__ import annotations

import heapq

NS = 1
US = 1_000
MS = 1_000_000
S = 1_000_000_000


class Scheduler:
    """One-shot events in virtual time. `now` is integer nanoseconds."""

    def __init__(self, start_ns: int = 0):
        self.now = start_ns
        self._queue: list[tuple[int, int, object]] = []
        self.heap = self._queue                 # the same list: see the module docstring
        self._seq = 0                           # the next event's insertion number
        self._cancelled: set[int] = set()

    def schedule(self, delay_ns: int, callback) -> int:
        """Call `callback()` `delay_ns` from now; returns a handle for `cancel`."""
        return self.schedule_at(self.now + max(0, int(delay_ns)), callback)

    def schedule_at(self, t_ns: int, callback) -> int:
        seq = self._seq
        self._seq = seq + 1
        heapq.heappush(self._queue, (max(int(t_ns), self.now), seq, callback))
        return seq

    def cancel(self, handle: int | None) -> None:
        if handle is not None:
            self._cancelled.add(handle)

    def next_time(self) -> int | None:
        """Time of the next pending event, or None."""
        while self._queue and self._queue[0][1] in self._cancelled:
            self._cancelled.discard(heapq.heappop(self._queue)[1])
        return self._queue[0][0] if self._queue else None

    @property
    def next_seq(self) -> int:
        """The insertion number the next scheduled event will get."""
        return self._seq

    def run_before(self, t_ns: int, seq: int) -> None:
        """Fire every event that comes before (t_ns, seq) in (time, insertion order), then leave
        `now` at `t_ns`: a host that keeps events of its own outside the queue, each with the
        place (time, `next_seq` when it was made) it would have had, fires them in that place."""
        queue = self._queue
        while True:
            nxt = self.next_time()
            if nxt is None or nxt > t_ns or (nxt == t_ns and queue[0][1] >= seq):
                break
            when, _, callback = heapq.heappop(queue)
            self.now = when
            callback()
        if t_ns > self.now:
            self.now = t_ns

    def run_until(self, t_ns: int) -> None:
        """Fire every event due at or before `t_ns`, then leave `now` at `t_ns`."""
        while True:
            nxt = self.next_time()
            if nxt is None or nxt > t_ns:
                break
            when, seq, callback = heapq.heappop(self._queue)
            self.now = when
            callback()
        if t_ns > self.now:
            self.now = t_ns
