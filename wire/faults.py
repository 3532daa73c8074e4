"""Fault files (INTERFACES §4) and the faults each host injects where their physics is (DESIGN §4).

A fault file is TOML with `[[fault]]` tables. `load_faults(path)` validates it once and raises
ConfigError with one line naming the file, the fault and the key: a file that is not UTF-8 or not
TOML, a `fault` that is not an array of tables, a wrong type, a number that is not finite or beyond
TIME_MAX_S (1e6: `start`, `duration`, any number), an integer beyond 0..255, as well as the
per-kind ranges below. Each host builds a `FaultSet`
from the same list and asks it for the faults of the wires it owns; a fault acts only inside its
window [start, start + duration) and draws from its own generator, seeded from SEED and its id,
so a run is reproducible and one fault's draws never shift another's.

Every time a fault acts it is counted, and the first LOG_LIMIT times are events
(`{"kind": "fault", "id", "wire", "what"}` plus evidence: the byte before/after, the address ...).
The summary lists every fault of the file with `fired`, `count` and `first_t`: a fault that
never fired proves nothing, and says so.

Kinds by wire (rate is per the unit named; kinds without a rate act on every unit in the window):
  sonar-serial   bit-flip (per data bit), burst (per byte: `length` consecutive bits flipped),
                 drop-byte, insert-byte (per byte: a random byte in the next idle byte slot)
                 -- on the board's transmitted frames, before the pty, so every client sees them;
                 break (the line held at space for the window), baud-drift (each frame's bits
                 `percent` longer, frame starts on the firmware's schedule) -- line faults, where
                 the controller's 16550 samples bits, so they show in its LSR
  isa-bus        stuck-bit (data line `bit` held at `value`, reads and writes), drop-cycle (per
                 cycle: the cycle never reaches a board; a read sees the floating bus), glitch
                 (per cycle: one random data bit inverted)
  sonar-echo     no-echo (per reading: that module hears nothing this ping), ghost (per reading:
                 an extra early echo at `range_m`, default uniform 0.15..1.5 m), crosstalk (per
                 reading: the module also hears the first echo of another transducer of its group)
  adc-data       stuck-bit (ADC0808 output line D`bit` as the bus sees it, held at `value`),
                 glitch (per read: one random bit of the byte read inverted)
  encoder-left/right  slip (per encoder millisecond: the wheel's count does not advance)
  motor-left/right    stall (the motor gets no drive: its PWM reaches it as 0)
  ppi1-porta/b/c, ppi2-portc  stuck-bit (the net of port bit `bit` held at `value`: a short, or a
                 cut strobe held high by its input's pull-up; the chip and the PPI both see it)
  board-sonar/locomotion/light  unplug (the board is gone: its bus range floats, its line is quiet)
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from wire.config import ConfigError, read_toml
from wire.sched import S

if TYPE_CHECKING:
    import numpy as np

LOG_LIMIT = 200                  # events per fault; the count goes on
TIME_MAX_S = 1e6                 # `start`, `duration` (and any number): UNTIL's bound, virtual seconds

RATED = {"bit-flip", "burst", "drop-byte", "insert-byte", "drop-cycle", "glitch", "no-echo",
         "ghost", "crosstalk", "slip"}
KINDS = {
    "sonar-serial": {"bit-flip", "burst", "drop-byte", "insert-byte", "break", "baud-drift"},
    "isa-bus": {"stuck-bit", "drop-cycle", "glitch"},
    "ppi1-porta": {"stuck-bit"}, "ppi1-portb": {"stuck-bit"}, "ppi1-portc": {"stuck-bit"},
    "ppi2-portc": {"stuck-bit"},
    "sonar-echo": {"no-echo", "ghost", "crosstalk"},
    "adc-data": {"stuck-bit", "glitch"},
    "encoder-left": {"slip"}, "encoder-right": {"slip"},
    "motor-left": {"stall"}, "motor-right": {"stall"},
    "board-sonar": {"unplug"}, "board-locomotion": {"unplug"}, "board-light": {"unplug"},
}
KEYS = {"id", "wire", "kind", "rate", "start", "duration", "bit", "value", "length", "range_m",
        "percent"}


@dataclass
class Fault:
    id: str
    wire: str
    kind: str
    rate: float = 1.0
    start: float = 0.0
    duration: float | None = None
    bit: int | None = None
    value: int | None = None
    length: int = 4
    range_m: float | None = None
    percent: float | None = None
    start_ns: int = field(init=False)
    end_ns: int | None = field(init=False)

    def __post_init__(self):
        self.start_ns = int(round(self.start * S))
        self.end_ns = None if self.duration is None else int(round((self.start + self.duration) * S))

    def active(self, t_ns: int) -> bool:
        return t_ns >= self.start_ns and (self.end_ns is None or t_ns < self.end_ns)


def _check(where: str, f) -> Fault:
    if not isinstance(f, dict):
        raise ConfigError(f"{where}: must be a table ([[fault]]), got {_shown(f)}")
    unknown = set(f) - KEYS
    if unknown:
        raise ConfigError(f"{where}: unknown key {_shown(sorted(unknown)[0])} (one of {', '.join(sorted(KEYS))})")
    for key in ("id", "wire", "kind"):
        if not isinstance(f.get(key), str) or not f[key]:
            raise ConfigError(f"{where}: `{key}` is required (a string)")
    wire, kind = f["wire"], f["kind"]
    if wire not in KINDS:
        raise ConfigError(f"{where}: unknown wire {_shown(wire)} (one of {', '.join(sorted(KINDS))})")
    if kind not in KINDS[wire]:
        raise ConfigError(f"{where}: kind {_shown(kind)} does not act on {wire} (one of {', '.join(sorted(KINDS[wire]))})")
    for key in ("rate", "start", "duration", "range_m", "percent"):
        if key in f and (isinstance(f[key], bool) or not isinstance(f[key], (int, float))):
            raise ConfigError(f"{where}: `{key}` must be a number, got {_shown(f[key])}")
        if key in f and not (abs(f[key]) <= TIME_MAX_S and math.isfinite(f[key])):
            raise ConfigError(f"{where}: `{key}` must be a finite number (at most {TIME_MAX_S:g}), "
                              f"got {_shown(f[key])}")
    for key in ("bit", "value", "length"):
        if key in f and (isinstance(f[key], bool) or not isinstance(f[key], int)):
            raise ConfigError(f"{where}: `{key}` must be an integer, got {_shown(f[key])}")
        if key in f and not 0 <= f[key] <= 255:
            raise ConfigError(f"{where}: `{key}` must be an integer in 0..255, got {_shown(f[key])}")
    if "rate" in f and kind not in RATED:
        raise ConfigError(f"{where}: {kind} acts on every unit of its window; it takes no `rate`")
    if kind in RATED and not 0.0 < f.get("rate", 1.0) <= 1.0:
        raise ConfigError(f"{where}: `rate` must be in (0, 1], got {f['rate']!r}")
    if f.get("start", 0.0) < 0 or f.get("duration", 1.0) <= 0:
        raise ConfigError(f"{where}: `start` must be >= 0 and `duration` > 0 (virtual seconds)")
    if kind == "stuck-bit":
        if f.get("bit") not in range(8) or f.get("value") not in (0, 1):
            raise ConfigError(f"{where}: stuck-bit needs `bit` 0..7 and `value` 0 or 1")
    if kind == "burst" and not 1 <= f.get("length", 4) <= 8:
        raise ConfigError(f"{where}: burst `length` must be 1..8 bits")
    if kind == "baud-drift" and not (f.get("percent") and -20 <= f["percent"] <= 20):
        raise ConfigError(f"{where}: baud-drift needs `percent`, the transmitter's bit-clock error, -20..20 (not 0)")
    if kind == "break" and "duration" not in f:
        raise ConfigError(f"{where}: a break needs a `duration` (virtual seconds the line is held at space)")
    if "range_m" in f and not 0.0 < f["range_m"] <= 10.7:
        raise ConfigError(f"{where}: ghost `range_m` must be in (0, 10.7]")
    return Fault(**f)


EXAMPLES = Path(__file__).with_name("fault_examples")     # shipped fault files, by name


def examples() -> list[str]:
    return sorted(p.stem for p in EXAMPLES.glob("*.toml"))


def fault_path(name_or_path: str | Path) -> Path:
    """A fault file's path: the file itself, or a shipped example by name (FAULTS=noisy-line)."""
    p = Path(name_or_path)
    if _is_file(p):
        return p
    shipped = EXAMPLES / f"{name_or_path}.toml"
    if _is_file(shipped):
        return shipped
    raise ConfigError(f"FAULTS={_shown(str(name_or_path))}: no such file, nor a shipped example "
                      f"({', '.join(examples())})")


