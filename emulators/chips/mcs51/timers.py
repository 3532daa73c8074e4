"""AT89C55 timer/counters 0 and 1 (MCS-51 user's manual, "Timer/Counters"; spec §3.3-3.4).

Evaluated lazily: the registers hold their values as of `synced` (a machine cycle) and `sync(c)`
advances them arithmetically to cycle c (c increments counted), setting TF0/TF1 in TCON on overflow
and counting timer 1's overflows for the serial port's baud clock. Nothing ticks per cycle.

Modes (TMOD M1 M0): 0 = 13-bit (TH and the low 5 bits of TL; TL's upper 3 bits are kept as
written, the manual says they are indeterminate), 1 = 16-bit, 2 = 8-bit auto-reload of TL from TH,
3 = timer 0 split in two 8-bit counters (TL0 under TR0/TF0, TH0 under TR1/TF1), timer 1 stopped.
While timer 0 is in mode 3, timer 1 (modes 0-2) runs without TR1 and sets no flag: it is the baud
generator only. C/T = 1 counts 1->0 edges of the T0/T1 pins (`count_edge`, given by the core when
the pin changes); GATE = 1 runs the timer only while its INTx pin is high (`gate_pins`).
"""
from __future__ import annotations

TR0, TF0, TR1, TF1 = 0x10, 0x20, 0x40, 0x80
PERIOD = {0: 1 << 13, 1: 1 << 16}


