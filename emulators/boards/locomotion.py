"""The locomotion board (thesis 3.8): 8255 PPI #1 at 0x300, 8255 PPI #2 at 0x308, two HCTL-1100s.

Wiring is read from `emulators/platform.toml` [locomotion] (and the ISA decode from [isa]):

* `ppi1_porta = {bit = "<side>_<pin>"}`: PPI #1 port A bits drive the HCTL strobes (RW, ALE,
  CS, OE). A port write, a bit set/reset or a mode-set word changes a port's bits at once, so
  each chip gets one `set_strobes` call per port change that moves its lines.
* `left_AD = "ppi1_portc"`, `right_AD = "ppi1_portb"`: the AD0-7 buses. A PPI port programmed
  as output drives its bus (`set_ad(latch)`); as input it releases it (`set_ad(None)`) and reads
  the chip's `ad_out`, or 0xFF when nobody drives (floating ISA-style pull-ups).
* `ppi2_portc = {bit = "<side>_PROF" | "<side>_INIT_IDLE"}`: HCTL status pins read through
  PPI #2 port C inputs; unconnected input bits read 1.
* `left_motor`, `right_motor`: the keys of `motor_outputs()`.

Line faults (`stick`/`unstick`, used by fault injection): a net between a PPI port bit and its
chip held at 0 or 1 whoever drives it, as a short to ground or Vcc, or a cut strobe line that its
HCTL input's pull-up holds high. The chip sees the stuck level on outputs and the PPI reads it
on inputs; `on_line_fault(net, before, after)` is told each time it changes what crosses.

Fast path (`fast_path=True`, the default): each PPI port is wired straight to its nets, the
strobe port's 256 levels decoded once into each chip's (ALE, CS, RW, OE), and each ISA address
to its PPI register. A port with a stuck net, a floating strobe, a partly driven AD bus, a pin
log (`on_pin`), or `fast_path=False` takes `_output`, the reference path, which does all of it.
Both give the same reads, events and chip state (tests/test_locomotion_fastpath.py replays
recorded and generated bus streams through both).

Board policies, each reported as a protocol event on wire "locomotion":
* "strobe-floating": a strobe bit whose port bit is an input; the HCTL sees it high (idle).
* "ad-partially-driven": one AD nibble driven, the other floating (reads as 1s on the chip side).
* "pin-contention": a PPI #2 output bit drives a net an HCTL status pin also drives.
* "address-not-decoded": an I/O address outside this board's segments; reads 0xFF.

The board imports nothing outside emulators/ and wire/.
"""
from __future__ import annotations

import re
from functools import partial
from typing import NamedTuple

from emulators import platform as platform_mod
from emulators.chips.hctl1100 import Hctl1100
from emulators.chips.ppi8255 import PORTS, Ppi8255

BOARD = "locomotion-board"
SIDES = ("left", "right")
STROBE_PINS = ("ALE", "CS", "RW", "OE")
STATUS_PINS = ("PROF", "INIT_IDLE")
FLOATING_STROBE_LEVEL = 1
FLOATING_BUS = 0xFF
_PORT_KEY = re.compile(r"(ppi[12])_port([abc])")
_NET = re.compile(r"(left|right)_(\w+)")


def _parse_net(name: str, allowed: tuple[str, ...], where: str) -> tuple[str, str]:
    m = _NET.fullmatch(name)
    if not m or m.group(2) not in allowed:
        raise ValueError(f"platform [locomotion] {where}: bad net {name!r} (want <side>_{allowed})")
    return m.group(1), m.group(2)


def _parse_port_ref(ref: str, where: str) -> tuple[str, str]:
    m = _PORT_KEY.fullmatch(ref)
    if not m:
        raise ValueError(f"platform [locomotion] {where}: bad port {ref!r} (want ppiN_portX)")
    return m.group(1), m.group(2).upper()


