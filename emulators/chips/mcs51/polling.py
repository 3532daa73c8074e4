"""Skipping polling loops, with exact cycle accounting.

Firmware spends most of its time in loops that poll a pin, a flag or a running timer. A loop
iteration is a function of the state at the loop head and of what it reads; when nothing it reads
can change for a while, the iterations can be worked out instead of executed. The rule, applied
at a backward jump that has come back to the same head with the same iteration length L at least
three times:

1. Probe: run the next iteration on a copy of the state, with side effects refused (a port or
   SBUF or MOVX write, a fault: the loop is not skipped). It must come back to the head after
   exactly L cycles. Note what it read: the timers' count registers, TCON, SCON.
2. Window: the loop may be worked out only up to the first cycle E at which something it can see
   may change: the run's limit (the board's next external event: an echo, a pin), the next
   interrupt check, the serial port's next TI, and the next overflow of a timer whose count it
   reads (or whose TF is still 0 when it reads TCON). K = (E - 1 - c0) // L whole iterations end
   before E, their reads all before E.
3. A pure poll (the iteration leaves the state as it found it and reads no timer count: `while
   (!TI)`, the echo-wait loop with no echo yet) does the same K times: the core moves to
   c0 + K*L with the state unchanged. With no bound at all it can never end: IDLE.
4. A timer loop (`while (t < N) t = TH0 << 8 | TL0;`) changes its state each iteration, but if the
   state after d iterations (d = 1..3) depends only on when they ran (checked: the same d
   iterations from the previous head state and from the one before give equal states; SDCC's
   compare leaves flags that depend on the previous reading, so d is 2 in the listing), the head
   state before iteration j can be worked out from any earlier head state by running the d
   iterations before it at their own start times. The first iteration that does not
   come back to the head is found by bisection over [d, K-1] and the core moves to its start with
   the state the iteration before it left (the iteration it left at last time is tried first:
   the listing's waits leave at the same one each time). The bisection takes the loop's exit condition to be
   monotone in time within the window (once the loop would leave, it would leave at any later
   iteration): true of comparisons of an up-counting timer with a bound, the only timer loops in
   the App. 3 firmware; `skip_polling=False` steps every instruction instead.

Everything that runs is the core's own handlers, so the worked-out state is the state stepping
would have reached (tests/test_at89c55_polling.py compares pin and UART timelines both ways).
A head that failed the checks (a computation loop) is not probed again.
"""
from __future__ import annotations

from emulators.chips.mcs51.sfr import ACC, PARITY, PSW

NEVER = 1 << 62
TIMER_READS = 3                          # bits of cpu._reads: 1 timer 0, 2 timer 1, 4 TCON, 8 SCON
TCON_READ = 4
MIN_SKIP = 3                             # iterations below which probing costs more than stepping
MAX_DEPTH = 3                            # iterations a timer loop's state may carry over


