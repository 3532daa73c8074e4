"""Intel 8255A programmable peripheral interface (PPI), mode 0.

Datasheet facts used (spec/hctl1100_8255.md §8): A1/A0 register select (§8.1), the mode-set
control word (§8.2), port C bit set/reset (§8.3), mode 0 basic I/O (§8.4), RESET and the
"every mode-set clears all output latches" rule (§8.5).

Pins modelled: PA0-7, PB0-7, PC0-7 as levels. Input bits are read live from the board through
`read_pins(port)`; output changes are announced through `on_output(port, value, output_mask)`,
or per port through `connect(port, callback(value, output_mask))`, which a board uses to wire
each port straight to its nets. The data bus side is `read(offset)` / `write(offset, value)`;
offset is masked to A1-A0, so a board that decodes fewer lines sees mirrors; `writer(offset)`
is one offset's write as a callable, for a board that has decoded the address itself.

Supported: all 16 mode-0 direction combinations, port C halves, bit set/reset (also on an input
nibble's latch, as MAME does: it becomes visible only if the nibble is an output), output latch
read-back, live input reads, RESET = mode word 9BH (all inputs) with latches 0.
Not modelled: mode 1 and mode 2 handshakes (a mode word selecting them is reported as the
protocol event "unsupported-mode" and the ports are run in mode 0 with the word's directions),
INTE flip-flops, bus timing.

Policy (the Intel sheet defines no control-register read, §8.1): `control_read="float"` answers
0xFF (NMOS data bus floating); `"last"` answers the last control word (MAME, openMSX). Either
way the read is reported as "control-read".
"""
from __future__ import annotations

from enum import IntEnum, IntFlag
from functools import partial


class Reg(IntEnum):
    """A1 A0 register select."""
    PORT_A = 0
    PORT_B = 1
    PORT_C = 2
    CONTROL = 3


class ModeWord(IntFlag):
    """Mode-set control word (D7 = 1). Direction bits: 1 = input."""
    CL_INPUT = 0x01      # port C lower, PC3-PC0
    B_INPUT = 0x02
    B_MODE = 0x04        # group B mode: 0 = mode 0, 1 = mode 1
    CU_INPUT = 0x08      # port C upper, PC7-PC4
    A_INPUT = 0x10
    A_MODE = 0x60        # group A mode: 00 = mode 0, 01 = mode 1, 1x = mode 2
    MODE_SET = 0x80


class BsrWord(IntFlag):
    """Port C bit set/reset word (D7 = 0)."""
    SET = 0x01
    BIT_SELECT = 0x0E


# Plain-int copies for the bus path: an IntFlag operand sends every `&` through the enum
# machinery (about 25x slower than int & int in Python 3.11), and even `==` with an IntEnum
# costs a few times more than with an int.
_CONTROL = int(Reg.CONTROL)
_MODE_SET = int(ModeWord.MODE_SET)
_UNSUPPORTED_MODES = int(ModeWord.A_MODE | ModeWord.B_MODE)
_A_INPUT, _B_INPUT = int(ModeWord.A_INPUT), int(ModeWord.B_INPUT)
_CU_INPUT, _CL_INPUT = int(ModeWord.CU_INPUT), int(ModeWord.CL_INPUT)
_BSR_SET, _BSR_BIT_SELECT = int(BsrWord.SET), int(BsrWord.BIT_SELECT)

CONTROL_READ_POLICIES = ("float", "last")
RESET_MODE_WORD = 0x9B          # all ports input, mode 0 (RESET pin, §8.5)
FLOATING_BUS = 0xFF
PORTS = ("A", "B", "C")
C_LOWER, C_UPPER = 0x0F, 0xF0