class _Wiring:
    """The [locomotion] nets turned into lookup tables, checked once."""

    def __init__(self, cfg: dict):
        self.strobes: dict[tuple[str, str], dict[int, tuple[str, str]]] = {}
        self.status: dict[tuple[str, str], dict[int, tuple[str, str]]] = {}
        for key, nets in cfg.items():
            if not (isinstance(nets, dict) and _PORT_KEY.fullmatch(key)):
                continue
            port = _parse_port_ref(key, key)
            pins = STROBE_PINS if port[0] == "ppi1" else STATUS_PINS
            table = self.strobes if port[0] == "ppi1" else self.status
            table[port] = {int(bit): _parse_net(net, pins, key) for bit, net in nets.items()}
        self.ad = {side: _parse_port_ref(cfg[f"{side}_AD"], f"{side}_AD") for side in SIDES}
        self.motor_names = {side: cfg.get(f"{side}_motor", side) for side in SIDES}
        self._check()

    def _check(self) -> None:
        driven = [net for table in self.strobes.values() for net in table.values()]
        wanted = {(side, pin) for side in SIDES for pin in STROBE_PINS}
        if sorted(driven) != sorted(wanted):
            raise ValueError(f"platform [locomotion]: strobe nets must be each of {sorted(wanted)} once")
        if len(set(self.ad.values())) != 2 or set(self.ad.values()) & set(self.strobes):
            raise ValueError("platform [locomotion]: the AD buses need two ports of their own")
        for port in self.ad.values():
            if port[0] != "ppi1":
                raise ValueError(f"platform [locomotion]: AD bus on {port}, want ppi1")


class _StrobeSide(NamedTuple):
    """One chip's strobes on one strobe port: pin name -> port bit."""
    side: str
    bits: dict[str, int]
    all_bits: tuple[int, int, int, int] | None    # ALE, CS, RW, OE bits when all are here


class _StrobePort(NamedTuple):
    """A port carrying strobes, worked out once from the wiring."""
    nets: tuple[tuple[int, str], ...]     # (bit, "<side>_<pin>") in platform order
    bits: int                             # every strobe bit on the port
    sides: tuple[_StrobeSide, ...]        # in SIDES order, only sides with a pin here