class LoopSkipper:
    def __init__(self, cpu):
        self.cpu = cpu
        self.reset()

    def reset(self) -> None:
        self.head = -1
        self.head_cycle = 0
        self.length = -1
        self.repeats = 0
        self.bad: set[int] = set()
        self.exits: dict[tuple[int, int], int] = {}   # (head, L) -> the iteration it last left at
        self.depths: dict[tuple[int, int], int] = {}  # (head, L) -> its verified depth
        self._impure = False
        self._exiting = False
        self.counts = {"skips": 0, "skipped_cycles": 0, "probes": 0}

    # ---- detection ---------------------------------------------------------------------------
    def backward(self, pc: int, target: int, cycle: int, limit: int):
        """Called by the run loop after a jump from `pc` back to `target` (the core is at the
        head, at `cycle`). Returns None (go on), "skipped" (pc/cycles/state moved) or "idle"."""
        if target in self.bad:                       # a computation loop: nothing to watch
            return None
        if target != self.head:
            self.head, self.head_cycle, self.length, self.repeats = target, cycle, -1, 0
            return None
        length = cycle - self.head_cycle
        self.head_cycle = cycle
        if length != self.length:
            self.length, self.repeats = length, 0
            return None
        self.repeats += 1
        if self.repeats < 2:
            return None
        cpu = self.cpu
        cpu._probing = True
        try:
            verdict = self._try(target, cycle, length, limit)
        finally:
            cpu._probing = False
            cpu._attn = False
        if verdict is not None:
            self.head = -1
        return verdict

    # ---- the skip ----------------------------------------------------------------------------
    def _try(self, head: int, c0: int, L: int, limit: int):
        self.cpu.sync()                              # lazy flags (TI, TF) made current first
        s0 = self._snap(head)
        self.cpu._reads = 0
        s1 = self._iterate(s0, c0, head, L)
        reads = self.cpu._reads
        if s1 is None:                               # leaving now, or writes outside
            return self._back(s0, bad=self._impure)
        self._restore(s0)
        end = self._window(c0, limit, reads)
        k = None if end >= NEVER else (end - 1 - c0) // L
        if self._same(s0, s1) and not reads & TIMER_READS:
            if k is None:
                return "idle"
            if k < MIN_SKIP:
                return None
            return self._moved(s0, c0, k, L)
        if not reads & TIMER_READS or k is None:     # a computation loop, not a poll
            return self._back(s0, bad=True)
        depth = self._depth(s0, s1, c0, head, L)
        if depth is None or k < depth + MIN_SKIP:
            return self._back(s0, bad=depth is None and not self._exiting)
        return self._bisect(s0, c0, head, L, k, depth)

    def _depth(self, s0, s1, c0: int, head: int, L: int):
        """The number of iterations d (1..MAX_DEPTH) after which the head state depends only on
        when they ran, not on the state they started from (checked from s0 and from s1: a loop
        that compares the previous iteration's reading leaves its flags (AC, OV) behind, d = 2)."""
        self._exiting = False
        known = self.depths.get((head, L))           # verified before: check that depth first
        for d in ([known] if known else []) + list(range(1, MAX_DEPTH + 1)):
            true = self._chain(s1, c0 + L, head, L, d)
            if true is None:
                self._exiting = not self._impure
                return None
            other = self._chain(s0, c0 + L, head, L, d)
            if other is not None and self._same(true, other):
                self.depths[(head, L)] = d
                return d
        return None

    def _chain(self, state, start: int, head: int, L: int, n: int):
        """The head state after n iterations from `state`, the first at cycle `start`."""
        self._restore(state)
        for i in range(n):
            if not self._run_iteration(start + i * L, head, L):
                return None
        return self._snap(head)

    def _bisect(self, s0, c0: int, head: int, L: int, k: int, d: int):
        memo: dict[int, object] = {}

        def after(j):
            """The head state after iteration j if it comes back to the head, else None (its
            head state worked out from s0 by the d iterations before it)."""
            if j not in memo:
                before = self._chain(s0, c0 + (j - d) * L, head, L, d)
                memo[j] = None if before is None else self._iterate(before, c0 + j * L, head, L)
            return memo[j]

        lo, hi = d, None                             # iterations up to d came back (checked)
        guess = self.exits.get((head, L))            # where it left last time: often the same
        if guess is not None and lo < guess < k:
            if after(guess) is None:
                hi = guess
                if guess - 1 > lo and after(guess - 1) is not None:
                    lo = guess - 1
            else:
                lo = guess
        if hi is None:
            if after(k - 1) is not None:             # the whole window polls on
                return self._moved(memo[k - 1], c0, k, L)
            hi = k - 1
        while hi - lo > 1:                           # lo comes back, hi does not
            mid = (lo + hi) // 2
            if after(mid) is not None:
                lo = mid
            else:
                hi = mid
        state = after(hi - 1)                        # the head state before iteration hi
        if state is None:                            # not monotone after all: step it
            return self._back(s0, bad=True)
        self.exits[(head, L)] = hi
        return self._moved(state, c0, hi, L)

    def _window(self, c0: int, limit: int, reads: int) -> int:
        cpu = self.cpu
        timers = cpu.timers
        end = min(limit, cpu._irq_at, cpu.uart.ti_at)
        tcon = cpu.sfr[0x88]
        for x, tf in ((0, 0x20), (1, 0x80)):
            if reads & (1 << x) or (reads & TCON_READ and not tcon & tf):
                t = timers.next_overflow(x)
                if t is not None:
                    end = min(end, t)
        return end

    # ---- running one iteration on a copy -----------------------------------------------------
    def _iterate(self, state, start: int, head: int, L: int):
        """The head state after one iteration from `state` at cycle `start`, or None if it does
        not come back to `head` after exactly L cycles (or would write outside)."""
        self._restore(state)
        return self._snap(head) if self._run_iteration(start, head, L) else None

    def _run_iteration(self, start: int, head: int, L: int) -> bool:
        """One iteration on the core as it is; True if it came back to `head` after L cycles."""
        from emulators.chips.mcs51.core import CYCLES, Fault
        cpu = self.cpu
        self.counts["probes"] += 1
        self._impure = False
        ops, H, blocks = cpu._ops, cpu._h, cpu._blocks
        pc, cyc, end = head, start, start + L
        cpu.cycles = start
        try:
            while cyc < end:
                block = blocks[pc]                   # straight-line blocks as in the run loop
                if block and cyc + block[1] <= end:
                    cyc += block[1]
                    pc = block[0]()
                    continue
                op = ops[pc]
                cyc += CYCLES[op]
                cpu.cycles = cyc
                pc = H[op](pc)
        except Fault:
            self._impure = True
            return False
        return cyc == end and pc == head

    def _snap(self, pc: int):
        cpu = self.cpu
        sfr = cpu.sfr
        sfr[PSW] = (sfr[PSW] & 0xFE) | PARITY[sfr[ACC]]   # P is computed lazily: make it current
        return (pc, cpu.ram[:], sfr[:], cpu.timers.state(), cpu.uart.state(), cpu._irq_at)

    def _restore(self, st) -> None:
        cpu = self.cpu
        cpu.pc = st[0]
        cpu.ram[:] = st[1]
        cpu.sfr[:] = st[2]
        cpu.timers.restore(st[3])
        cpu.uart.restore(st[4])
        cpu._irq_at = st[5]
        cpu.rb = st[2][PSW] & 0x18

    @staticmethod
    def _same(a, b) -> bool:
        return a[1] == b[1] and a[2] == b[2]

    def _back(self, s0, bad: bool):
        self._restore(s0)
        self.cpu.cycles = self.head_cycle
        if bad:
            self.bad.add(s0[0])
        return None

    def _moved(self, state, c0: int, k: int, L: int) -> str:
        self._restore(state)
        self.cpu.cycles = c0 + k * L
        self.counts["skips"] += 1
        self.counts["skipped_cycles"] += k * L
        return "skipped"
