"""Atmel AT89C55: an MCS-51 (8052-class) microcontroller, 20 KB flash, 256 bytes RAM.

One chip, organised after the MCS-51 family user's manual and the AT89C55 datasheet:
  sfr.py      the SFR map, bits and reset values
  isa.py      the opcode table (bytes, machine cycles) and one handler per opcode
  timers.py   timer/counters 0 and 1, modes 0-3, evaluated lazily
  uart.py     the serial port's mode-1 transmitter, baud from timer 1 and SMOD
  core.py     memories, ports (latch/pin), interrupts, the run loop
  polling.py  skipping polling loops with exact cycle accounting
  ihex.py     Intel HEX images
  at89c55.c   the same core in C (the run loop, timers, serial port, pure-poll skip), and
  compiled.py its build (into build/mcs51/) and wrapper with core.py's interface; core.py stays
              the reference (tests/test_at89c55_compiled.py holds the two equal)
"""
from emulators.chips.mcs51.core import FAULT, FLASH_BYTES, IDLE, LIMIT, NEVER, OUTPUT, AT89C55
from emulators.chips.mcs51.ihex import HexError, load_hex, parse_hex

__all__ = ["AT89C55", "FAULT", "FLASH_BYTES", "HexError", "IDLE", "LIMIT", "NEVER", "OUTPUT",
           "load_hex", "parse_hex"]
