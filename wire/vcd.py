"""wires.vcd: the run's pin-level waveforms (INTERFACES §2), for GTKWave or PulseView.

Each host keeps a `PinLog` of its own pins' changes (a board knows its pins; nothing crosses a
process boundary for this during the run). At the end each process leaves its log in
`.parts/<name>.pins` and the launcher (or the in-process run) merges them by time into one
VCD file with pyvcd, 1 ns resolution, a fixed date line so equal runs give equal files.

Signals (scope.name): locomotion.ppi1/ppi2 PA, PB, PC (8-bit, the port pins: an input bit reads
1, as the pull-ups hold it), locomotion.hctl_left/right ALE, CS, RW, OE, PWM (duty %), SIGN;
sonar INIT1-3, BINH1-3, ECHO1-3, TXD (after line faults); controller.com2 SIN (as the 16550 is
given it); light.adc ALE, START, EOC, OE.
"""
from __future__ import annotations

import pickle
from array import array
from pathlib import Path

VCD_DATE = "Sat Jan 01 00:00:00 2000"     # fixed: the trace is in virtual time


class PinLog:
    """One host's pin changes: `log(net, level, width=1, t=None)` records when the level moves.

    Changes are kept as (t, net id, level) triples in one array of 64-bit ints (24 bytes each):
    a map run logs about 25 000 pin changes per virtual second. In a run's process the array is
    spilled to `.parts/<name>.pins.data` every SPILL_AT ints (`spill_to`), so the process's
    memory stays flat however long the run."""

    SPILL_AT = 1 << 20                      # ints (8 MB)

    def __init__(self, clock, enabled: bool = True, prefix: str = ""):
        self.clock = clock                  # anything with .now (ns)
        self.enabled = enabled
        self.prefix = prefix                # scope of this host's nets, e.g. "locomotion."
        self.index: dict[str, int] = {}
        self.names: list[str] = []
        self.widths: list[int] = []
        self.last: list[int] = []
        self.data = array("q")
        self._spill = None                  # (path, file) once spill_to was called

    def log(self, net: str, level: int, width: int = 1, t: int | None = None) -> None:
        i = self.index.get(net)
        if i is None:
            i = self.index[net] = len(self.names)
            self.names.append(self.prefix + net)
            self.widths.append(width)
            self.last.append(-1)
        elif self.last[i] == level:
            return
        self.last[i] = level
        self.data.extend((self.clock.now if t is None else t, i, level))
        if self._spill is not None and len(self.data) >= self.SPILL_AT:
            self._spill_now()

    def spill_to(self, path: Path) -> None:
        self._spill = (Path(path), open(path, "xb"))

    def _spill_now(self) -> None:
        self.data.tofile(self._spill[1])
        self.data = array("q")

    def frame(self, net: str, t_start: int, bit_ns: int, byte: int) -> None:
        """An 8N1 UART frame on a line: start bit, D0..D7, stop bit."""
        bits = [0] + [(byte >> k) & 1 for k in range(8)] + [1]
        for k, level in enumerate(bits):
            self.log(net, level, t=t_start + k * bit_ns)

    def part(self) -> tuple[list, list, bytes]:
        if self._spill is None:
            return self.names, self.widths, self.data.tobytes()
        self._spill_now()
        self._spill[1].flush()
        return self.names, self.widths, self._spill[0].read_bytes()

    def save(self, path: Path) -> None:
        """The part for the merge: names and widths, and the changes (or where they were spilled)."""
        if self._spill is not None:
            self._spill_now()
            self._spill[1].close()
            part = (self.names, self.widths, None, self._spill[0].name)
        else:
            part = (self.names, self.widths, self.data.tobytes())
        with open(path, "wb") as fh:
            pickle.dump(part, fh)


def load(path: Path) -> tuple[list, list, bytes]:
    with open(path, "rb") as fh:
        part = pickle.load(fh)
    if len(part) == 4:                      # spilled beside the part
        names, widths, _, data_name = part
        return names, widths, (Path(path).parent / data_name).read_bytes()
    return part


PIN_HOSTS = ("sonar-board", "locomotion-board", "light-board", "controller")   # merge order


def write_vcd(path: Path, parts: list[tuple[list, list, bytes]]) -> int:
    """Merge PinLog parts, in host order, into one VCD file; returns the change count."""
    import numpy as np
    from vcd import VCDWriter
    logs = [np.frombuffer(blob, dtype=np.int64).reshape(-1, 3) for _, _, blob in parts]
    host = np.concatenate([np.full(len(log), h) for h, log in enumerate(logs)]).tolist()
    rows = np.concatenate(logs)
    order = np.argsort(rows[:, 0], kind="stable")   # equal times keep host and log order
    with open(path, "w") as fh, VCDWriter(fh, timescale="1 ns", date=VCD_DATE,
                                          version="limerick-robot wire.vcd") as w:
        variables = [[w.register_var(*_scope_var(name), "wire", size=width)
                      for name, width in zip(names, widths)] for names, widths, _ in parts]
        for k in order.tolist():
            t, i, level = rows[k].tolist()
            w.change(variables[host[k]][i], t, level)
    return len(order)


def _scope_var(name: str) -> tuple[str, str]:
    scope, _, var = name.rpartition(".")
    return scope or "top", var