class Timers:
    """Timer 0 and timer 1 of one core (`tcon` and `tmod` are read from the core's SFR list)."""

    def __init__(self, sfr: list):
        self.sfr = sfr
        self.reset()

    def reset(self) -> None:
        self.tl = [0, 0]
        self.th = [0, 0]
        self.synced = 0                  # cycle up to which the registers are current
        self.t1_overflows = 0            # timer 1 overflows since reset (serial port clock)
        self.gate_pins = [1, 1]          # INT0, INT1 pin levels (for GATE)
        self.changed()

    def state(self) -> tuple:
        return (tuple(self.tl), tuple(self.th), self.synced, self.t1_overflows)

    def restore(self, st: tuple) -> None:
        self.tl, self.th = list(st[0]), list(st[1])
        self.synced, self.t1_overflows = st[2], st[3]
        self.changed()

    def changed(self) -> None:
        """TMOD, TCON's TR bits or a gate pin changed (the core calls this after the write)."""
        self._config = None

    def _configure(self) -> tuple:
        self._config = (self._mode(0), self._counts_cycles(0), self._counts_cycles(1), self._mode(1))
        return self._config

    # ---- which counters run ------------------------------------------------------------------
    def _mode(self, x: int) -> int:
        return (self.sfr[0x89] >> (4 * x)) & 3

    def _counts_cycles(self, x: int) -> bool:
        """Timer x counts machine cycles now (timer mode, run control and gate allow it)."""
        tmod, tcon = self.sfr[0x89] >> (4 * x), self.sfr[0x88]
        if tmod & 0x04:                  # C/T: counter of pin edges
            return False
        if x == 1 and self._mode(0) == 3:
            return self._mode(1) != 3    # TR1 belongs to TH0; timer 1 is the baud clock only
        if x == 1 and self._mode(1) == 3:
            return False
        run = tcon & (TR0 if x == 0 else TR1)
        return bool(run) and (not tmod & 0x08 or self.gate_pins[x])

    def running(self, x: int) -> bool:
        return self._counts_cycles(x) or (x == 0 and self._mode(0) == 3 and bool(self.sfr[0x88] & TR1))

    # ---- advancing ---------------------------------------------------------------------------
    def sync(self, cycle: int) -> None:
        n = cycle - self.synced
        if n <= 0:
            return
        self.synced = cycle
        mode0, run0, run1, mode1 = self._config or self._configure()
        if mode0 == 3:
            if run0:
                self._advance8(0, n, TF0, reload=False)
            if self.sfr[0x88] & TR1:     # TH0 as an 8-bit timer under TR1, overflow -> TF1
                total = self.th[0] + n
                self.th[0] = total & 0xFF
                if total > 0xFF:
                    self.sfr[0x88] |= TF1
        elif run0:
            if mode0 == 1:               # the listing's timer 0: 16 bits, inline
                total = ((self.th[0] << 8) | self.tl[0]) + n
                if total > 0xFFFF:
                    self.sfr[0x88] |= TF0
                self.th[0], self.tl[0] = (total >> 8) & 0xFF, total & 0xFF
            else:
                self._advance(0, n)
        if run1:
            if mode1 == 2 and mode0 != 3:    # the baud generator: 8-bit auto-reload, inline
                tl = self.tl[1] + n
                if tl <= 0xFF:
                    self.tl[1] = tl
                else:
                    rem, period = tl - 0x100, 0x100 - self.th[1]
                    self.t1_overflows += 1 + rem // period
                    self.tl[1] = self.th[1] + rem % period
                    self.sfr[0x88] |= TF1
            else:
                self._advance(1, n)

    def _advance(self, x: int, n: int) -> None:
        mode = self._mode(x)
        if mode == 2:
            ov = self._advance8(x, n, TF0 if x == 0 else TF1, reload=True)
        else:
            ov = self.add(x, n)
        if x == 1:
            self.t1_overflows += ov

    def _advance8(self, x: int, n: int, flag: int, reload: bool) -> int:
        tl = self.tl[x] + n
        if tl <= 0xFF:
            self.tl[x] = tl
            return 0
        rem = tl - 0x100
        if reload:
            period = 0x100 - self.th[x]
            ov, self.tl[x] = 1 + rem // period, self.th[x] + rem % period
        else:
            ov, self.tl[x] = 1 + (rem >> 8), rem & 0xFF
        if flag == TF0 or not (x == 1 and self._mode(0) == 3):
            self.sfr[0x88] |= flag
        return ov

    def add(self, x: int, n: int) -> int:
        """Modes 0 and 1: add n counts; returns the overflows (and sets TFx on any)."""
        if self._mode(x) == 0:
            count = (self.th[x] << 5) | (self.tl[x] & 0x1F)
            total = count + n
            ov, count = total >> 13, total & 0x1FFF
            self.th[x], self.tl[x] = count >> 5, (self.tl[x] & 0xE0) | (count & 0x1F)
        else:
            total = (self.th[x] << 8) | self.tl[x]
            total += n
            ov = total >> 16
            self.th[x], self.tl[x] = (total >> 8) & 0xFF, total & 0xFF
        if ov and not (x == 1 and self._mode(0) == 3):
            self.sfr[0x88] |= TF0 if x == 0 else TF1
        return ov

    def count_edge(self, x: int) -> None:
        """A 1->0 edge on the T0/T1 pin (the core has synced to the edge's cycle)."""
        tmod, tcon = self.sfr[0x89] >> (4 * x), self.sfr[0x88]
        if not tmod & 0x04 or not tcon & (TR0 if x == 0 else TR1):
            return
        if tmod & 0x08 and not self.gate_pins[x]:
            return
        if self._mode(x) == 2 or (x == 0 and self._mode(0) == 3):
            ov = self._advance8(x, 1, TF0 if x == 0 else TF1, reload=self._mode(x) == 2)
        elif self._mode(x) == 3:
            return
        else:
            ov = self.add(x, 1)
        if x == 1:
            self.t1_overflows += ov

    # ---- prediction (for the serial port, interrupts and the polling-loop skip) --------------
    def overflow_period(self, x: int) -> tuple[int, int] | None:
        """(cycles from `synced` to the next overflow, cycles between later ones) of timer x's
        main counter while nothing writes it, or None if it does not count machine cycles."""
        mode = self._mode(x)
        if x == 0 and mode == 3:
            if not self._counts_cycles(0):
                return None
            return 0x100 - self.tl[0], 0x100
        if not self._counts_cycles(x):
            return None
        if mode == 2:
            return 0x100 - self.tl[x], 0x100 - self.th[x]
        if mode == 0:
            return PERIOD[0] - ((self.th[x] << 5) | (self.tl[x] & 0x1F)), PERIOD[0]
        return PERIOD[1] - ((self.th[x] << 8) | self.tl[x]), PERIOD[1]

    def next_overflow(self, x: int) -> int | None:
        """The cycle of timer x's next overflow (sets TFx or, for TH0 in mode 3, TF1)."""
        if x == 1 and self._mode(0) == 3:
            if not self.sfr[0x88] & TR1:
                return None
            return self.synced + 0x100 - self.th[0]
        p = self.overflow_period(x)
        return None if p is None else self.synced + p[0]

    def t1_overflow_cycle(self, k: int) -> int | None:
        """The cycle of timer 1's k-th overflow after `synced` (k >= 1)."""
        p = self.overflow_period(1)
        if p is None:
            return None
        return self.synced + p[0] + (k - 1) * p[1]