class Ppi8255:
    """One 8255A. `events` is an EventSink (or any callable taking a dict) or None."""

    def __init__(self, name: str, events=None, read_pins=None, on_output=None,
                 control_read: str = "float"):
        if control_read not in CONTROL_READ_POLICIES:
            raise ValueError(f"{name}: control_read must be one of {CONTROL_READ_POLICIES}")
        self.name = name
        self.events = events
        self.read_pins = read_pins or (lambda port: FLOATING_BUS)
        self.control_read = control_read
        # `_out_mask`, `latch` and `_outputs` are updated in place, never replaced: the port
        # writers below hold them.
        self._out_mask = {"A": 0, "B": 0, "C": 0}   # per port, derived from `control`
        self.latch = {"A": 0, "B": 0, "C": 0}
        self._outputs = {"A": None, "B": None, "C": None}   # per port: callback(value, mask)
        self.on_output = on_output
        self.control = RESET_MODE_WORD      # last mode-set word (directions)
        # Keyed by plain int (A1 A0), looked up with `offset & 3` as is.
        self._write_table = {int(Reg.PORT_A): self._port_writer("A"),
                             int(Reg.PORT_B): self._port_writer("B"),
                             int(Reg.PORT_C): self._port_writer("C"),
                             int(Reg.CONTROL): self._write_control}
        self._reset_state()

    # ---- output signals -----------------------------------------------------------------------
    @property
    def on_output(self):
        """callback(port, value, output_mask) for every port output change, or None."""
        return self._on_output

    @on_output.setter
    def on_output(self, callback) -> None:
        self._on_output = callback
        for port in PORTS:
            self._outputs[port] = None if callback is None else partial(callback, port)

    def connect(self, port: str, callback) -> None:
        """Port `port`'s output signal alone: callback(value, output_mask), replacing what
        `on_output` gave that port (a board wires each port to its own nets this way)."""
        if port not in self._outputs:
            raise ValueError(f"{self.name}: no port {port!r}")
        self._outputs[port] = callback

    def writer(self, offset: int):
        """The write of A1-A0 `offset` as a callable(value), value already 00H-FFH: a board
        that has decoded the address calls it directly."""
        return self._write_table[offset & 3]

    # ---- directions -------------------------------------------------------------------------
    @property
    def control(self) -> int:
        """The last mode-set word; it alone sets the port directions."""
        return self._control

    @control.setter
    def control(self, word: int) -> None:
        # Directions change only with a mode-set word, so the masks are worked out here once
        # instead of on every port access.
        self._control = word
        masks = self._out_mask
        masks["A"] = 0 if word & _A_INPUT else 0xFF
        masks["B"] = 0 if word & _B_INPUT else 0xFF
        masks["C"] = (0 if word & _CU_INPUT else C_UPPER) | (0 if word & _CL_INPUT else C_LOWER)

    def output_mask(self, port: str) -> int:
        """Bits of `port` that are outputs (port C per half)."""
        try:
            return self._out_mask[port]
        except KeyError:
            raise ValueError(f"{self.name}: no port {port!r}") from None

    def port_is_output(self, port: str) -> bool:
        """True when every bit of the port (both halves for C) is an output."""
        return self.output_mask(port) == 0xFF

    # ---- bus side -----------------------------------------------------------------------------
    def read(self, offset: int) -> int:
        offset &= 3
        if offset == _CONTROL:
            self._report("control-read", offset=offset, policy=self.control_read)
        return self.peek(offset)

    def peek(self, offset: int) -> int:
        """What a read would return, without reporting anything."""
        offset &= 3
        if offset == _CONTROL:
            return self.control if self.control_read == "last" else FLOATING_BUS
        port = PORTS[offset]
        mask = self._out_mask[port]
        pins = self.read_pins(port) & 0xFF if mask != 0xFF else 0
        return (self.latch[port] & mask) | (pins & ~mask & 0xFF)

    def write(self, offset: int, value: int) -> None:
        self._write_table[offset & 3](value & 0xFF)

    def reset(self) -> None:
        """RESET pin: mode word 9BH, latches 0; announces that no port drives any more."""
        self._reset_state()
        for port in PORTS:
            self._emit(port)

    def snapshot(self) -> dict:
        return {"name": self.name, "control": self.control, "latch": dict(self.latch),
                "output_mask": {p: self.output_mask(p) for p in PORTS}}

    # ---- writes -----------------------------------------------------------------------------
    def _port_writer(self, port: str):
        latch, out_mask, outputs = self.latch, self._out_mask, self._outputs

        def write_port(value: int) -> None:
            # The latch loads even when the port is an input; only output bits reach the pins.
            latch[port] = value
            mask = out_mask[port]
            if mask:
                out = outputs[port]
                if out is not None:
                    out(value & mask, mask)
        return write_port

    def _write_control(self, value: int) -> None:
        if value & _MODE_SET:
            self._mode_set(value)
        else:
            self._bit_set_reset(value)

    def _mode_set(self, value: int) -> None:
        if value & _UNSUPPORTED_MODES:
            self._report("unsupported-mode", value=value)
        if value != self._control:          # the same word gives the same directions
            self.control = value
        # Intel 8255A: every mode-set word clears all output latches, even with equal directions.
        latch = self.latch
        latch["A"] = latch["B"] = latch["C"] = 0
        for port in PORTS:
            self._emit(port)

    def _bit_set_reset(self, value: int) -> None:
        bit = 1 << ((value & _BSR_BIT_SELECT) >> 1)
        old = self.latch["C"]
        self.latch["C"] = (old | bit) if value & _BSR_SET else (old & ~bit & 0xFF)
        if self._out_mask["C"] & bit:
            self._emit("C")

    # ---- helpers ----------------------------------------------------------------------------
    def _reset_state(self) -> None:
        self.control = RESET_MODE_WORD
        self.latch.update(A=0, B=0, C=0)

    def _emit(self, port: str) -> None:
        out = self._outputs[port]
        if out is not None:
            mask = self._out_mask[port]
            out(self.latch[port] & mask, mask)

    def _report(self, what: str, **detail) -> None:
        if self.events is not None:
            self.events({"kind": "protocol", "wire": self.name, "what": what, **detail})
