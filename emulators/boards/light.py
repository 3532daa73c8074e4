"""Light board: one ADC0808 at 0x310-0x317 on the PC/104 (ISA) bus, two LDR voltage dividers.

Sources: thesis 3.9 (ADC0808 on A0-A2, two NOR gates from IOR/IOW and the 74HCT138 chip select,
1 MHz clock shared with the HCTL-1100s, VREF 0 V / 5 V, "write a dummy value, wait 1 ms, read");
spec/robot.md §1, §2, §7; App. 4 `Follow_Light` and `Lsb2Msb`; platform.toml [light] and [isa].

Wiring (the board knows it; nets named as on the schematic):
- `IOW_CS` = NOR(IOW#, CS#) drives ALE and START together: a write to 0x310+n puts A0-A2 = n on
  ADD A-C, raises ALE+START for the write strobe, then drops them (`IOW_PULSE_NS`); the ADC latches
  channel n on ALE rising and starts converting on START falling. The data byte is not used.
- `IOR_CS` = NOR(IOR#, CS#) drives OE: a read of 0x310+n pulses OE and returns the outputs.
- D0-D7 of the ADC reach the bus reversed (D0<->D7), which is why the listing calls `Lsb2Msb()`.
- The ADC decodes only A0-A2, so the segment's eight addresses all reach it (0x310+n selects INn).
- IN0 = right LDR, IN1 = left LDR (platform.toml channels, and why); IN2-IN7 are unconnected (0 V).

Supported: the listing's sequence (write, a read >= 72.5 us later) returns the channel's code; reads
during a conversion follow the ADC's policy and are reported by it; a read while OE would float
cannot happen (every read drives OE). The pin log (`on_pin(net, level)`, or `(net, level, 1, t)`
for a level due at t) shows OE high for one ISA read cycle ([isa] cycle_ns), ALE/START for IOW#.
Not modelled: LDR resistance and divider (the world gives volts), bus timing inside a cycle.
"""
from __future__ import annotations

from emulators.chips.adc0808 import Adc0808, EarlyRead

IOW_PULSE_NS = 500            # IOW# low time of an 8-bit ISA I/O write (~4 wait states at 8 MHz)
WIRE = "light-board"


def reverse_bits(value: int) -> int:
    """D0<->D7 wiring: the bus sees the ADC's bit 7 on D0, bit 0 on D7 (`Lsb2Msb` undoes it)."""
    return int(f"{value & 0xFF:08b}"[::-1], 2)


FLOATING_BUS = 0xFF                 # an address nobody decodes reads the pull-ups


class LightBoard:
    """The ADC segment of the ISA bus. `io_read`/`io_write` at sched.now; volts from the world."""

    def __init__(self, sched, events, platform: dict | None = None, *,
                 early_read: EarlyRead | str = EarlyRead.PREVIOUS, on_pin=None):
        if platform is None:
            from emulators import platform as platform_file
            platform = platform_file.load()
        light = platform.get("light", {})
        self.base, self.size = self._segment(platform)
        self.reversed = bool(light.get("data_lines_reversed", True))
        channels = {int(k): v for k, v in light.get("channels", {0: "left_LDR", 1: "right_LDR"}).items()}
        names = {v: k for k, v in channels.items()}
        if "left_LDR" not in names or "right_LDR" not in names:
            raise ValueError("light wiring: [light] channels must name left_LDR and right_LDR")
        self.left_channel, self.right_channel = names["left_LDR"], names["right_LDR"]
        self.sched = sched
        self.events = events
        self.on_pin = on_pin
        # OE's width in the pin log: the ISA read cycle (the read itself is at the cycle's time)
        self.read_cycle_ns = int(platform.get("isa", {}).get("cycle_ns", 1000))
        self.adc = Adc0808(sched, events, int(light.get("adc_clock_hz", 1_000_000)),
                           vref_plus=float(light.get("adc_vref", 5.0)), early_read=early_read,
                           on_eoc=lambda level: self._pin("EOC", level))
        self._pulse = None
        self.counts = {"reads": 0, "writes": 0}

    @staticmethod
    def _segment(platform: dict) -> tuple[int, int]:
        for seg in platform.get("isa", {}).get("segments", []):
            if seg.get("chip") == "adc":
                return int(seg["base"]), int(seg["size"])
        return 0x310, 8

    def reset(self) -> None:
        self.sched.cancel(self._pulse)
        self._pulse = None
        self.adc.reset()
        self.counts = {"reads": 0, "writes": 0}

    # ---- the world's side --------------------------------------------------------------------
    def set_ldr_volts(self, left_v: float, right_v: float) -> None:
        self.adc.set_input(self.left_channel, left_v)
        self.adc.set_input(self.right_channel, right_v)

    # ---- the bus's side ----------------------------------------------------------------------
    def _offset(self, address: int) -> int | None:
        """A0-A2 for an address in the board's segment; None (reported) for one it does not decode
        (the run's bus master never sends one; a client of a standalone endpoint may)."""
        if not self.base <= address < self.base + self.size:
            if self.events is not None:
                self.events({"kind": "protocol", "wire": "light", "what": "address-not-decoded",
                             "address": address})
            return None
        return address & 0x07                  # A0-A2 -> ADD A-C; the ADC sees nothing else

    def io_write(self, address: int, value: int) -> None:
        """IOW# with CS#: ADD = A0-A2, ALE+START high for the strobe, then low (value unused)."""
        offset = self._offset(address)
        if offset is None:
            return
        self.counts["writes"] += 1
        if self._pulse is not None:            # a new bus cycle: the previous strobe has ended
            self.sched.cancel(self._pulse)
            self._strobe(0)
        self.adc.set_add(offset)
        self._strobe(1)
        self._pulse = self.sched.schedule(IOW_PULSE_NS, lambda: self._strobe(0))

    def io_read(self, address: int) -> int:
        """IOR# with CS#: OE pulsed; the byte on D0-D7 as the bus sees it (reversed lines).
        An address outside the board floats: 0xFF."""
        if self._offset(address) is None:
            return FLOATING_BUS
        self.counts["reads"] += 1
        self.adc.set_oe(1)
        self._pin("OE", 1)
        value = self.adc.read()
        self.adc.set_oe(0)
        self._pin("OE", 0, self.sched.now + self.read_cycle_ns)
        return self._bus_byte(value)

    def peek(self, address: int) -> int:
        """What a read would return now, without pulsing OE or counting."""
        if not self.base <= address < self.base + self.size:
            return FLOATING_BUS
        return self._bus_byte(self.adc.latch)

    def _bus_byte(self, value: int | None) -> int:
        if value is None:
            return 0xFF                          # nothing drives the bus: it floats high
        return reverse_bits(value) if self.reversed else value

    def _strobe(self, level: int) -> None:
        if not level:
            self._pulse = None
        self.adc.set_ale(level)
        self.adc.set_start(level)
        self._pin("ALE", level)
        self._pin("START", level)

    def _pin(self, name: str, level: int, t: int | None = None) -> None:
        if self.on_pin is not None:
            if t is None:
                self.on_pin(name, level)
            else:                                # a level due later: on_pin(net, level, width, t)
                self.on_pin(name, level, 1, t)

    def snapshot(self) -> dict:
        return {"adc": self.adc.snapshot(), **self.counts}

    def stats(self) -> dict:
        adc = self.adc.counts
        return {"reads": self.counts["reads"], "writes": self.counts["writes"],
                "conversions": adc["conversions"], "abandoned": adc["abandoned"],
                "reads_during_conversion": adc["reads_during_conversion"]}
