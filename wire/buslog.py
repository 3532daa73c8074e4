"""The bus trace's python-can writers (imported only by a process that writes bus.<ext>).

Bus cycle <-> python-can Message (README "Attaching a python-can tool"):
  arbitration_id = I/O address (11-bit standard id), data = [value], dlc = 1,
  is_rx = True for a read (the controller receives the byte), False for a write,
  timestamp = virtual seconds since power-on, channel = 0.
"""
from __future__ import annotations

from pathlib import Path

import can
from can.io.asc import ASCWriter

EPOCH_TEXT = "Sat Jan 01 00:00:00.000 2000"   # fixed header date: traces must not carry wall time


def cycle_message(t_ns: int, address: int, value: int, is_read: bool) -> can.Message:
    return can.Message(timestamp=t_ns / 1e9, arbitration_id=address, is_extended_id=False,
                       data=bytes((value,)), is_rx=is_read, channel=0)


class VirtualTimeASCWriter(ASCWriter):
    """python-can's ASC writer with a fixed header date and absolute virtual timestamps.

    `log_cycles` writes the same line python-can's `on_message_received` would for a one-byte
    standard frame on channel 0 (a test holds the two side by side), without building a
    `can.Message` per cycle: the bus runs thousands of cycles per virtual second.
    """

    def _format_header_datetime(self, dt) -> str:
        return EPOCH_TEXT

    def __init__(self, file, channel: int = 0, **kwargs):
        super().__init__(file, channel=channel, **kwargs)
        self.log_event("timestamps: virtual seconds since power-on", timestamp=0.0)
        # Everything after the timestamp depends on (address, value, direction) alone, and a run
        # uses a few hundred of them: each is formatted once. (~2x cheaper per line.)
        self._tails: dict[tuple[int, int, bool], str] = {}

    def log_cycles(self, cycles) -> None:
        tail = self._tails.get
        self.file.write("".join(["% 9.6f%s" % (t / 1e9, tail((a, v, r)) or self._tail(a, v, r))
                                 for t, a, v, r in cycles]))

    def _tail(self, address: int, value: int, is_read: bool) -> str:
        text = f" 1  {address:<15X} {'Rx' if is_read else 'Tx':<4} d 1 {value:02X}\n"
        self._tails[(address, value, is_read)] = text
        return text


def open_bus_writer(path: Path):
    """A python-can writer for the run's bus trace, chosen by the file's extension."""
    if path.suffix == ".asc":
        return VirtualTimeASCWriter(str(path))
    return can.Logger(str(path))


