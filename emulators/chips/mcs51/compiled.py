"""The AT89C55 core compiled: at89c55.c (the same semantics as core.py, in C) behind core.py's
interface, for speed. The Python core stays the reference (tests/test_at89c55_compiled.py runs
both and compares them exactly).

Built on first use with the C compiler ($CC, else gcc) into build/mcs51/, one shared library per
version of the source and flags (their hash in the name) beside a cffi module generated from the
source's CDEF part (cffi's out-of-line ABI mode: no Python headers needed, and loading parses no
C, ~1 ms). `available()` says why not, when it cannot be: no compiler, no cffi, a failed
build; `make_core` then gives the Python core and one line on stderr says so.

`MCS51_CORE=python` picks the Python core (for comparing, debugging); `compiled` insists on the
compiled one (an error if it cannot be built); unset: compiled when it can be.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import importlib.util
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

from emulators.chips.mcs51 import isa
from emulators.chips.mcs51.core import FAULT, FLASH_BYTES, IDLE, LIMIT, OUTPUT, AT89C55
from emulators.chips.mcs51.sfr import ACC, P0, PSW, SP

SOURCE = Path(__file__).with_name("at89c55.c")
BUILD = Path(__file__).resolve().parents[3] / "build" / "mcs51"
CFLAGS = ("-O2", "-shared", "-fPIC", "-std=gnu11")
CHOICES = ("python", "compiled")
R_LIMIT, R_OUTPUT, R_IDLE, R_FAULT, R_EVENT, R_CHUNK = range(6)
VERDICT = {R_LIMIT: LIMIT, R_OUTPUT: OUTPUT, R_IDLE: IDLE, R_FAULT: FAULT}
HALTS = {1: "unprogrammed-memory", 2: "undefined-opcode"}
TCON, SCON = 0x88, 0x98
_loaded: tuple | None = None
_why_not: str | None = None
_warned = False


class CoreUnavailable(Exception):
    pass


def _cdef(text: str) -> str:
    return text.split("/* CDEF-BEGIN */", 1)[1].split("/* CDEF-END */", 1)[0]


def _build(text: str) -> tuple[Path, Path]:
    """The shared library of this source and its cffi module (the struct and functions declared,
    so that loading needs no C parsing), built if not there yet (two processes: in turn)."""
    digest = hashlib.sha1(" ".join(CFLAGS).encode() + text.encode()).hexdigest()[:12]
    lib, mod = BUILD / f"at89c55-{digest}.so", BUILD / f"at89c55_{digest}_ffi.py"
    if lib.exists() and mod.exists():
        return lib, mod
    cc = os.environ.get("CC") or "gcc"
    if shutil.which(cc) is None:
        raise CoreUnavailable(f"no C compiler ({cc} not found: apt-get install gcc)")
    try:
        BUILD.mkdir(parents=True, exist_ok=True)
        with open(BUILD / ".lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not lib.exists():
                _compile(cc, lib)
            if not mod.exists():
                _emit(text, mod)
    except OSError as exc:
        raise CoreUnavailable(f"cannot build in {BUILD}: {exc.strerror or exc}") from None
    return lib, mod


def _compile(cc: str, lib: Path) -> None:
    tmp = lib.with_suffix(f".{os.getpid()}.tmp")
    done = subprocess.run([cc, *CFLAGS, "-o", str(tmp), str(SOURCE)], capture_output=True, text=True)
    if done.returncode != 0:
        tmp.unlink(missing_ok=True)
        first = (done.stderr.strip().splitlines() or ["?"])[0]
        raise CoreUnavailable(f"{SOURCE.name} does not compile with {cc}: {first}")
    os.replace(tmp, lib)


def _emit(text: str, mod: Path) -> None:
    """cffi's out-of-line ABI module for the CDEF part of the source."""
    from cffi import FFI
    builder = FFI()
    builder.cdef(_cdef(text))
    builder.set_source("_at89c55_ffi", None)
    tmp = mod.with_suffix(f".{os.getpid()}.tmp")
    with contextlib.redirect_stdout(io.StringIO()):      # cffi says "generating ..."
        builder.emit_python_code(str(tmp))
    os.replace(tmp, mod)


