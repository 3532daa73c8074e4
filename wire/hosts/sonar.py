"""The sonar board process: the App. 3 firmware (the behavioural model, or with SONAR=firmware the
compiled listing on the AT89C55 core), three Polaroid 6500s and the UART TX.

The world ticks the board only in quanta where it has an event due. After each, the board writes
the quantum's bytes to the sonar line pty (and its monitor), sends their frame times to the
controller and its next event time to the world.
"""
from __future__ import annotations

import os
from pathlib import Path

from wire import messages as m
from wire.channel import Channel
from wire.events import EventSink
from wire.faults import FaultSet
from wire.hosts.board import ticks
from wire.progress import NoProgress
from wire.sched import Scheduler
from wire.vcd import PinLog


class SonarHost:
    """The sonar board: firmware + Polaroid modules + UART TX; frames leave on the sonar line."""

    name = "sonar-board"

    def __init__(self, cfg, ping, line_out=None):
        self.cfg = cfg
        self.sched = Scheduler()
        self.events = EventSink(self.sched, self.name)
        self._ping = ping
        self.line_out = line_out           # callable(bytes) writing to the pty, or None
        self.frames: list[tuple[int, int, int]] = []
        self.pins = PinLog(self.sched, enabled=cfg.trace and cfg.vcd, prefix="sonar.")
        self.faults = FaultSet.from_config(cfg, self.events)
        self._line_wired = self.faults.wires("sonar-serial", "board-sonar")
        self._insert = None                # (fault, byte) of an `insert-byte` waiting for an idle slot
        self._t0 = self._t1 = self._line_free = self._bit_ns = 0
        on_pin = self.pins.log if self.pins.enabled else None
        if getattr(cfg, "sonar", "model") == "firmware":
            from emulators.boards.sonar_firmware import SonarFirmwareBoard
            self.board = SonarFirmwareBoard(self.sched, self.events, ping=ping, tx=self._tx,
                                            image=cfg.sonar_image, on_pin=on_pin)
        else:
            from emulators.boards.sonar import SonarBoard
            self.board = SonarBoard(self.sched, self.events, ping=ping, tx=self._tx, on_pin=on_pin)
        for net, level in self.board.pins.items():     # the port latches and modules after reset
            self.pins.declare(net, level)
        self.pins.declare("TXD", 1)                    # the line idles at mark
        self.board.start()

    def _tx(self, t_start: int, byte: int, bit_ns: int) -> None:
        self.frames.append((t_start, bit_ns, byte))

    def run(self, t0: int, t1: int) -> None:
        self.sched.run_until(t0)
        self.sched.run_until(t1)
        self._t0, self._t1 = t0, t1

    def done(self) -> bytes:
        """The quantum's frames, after the time of the board's next event (-1: none, it is stalled)."""
        frames, self.frames = self.frames, []
        if self._line_wired:
            frames = self._line_faults(frames)
        for t, bit_ns, byte in frames if self.pins.enabled else ():
            self.pins.frame("TXD", t, bit_ns, byte)
        if self.line_out is not None and frames:
            self.line_out(bytes(b for _, _, b in frames))
        nxt = self.sched.next_time()
        return m.NEXT.pack(-1 if nxt is None else nxt) + m.pack_frames(frames)

    def _line_faults(self, frames: list[tuple[int, int, int]]) -> list[tuple[int, int, int]]:
        """Byte faults between the board's transmitter and the line (so the pty carries them)."""
        out = []
        for t, bit_ns, byte in frames:
            self._bit_ns = bit_ns
            self._place_insert(out, t)
            sent = self._frame_faults(t, byte)
            if sent is not None:
                out.append((t, bit_ns, sent))
            self._line_free = t + 10 * bit_ns
        self._place_insert(out, self._t1)
        return out

    def _place_insert(self, out: list, until: int) -> None:
        """A pending `insert-byte` goes out in the first idle byte slot that ends before `until`."""
        if self._insert is None:
            return
        start = max(self._line_free, self._t0)
        if until - start >= 10 * self._bit_ns:
            lf, extra = self._insert
            out.append((start, self._bit_ns, extra))
            self.faults.fired(lf, start, inserted=extra)
            self._line_free = start + 10 * self._bit_ns
            self._insert = None

    def _frame_faults(self, t: int, byte: int) -> int | None:
        """The byte as it leaves the board (None: it never does)."""
        fs = self.faults
        for lf in fs.on("board-sonar", t):
            fs.fired(lf, t, byte=byte)
            return None
        for lf in fs.on("sonar-serial", t):
            kind, before = lf.fault.kind, byte
            if kind == "drop-byte" and fs.hit(lf):
                fs.fired(lf, t, byte=byte)
                return None
            if kind == "bit-flip":
                for b in range(8):
                    if fs.hit(lf):
                        byte ^= 1 << b
            elif kind == "burst" and fs.hit(lf):
                first = int(lf.rng.integers(0, 9 - lf.fault.length))
                byte ^= ((1 << lf.fault.length) - 1) << first
            elif kind == "insert-byte" and self._insert is None and fs.hit(lf):
                self._insert = (lf, int(lf.rng.integers(0, 256)))     # sent in the next idle slot
            if byte != before:
                fs.fired(lf, t, byte=before, sent=byte)
        return byte

    def stats(self) -> dict:
        return {**self.board.stats(), "faults": self.faults.counts()}

    def write_files(self, out: Path) -> None:
        pass


def run_sonar(host: SonarHost, tick: Channel, frames: Channel, progress=NoProgress()) -> None:
    """Answer each TICK: run the quantum, FRAMES to the controller first (it may be waiting for
    them), then DONE with the next event time to the world, until the world says STOP."""
    for t0, t1, _ in ticks(tick, progress):
        progress.at(t0, "running")
        host.run(t0, t1)
        done = host.done()
        frames.send(m.sonar_frames(t1, done))
        tick.send(m.DONE + done[:m.NEXT.size])
        progress.at(t1)


class SonarLine:
    """The board's end of the sonar line pty and of its monitor pty (INTERFACES §5)."""

    def __init__(self, line_fd: int, line_slave_fd: int, mon_fd: int, mon_slave_fd: int):
        self.line_fd, self.mon_fd, self.mon_slave_fd = line_fd, mon_fd, mon_slave_fd
        self.line_slave_fd = line_slave_fd       # held open: the line never hangs up
        os.set_blocking(mon_fd, False)
        os.set_blocking(mon_slave_fd, False)
        self.monitor_dropped = 0

    def write(self, data: bytes) -> None:
        os.write(self.line_fd, data)
        try:
            os.write(self.mon_fd, data)
        except BlockingIOError:                  # nobody reads the monitor: discard its oldest bytes
            try:
                self.monitor_dropped += len(os.read(self.mon_slave_fd, 4096))
            except BlockingIOError:
                pass
            try:
                os.write(self.mon_fd, data)
            except BlockingIOError:
                self.monitor_dropped += len(data)
