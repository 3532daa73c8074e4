"""The AT89C55 core: memories, SFR access, ports, interrupts and the run loop.

Atmel AT89C55 datasheet (20 KB flash, 256 bytes RAM, the 8052's SFR set) and the MCS-51 family
user's manual ("Memory Organization", "Special Function Registers", "I/O Port Structure",
"Interrupts"); spec/adc_uart_8051_polaroid.md §3.

Time: `cycles` counts machine cycles (12 oscillator periods) from reset. An instruction that
starts at cycle c and takes n cycles does its reads and writes at cycle c + n (its end): a timer
read by it shows c + n counts since the timer started, a pin it writes changes at c + n.

Memories: `code` is the flash image (bytes never programmed read 0xFF, as erased flash does, but
fetching an opcode from one is a fault: `unprogrammed-memory`); `ram` is the 256-byte internal
RAM (the upper 128 bytes only indirectly; direct 0x80-0xFF are the SFRs), cleared here although
the real part powers up with random contents; `xram` the external data memory, None on this board
(MOVX reads 0xFF, the floating bus, and writes go nowhere; each reported once as an event).

Ports: each port has its latch (the SFR) and its pins. P1-P3 are quasi-bidirectional: a pin reads
`latch AND external`, where `external` is what outside drivers do (1 = released). P0 is open-drain:
with its latch at 1 a pin floats and reads what the board's pull-ups and drivers give, the same
formula with the board's pull-ups counted in `external`. Ordinary reads (MOV A,P1, JB P1.0) read
the pins; read-modify-write instructions (ANL, ORL, XRL, INC, DEC, DJNZ, CPL, CLR, SETB, JBC, MOV
bit,C on a port) read the latch. P3.1 (TXD) carries the serial port's output (frames through
`on_tx`), P3.2/P3.3 are INT0/INT1 (IE0/IE1, edge or level by IT0/IT1, and the timers' GATE),
P3.4/P3.5 the T0/T1 counter inputs.

Interrupts: IE0, TF0, IE1, TF1 and RI/TI, two priority levels by IP, polled in that order. A flag
set at cycle f is served at the first instruction boundary at or after f + 1 by a 2-cycle LCALL to
its vector (TF0/TF1 and an edge-triggered IE0/IE1 are cleared by it); never straight after RETI or
a write to IE or IP (one more instruction first), nor while an interrupt of the same or higher
level is in progress.

Not modelled: timer 2 (T2CON..TH2 are storage), the serial receiver (see uart.py), idle and
power-down modes (PCON IDL/PD are storage), external code memory (EA: a fetch beyond the 20 KB is
a fault), the ALE/PSEN/RD/WR strobes.
"""
from __future__ import annotations

from emulators.chips.mcs51 import isa
from emulators.chips.mcs51.blocks import compile_block
from emulators.chips.mcs51.polling import LoopSkipper
from emulators.chips.mcs51.sfr import ACC, IMPLEMENTED, INTERRUPTS, P0, P3, PARITY, PSW, RESET, SP
from emulators.chips.mcs51.timers import Timers
from emulators.chips.mcs51.uart import NEVER, SerialPort

FLASH_BYTES = 20 * 1024                  # AT89C55: 20 KB of on-chip flash
CODE_SPACE = 0x10000
UNPROGRAMMED = 256                       # the fetch table's marker for a never-programmed byte
CYCLES = isa.CYCLES + (1,)               # ... which costs one cycle to discover
TCON, TMOD, TL0, TL1, TH0, TH1, SCON, SBUF, IE, IP, PCON = (
    0x88, 0x89, 0x8A, 0x8B, 0x8C, 0x8D, 0x98, 0x99, 0xA8, 0xB8, 0x87)
TF0, TF1, IE0, IE1, IT0, IT1 = 0x20, 0x80, 0x02, 0x08, 0x01, 0x04
TI, RI, EA = 0x02, 0x01, 0x80
FLAG_OF = {"IE0": (TCON, IE0), "TF0": (TCON, TF0), "IE1": (TCON, IE1), "TF1": (TCON, TF1)}

