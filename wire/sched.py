"""Virtual time inside one process: an integer-nanosecond clock and a one-shot event queue.

Every chip in a process is given the process's `Scheduler`; it never reads a wall clock.
Events fire in (time, insertion order), so equal inputs give equal runs. A cancelled event
stays in the queue and is dropped when it comes up (its handle is its insertion number).

`heap` is the pending queue itself, read-only for a host's hot loop: `heap[0][0]` is a lower
bound of the next event's time (the head may be a cancelled event), so while it is above a
cycle's time `run_until` would fire nothing and the host may set `now` itself.
"""
from __future__ import annotations

from heapq import heappop, heappush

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
        if type(delay_ns) is not int:
            delay_ns = int(delay_ns)
        return self.schedule_at(self.now + delay_ns if delay_ns > 0 else self.now, callback)

    def schedule_at(self, t_ns: int, callback) -> int:
        """Call `callback()` at `t_ns` (now, if that has passed); returns a handle for `cancel`."""
        if type(t_ns) is not int:
            t_ns = int(t_ns)
        seq = self._seq
        self._seq = seq + 1
        now = self.now
        heappush(self._queue, (t_ns if t_ns > now else now, seq, callback))
        return seq

    def cancel(self, handle: int | None) -> None:
        """The event stays queued and is dropped when it comes up."""
        if handle is not None:
            self._cancelled.add(handle)

    def next_time(self) -> int | None:
        """Time of the next pending event, or None."""
        queue, cancelled = self._queue, self._cancelled
        while queue and queue[0][1] in cancelled:
            cancelled.discard(heappop(queue)[1])
        return queue[0][0] if queue else None

    @property
    def next_seq(self) -> int:
        """The insertion number the next scheduled event will get."""
        return self._seq

    def run_before(self, t_ns: int, seq: int) -> None:
        """Fire every event that comes before (t_ns, seq) in (time, insertion order), then leave
        `now` at `t_ns`: a host that keeps events of its own outside the queue, each with the
        place (time, `next_seq` when it was made) it would have had, fires them in that place."""
        queue, cancelled = self._queue, self._cancelled
        while queue:
            head = queue[0]
            if head[0] > t_ns or (head[0] == t_ns and head[1] >= seq):
                break
            when, handle, callback = heappop(queue)
            if cancelled and handle in cancelled:
                cancelled.discard(handle)
                continue
            self.now = when
            callback()
        if t_ns > self.now:
            self.now = t_ns

    def run_until(self, t_ns: int) -> None:
        """Fire every event due at or before `t_ns`, then leave `now` at `t_ns`."""
        queue = self._queue
        if queue and queue[0][0] <= t_ns:
            cancelled = self._cancelled
            while queue and queue[0][0] <= t_ns:
                when, handle, callback = heappop(queue)
                if cancelled and handle in cancelled:
                    cancelled.discard(handle)
                    continue
                self.now = when
                callback()
        if t_ns > self.now:
            self.now = t_ns
