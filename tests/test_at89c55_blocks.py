"""Straight-line blocks (blocks.py) against one-by-one dispatch: random runs of the instructions a
block may hold give the same RAM and SFRs both ways."""
from __future__ import annotations

import random

from emulators.chips.mcs51.blocks import _pure
from emulators.chips.mcs51.isa import LENGTH
from tests.at89c55_util import core


def random_block(rng: random.Random, n: int) -> bytes:
    out = bytearray()
    while len(out) < 3 * n:
        op = rng.randrange(256)
        ins = bytes([op]) + bytes(rng.choice([rng.randrange(0x20, 0x80), rng.choice([0xE0, 0xF0, 0x82, 0x83]),
                                             rng.randrange(256)]) for _ in range(LENGTH[op] - 1))
        if op in (0xC0, 0xD0) or op & 0x0F in (6, 7) and op not in (0xE6, 0xE7, 0xF6, 0xF7):
            continue                    # PUSH/POP and @Ri writes: pointers anywhere; keep them simple
        padded = ins + bytes(3)
        if _pure(list(padded), 0, op):
            out += ins
    return bytes(out)


def test_blocks_give_the_state_one_by_one_dispatch_gives():
    rng = random.Random(16)
    for trial in range(60):
        # R0/R1 point into 30H..7FH so @Ri stays in plain RAM; then a random block; then SJMP $
        setup = bytes([0x78, rng.randrange(0x30, 0x80), 0x79, rng.randrange(0x30, 0x80),
                       0x74, rng.randrange(256), 0xC3 if rng.random() < 0.5 else 0xD3])
        prog = setup + random_block(rng, 40) + bytes([0x80, 0xFE])
        fast, slow = core(prog), core(prog, blocks=False)
        for c in (fast, slow):
            c.ram[0x20:0x80] = [rng.randrange(256) for _ in range(0x60)] if c is fast else fast.ram[0x20:0x80]
        slow.ram[:] = fast.ram
        end = len(prog) - 2
        for c in (fast, slow):
            assert c.run(2000) == "limit" and c.pc == end, (trial, hex(c.pc), c.halted)
        assert fast.ram == slow.ram and fast.rd(0xD0) == slow.rd(0xD0), trial
        assert fast.sfr == slow.sfr and fast.cycles == slow.cycles, trial
