"""AT89C55 special function registers: addresses, bits and reset values.

MCS-51 family user's manual, "Special Function Registers" (Table 1, the SFR map) and the AT89C55
datasheet's SFR map (the 8052 set: timer 2's T2CON..TH2 added); spec/adc_uart_8051_polaroid.md §3.2.
The classes are the register description; the core uses plain-int copies (module constants) on
its hot paths.
"""
from __future__ import annotations

from enum import IntEnum, IntFlag


class Sfr(IntEnum):
    P0 = 0x80
    SP = 0x81
    DPL = 0x82
    DPH = 0x83
    PCON = 0x87
    TCON = 0x88
    TMOD = 0x89
    TL0 = 0x8A
    TL1 = 0x8B
    TH0 = 0x8C
    TH1 = 0x8D
    P1 = 0x90
    SCON = 0x98
    SBUF = 0x99
    P2 = 0xA0
    IE = 0xA8
    P3 = 0xB0
    IP = 0xB8
    T2CON = 0xC8
    T2MOD = 0xC9
    RCAP2L = 0xCA
    RCAP2H = 0xCB
    TL2 = 0xCC
    TH2 = 0xCD
    PSW = 0xD0
    ACC = 0xE0
    B = 0xF0


class Psw(IntFlag):
    P = 0x01        # parity of ACC (odd number of ones -> 1); hardware-computed, read-only
    UD = 0x02       # user-definable flag (F1 on some derivatives)
    OV = 0x04
    RS0 = 0x08
    RS1 = 0x10
    F0 = 0x20
    AC = 0x40
    CY = 0x80


class Tcon(IntFlag):
    IT0 = 0x01
    IE0 = 0x02
    IT1 = 0x04
    IE1 = 0x08
    TR0 = 0x10
    TF0 = 0x20
    TR1 = 0x40
    TF1 = 0x80


class Tmod(IntFlag):
    T0M0 = 0x01
    T0M1 = 0x02
    CT0 = 0x04
    GATE0 = 0x08
    T1M0 = 0x10
    T1M1 = 0x20
    CT1 = 0x40
    GATE1 = 0x80


class Scon(IntFlag):
    RI = 0x01
    TI = 0x02
    RB8 = 0x04
    TB8 = 0x08
    REN = 0x10
    SM2 = 0x20
    SM1 = 0x40
    SM0 = 0x80


class Ie(IntFlag):
    EX0 = 0x01
    ET0 = 0x02
    EX1 = 0x04
    ET1 = 0x08
    ES = 0x10
    ET2 = 0x20
    EA = 0x80


class Pcon(IntFlag):
    IDL = 0x01
    PD = 0x02
    GF0 = 0x04
    GF1 = 0x08
    SMOD = 0x80


# Reset values (user's manual, "Reset"): everything 0 except the ports (0xFF) and SP (0x07).
# SBUF is indeterminate after reset; 0 here. Internal RAM is not cleared by reset (random at
# power-up); the core fills it with a documented pattern (see core.AT89C55).
RESET = {Sfr.P0: 0xFF, Sfr.SP: 0x07, Sfr.P1: 0xFF, Sfr.P2: 0xFF, Sfr.P3: 0xFF}
IMPLEMENTED = frozenset(int(r) for r in Sfr)

# plain-int copies for the hot paths
ACC, B, PSW, SP, DPL, DPH = int(Sfr.ACC), int(Sfr.B), int(Sfr.PSW), int(Sfr.SP), int(Sfr.DPL), int(Sfr.DPH)
P0, P1, P2, P3 = int(Sfr.P0), int(Sfr.P1), int(Sfr.P2), int(Sfr.P3)
PORTS = (P0, P1, P2, P3)
CY, AC, OV = int(Psw.CY), int(Psw.AC), int(Psw.OV)

# interrupt sources in the hardware's polling order within one priority level:
# (name, IE enable bit, vector)
INTERRUPTS = (("IE0", int(Ie.EX0), 0x03), ("TF0", int(Ie.ET0), 0x0B), ("IE1", int(Ie.EX1), 0x13),
              ("TF1", int(Ie.ET1), 0x1B), ("RI+TI", int(Ie.ES), 0x23))

PARITY = tuple(bin(v).count("1") & 1 for v in range(256))
