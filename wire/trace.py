"""Run traces: the ISA bus trace (python-can writers in wire/buslog.py), the sonar line log, digests.

python-can is imported only when a bus trace file or a monitor is wanted (start-up of a process
with TRACE=0, and of the launcher, which only hashes the files).
"""
from __future__ import annotations

import hashlib
from pathlib import Path


def __getattr__(name: str):
    if name in ("VirtualTimeASCWriter", "cycle_message", "open_bus_writer", "EPOCH_TEXT"):
        from wire import buslog
        return getattr(buslog, name)
    raise AttributeError(f"module 'wire.trace' has no attribute {name!r}")


class BusTrace:
    """Buffers cycles (cheap tuples on the hot path) and writes them as python-can messages."""

    def __init__(self, path: Path | None):
        if path:
            from wire.buslog import open_bus_writer
        self.writer = open_bus_writer(path) if path else None
        self.pending: list[tuple[int, int, int, bool]] = []
        self.listeners: list = []      # callables taking the quantum's cycle tuples (live monitors)

    def cycle(self, t_ns: int, address: int, value: int, is_read: bool) -> None:
        if self.writer is not None or self.listeners:
            self.pending.append((t_ns, address, value, is_read))

    def writes(self, cycles: list[tuple[int, int, int]]) -> None:
        """`cycle(t, address, value, False)` for each (address, value, t) of a burst."""
        if self.writer is not None or self.listeners:
            self.pending.extend([(t, address, value, False) for address, value, t in cycles])

    def flush(self) -> None:
        if not self.pending:
            return
        for listener in self.listeners:
            listener(self.pending)
        if hasattr(self.writer, "log_cycles"):          # VirtualTimeASCWriter: no Message per cycle
            self.writer.log_cycles(self.pending)
        elif self.writer is not None:
            from wire.buslog import cycle_message
            for c in self.pending:
                self.writer.on_message_received(cycle_message(*c))
        self.pending = []

    def close(self) -> None:
        if self.writer is not None:
            self.flush()
            self.writer.stop()
            self.writer = None


def serial_line(t_ns: int, byte: int, note: str = "") -> str:
    ch = chr(byte) if 32 <= byte < 127 else "."
    return f"{t_ns / 1e9:.9f} {byte:02X} {ch}{(' ' + note) if note else ''}\n"


def digest(path: Path) -> str | None:
    if not path.exists():
        return None
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 16), b""):
            h.update(block)
    return h.hexdigest()
