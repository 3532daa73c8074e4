"""Straight-line blocks: runs of instructions that only touch registers, internal RAM, ACC, B,
DPTR, SP and the carry, executed as one generated Python function.

Such an instruction reads nothing that changes with time and writes nothing anyone outside sees,
so a run of them gives the same state whether its instructions are dispatched one by one or all at
once: the run loop executes a block in one call when the block ends before the run's limit and
before the next interrupt check (else it steps the block's instructions as usual). A block stops
before any jump, call or return, any access to another SFR (ports, timers, SCON, SBUF, PSW as a
byte: the bank select), MOVX, and the undefined or an unprogrammed opcode. Its code calls the
instructions' own handlers with their constant PCs, so semantics live in one place (isa.py).
"""
from __future__ import annotations

from emulators.chips.mcs51.isa import CYCLES, LENGTH, MNEMONIC

MAX_BLOCK = 48
# SFRs a block may touch (no side effects, no time): ACC, B, DPL, DPH, SP
PLAIN = frozenset((0xE0, 0xF0, 0x82, 0x83, 0x81))
_STOP = ("AJMP", "ACALL", "LJMP", "LCALL", "SJMP", "RET", "RETI", "JMP", "JC", "JNC", "JZ", "JNZ",
         "JB", "JNB", "JBC", "CJNE", "DJNZ", "MOVX", "(undefined)")


def _operands(mnemonic: str) -> tuple[int, int]:
    """(direct addresses, bit addresses) the instruction's operand bytes hold."""
    ops = mnemonic.split(" ", 1)[1] if " " in mnemonic else ""
    return ops.count("direct"), ops.count("bit")


def _pure(code, pc: int, op: int) -> bool:
    m = MNEMONIC[op]
    if m.split()[0] in _STOP:
        return False
    directs, bits = _operands(m)
    if directs:
        # MOV direct,direct holds two; every other one its single direct at pc + 1
        addrs = [code[pc + 1], code[pc + 2]] if directs == 2 else [code[pc + 1]]
        if any(a >= 0x80 and a not in PLAIN for a in addrs):
            return False
    if bits:
        b = code[pc + 1]
        if b >= 0x80 and (b & 0xF8) not in (0xE0, 0xF0):
            return False
    return True


def compile_block(cpu, pc: int):
    """(function, cycles, next pc) for the block starting at pc, or False if there is none
    worth one (fewer than two instructions)."""
    code, ops, H = cpu.code, cpu._ops, cpu._h
    names, lines, cycles, at = {}, [], 0, pc
    while len(lines) < MAX_BLOCK and at < 0x10000:
        op = ops[at]
        if op > 0xFF or not _pure(code, at, op):
            break
        name = f"h{len(lines)}"
        names[name] = H[op]
        lines.append(f"    {name}({at})")
        cycles += CYCLES[op]
        at += LENGTH[op]
    if len(lines) < 2:
        return False
    args = ", ".join(f"{n}={n}" for n in names)
    source = f"def block({args}):\n" + "\n".join(lines) + "\n"
    scope = dict(names)
    exec(compile(source, f"<8051 block {pc:04X}>", "exec"), scope)
    return scope["block"], cycles, at