# run() results
LIMIT, OUTPUT, IDLE, FAULT = "limit", "output", "idle", "fault"


class Fault(Exception):
    pass


class AT89C55:
    """One AT89C55. `run(limit)` executes; the board reads `outputs` and calls `set_pin`."""

    def __init__(self, image: bytes | dict, *, protocol=None, xram: bytearray | None = None,
                 skip_polling: bool = True, blocks: bool = True):
        self.protocol = protocol or (lambda what, **detail: None)
        self.code = [0xFF] * (CODE_SPACE + 3)        # +3: operand fetches past the end read 0xFF
        self._ops = [UNPROGRAMMED] * (CODE_SPACE + 3)
        self.load(image)
        self.ram = [0] * 256
        self.sfr = [0] * 256
        self.xram = xram
        self.timers = Timers(self.sfr)
        self.uart = SerialPort(self.sfr, self.timers, self._event)
        self.uart.on_tx = self._tx
        self.on_tx = None                            # (start_cycle, byte, bit_cycles)
        self.external = [0xFF] * 4                   # pins as outside drivers leave them
        self._h = isa.make_handlers(self)
        self._h.append(self._unprogrammed)
        self.skipper = LoopSkipper(self) if skip_polling else None
        # straight-line blocks by start PC (blocks.py); False everywhere: dispatch every instruction
        self._blocks: list = [None if blocks else False] * (CODE_SPACE + 3)
        self._reported: set[str] = set()
        self.reset()

    # ---- image -------------------------------------------------------------------------------
    def load(self, image) -> None:
        """Program the flash: bytes or {address: byte} (gaps stay unprogrammed)."""
        items = enumerate(image) if isinstance(image, (bytes, bytearray)) else image.items()
        for addr, value in items:
            if not 0 <= addr < FLASH_BYTES:
                raise ValueError(f"address 0x{addr:04X} is outside the AT89C55's {FLASH_BYTES // 1024} KB flash")
            self.code[addr] = value & 0xFF
            self._ops[addr] = value & 0xFF

    # ---- reset / state -----------------------------------------------------------------------
    def reset(self) -> None:
        sfr = self.sfr
        for i in range(256):
            sfr[i] = 0
        for reg, value in RESET.items():
            sfr[reg] = value
        self.pc = 0
        self.cycles = 0
        self.rb = 0                                  # register bank base (PSW RS1:RS0 * 8)
        self.timers.reset()
        self.uart.reset()
        self.outputs: list[tuple[int, int, int]] = []   # (cycle, port, latch) of latch changes
        self.halted: tuple[str, int] | None = None
        self._levels: list[int] = []                 # interrupt levels in progress
        self._irq_at = NEVER
        self._sent = False                           # an SBUF write started a frame
        self._attn = False
        self._probing = False
        self._reads = 0                              # what a probed loop iteration read (polling.py)
        if self.skipper is not None:
            self.skipper.reset()

    def pin(self, port: int, bit: int) -> int:
        """A pin's level now (latch AND external drivers)."""
        return (self.sfr[P0 + 0x10 * port] & self.external[port]) >> bit & 1

    def snapshot(self) -> dict:
        self.sync()
        return {"pc": self.pc, "cycles": self.cycles, "A": self.sfr[ACC], "PSW": self.rd(PSW),
                "SP": self.sfr[SP], "R": [self.ram[self.rb + n] for n in range(8)],
                "TL0": self.timers.tl[0], "TH0": self.timers.th[0], "TL1": self.timers.tl[1],
                "TH1": self.timers.th[1], "TCON": self.sfr[TCON], "SCON": self.sfr[SCON],
                "ports": [self.sfr[P0 + 0x10 * p] for p in range(4)], "halted": self.halted}

    def sync(self) -> None:
        self.timers.sync(self.cycles)
        self.uart.sync(self.cycles)

    # ---- SFR access (the handlers' accessors) ---------------------------------------------
    def rd(self, a: int) -> int:
        """Direct read of SFR `a` (0x80-0xFF): ports give their pins."""
        if a in _PLAIN:
            return self.sfr[a]
        if a & 0xCF == 0x80:                         # P0, P1, P2, P3
            return self.sfr[a] & self.external[(a - P0) >> 4]
        return self._rd_special(a)

    def rdl(self, a: int) -> int:
        """Read for a read-modify-write instruction: ports give their latches."""
        if a & 0xCF == 0x80:
            return self.sfr[a]
        return self.rd(a)

    def _rd_special(self, a: int) -> int:
        sfr = self.sfr
        if a == PSW:
            v = (sfr[PSW] & 0xFE) | PARITY[sfr[ACC]]
            sfr[PSW] = v
            return v
        if a in (TL0, TL1, TH0, TH1):
            self._reads |= 1 if a in (TL0, TH0) else 2
            self.timers.sync(self.cycles)
            t = self.timers
            return (t.tl if a in (TL0, TL1) else t.th)[0 if a in (TL0, TH0) else 1]
        if a == TCON:
            self._reads |= 4
            self.timers.sync(self.cycles)
            return sfr[TCON]
        if a == SCON:
            self._reads |= 8
            self.uart.sync(self.cycles)
            return sfr[SCON]
        if a not in IMPLEMENTED:
            self._event("unimplemented-sfr-read", address=a)
            return 0xFF
        return sfr[a]

    def wr(self, a: int, v: int) -> None:
        """Direct write of SFR `a` (0x80-0xFF)."""
        sfr = self.sfr
        if a in _PLAIN:
            sfr[a] = v
            return
        if a & 0xCF == 0x80:
            if sfr[a] != v:
                self._output_check()
                sfr[a] = v
                self.outputs.append((self.cycles, (a - P0) >> 4, v))
                self._attn = True
            return
        if a == PSW:
            sfr[PSW] = v
            self.rb = v & 0x18
            return
        if a in (TCON, TMOD, TL0, TL1, TH0, TH1, SCON, PCON, IE, IP):
            self.timers.sync(self.cycles)
            self.uart.sync(self.cycles)
            if a in (TL0, TL1, TH0, TH1):
                t = self.timers
                (t.tl if a in (TL0, TL1) else t.th)[0 if a in (TL0, TH0) else 1] = v
            else:
                sfr[a] = v
                if a in (TCON, TMOD):
                    self.timers.changed()
            self._irq_changed(hold=a in (IE, IP))
            return
        if a == SBUF:
            self._output_check()
            sfr[SBUF] = v
            self.uart.write_sbuf(self.cycles, v)
            self._irq_changed()
            return
        if a not in IMPLEMENTED:
            self._event("unimplemented-sfr-write", address=a, value=v)
        sfr[a] = v

    def rbit(self, b: int) -> int:
        if b < 0x80:
            return (self.ram[0x20 + (b >> 3)] >> (b & 7)) & 1
        return (self.rd(b & 0xF8) >> (b & 7)) & 1

    def rbitl(self, b: int) -> int:
        if b < 0x80:
            return (self.ram[0x20 + (b >> 3)] >> (b & 7)) & 1
        return (self.rdl(b & 0xF8) >> (b & 7)) & 1

    def wbit(self, b: int, v: int) -> None:
        """A bit write is read-modify-write of its byte (ports: of the latch)."""
        mask = 1 << (b & 7)
        if b < 0x80:
            a = 0x20 + (b >> 3)
            self.ram[a] = (self.ram[a] | mask) if v else (self.ram[a] & ~mask)
            return
        a = b & 0xF8
        old = self.rdl(a)
        self.wr(a, (old | mask) if v else (old & ~mask & 0xFF))

    def movc(self, addr: int) -> int:
        return self.code[addr]

    def movx_read(self, addr: int) -> int:
        if self.xram is None:
            self._event_once("movx-without-external-ram", address=addr, op="read", value=0xFF)
            return 0xFF
        return self.xram[addr % len(self.xram)]

    def movx_write(self, addr: int, v: int) -> None:
        if self._probing:
            raise Fault("probe")
        if self.xram is None:
            self._event_once("movx-without-external-ram", address=addr, op="write", value=v)
            return
        self.xram[addr % len(self.xram)] = v

    # ---- outputs and faults ------------------------------------------------------------------
    def _output_check(self) -> None:
        if self._probing:
            raise Fault("probe")                     # a loop that writes outside is not skipped

    def _tx(self, start: int, byte: int, bit: int) -> None:
        if self.on_tx is not None:
            self.on_tx(start, byte, bit)
        self._sent = True
        self._attn = True

    def fault(self, what: str, pc: int) -> None:
        if self._probing:
            raise Fault(what)
        self.halted = (what, pc)
        self._attn = True

    def _unprogrammed(self, pc: int) -> int:
        self.fault("unprogrammed-memory", pc)
        return pc

    def _event(self, what: str, **detail) -> None:
        if not self._probing:
            self.protocol(what, pc=self.pc, cycle=self.cycles, **detail)

    def _event_once(self, what: str, **detail) -> None:
        if what not in self._reported and not self._probing:
            self._reported.add(what)
            self._event(what, **detail)

    # ---- pins from outside -------------------------------------------------------------------
    def set_pin(self, port: int, bit: int, level: int) -> None:
        """An outside driver releases (1) or pulls low (0) a pin, at the core's current cycle."""
        mask = 1 << bit
        old = self.external[port] & mask
        new = mask if level else 0
        if old == new:
            return
        self.timers.sync(self.cycles)
        self.external[port] = (self.external[port] & ~mask) | new
        if port != 3:
            return
        pin = self.pin(3, bit)
        if bit in (2, 3):                            # INT0 / INT1
            x = bit - 2
            self.timers.gate_pins[x] = pin
            self.timers.changed()
            it, ie = (IT0, IE0) if x == 0 else (IT1, IE1)
            if self.sfr[TCON] & it:
                if not pin and old:
                    self.sfr[TCON] |= ie
            else:
                self.sfr[TCON] = (self.sfr[TCON] & ~ie) | (0 if pin else ie)
            self._irq_changed()
        elif bit in (4, 5) and old and not new:      # T0 / T1 falling edge
            self.timers.count_edge(bit - 4)
            self._irq_changed()

    # ---- interrupts --------------------------------------------------------------------------
    def _irq_changed(self, hold: bool = False) -> None:
        self._irq_at = self.cycles + 1 if hold else 0
        self._attn = True

    def reti(self) -> None:
        if self._levels:
            self._levels.pop()
        self._irq_changed(hold=True)

    def _interrupts(self) -> None:
        """At an instruction boundary: vector to the highest pending interrupt, if any, and work
        out when to look again."""
        sfr = self.sfr
        if not sfr[IE] & EA:
            self._irq_at = NEVER
            return
        self.sync()
        current = self._levels[-1] if self._levels else -1
        for level in (1, 0):
            if level <= current:
                break
            for name, enable, vector in INTERRUPTS:
                if not sfr[IE] & enable or bool(sfr[IP] & enable) != bool(level):
                    continue
                if self._flag(name):
                    self._vector(name, vector, level)
                    return
        self._irq_at = self._next_flag_time(current)

    def _flag(self, name: str) -> bool:
        if name == "RI+TI":
            return bool(self.sfr[SCON] & (RI | TI))
        reg, bit = FLAG_OF[name]
        return bool(self.sfr[reg] & bit)

    def _vector(self, name: str, vector: int, level: int) -> None:
        sfr, ram = self.sfr, self.ram
        if name in ("TF0", "TF1"):
            sfr[TCON] &= ~FLAG_OF[name][1]
        elif name == "IE0" and sfr[TCON] & IT0 or name == "IE1" and sfr[TCON] & IT1:
            sfr[TCON] &= ~FLAG_OF[name][1]
        sp = sfr[SP]
        ram[(sp + 1) & 0xFF] = self.pc & 0xFF
        ram[(sp + 2) & 0xFF] = self.pc >> 8
        sfr[SP] = (sp + 2) & 0xFF
        self.pc = vector
        self.cycles += 2                             # the hardware-generated LCALL
        self._levels.append(level)
        self._irq_at = NEVER if level == 1 else 0    # a high-level one may still preempt

    def _next_flag_time(self, current: int) -> int:
        """Earliest cycle an enabled interrupt that could be served now may become pending."""
        ie, times = self.sfr[IE], []
        for name, enable, _ in INTERRUPTS:
            if not ie & enable or (1 if self.sfr[IP] & enable else 0) <= current:
                continue
            if name in ("TF0", "TF1"):
                t = self.timers.next_overflow(0 if name == "TF0" else 1)
                if t is not None:
                    times.append(t + 1)
            elif name == "RI+TI" and self.uart.ti_at < NEVER:
                times.append(self.uart.ti_at + 1)
        return min(times, default=NEVER)

    # ---- the run loop ------------------------------------------------------------------------
    def step(self) -> int:
        """Execute one instruction (after serving a due interrupt, as the run loop does);
        returns the machine cycles it took. For tests and debuggers."""
        if self.halted:
            return 0
        start = self.cycles
        if self.cycles >= self._irq_at:
            self._attn = False
            self._interrupts()
        op = self._ops[self.pc]
        self.cycles += CYCLES[op]
        npc = self._h[op](self.pc)
        self._attn = self._sent = False
        if not self.halted:
            self.pc = npc
        return self.cycles - start

    def run(self, limit: int) -> str:
        """Execute instructions that end before cycle `limit`. Returns LIMIT, OUTPUT (after an
        instruction that changed a port latch or wrote SBUF: `outputs`, `on_tx`), IDLE (a polling
        loop nothing can end before `limit`; only with limit = NEVER), or FAULT (`halted`)."""
        if self.halted:
            return FAULT
        ops, H, CYC, skipper, blocks = self._ops, self._h, CYCLES, self.skipper, self._blocks
        pc, cyc = self.pc, self.cycles
        irq_at = self._irq_at
        while True:
            if cyc >= irq_at:
                self.pc, self.cycles = pc, cyc
                self._attn = False
                self._interrupts()
                pc, cyc, irq_at = self.pc, self.cycles, self._irq_at
            block = blocks[pc]
            if block is None:
                block = blocks[pc] = compile_block(self, pc)
            if block:
                fn, n, branch = block
                if cyc + n < limit and cyc + n < irq_at:
                    cyc += n
                    npc = fn()
                    if npc > branch or skipper is None:     # no branch back (branch -1: none)
                        pc = npc
                        continue
                    pc = branch                              # the skipper sees the branch
                    self.cycles = cyc
                else:
                    block = None
            if not block:
                op = ops[pc]
                n = CYC[op]
                if cyc + n >= limit:
                    self.pc, self.cycles = pc, cyc
                    return LIMIT
                cyc += n
                self.pc, self.cycles = pc, cyc           # events name the instruction's pc
                npc = H[op](pc)
            if self._attn:
                self._attn = False
                self.pc = npc
                if self.halted:
                    self.pc = pc
                    return FAULT
                irq_at = self._irq_at
                if self.outputs or self._sent:
                    self._sent = False
                    return OUTPUT
            if npc <= pc and skipper is not None:
                self.pc = npc
                verdict = skipper.backward(pc, npc, cyc, limit)
                if verdict is not None:
                    if verdict == IDLE:
                        self.cycles = cyc
                        return IDLE
                    npc, cyc = self.pc, self.cycles
                    irq_at = self._irq_at
            pc = npc


_PLAIN = frozenset(range(0x80, 0x100)) - {0x80, 0x90, 0xA0, 0xB0, PSW, TCON, TMOD, TL0, TL1, TH0,
                                         TH1, SCON, SBUF, IE, IP, PCON} - (frozenset(range(0x80, 0x100)) - IMPLEMENTED)