def _load() -> tuple:
    global _loaded, _why_not
    if _loaded is not None:
        return _loaded
    if _why_not is not None:
        raise CoreUnavailable(_why_not)
    try:
        try:
            import _cffi_backend  # noqa: F401  (cffi's C part: what the built module needs)
        except ImportError:
            raise CoreUnavailable("cffi is not installed (pip install cffi)") from None
        lib_path, mod_path = _build(SOURCE.read_text())
        try:
            spec = importlib.util.spec_from_file_location("_at89c55_ffi", mod_path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            ffi = module.ffi
            lib = ffi.dlopen(str(lib_path))
        except (OSError, ImportError, AttributeError) as exc:
            raise CoreUnavailable(f"cannot load the built core: {exc}") from None
    except CoreUnavailable as e:
        _why_not = str(e)
        raise
    _loaded = (ffi, lib)
    return _loaded


def available() -> str | None:
    """None if the compiled core can be used, else why not (one line)."""
    try:
        _load()
    except CoreUnavailable as e:
        return str(e)
    return None


def choice() -> str | None:
    """MCS51_CORE from the environment: "python", "compiled" or None (the best available)."""
    value = os.environ.get("MCS51_CORE", "").strip()
    if value and value not in CHOICES:
        raise ValueError(f"MCS51_CORE={value!r}: must be python or compiled")
    return value or None


def make_core(image, *, core: str | None = None, protocol=None, skip_polling: bool = True):
    """The AT89C55 to run `image` on: compiled unless `core` (or MCS51_CORE) says python, or it
    cannot be built (then one line on stderr); skip_polling=False: the Python core stepping."""
    global _warned
    want = core or choice()
    if want not in (None, *CHOICES):
        raise ValueError(f"core={want!r}: must be python or compiled")
    if want == "python" or not skip_polling:
        return AT89C55(image, protocol=protocol, skip_polling=skip_polling, blocks=skip_polling)
    why = available()
    if why is None:
        return CompiledAT89C55(image, protocol=protocol)
    if want == "compiled":
        raise CoreUnavailable(f"MCS51_CORE=compiled: {why}")
    if not _warned:
        _warned = True
        sys.stderr.write(f"AT89C55: the compiled core is not available ({why}); running the Python core\n")
    return AT89C55(image, protocol=protocol)


class _Counts:
    def __init__(self, counts: dict):
        self.counts = counts


class CompiledAT89C55:
    """core.AT89C55's interface (run, step, set_pin, reset, snapshot, outputs, on_tx, halted, pc,
    cycles, ram, sfr, skipper.counts) on the C core."""

    xram = None

    def __init__(self, image, *, protocol=None):
        self._ffi, self._lib = _load()
        self.protocol = protocol or (lambda what, **detail: None)
        self._s = s = self._ffi.new("mcs51_t *")
        for i, c in enumerate(isa.CYCLES):
            s.cyc[i] = c
        code, programmed = bytearray(b"\xff" * len(s.code)), bytearray(len(s.code))
        items = enumerate(image) if isinstance(image, (bytes, bytearray)) else image.items()
        for addr, value in items:
            if not 0 <= addr < FLASH_BYTES:
                raise ValueError(f"address 0x{addr:04X} is outside the AT89C55's {FLASH_BYTES // 1024} KB flash")
            code[addr] = value & 0xFF
            programmed[addr] = 1
        self._ffi.memmove(s.code, code, len(code))
        self._ffi.memmove(s.programmed, programmed, len(programmed))
        for port in range(4):
            s.external[port] = 0xFF                  # pins as outside drivers leave them
        self.on_tx = None
        self.ram = s.ram                             # cdata arrays: index, assign, slice
        self.sfr = s.sfr
        self.external = s.external
        self.reset()

    # ---- state -------------------------------------------------------------------------------
    def reset(self) -> None:
        self._lib.mcs51_reset(self._s)
        self.outputs: list[tuple[int, int, int]] = []
        self.halted: tuple[str, int] | None = None

    @property
    def skipper(self):
        """The pure polls worked out (polling.py's counts; no probes: the C watches instead)."""
        return _Counts({"skips": self._s.skips, "skipped_cycles": self._s.skipped_cycles, "probes": 0})

    pc = property(lambda self: self._s.pc, lambda self, v: setattr(self._s, "pc", v))
    cycles = property(lambda self: self._s.cycles, lambda self, v: setattr(self._s, "cycles", v))
    rb = property(lambda self: self._s.rb)

    def sync(self) -> None:
        self._lib.mcs51_sync(self._s)

    def rd(self, a: int) -> int:
        value = self._lib.mcs51_rd(self._s, a)
        self._drain()
        return value

    def pin(self, port: int, bit: int) -> int:
        return (self._s.sfr[P0 + 0x10 * port] & self._s.external[port]) >> bit & 1

    def timer_state(self) -> dict:
        s = self._s
        return {"tl": [s.tl[0], s.tl[1]], "th": [s.th[0], s.th[1]], "synced": s.synced,
                "t1_overflows": s.t1_overflows, "ti_at": s.ti_at, "busy_until": s.busy_until,
                "frames": s.frames}

    def snapshot(self) -> dict:
        self.sync()
        s = self._s
        return {"pc": s.pc, "cycles": s.cycles, "A": s.sfr[ACC], "PSW": self.rd(PSW),
                "SP": s.sfr[SP], "R": [s.ram[s.rb + n] for n in range(8)],
                "TL0": s.tl[0], "TH0": s.th[0], "TL1": s.tl[1], "TH1": s.th[1],
                "TCON": s.sfr[TCON], "SCON": s.sfr[SCON],
                "ports": [s.sfr[P0 + 0x10 * p] for p in range(4)], "halted": self.halted}

    # ---- pins, running -------------------------------------------------------------------------
    def set_pin(self, port: int, bit: int, level: int) -> None:
        self._lib.mcs51_set_pin(self._s, port, bit, 1 if level else 0)

    def step(self) -> int:
        n = self._lib.mcs51_step(self._s)
        self._drain()
        return n

    def run(self, limit: int) -> str:
        """core.AT89C55.run: instructions that end before `limit`; LIMIT, OUTPUT, IDLE, FAULT."""
        s, run = self._s, self._lib.mcs51_run
        while True:
            s.stale_outputs = 1 if self.outputs else 0
            r = run(s, limit)
            if s.n_out or s.n_tx or s.n_ev or s.halted:
                self._drain()
            if r < R_EVENT:
                return VERDICT[r]

    def _drain(self) -> None:
        """Hand on what the last instructions queued: events, port outputs, frames, a halt."""
        s = self._s
        for i in range(s.n_ev):
            self._event(s.ev_code[i], s.ev_pc[i], s.ev_cycle[i], s.ev_a[i], s.ev_b[i])
        s.n_ev = 0
        for i in range(s.n_out):
            self.outputs.append((s.out_cycle[i], s.out_port[i], s.out_value[i]))
        s.n_out = 0
        for i in range(s.n_tx):
            if self.on_tx is not None:
                self.on_tx(s.tx_start[i], s.tx_byte[i], s.tx_bit[i])
        s.n_tx = 0
        if s.halted and self.halted is None:
            self.halted = (HALTS[s.halted], s.halt_pc)

    def _event(self, code: int, pc: int, cycle: int, a: int, b: int) -> None:
        report = self.protocol
        if code == 1:
            report("unimplemented-sfr-read", pc=pc, cycle=cycle, address=a)
        elif code == 2:
            report("unimplemented-sfr-write", pc=pc, cycle=cycle, address=a, value=b)
        elif code in (3, 4):
            report("movx-without-external-ram", pc=pc, cycle=cycle, address=a,
                   op="read" if code == 3 else "write", value=b)
        elif code == 5:
            report("serial-mode-not-modelled", pc=pc, cycle=cycle, scon=a, byte=b)
        elif code == 6:
            report("serial-no-baud-clock", pc=pc, cycle=cycle, byte=a, detail="timer 1 is not counting")
        elif code == 7:
            report("sbuf-written-while-sending", pc=pc, cycle=cycle, byte=a)