def load_faults(path: str | Path) -> list[Fault]:
    p = fault_path(path)
    doc = read_toml(p)
    extra = set(doc) - {"fault"}
    if extra:
        raise ConfigError(f"{p}: unknown table {sorted(extra)[0]!r} (a fault file has [[fault]] tables)")
    tables = doc.get("fault", [])
    if not isinstance(tables, list) or not tables:
        raise ConfigError(f"{p}: no [[fault]] tables")
    faults, seen = [], set()
    for i, f in enumerate(tables):
        fault = _check(f"{p}: fault[{i}]", f)
        if fault.id in seen:
            raise ConfigError(f"{p}: fault[{i}]: id {fault.id!r} used twice")
        seen.add(fault.id)
        faults.append(fault)
    return faults


def _is_file(p: Path) -> bool:
    try:
        return p.is_file()
    except (OSError, ValueError):        # a name too long, or holding a NUL
        return False


def _shown(v) -> str:
    r = repr(v)
    return r if len(r) <= 60 else r[:60] + "..."


@dataclass
class _Live:
    fault: Fault
    rng: np.random.Generator
    count: int = 0
    first_t: float | None = None


@dataclass
class FaultSet:
    """The faults one host injects: `on(wire)` gives the live faults of a wire, `fired` records."""

    faults: list[Fault]
    seed: int
    events: object                       # an EventSink
    live: dict[str, list[_Live]] = field(default_factory=dict)

    def __post_init__(self):
        for f in self.faults:
            self._arm(f)

    def _arm(self, f: Fault) -> None:
        import numpy as np                 # only a run with faults pays numpy's import
        rng = np.random.default_rng([self.seed, zlib.crc32(f.id.encode())])
        self.live.setdefault(f.wire, []).append(_Live(f, rng))

    def add(self, f: Fault) -> None:
        """A fault injected live: armed as if it had been in the file (same generator)."""
        self.faults.append(f)
        self._arm(f)

    @classmethod
    def from_config(cls, cfg, events) -> "FaultSet":
        return cls(load_faults(cfg.faults) if cfg.faults else [], cfg.seed, events)

    def wires(self, *wires: str) -> bool:
        """Does this run have a fault on any of these wires?"""
        return any(w in self.live for w in wires)

    def on(self, wire: str, t_ns: int) -> list[_Live]:
        return [lf for lf in self.live.get(wire, ()) if lf.fault.active(t_ns)]

    def hit(self, lf: _Live) -> bool:
        """One unit (bit, byte, cycle, reading) under a rated fault: does it act on this one?"""
        return lf.fault.kind not in RATED or lf.rng.random() < lf.fault.rate

    def fired(self, lf: _Live, t_ns: int, **evidence) -> None:
        lf.count += 1
        if lf.first_t is None:
            lf.first_t = round(t_ns / S, 6)
        if lf.count <= LOG_LIMIT:
            f = lf.fault
            self.events({"kind": "fault", "id": f.id, "wire": f.wire, "what": f.kind, **evidence})

    def counts(self) -> dict[str, dict]:
        """{id: {"count", "first_t"}} of the faults that fired in this host (for the summary,
        which lists every fault of the file, so each host need not name those it never injects)."""
        return {lf.fault.id: {"count": lf.count, "first_t": lf.first_t}
                for lfs in self.live.values() for lf in lfs if lf.count}


def data_faults(fs: FaultSet, wire: str, value: int, t_ns: int, **evidence) -> int:
    """`stuck-bit` and `glitch` on a byte-wide set of data lines (the ISA bus, the ADC outputs)."""
    for lf in fs.on(wire, t_ns):
        f, before = lf.fault, value
        if f.kind == "stuck-bit":
            value = (value & ~(1 << f.bit)) | (f.value << f.bit)
        elif f.kind == "glitch" and fs.hit(lf):
            value ^= 1 << int(lf.rng.integers(0, 8))
        if value != before:
            fs.fired(lf, t_ns, **evidence, value=before, bus=value)
    return value


def summary_rows(faults: list[Fault], per_host: list[dict]) -> list[dict]:
    """summary.json `faults`: every fault of the file, fired or not, counts merged over hosts."""
    rows = []
    for f in faults:
        seen = [h[f.id] for h in per_host if f.id in h]
        count = sum(s["count"] for s in seen)
        firsts = [s["first_t"] for s in seen if s["first_t"] is not None]
        rows.append({"id": f.id, "wire": f.wire, "kind": f.kind, "fired": count > 0,
                     "count": count, "first_t": min(firsts) if firsts else None})
    return rows
