"""AT89C55 serial port, transmitter in mode 1 (MCS-51 user's manual, "Serial Interface";
spec/adc_uart_8051_polaroid.md §3.5-3.7).

Mode 1 frames are 10 bits: start, 8 data bits LSB first, stop. The bit clock is timer 1's
overflow rate divided by 32 (SMOD = 0) or 16 (SMOD = 1): baud = 2^SMOD * Fosc / (384 * (256 - TH1))
with timer 1 in mode 2. The divide-by-16 bit counter runs from reset, counting timer 1 overflows;
a write to SBUF starts the start bit one machine cycle after the counter's next rollover, and TI is
set at the start of the stop bit (9 bit times after the start); a write during the stop bit
therefore gives back-to-back frames.

The frame's bit time is fixed at the SBUF write from timer 1's state then (a TH1 or SMOD change
in mid-frame is not followed). `on_tx(start_cycle, byte, bit_cycles)` is called at the write.

Not modelled (events through the core's `protocol`): modes 0, 2 and 3 (a write to SBUF in those
modes is reported and sends nothing), the receiver (REN is stored; nothing drives RXD on this
board), a write to SBUF while a frame is still being shifted (reported; the new frame follows the
schedule above, the old one is not cut).
"""
from __future__ import annotations

TI, RI, SM0, SM1 = 0x02, 0x01, 0x80, 0x40
SMOD = 0x80
NEVER = 1 << 62


def bit_time(port, period, per_bit) -> int:
    return period[1] * per_bit


class SerialPort:
    def __init__(self, sfr: list, timers, protocol):
        self.sfr = sfr
        self.timers = timers
        self.protocol = protocol
        self.on_tx = None
        self.reset()

    def reset(self) -> None:
        self.ti_at = NEVER               # cycle at which the frame in flight sets TI
        self.busy_until = 0              # cycle at which the frame in flight ends (stop bit)
        self.frames = 0

    def state(self) -> tuple:
        return (self.ti_at, self.busy_until, self.frames)

    def restore(self, st: tuple) -> None:
        self.ti_at, self.busy_until, self.frames = st

    def sync(self, cycle: int) -> None:
        if cycle >= self.ti_at:
            self.sfr[0x98] |= TI
            self.ti_at = NEVER

    def bit_cycles(self) -> int | None:
        p = self.timers.overflow_period(1)
        if p is None:
            return None
        return p[1] * (16 if self.sfr[0x87] & SMOD else 32)

    def write_sbuf(self, cycle: int, byte: int) -> None:
        scon = self.sfr[0x98]
        if scon & (SM0 | SM1) != SM1:
            self.protocol("serial-mode-not-modelled", scon=scon, byte=byte)
            return
        self.timers.sync(cycle)
        per_bit = 16 if self.sfr[0x87] & SMOD else 32
        p = self.timers.overflow_period(1)
        if p is None:
            self.protocol("serial-no-baud-clock", byte=byte, detail="timer 1 is not counting")
            return
        if cycle < self.busy_until - bit_time(self, p, per_bit):     # before the stop bit
            self.protocol("sbuf-written-while-sending", byte=byte)
        done = self.timers.t1_overflows
        k = (done // per_bit + 1) * per_bit - done          # overflows until the next rollover
        rollover = self.timers.t1_overflow_cycle(k)
        bit = p[1] * per_bit
        start = rollover + 1
        self.ti_at = start + 9 * bit
        self.busy_until = start + 10 * bit
        self.frames += 1
        if self.on_tx is not None:
            self.on_tx(start, byte, bit)
