"""Helpers for the AT89C55 tests: a core with a program at 0, stepping, register access."""
from __future__ import annotations

from emulators.chips.mcs51 import AT89C55
from emulators.chips.mcs51.sfr import ACC, B, PSW

CY, AC, OV, P = 0x80, 0x40, 0x04, 0x01


def core(program: bytes | dict, **kw) -> AT89C55:
    return AT89C55(program, skip_polling=kw.pop("skip_polling", False), **kw)


def steps(cpu: AT89C55, n: int) -> int:
    """Execute n instructions; the machine cycles they took."""
    return sum(cpu.step() for _ in range(n))


def a(cpu) -> int:
    return cpu.sfr[ACC]


def b(cpu) -> int:
    return cpu.sfr[B]


def psw(cpu) -> int:
    return cpu.rd(PSW)


def flags(cpu) -> dict:
    p = psw(cpu)
    return {"CY": int(bool(p & CY)), "AC": int(bool(p & AC)), "OV": int(bool(p & OV))}


def r(cpu, n: int) -> int:
    return cpu.ram[cpu.rb + n]
