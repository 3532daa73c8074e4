"""The bus trace's python-can writers (imported only by a process that writes bus.<ext>).

Bus cycle <-> python-can Message (README "Attaching a python-can tool"):
  arbitration_id = I/O address (11-bit standard id), data = [value], dlc = 1,
  is_rx = True for a read (the controller receives the byte), False for a write,
  timestamp = virtual seconds since power-on, channel = 0.

Every BUSLOG reads back with `can.LogReader` at the virtual times (a test compares each format's
messages with bus.asc's):
  asc  fixed header date (2000-01-01), timestamps absolute: virtual seconds since power-on.
  blf  start time 0 (the header's date fields are zero, which python-can's reader takes as 0):
       each object's time is its virtual ns since power-on, exactly.
  log  candump -L text: virtual seconds as written; the channel reads back as "can0".
  csv  python-can's CSV has no direction and no channel column: every message reads back as
       is_rx=True, channel None (one line on stderr says so when the run starts).

python-can's own ASC writer (`python -m can.logconvert bus.blf x.asc`, `can.logger -f x.asc`) and
BLF writer rebase time to the first message (ASC: header date 1970-01-01 00:00:02, first message
at 0.000000); its .log and .trc writers keep the times. `python -m wire.buslog IN OUT` converts
between the four formats with the writers above, keeping virtual time since power-on.

Not modelled: CAN bits, error frames, bus load (a cycle is one message, nothing more).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import can
from can.io.asc import ASCWriter
from can.io.blf import BLFWriter

from wire.ascfile import EPOCH_TEXT, TIME_EVENT, AscLines

CSV_WARNING = ("BUSLOG=csv: python-can's CSV format has no direction or channel column: every "
               "cycle reads back as a read (is_rx=True), channel None; BUSLOG=asc or blf keep both")


def cycle_message(t_ns: int, address: int, value: int, is_read: bool) -> can.Message:
    return can.Message(timestamp=t_ns / 1e9, arbitration_id=address, is_extended_id=False,
                       data=bytes((value,)), is_rx=is_read, channel=0)


class VirtualTimeASCWriter(AscLines, ASCWriter):
    """python-can's ASC writer with a fixed header date and absolute virtual timestamps; its
    cycle lines are `AscLines`' (wire/ascfile.py, whose `AscFile` writes the same file without
    python-can for a run's bus.asc)."""

    def _format_header_datetime(self, dt) -> str:
        return EPOCH_TEXT

    def __init__(self, file, channel: int = 0, **kwargs):
        super().__init__(file, channel=channel, **kwargs)
        self.log_event(TIME_EVENT, timestamp=0.0)
        self._tails: dict[tuple[int, int, bool], str] = {}


class VirtualTimeBLFWriter(BLFWriter):
    """python-can's BLF writer with its start time fixed at 0 (power-on).

    Left to itself the writer takes the first message's time as the file's start and, that time
    being below its Unix-time threshold, writes a zero start date: the reader then puts every
    message `first time` early (2.0 s, when the program's first cycle comes). With the start at 0
    each object holds its virtual ns since power-on; the half ns added here makes the writer's
    truncating `int(t * 1e9)` land on the cycle's own ns.
    """

    def __init__(self, file, **kwargs):
        super().__init__(file, channel=1, **kwargs)
        self.start_timestamp = 0.0

    def log_cycles(self, cycles) -> None:
        put = self.on_message_received
        for t, a, v, r in cycles:
            put(can.Message(timestamp=(t + 0.5) / 1e9, arbitration_id=a, is_extended_id=False,
                            data=bytes((v,)), is_rx=r, channel=0))


def open_bus_writer(path: Path):
    """A python-can writer for the run's bus trace, chosen by the file's extension."""
    if path.suffix == ".asc":
        return VirtualTimeASCWriter(str(path))
    if path.suffix == ".blf":
        return VirtualTimeBLFWriter(str(path))
    if path.suffix == ".csv":
        print(f"sim: {CSV_WARNING}", file=sys.stderr, flush=True)
    return can.Logger(str(path))


def convert(src: Path, dst: Path) -> int:
    """Every message of `src` (any format python-can reads) into `dst` at the same times."""
    writer = open_bus_writer(dst)
    n = 0
    for msg in can.LogReader(str(src)):
        t = round(msg.timestamp * 1e9)
        cycle = (t, msg.arbitration_id, msg.data[0] if msg.data else 0, msg.is_rx)
        if hasattr(writer, "log_cycles"):
            writer.log_cycles([cycle])
        else:
            writer.on_message_received(cycle_message(*cycle))
        n += 1
    writer.stop()
    return n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m wire.buslog",
                                 description="Convert a bus trace (asc, blf, log, csv) keeping "
                                             "virtual time since power-on.")
    ap.add_argument("src", type=Path)
    ap.add_argument("dst", type=Path)
    args = ap.parse_args(argv)
    if args.dst.suffix not in (".asc", ".blf", ".log", ".csv"):
        print(f"buslog: {args.dst}: the extension must be .asc, .blf, .log or .csv", file=sys.stderr)
        return 2
    try:
        n = convert(args.src, args.dst)
    except (OSError, ValueError) as exc:
        print(f"buslog: {exc}", file=sys.stderr)
        return 2
    print(f"buslog: {n} messages {args.src} -> {args.dst}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