class LocomotionBoard:
    def __init__(self, sched, events, platform: dict | None = None, policy: str = "tolerant",
                 on_motor=None, on_pin=None, fast_path: bool = True):
        plat = platform or platform_mod.load()
        cfg = plat["locomotion"]
        self.sched = sched
        self.events = events
        self.on_motor = on_motor
        self._fast_path = fast_path             # False: every port change takes `_output`
        self._on_pin = on_pin                   # on_pin(net, level, width): for waveform traces
        self.on_line_fault = None
        self._stuck: dict[tuple[str, str], tuple[int, int]] = {}    # (ppi, port) -> (mask, levels)
        self.wiring = _Wiring(cfg)
        self._counts = {"io_reads": 0, "io_writes": 0, "protocol_events": 0}
        self._segments = self._decode(plat)
        sink = self._count_events
        clock = int(cfg.get("hctl_clock_hz", 1_000_000))
        self.hctl_left = Hctl1100(sched, "hctl_left", clock_hz=clock, policy=policy, events=sink,
                                  on_pwm=lambda d, s: self._motor_changed("left", d, s))
        self.hctl_right = Hctl1100(sched, "hctl_right", clock_hz=clock, policy=policy,
                                   events=sink,
                                   on_pwm=lambda d, s: self._motor_changed("right", d, s))
        self.hctl = {"left": self.hctl_left, "right": self.hctl_right}
        self.ppi1 = Ppi8255("ppi1", events=sink, read_pins=partial(self._pins, "ppi1"))
        self.ppi2 = Ppi8255("ppi2", events=sink, read_pins=partial(self._pins, "ppi2"))
        self.ppi = {"ppi1": self.ppi1, "ppi2": self.ppi2}
        # The wiring is fixed from here on: resolve it once, not on every bus cycle.
        self._address_map = self._address_table()
        self._writers = {address: self.ppi[chip].writer(offset)
                         for address, (chip, offset) in self._address_map.items()}
        self._port_drivers = {(ppi, port): self._drivers_for((ppi, port))
                              for ppi in self.ppi for port in PORTS}
        self._fast_drivers = {key: self._fast_driver_for(key) for key in self._port_drivers}
        self._port_pins = {(ppi, port): self._pin_reader_for((ppi, port))
                           for ppi in self.ppi for port in PORTS}
        self._connect_ports()

    # ---- ISA side -------------------------------------------------------------------------------
    def io_read(self, address: int) -> int:
        self._counts["io_reads"] += 1
        hit = self._address_map.get(address) or self._not_decoded(address)
        return self.ppi[hit[0]].read(hit[1]) if hit else FLOATING_BUS

    def io_write(self, address: int, value: int) -> None:
        self._counts["io_writes"] += 1
        write = self._writers.get(address)
        if write is None:
            self._not_decoded(address)
        else:
            write(value & 0xFF)

    def decoded_writers(self) -> dict:
        """address -> write(value 00H-FFH) for every address this board decodes: `io_write`
        without its decode and count, for a host that applies a packet of cycles in one loop;
        it counts them with `count_io_writes` and sends other addresses to `io_write`."""
        return self._writers

    def count_io_writes(self, n: int) -> None:
        self._counts["io_writes"] += n

    def _decode(self, plat: dict) -> list[tuple[int, int, str]]:
        segs = [(s["base"], s["size"], s["chip"]) for s in plat["isa"]["segments"]
                if s["board"] == BOARD]
        if sorted(chip for *_, chip in segs) != ["ppi1", "ppi2"]:
            raise ValueError("platform [isa]: the locomotion board needs segments for ppi1, ppi2")
        return segs

    def _address_table(self) -> dict[int, tuple[str, int]]:
        table: dict[int, tuple[str, int]] = {}
        for base, size, chip in self._segments:
            for address in range(base, base + size):
                # the 8255 decodes A1-A0 only; an earlier segment wins an overlap
                table.setdefault(address, (chip, (address - base) & 3))
        return table

    def _not_decoded(self, address: int) -> None:
        self._report("address-not-decoded", address=address)

    # ---- world side -----------------------------------------------------------------------------
    def set_encoders(self, left_count: int, right_count: int) -> None:
        self.hctl_left.set_encoder(left_count)
        self.hctl_right.set_encoder(right_count)

    def motor_outputs(self) -> dict:
        return {self.wiring.motor_names[side]: (chip.pwm_duty, chip.sign)
                for side, chip in self.hctl.items()}

    def reset(self) -> None:
        for chip in (*self.hctl.values(), *self.ppi.values()):
            chip.reset()

    def stats(self) -> dict:
        out = dict(self._counts)
        for side, chip in self.hctl.items():
            out[f"hctl_{side}"] = dict(chip.stats)
        return out

    # ---- line faults ----------------------------------------------------------------------------
    def stick(self, ppi: str, port: str, bit: int, level: int) -> None:
        """Hold the net on `ppi` port `port` bit `bit` at `level` from now on."""
        mask, levels = self._stuck.get((ppi, port), (0, 0))
        self._stuck[ppi, port] = (mask | 1 << bit, (levels & ~(1 << bit)) | level << bit)
        self._connect_ports()
        self._redrive(ppi, port)

    def unstick(self, ppi: str, port: str, bit: int) -> None:
        mask, levels = self._stuck.get((ppi, port), (0, 0))
        self._stuck[ppi, port] = (mask & ~(1 << bit), levels & ~(1 << bit))
        self._connect_ports()
        self._redrive(ppi, port)

    def _redrive(self, ppi: str, port: str) -> None:
        chip = self.ppi[ppi]
        mask = chip.output_mask(port)
        self._output(ppi, port, chip.latch[port] & mask, mask)

    def _stuck_lines(self, ppi: str, port: str, value: int, driven: int) -> tuple[int, int]:
        """(value, driven) with the stuck nets forced; a stuck net counts as driven."""
        mask, levels = self._stuck[ppi, port]
        after = (value & ~mask) | levels
        if (after ^ value) & mask & driven and self.on_line_fault is not None:
            self.on_line_fault(f"{ppi}-port{port.lower()}", value, after)
        return after, driven | mask

    # ---- nets -----------------------------------------------------------------------------------
    @property
    def on_pin(self):
        return self._on_pin

    @on_pin.setter
    def on_pin(self, callback) -> None:
        self._on_pin = callback
        self._connect_ports()

    def _connect_ports(self) -> None:
        """Each PPI port's output signal to its nets: the fast driver while nothing needs the
        reference path's extras (pin log, stuck nets), else `_output`."""
        for (ppi, port), fast in self._fast_drivers.items():
            plain = (self._fast_path and fast is not None and self._on_pin is None
                     and not self._stuck.get((ppi, port), (0,))[0])
            self.ppi[ppi].connect(port, fast if plain else partial(self._output, ppi, port))

    def _fast_driver_for(self, key: tuple[str, str]):
        """`_output` for port `key` without pin log or stuck nets, as one callable(value, mask);
        None when the reference path must run (strobes of one chip split over ports)."""
        drivers = []
        if key in self.wiring.strobes:
            strobe_port = self._strobe_port(self.wiring.strobes[key])
            if not all(side.all_bits for side in strobe_port.sides):
                return None
            drivers.append(self._fast_strobes(strobe_port))
        for side, ad_port in self.wiring.ad.items():
            if ad_port == key:
                drivers.append(self._fast_ad(side))
        if key in self.wiring.status:
            drivers.append(self._status_driver(key))
        if len(drivers) == 1:
            return drivers[0]
        drivers = tuple(drivers)

        def drive_all(value: int, mask: int) -> None:
            for drive in drivers:
                drive(value, mask)
        return drive_all

    def _fast_strobes(self, port: _StrobePort):
        """`_drive_strobes` for a port carrying all four strobes of each of its chips: each
        port level decoded once, here, into the (ALE, CS, RW, OE) tuple each chip gets."""
        chips = [self.hctl[side.side] for side in port.sides]
        table = [tuple((chip, tuple(levels >> bit & 1 for bit in side.all_bits))
                       for chip, side in zip(chips, port.sides)) for levels in range(256)]
        bits = port.bits

        def drive_strobes(value: int, mask: int) -> None:
            if mask & bits != bits:
                self._drive_strobes(port, value, mask)     # a floating strobe: reported there
                return
            for chip, levels in table[value | (0xFF ^ mask)]:
                # Most writes move one chip's strobes only; the other chip has nothing to see.
                if levels != chip.strobe_levels:
                    chip.set_strobe_levels(levels)
        return drive_strobes

    def _fast_ad(self, side: str):
        set_ad = self.hctl[side].set_ad

        def drive_ad(value: int, mask: int) -> None:
            if mask == 0xFF:
                set_ad(value)
            else:
                self._drive_ad(side, value, mask)
        return drive_ad

    def _output(self, ppi: str, port: str, value: int, mask: int) -> None:
        if self._stuck and self._stuck.get((ppi, port), (0,))[0]:
            value, mask = self._stuck_lines(ppi, port, value, mask)
        if self.on_pin is not None:
            self.on_pin(f"{ppi}_P{port}", value | (~mask & 0xFF), 8)
        for drive in self._port_drivers[ppi, port]:
            drive(value, mask)

    def _drivers_for(self, key: tuple[str, str]) -> tuple:
        """What a change on PPI port `key` drives: strobes, then AD buses, then status nets."""
        drivers = []
        if key in self.wiring.strobes:
            strobe_port = self._strobe_port(self.wiring.strobes[key])
            drivers.append(partial(self._drive_strobes, strobe_port))
        for side, ad_port in self.wiring.ad.items():
            if ad_port == key:
                drivers.append(partial(self._drive_ad, side))
        if key in self.wiring.status:
            drivers.append(self._status_driver(key))
        return tuple(drivers)

    def _status_driver(self, key: tuple[str, str]):
        return partial(self._check_status_nets, f"{key[0]}_port{key[1].lower()}",
                       sum(1 << bit for bit in self.wiring.status[key]))

    @staticmethod
    def _strobe_port(nets: dict[int, tuple[str, str]]) -> _StrobePort:
        sides = []
        for side in SIDES:
            bits = {pin: bit for bit, (s, pin) in nets.items() if s == side}
            if bits:
                all_bits = (bits["ALE"], bits["CS"], bits["RW"], bits["OE"]) \
                    if len(bits) == len(STROBE_PINS) else None
                sides.append(_StrobeSide(side, bits, all_bits))
        return _StrobePort(nets=tuple((bit, f"{s}_{p}") for bit, (s, p) in nets.items()),
                           bits=sum(1 << bit for bit in nets), sides=tuple(sides))

    def _drive_strobes(self, port: _StrobePort, value: int, mask: int) -> None:
        if mask & port.bits != port.bits:
            self._report("strobe-floating",
                         nets=[net for bit, net in port.nets if not mask >> bit & 1])
        # `value` has 0 in the input bits; a floating strobe is seen at FLOATING_STROBE_LEVEL.
        levels = value | (~mask & 0xFF) if FLOATING_STROBE_LEVEL else value
        for side in port.sides:
            chip = self.hctl[side.side]
            if side.all_bits:
                ale, cs, rw, oe = side.all_bits
                ale, cs, rw, oe = levels >> ale & 1, levels >> cs & 1, levels >> rw & 1, \
                    levels >> oe & 1
                # Most writes move one chip's strobes only; the other chip has nothing to see.
                if (ale, cs, rw, oe) != chip.strobe_levels:
                    self._strobe_pins(side.side, ale=ale, cs=cs, rw=rw, oe=oe)
                    chip.set_strobes(ALE=ale, CS=cs, RW=rw, OE=oe)
            else:
                # Strobes of one chip may sit on several ports; the others keep their level.
                chip.set_strobes(**{**chip.strobes, **{pin: levels >> bit & 1
                                                       for pin, bit in side.bits.items()}})

    def _check_status_nets(self, port_name: str, status_bits: int, value: int, mask: int) -> None:
        # An HCTL status output drives these nets, so a PPI output bit on one fights it.
        clash = mask & status_bits
        if clash:
            self._report("pin-contention", port=port_name, bits=clash)

    def _drive_ad(self, side: str, value: int, mask: int) -> None:
        if mask == 0:
            self.hctl[side].set_ad(None)
            return
        if mask != 0xFF:
            self._report("ad-partially-driven", side=side, mask=mask)
        self.hctl[side].set_ad(value | (~mask & 0xFF))

    def _pins(self, ppi: str, port: str) -> int:
        level = self._port_pins[ppi, port]()
        if self._stuck and self._stuck.get((ppi, port), (0,))[0]:
            level = self._stuck_lines(ppi, port, level, 0xFF)[0]
        return level

    def _pin_reader_for(self, key: tuple[str, str]):
        """What PPI port `key` reads as input: an AD bus, status nets, or pull-ups."""
        for side, ad_port in self.wiring.ad.items():
            if ad_port == key:
                return partial(self._read_ad, side)
        return partial(self._read_status, tuple((bit, side, pin) for bit, (side, pin)
                                                in self.wiring.status.get(key, {}).items()))

    def _read_ad(self, side: str) -> int:
        out = self.hctl[side].ad_out
        return FLOATING_BUS if out is None else out

    def _read_status(self, status: tuple[tuple[int, str, str], ...]) -> int:
        level = FLOATING_BUS
        for bit, side, pin in status:
            if not getattr(self.hctl[side], pin):
                level &= ~(1 << bit)
        return level

    def _strobe_pins(self, side: str, **levels) -> None:
        if self.on_pin is not None:
            for pin, level in levels.items():
                self.on_pin(f"hctl_{side}_{pin.upper()}", level, 1)

    def _motor_changed(self, side: str, duty: int, sign: int) -> None:
        if self.on_pin is not None:
            self.on_pin(f"hctl_{side}_PWM", duty, 8)
            self.on_pin(f"hctl_{side}_SIGN", sign, 1)
        if self.on_motor:
            self.on_motor(self.wiring.motor_names[side], duty, sign)

    def _count_events(self, event: dict) -> None:
        if event.get("kind") == "protocol":
            self._counts["protocol_events"] += 1
        if self.events is not None:
            self.events(event)

    def _report(self, what: str, **detail) -> None:
        self._count_events({"kind": "protocol", "wire": "locomotion", "what": what, **detail})
