"""The light board process: the ADC0808 at 0x310 (emulators/boards/light.py).

It takes no part in the quanta: it wakes for its own bus cycles, each write acknowledged, and asks
the world for the LDR voltages when a write starts a conversion.
"""
from __future__ import annotations

import select

from wire import messages as m
from wire.channel import Channel
from wire.faults import data_faults
from wire.hosts.board import BoardHost, serve_bus_packet
from wire.progress import NoProgress


class LightHost(BoardHost):
    """The light board takes no part in the quanta: it wakes for its own bus cycles only, and asks
    the world for the LDR voltages when a write starts a conversion (the ADC samples then)."""

    name = "light-board"
    pin_scope = "light.adc_"

    def __init__(self, cfg, ldr_source):
        self.ldr_source = ldr_source       # callable() -> (left_v, right_v) from the world
        self.cycle_t = 0                   # the time of the cycle being served (for ldr_source)
        self.progress = NoProgress()
        super().__init__(cfg)

    def _make_board(self):
        from emulators.boards.light import LightBoard
        board = LightBoard(self.sched, self.events, on_pin=self.pins.log if self.pins.enabled else None)
        for pin in ("ALE", "START", "EOC", "OE"):                 # the ADC's levels after reset
            self.pins.declare(pin, getattr(board.adc, pin))
        return board

    def cycle_write(self, address: int, value: int, t: int) -> None:
        self.cycle_t = t
        self.board.set_ldr_volts(*self.ldr_source())
        super().cycle_write(address, value, t)

    def cycle_read(self, address: int, t: int) -> int:
        """The ADC's output byte, with `adc-data` faults on its data lines."""
        return data_faults(self.faults, "adc-data", super().cycle_read(address, t), t)

    def end_quantum(self, t1: int, status=None) -> None:
        """Nothing to do: the ADC's own events run when the next cycle brings the board up to time."""


def run_light(host: LightHost, world: Channel, bus: Channel, progress=NoProgress()) -> None:
    """Serve bus cycles (each write acknowledged) until the world says STOP."""
    while True:
        progress.at(host.sched.now, "bus cycle")
        ready, _, _ = select.select([world, bus], [], [])
        if world in ready:
            world.recv()
            return
        serve_bus_packet(host, bus, bus.recv(), ack_writes=True)


def world_ldr(host: LightHost, world: Channel):
    """The LDR source of a light-board process: the world's volts at the end of the quantum that
    holds the cycle being served (the world holds the answer until it has stepped that far)."""
    def ldr():
        host.progress.waiting("world LDR")
        world.send(m.ldr_query(host.cycle_t))
        return m.LDR.unpack(world.recv())
    return ldr
