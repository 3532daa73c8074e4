"""python -m wire.busdiff: two bus.asc files (written by the run's own BusTrace) aligned on
(direction, address, value); the first divergence is printed with context, exit 1; the same
cycles at other times are the same (exit 0) with the first time difference named."""
from __future__ import annotations

import subprocess
import sys

from wire.busdiff import main
from wire.trace import BusTrace

WTR = [(0x303, 0x80), (0x302, 0x3C), (0x300, 0xFD), (0x300, 0xFA), (0x302, 0x08), (0x300, 0xFE),
       (0x300, 0xFF)]                                     # Write_To_Register(LEFT, 0x3C, 8)


def trace(path, cycles):
    bt = BusTrace(path)
    for t, address, value, is_read in cycles:
        bt.cycle(t, address, value, is_read)
    bt.close()
    return str(path)


def writes(start_ns, pairs):
    return [(start_ns + i * 1000, a, v, False) for i, (a, v) in enumerate(pairs)]


def test_first_divergence_with_context(tmp_path, capsys):
    a = writes(0, WTR * 3) + [(30_000, 0x30A, 0x04, True)]
    changed = WTR * 2 + [WTR[0], WTR[1], WTR[2], WTR[3], (0x302, 0x09)] + WTR[5:]
    b = writes(0, changed) + [(30_000, 0x30A, 0x04, True)]
    assert main([trace(tmp_path / "a.asc", a), trace(tmp_path / "b.asc", b), "--context", "2"]) == 1
    out = capsys.readouterr().out
    assert "the same for the first 18 cycles" in out and "first divergence at cycle 18:" in out
    lines = out.splitlines()
    marked = [line for line in lines if line.startswith(">")]
    assert len(marked) == 1 and "ppi_portc" in marked[0]
    assert marked[0].split()[-1] == "09" and " 08 " in marked[0]
    assert any(line.split()[:1] == ["16"] for line in lines)          # context before it
    assert "first time difference" not in out


def test_same_cycles_other_times_and_a_shorter_trace(tmp_path, capsys):
    a = writes(0, WTR * 2)
    b = writes(5_000, WTR * 2)
    pa, pb = trace(tmp_path / "a.asc", a), trace(tmp_path / "b.asc", b)
    assert main([pa, pb]) == 0
    out = capsys.readouterr().out
    assert "first time difference at cycle 0: A 0.000000 s, B 0.000005 s" in out
    assert "the same 14 cycles" in out
    pc = trace(tmp_path / "c.asc", writes(0, WTR))
    assert main([pa, pc]) == 1
    assert "(B ends)" in capsys.readouterr().out
    assert main([pa, pc, "--until", "0.000007"]) == 0        # the first 7 us: the same


def test_not_a_trace_is_exit_2(tmp_path):
    bad = tmp_path / "x.asc"
    bad.write_text("hello\n")
    r = subprocess.run([sys.executable, "-m", "wire.busdiff", str(bad), str(bad)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip() == f"busdiff: {bad}: not an ASC trace (its first line is 'hello\\n')"
    r = subprocess.run([sys.executable, "-m", "wire.busdiff", str(bad), str(tmp_path / "none.asc")],
                       capture_output=True, text=True)
    assert r.returncode == 2
