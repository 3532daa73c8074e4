"""bus.asc without python-can: the bytes `wire.buslog.VirtualTimeASCWriter` (python-can's ASC
writer with a fixed date and virtual time) writes for a run's bus cycles.

The controller writes bus.asc as it commits each quantum; importing python-can for it cost the
controller's process ~0.1 CPU s at every start, for a writer whose lines it formats itself
(`AscLines`). tests/test_wire.py holds `AscFile` to python-can's writer, byte for byte.
"""
from __future__ import annotations

from pathlib import Path

EPOCH_TEXT = "Sat Jan 01 00:00:00.000 2000"   # fixed header date: traces must not carry wall time
TIME_EVENT = "timestamps: virtual seconds since power-on"


class AscLines:
    """The cycle lines: what python-can's `on_message_received` writes for a one-byte standard
    frame on channel 0 (a test holds the two side by side), without a `can.Message` per cycle."""

    def log_cycles(self, cycles) -> None:
        tail = self._tails.get
        self.file.write("".join(["% 9.6f%s" % (t / 1e9, tail((a, v, r)) or self._tail(a, v, r))
                                 for t, a, v, r in cycles]))

    def _tail(self, address: int, value: int, is_read: bool) -> str:
        # everything after the timestamp depends on (address, value, direction) alone, and a
        # run uses a few hundred of them: each is formatted once (~2x cheaper per line)
        text = f" 1  {address:<15X} {'Rx' if is_read else 'Tx':<4} d 1 {value:02X}\n"
        self._tails[(address, value, is_read)] = text
        return text


class AscFile(AscLines):
    """bus.asc: python-can's header with the fixed date, the time-base event, the cycles, and
    `End TriggerBlock` at `stop`."""

    def __init__(self, path: Path | str):
        self.file = open(path, "w")           # as python-can's text writers open it
        self.file.write(f"date {EPOCH_TEXT}\nbase hex  timestamps absolute\ninternal events logged\n"
                        f"Begin Triggerblock {EPOCH_TEXT}\n 0.000000 Start of measurement\n"
                        f" 0.000000 {TIME_EVENT}\n")
        self._tails: dict[tuple[int, int, bool], str] = {}

    def stop(self) -> None:
        if not self.file.closed:
            self.file.write("End TriggerBlock\n")
            self.file.close()
