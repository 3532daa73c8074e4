"""What every board process shares: a host on the ISA bus, and serving the controller's cycles.

A board applies each cycle at the cycle's own virtual time (its Scheduler is run up to it first),
so a read answers with the chips as they are at that instant.
"""
from __future__ import annotations

from pathlib import Path

from wire import messages as m
from wire.channel import Channel
from wire.events import EventSink
from wire.faults import FaultSet
from wire.sched import Scheduler
from wire.vcd import PinLog


class BoardHost:
    """A board on the ISA bus: applies each cycle at its own virtual time."""

    name = ""

    def __init__(self, cfg):
        self.cfg = cfg
        self.sched = Scheduler()
        self.events = EventSink(self.sched, self.name)
        self.pins = PinLog(self.sched, enabled=cfg.trace and cfg.vcd, prefix=self.pin_scope)
        self.board = self._make_board()
        self.faults = FaultSet.from_config(cfg, self.events)
        self.reads = self.writes = 0

    def cycle_write(self, address: int, value: int, t: int) -> None:
        self.sched.run_until(t)
        self.writes += 1
        self.board.io_write(address, value)

    def cycle_read(self, address: int, t: int) -> int:
        self.sched.run_until(t)
        self.reads += 1
        return self.board.io_read(address) & 0xFF

    def end_quantum(self, t1: int, status=None) -> None:
        """`status` is the controller's, for the world (it only passes through a process)."""
        self.sched.run_until(t1)

    def stats(self) -> dict:
        s = {"reads": self.reads, "writes": self.writes,
             "protocol_events": self.events.counts.get("protocol", 0), "faults": self.faults.counts()}
        s.update(self.board.stats())
        return s

    def write_files(self, out: Path) -> None:
        pass


def serve_bus_packet(host, bus: Channel, pkt: bytes, ack_writes: bool = False) -> bytes | None:
    """Apply one packet of cycles from the run's own controller; at its END record, returns what
    follows it (the controller's status), else None."""
    for off in range(0, len(pkt), m.CYCLE.size):
        kind, value, address, t = m.CYCLE.unpack_from(pkt, off)
        if kind == m.CYCLE_WRITE:
            host.cycle_write(address, value, t)
            if ack_writes:
                bus.send(b"\x00")
        elif kind == m.CYCLE_READ:
            bus.send(bytes((host.cycle_read(address, t),)))
        else:
            host.end_quantum(t)
            return pkt[off + m.CYCLE.size:]
    return None


def serve_bus_quantum(host, bus: Channel) -> bytes:
    """Apply the controller's cycles for one quantum, up to its END record; returns its status.
    A host with `serve_packet(bus, pkt)` (serve_bus_packet's work in one call) serves each
    packet whole."""
    serve = getattr(host, "serve_packet", None) or (lambda b, pkt: serve_bus_packet(host, b, pkt))
    while True:
        status = serve(bus, bus.recv())
        if status is not None:
            return status


def ticks(tick: Channel, progress):
    """The world's TICKs as (t0, t1, payload), until its STOP (the ticked boards' loops)."""
    while True:
        progress.waiting("world TICK")
        msg = tick.recv()
        if msg[:1] == m.STOP:
            return
        yield m.parse_tick(msg)
