"""HP/Agilent HCTL-1100 general purpose motion control IC.

Datasheet facts used (spec/hctl1100_8255.md): pins §1, user register map §2 (R00H flag encoding
§2.1, R05H program counter §2.2, R07H status §2.3, R08H/R09H motor command §2.4-2.5), sample
timer §3, digital filter D(z) §4, operating modes §5 (Init/Idle, Align, position control,
proportional velocity, integral velocity, trapezoidal profile). The host bus cycle follows
spec/robot.md §3, which the thesis listing (App. 4 Write_To_Register / Read_Register) settles:

* the address latch is transparent while ALE is low and holds the host's AD value when ALE
  rises; a bus the host does not drive gives an undefined address;
* a write is latched on CS rising with R/W low;
* a read starts on CS falling with R/W high (the register is read then, once, with its side
  effects); the chip drives AD from its output latch while OE is low, with CS high or low, and
  keeps driving through a mode-set glitch that pulls CS, R/W and ALE low; OE rising ends it;
* strobes changed in one `set_strobes` call change together: each edge is judged on the other
  lines' new levels.

Pins modelled: AD0-7 (`set_ad` / `ad_out`), ALE, CS, R/W, OE (`set_strobes`, or
`set_strobe_levels((ALE, CS, RW, OE))` from a board that decodes its port once), CHA/CHB as an
absolute quadrature count (`set_encoder`), PULSE/SIGN as PWM duty and sign (`pwm_duty`, `sign`,
`on_pwm`), PROF, INIT/IDLE. MC0-7 are R08H.

Supported: the full user register map with its latching rules, flags F0-F5, status R07H,
program counter 00H-03H, position control, proportional velocity, integral velocity (8.8 ramp),
trapezoidal profile (trapezoid or triangle, F0/PROF cleared when the final point is issued),
the lead filter in exact integer arithmetic with 8-bit saturation, the sample timer
16(T+1)/f_clk (T re-read every period), PWM at f_clk/100, sign-reversal inhibit, bipolar and
unipolar (F2) R08H.

Not modelled: the commutator (R18H-R1FH are plain storage; Align only runs its 2 x 2048-sample
timing with a zero motor command), the LIMIT and STOP pins (R07H bits 6-7 read 1 = clear), the
3-clock encoder input filter (the world supplies counts, not edges), SYNC, INDEX, bus timing
numbers (cycles take effect at the instant of the strobe change).

Choices where the sources are silent ([?]/[M] in the spec), each a class constant:
* RESET_VALUES: A=E5H, B=00H, K=40H, T=40H (datasheet values quoted from memory, spec §5.2);
  override per chip with `reset_values={Reg.FILTER_GAIN_K: ...}`. The listing never writes
  A, B or K, so the robot ran on these.
* SIGN_NEGATIVE_LEVEL = 1: the SIGN pin is high for a negative motor command.
* IDLE_ZEROES_MOTOR: entering Init/Idle sets R08H=80H, R09H=00H (motor off).
* IDLE_SYNCS_COMMAND: entering Init/Idle, and clearing or presetting the actual position while
  in Init/Idle, copy the actual position into the command position, so the next 03H starts
  with zero error (the listing's Clear_Motor_Flag_Registers + Reset_Motor_Counters stop the
  robot with it; without it a stale command position would make the wheel lurch).
* The R12H-R14H latch taken by an R14H read is released by the R12H read that ends the sequence.
* Soft reset (R05H=00H) = enter Init/Idle with F0, F2-F5 and R07H bits 0-3 cleared; registers
  (filter, timer, positions) are kept.
* Mode flags F3/F5 take effect at the next 03H; changing them while a control mode runs is
  reported ("mode-flag-while-running"). Setting F0 in position control starts a profile
  (datasheet); clearing F0 during a profile ends it in position control ("profile-aborted").
* Trapezoid parameters (R26H-R2BH) are taken when the profile starts.
* Filter: mc = floor((K*(256*X[n] - A*X[n-1]) - 4*B*MC[n-1]) / 1024), clamped to -128..127; the
  clamped value is the stored MC[n-1].
* Integral velocity and trapezoid keep 8 fraction bits of position and velocity internally;
  the 127-step rule is reported ("velocity-step-too-large") and the command still obeyed.

Fast samples (`fast_samples=True`, the default): integral velocity, the listing's mode, runs
as one body on plain ints and the pins are looked at only after the samples that can change
flags; `fast_samples=False` composes the per-step methods, the reference
(tests/test_hctl1100_samples.py compares them on random programs).

Policy `policy="tolerant"` reports only sequences with an effect on the chip's state; `"strict"`
also reports every sequence the datasheet leaves undefined, among them the listing's own mode-set
glitches. Behaviour is the same under both. See EVENT_WHATS for the `what` strings.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag
from types import SimpleNamespace

MASK24 = 0xFFFFFF
PWM_PERIOD_CLOCKS = 100          # f_PWM = f_clk / 100 (thesis 3.8.10)
SAMPLE_CLOCKS_PER_T = 16         # t = 16 (T + 1) / f_clk
ALIGN_SAMPLES_PER_PHASE = 2048
POLICIES = ("tolerant", "strict")
STROBE_PINS = ("ALE", "CS", "RW", "OE")      # the order of `strobe_levels`
STROBES_IDLE = (1, 1, 1, 1)                  # all active low

EVENT_WHATS = {
    # reported under both policies
    "bus-contention": "host and chip drive AD0-7 at once (every listing read does, briefly)",
    "write-ale-low": "write latched while ALE low: the transparent latch took the data as address",
    "write-bus-floating": "write latched while the host was not driving AD; ignored",
    "write-no-address": "write latched with no defined address (ALE rose on a floating bus); ignored",
    "read-no-address": "read started with no defined address; chip drives FFH",
    "rw-change-cs-low": "R/W changed alone while CS was low",
    "read-only-write": "write to R12H, R14H, R34H or R35H; ignored",
    "preset-outside-idle": "R17H preset written outside Init/Idle; ignored",
    "pc-command-ignored": "R05H 02H/03H outside Init/Idle; ignored",
    "pc-command-unknown": "R05H value other than 00H-03H; ignored",
    "multiple-mode-flags": "03H with more than one of F0/F3/F5 set; stays in Init/Idle",
    "mode-flag-while-running": "F0/F3/F5 set or cleared while a control mode runs; takes effect at next 03H",
    "profile-aborted": "F0 cleared during a trapezoid profile; position control holds the command",
    "profile-zero-rate": "profile started with zero acceleration or maximum velocity; it never ends",
    "flag-unused": "R00H write selecting flag 6 or 7; ignored",
    "flag-read-only": "R00H write selecting F1 (chip-owned); ignored",
    "velocity-step-too-large": "successive R3CH commands differ by more than 127",
    "accel-out-of-range": "R27H above 7FH; bit 7 ignored",
    "max-velocity-out-of-range": "R28H above 7FH; bit 7 ignored",
    "status-bit3-set": "R07H written with bit 3 set (must be 0); stored",
    # strict only
    "cs-ale-low": "CS fell while ALE was low (not the non-overlapped cycle)",
    "oe-during-write": "OE low while CS and R/W low",
    "strobe-glitch-during-read": "CS, R/W or ALE changed while the chip drives AD",
    "ale-bus-floating": "ALE rose while the host was not driving AD (address undefined)",
    "reserved-register": "access to an undocumented register (R01H-R04H, R06H, ...): plain storage",
    "write-outside-idle": "R08H/R09H written outside Init/Idle (overwritten each sample)",
    "write-during-profile": "command or profile register written while F0 is high",
    "sample-timer-below-minimum": "R0FH below 07H",
}
STRICT_ONLY = {"cs-ale-low", "oe-during-write", "strobe-glitch-during-read", "ale-bus-floating",
               "reserved-register", "write-outside-idle", "write-during-profile",
               "sample-timer-below-minimum"}


class Reg(IntEnum):
    """User registers (datasheet RxxH)."""
    FLAG = 0x00                   # R00H
    PROGRAM_COUNTER = 0x05        # R05H
    STATUS = 0x07                 # R07H
    MOTOR_COMMAND = 0x08          # R08H, MC0-7
    PWM = 0x09                    # R09H, PULSE/SIGN
    CMD_POS_MSB = 0x0C            # R0CH
    CMD_POS_MID = 0x0D            # R0DH
    CMD_POS_LSB = 0x0E            # R0EH: write transfers all 24 bits
    SAMPLE_TIMER = 0x0F           # R0FH
    ACT_POS_MSB = 0x12            # R12H
    ACT_POS_MID = 0x13            # R13H: any write clears the actual position
    ACT_POS_LSB = 0x14            # R14H: read latches R12H-R14H
    PRESET_MSB = 0x15             # R15H
    PRESET_MID = 0x16             # R16H
    PRESET_LSB = 0x17             # R17H: write loads the counter (Init/Idle only)
    COMMUTATOR_RING = 0x18
    COMMUTATOR_VEL_TIMER = 0x19
    COMMUTATOR_X = 0x1A
    COMMUTATOR_Y = 0x1B
    COMMUTATOR_OFFSET = 0x1C
    COMMUTATOR_MAX_ADVANCE = 0x1F
    FILTER_ZERO_A = 0x20          # R20H
    FILTER_POLE_B = 0x21          # R21H
    FILTER_GAIN_K = 0x22          # R22H
    CMD_VEL_LSB = 0x23            # R23H, proportional velocity, 12.4
    CMD_VEL_MSB = 0x24            # R24H
    ACCEL_LSB = 0x26              # R26H, 8.8 fraction
    ACCEL_MSB = 0x27              # R27H, 8.8 integer (00H-7FH)
    MAX_VEL = 0x28                # R28H, trapezoid
    FINAL_POS_LSB = 0x29          # R29H
    FINAL_POS_MID = 0x2A          # R2AH
    FINAL_POS_MSB = 0x2B          # R2BH
    ACT_VEL_LSB = 0x34            # R34H, proportional velocity only
    ACT_VEL_MSB = 0x35            # R35H
    INT_CMD_VEL = 0x3C            # R3CH, integral velocity, 8-bit two's complement


class Flag(IntFlag):
    """R00H flags."""
    F0 = 0x01      # trapezoidal profile (PROF pin)
    F1 = 0x02      # Initialization/Idle (INIT/IDLE pin), chip-owned
    F2 = 0x04      # unipolar R08H
    F3 = 0x08      # proportional velocity
    F4 = 0x10      # hold commutator
    F5 = 0x20      # integral velocity


class FlagWrite(IntFlag):
    """R00H write encoding: one flag per write."""
    SELECT = 0x07
    SET = 0x08


class Status(IntFlag):
    """R07H."""
    SIGN_REVERSAL_INHIBIT = 0x01
    FOUR_PHASE = 0x02
    FULL_COUNT_COMMUTATION = 0x04
    MUST_BE_ZERO = 0x08
    PROFILE = 0x10        # F0 copy
    INIT_IDLE = 0x20      # F1 copy
    STOP_CLEAR = 0x40     # active low: 1 = no STOP
    LIMIT_CLEAR = 0x80    # active low: 1 = no LIMIT
    HOST_WRITABLE = 0x0F


class Command(IntEnum):
    """R05H program counter commands."""
    RESET = 0x00
    INIT_IDLE = 0x01
    ALIGN = 0x02
    CONTROL = 0x03


class Mode(IntEnum):
    INIT_IDLE = 0
    ALIGN = 1
    POSITION = 2
    PROPORTIONAL_VELOCITY = 3
    TRAPEZOID = 4
    INTEGRAL_VELOCITY = 5


class _Phase(IntEnum):
    ACCEL = 0
    CRUISE = 1
    DECEL = 2


CONTROL_MODES = (Mode.POSITION, Mode.PROPORTIONAL_VELOCITY, Mode.TRAPEZOID,
                 Mode.INTEGRAL_VELOCITY)
MODE_FLAGS = Flag.F0 | Flag.F3 | Flag.F5
# Plain-int copies for the bus and per-sample paths, which keep `_flags` and `_status_low` as
# ints: an IntFlag operand sends every `&`/`|` through the enum machinery (about 25x slower than
# int arithmetic in Python 3.11). The IntFlags above remain the names.
_F0, _F1, _F2 = int(Flag.F0), int(Flag.F1), int(Flag.F2)
_MODE_FLAGS = int(MODE_FLAGS)
_SOFT_RESET_CLEARS = int(Flag.F0 | Flag.F2 | Flag.F3 | Flag.F4 | Flag.F5)
_FLAG_SELECT, _FLAG_SET = int(FlagWrite.SELECT), int(FlagWrite.SET)
_STATUS_MUST_BE_ZERO, _STATUS_HOST_WRITABLE = int(Status.MUST_BE_ZERO), int(Status.HOST_WRITABLE)
_STATUS_PROFILE, _STATUS_INIT_IDLE = int(Status.PROFILE), int(Status.INIT_IDLE)
_STATUS_PINS_CLEAR = int(Status.STOP_CLEAR | Status.LIMIT_CLEAR)
_SIGN_REVERSAL_INHIBIT = int(Status.SIGN_REVERSAL_INHIBIT)
DOCUMENTED = {int(r) for r in Reg}
_INT_CMD_VEL, _ACCEL_MSB, _ACCEL_LSB = int(Reg.INT_CMD_VEL), int(Reg.ACCEL_MSB), int(Reg.ACCEL_LSB)
_FILTER_ZERO_A, _FILTER_POLE_B = int(Reg.FILTER_ZERO_A), int(Reg.FILTER_POLE_B)
_FILTER_GAIN_K, _MOTOR_COMMAND, _PWM = int(Reg.FILTER_GAIN_K), int(Reg.MOTOR_COMMAND), int(Reg.PWM)
# The same names for the hot paths: reading `Reg.X` or `Mode.X` off an enum class costs several
# times a plain attribute read in Python 3.11. `_R`/`_C` hold ints, `_M`/`_P` the members.
_R = SimpleNamespace(**{r.name: int(r) for r in Reg})
_C = SimpleNamespace(**{c.name: int(c) for c in Command})
_M = SimpleNamespace(**{m.name: m for m in Mode})
_P = SimpleNamespace(**{p.name: p for p in _Phase})


def s8(v: int) -> int:
    return v - 0x100 if v & 0x80 else v


def s16(v: int) -> int:
    return v - 0x10000 if v & 0x8000 else v


def s24(v: int) -> int:
    v &= MASK24
    return v - 0x1000000 if v & 0x800000 else v


def clamp(v: int, lo: int, hi: int) -> int:
    return lo if v < lo else hi if v > hi else v


@dataclass
class _Profile:
    """Trapezoid generator state, positions and velocities in 1/256 quadrature count."""
    start: int = 0
    final: int = 0
    direction: int = 1
    distance: int = 0
    accel: int = 0
    vmax: int = 0
    travelled: int = 0
    k: int = 0               # acceleration samples taken, replayed backwards to decelerate
    ramp: int = 0            # distance covered while accelerating
    phase: _Phase = _Phase.ACCEL
    cruise_left: int = 0
    cap: int = 0


class Hctl1100:
    RESET_VALUES = {Reg.FILTER_ZERO_A: 0xE5, Reg.FILTER_POLE_B: 0x00,
                    Reg.FILTER_GAIN_K: 0x40, Reg.SAMPLE_TIMER: 0x40}
    SIGN_NEGATIVE_LEVEL = 1
    IDLE_ZEROES_MOTOR = True
    IDLE_SYNCS_COMMAND = True

    def __init__(self, sched, name: str, clock_hz: int = 1_000_000, policy: str = "tolerant",
                 events=None, on_pwm=None, on_prof=None, on_init_idle=None,
                 reset_values: dict | None = None, fast_samples: bool = True):
        if policy not in POLICIES:
            raise ValueError(f"{name}: policy must be one of {POLICIES}")
        if not 100_000 <= clock_hz <= 2_000_000:
            raise ValueError(f"{name}: EXT CLK must be 100 kHz-2 MHz, got {clock_hz}")
        self.sched = sched
        self.name = name
        self.clock_hz = int(clock_hz)
        self.policy = policy
        self.events = events
        self.on_pwm = on_pwm
        self.on_prof = on_prof
        self.on_init_idle = on_init_idle
        self.reset_values = {**self.RESET_VALUES, **(reset_values or {})}
        # pins (inputs as the chip sees them, outputs as it drives them)
        # (ALE, CS, RW, OE) as the chip sees them; a plain tuple, so the board can compare its
        # port levels with it without a call. Read-only: set through set_strobes.
        self.strobe_levels = STROBES_IDLE
        self._host_ad: int | None = None
        self._enc_last = 0
        self.pwm_duty = 0
        self.sign = 1 - self.SIGN_NEGATIVE_LEVEL
        self.PROF = 0
        self.INIT_IDLE = 1
        self.stats = {"bus_writes": 0, "bus_reads": 0, "contentions": 0, "samples": 0}
        self._write_table = self._build_write_table()
        self._read_table = self._build_read_table()
        self._sample_dispatch = self._build_sample_table(fast_samples)
        self._sample_handle = None
        self._refresh_handle = None
        self._hard_reset_state()
        self._start_timer()

    # =========================================================================================
    # host bus pins
    # =========================================================================================
    def set_strobes(self, *, ALE: int, CS: int, RW: int, OE: int) -> None:
        """Pin levels now; the lines changed in one call change together."""
        self.set_strobe_levels(((1 if ALE else 0), (1 if CS else 0), (1 if RW else 0),
                                (1 if OE else 0)))

    def set_strobe_levels(self, new: tuple[int, int, int, int]) -> None:
        """`set_strobes` with the levels as an (ALE, CS, RW, OE) tuple of 0/1, as a board that
        has decoded its port bits once hands them over."""
        old = self.strobe_levels
        if new == old:
            return
        ALE, CS, RW, OE = new
        old_ale, old_cs, old_rw, old_oe = old
        # The strict-only reports are tested for policy first: the listing's every mode-set
        # glitch would otherwise build an event only to drop it.
        strict = self.policy == "strict"
        if strict and self._read_armed and old_oe == 0 and (ALE, CS, RW) != old[:3]:
            self._report("strobe-glitch-during-read", ALE=ALE, CS=CS, RW=RW, OE=OE)
        self.strobe_levels = new
        if ALE == 0:
            host_ad = self._host_ad                  # _follow_bus, written out
            self._addr = None if host_ad is None else host_ad & 0x3F
        elif old_ale == 0 and self._addr is None and strict:
            self._report("ale-bus-floating")
        if CS != old_cs:
            # CS falling starts a read (R/W high), CS rising latches a write (R/W low); the
            # other edges only have strict reports.
            if CS == 0:
                if RW or strict:
                    self._cs_falling(ALE, RW)
            elif RW == 0:
                self._cs_rising(ALE, RW)
        elif CS == 0 and old_rw != RW:
            self._report("rw-change-cs-low", RW=RW)
        if OE != old_oe:
            if OE == 0:
                if CS == 0 and RW == 0 and strict:
                    self._report("oe-during-write")
            else:
                self._read_armed = False          # OE rising ends the read cycle
        if self._read_armed or self._contention:  # else there is no contention, nor was
            self._check_contention()

    def set_ad(self, value: int | None) -> None:
        """What the host drives on AD0-7 (None: not driving)."""
        host_ad = self._host_ad = None if value is None else int(value) & 0xFF
        if self.strobe_levels[0] == 0:            # ALE low: the latch is transparent
            self._addr = None if host_ad is None else host_ad & 0x3F      # _follow_bus
        if self._read_armed or self._contention:  # else there is no contention, nor was
            self._check_contention()

    @property
    def ad_out(self) -> int | None:
        """What the chip drives on AD0-7 now (None: high impedance)."""
        return self._out_latch if self._driving() else None

    def _driving(self) -> bool:
        return self._read_armed and self.strobe_levels[3] == 0       # OE low

    def _follow_bus(self) -> None:
        # Transparent address latch: follows what the host drives; a floating bus is undefined.
        self._addr = None if self._host_ad is None else self._host_ad & 0x3F

    def _cs_falling(self, ALE: int, RW: int) -> None:
        if ALE == 0 and self.policy == "strict":
            self._report("cs-ale-low", RW=RW)
        if RW == 1:
            if self._addr is None:
                self._report("read-no-address")
                self._out_latch = 0xFF
            else:
                self._out_latch = self.read(self._addr)
                self.stats["bus_reads"] += 1
            self._read_armed = True

    def _cs_rising(self, ALE: int, RW: int) -> None:
        if RW != 0:
            return
        if ALE == 0:
            self._report("write-ale-low", value=self._host_ad)
        if self._host_ad is None:
            self._report("write-bus-floating")
        elif self._addr is None:
            self._report("write-no-address", value=self._host_ad)
        else:
            self.write(self._addr, self._host_ad)
            self.stats["bus_writes"] += 1

    def _check_contention(self) -> None:
        # = _driving(), written out: this runs on every strobe change and every AD change
        both = self._host_ad is not None and self._read_armed and self.strobe_levels[3] == 0
        if both and not self._contention:
            self.stats["contentions"] += 1
            self._report("bus-contention", host=self._host_ad, chip=self._out_latch)
        self._contention = both

    # =========================================================================================
    # register file
    # =========================================================================================
    def read(self, reg: int) -> int:
        """A host read of register `reg` (00H-3FH), with its side effects."""
        reg &= 0x3F
        if reg == _R.ACT_POS_LSB:
            self._pos_latch = self._act_pos          # reading R14H freezes R12H-R14H
        value = self.peek(reg)
        if reg == _R.ACT_POS_MSB:
            self._pos_latch = None                   # the MSB read ends the sequence
        elif reg not in DOCUMENTED:
            self._report("reserved-register", reg=reg, access="read")
        return value

    def peek(self, reg: int) -> int:
        """Register value without side effects."""
        reg &= 0x3F
        reader = self._read_table.get(reg)
        return reader() if reader else self.regs[reg]

    def write(self, reg: int, value: int) -> None:
        """A host write of `value` to register `reg` (00H-3FH)."""
        reg &= 0x3F
        self._write_table.get(reg, self._write_reserved)(reg, int(value) & 0xFF)

    def _build_read_table(self) -> dict:
        pos = lambda shift, src: (lambda: (src() >> shift) & 0xFF)
        act = lambda: (self._pos_latch if self._pos_latch is not None else self._act_pos)
        cmd = lambda: self._cmd_pos
        vel = lambda: self._act_vel
        return {
            Reg.FLAG: lambda: self._flags & 0x3F,
            Reg.STATUS: self._status_value,
            Reg.CMD_POS_MSB: pos(16, cmd), Reg.CMD_POS_MID: pos(8, cmd),
            Reg.CMD_POS_LSB: pos(0, cmd),
            Reg.ACT_POS_MSB: pos(16, act), Reg.ACT_POS_MID: pos(8, act),
            Reg.ACT_POS_LSB: pos(0, act),
            Reg.ACT_VEL_MSB: pos(8, vel), Reg.ACT_VEL_LSB: pos(0, vel),
        }

    def _build_write_table(self) -> dict:
        table = {int(r): self._write_plain for r in Reg}
        table.update({
            Reg.FLAG: self._write_flag,
            Reg.PROGRAM_COUNTER: self._write_program_counter,
            Reg.STATUS: self._write_status,
            Reg.MOTOR_COMMAND: self._write_motor_command,
            Reg.PWM: self._write_motor_command,
            Reg.CMD_POS_MSB: self._write_profile_input,
            Reg.CMD_POS_MID: self._write_profile_input,
            Reg.CMD_POS_LSB: self._write_command_position,
            Reg.SAMPLE_TIMER: self._write_sample_timer,
            Reg.ACT_POS_MSB: self._write_read_only,
            Reg.ACT_POS_LSB: self._write_read_only,
            Reg.ACT_POS_MID: self._write_clear_actual,
            Reg.PRESET_LSB: self._write_preset,
            Reg.ACCEL_LSB: self._write_profile_input,
            Reg.ACCEL_MSB: self._write_accel_msb,
            Reg.MAX_VEL: self._write_max_velocity,
            Reg.FINAL_POS_LSB: self._write_profile_input,
            Reg.FINAL_POS_MID: self._write_profile_input,
            Reg.FINAL_POS_MSB: self._write_profile_input,
            Reg.ACT_VEL_LSB: self._write_read_only,
            Reg.ACT_VEL_MSB: self._write_read_only,
            Reg.INT_CMD_VEL: self._write_integral_velocity,
        })
        return table

    def _write_plain(self, reg: int, value: int) -> None:
        self.regs[reg] = value

    def _write_reserved(self, reg: int, value: int) -> None:
        self._report("reserved-register", reg=reg, access="write", value=value)
        self.regs[reg] = value

    def _write_read_only(self, reg: int, value: int) -> None:
        self._report("read-only-write", reg=reg, value=value)

    def _write_profile_input(self, reg: int, value: int) -> None:
        if self._flags & _F0 and self._mode == _M.TRAPEZOID:
            self._report("write-during-profile", reg=reg, value=value)
        self.regs[reg] = value

    def _write_command_position(self, reg: int, value: int) -> None:
        self._write_profile_input(reg, value)
        r = self.regs
        self._cmd_pos = s24(r[_R.CMD_POS_MSB] << 16 | r[_R.CMD_POS_MID] << 8 | value)
        self._cmd_frac = 0

    def _write_sample_timer(self, reg: int, value: int) -> None:
        if value < 0x07:
            self._report("sample-timer-below-minimum", value=value)
        self.regs[reg] = value                       # used from the next period on

    def _write_clear_actual(self, reg: int, value: int) -> None:
        self._set_actual(0)

    def _write_preset(self, reg: int, value: int) -> None:
        if self._mode != _M.INIT_IDLE:
            self._report("preset-outside-idle", value=value)
            return
        r = self.regs
        r[reg] = value
        self._set_actual(s24(r[_R.PRESET_MSB] << 16 | r[_R.PRESET_MID] << 8 | value))

    def _set_actual(self, value: int) -> None:
        self._act_pos = s24(value)
        self._prev_act = self._act_pos
        self._pos_latch = None
        if self._mode == _M.INIT_IDLE and self.IDLE_SYNCS_COMMAND:
            self._cmd_pos, self._cmd_frac = self._act_pos, 0

    def _write_accel_msb(self, reg: int, value: int) -> None:
        if value > 0x7F:
            self._report("accel-out-of-range", value=value)
        self._write_profile_input(reg, value)

    def _write_max_velocity(self, reg: int, value: int) -> None:
        if value > 0x7F:
            self._report("max-velocity-out-of-range", value=value)
        self._write_profile_input(reg, value)

    def _write_integral_velocity(self, reg: int, value: int) -> None:
        step = s8(value) - s8(self.regs[reg])
        if abs(step) > 127:
            self._report("velocity-step-too-large", previous=self.regs[reg], value=value)
        self.regs[reg] = value

    def _write_motor_command(self, reg: int, value: int) -> None:
        if self._mode != _M.INIT_IDLE:
            self._report("write-outside-idle", reg=reg, value=value)
        self.regs[reg] = value
        if reg == _R.PWM:
            self._update_pwm()

    def _write_status(self, reg: int, value: int) -> None:
        if value & _STATUS_MUST_BE_ZERO:
            self._report("status-bit3-set", value=value)
        self._status_low = value & _STATUS_HOST_WRITABLE

    def _status_value(self) -> int:
        return (self._status_low
                | (_STATUS_PROFILE if self._flags & _F0 else 0)
                | (_STATUS_INIT_IDLE if self._flags & _F1 else 0)
                | _STATUS_PINS_CLEAR)

    # ---- R00H flags ----------------------------------------------------------------------
    def _write_flag(self, reg: int, value: int) -> None:
        number, setting = value & _FLAG_SELECT, bool(value & _FLAG_SET)
        if number > 5:
            self._report("flag-unused", value=value)
            return
        flag = Flag(1 << number)
        if flag == Flag.F1:
            self._report("flag-read-only", value=value)
            return
        bit = int(flag)
        was = bool(self._flags & bit)
        self._flags = (self._flags | bit) if setting else (self._flags & ~bit)
        if was != setting and flag in MODE_FLAGS:
            self._mode_flag_changed(flag, setting)
        self._update_pins()

    def _mode_flag_changed(self, flag: Flag, setting: bool) -> None:
        if flag == Flag.F0 and setting and self._mode == _M.POSITION:
            self._start_profile()
        elif flag == Flag.F0 and not setting and self._mode == _M.TRAPEZOID:
            self._report("profile-aborted", cmd=self._cmd_pos)
            self._mode = _M.POSITION
        elif self._mode in CONTROL_MODES or self._mode == _M.ALIGN:
            self._report("mode-flag-while-running", flag=flag.name, set=setting,
                         mode=self._mode.name)

    # ---- R05H program counter ----------------------------------------------------------------
    def _write_program_counter(self, reg: int, value: int) -> None:
        self.regs[reg] = value
        if value == _C.RESET:
            self._soft_reset()
        elif value == _C.INIT_IDLE:
            self._enter_idle()
        elif value in (_C.ALIGN, _C.CONTROL):
            if self._mode != _M.INIT_IDLE:
                self._report("pc-command-ignored", value=value, mode=self._mode.name)
            elif value == _C.ALIGN:
                self._set_mode(_M.ALIGN)
                self._align_samples = 0
            else:
                self._enter_control_mode()
        else:
            self._report("pc-command-unknown", value=value)
        self._update_pins()

    def _soft_reset(self) -> None:
        self._flags &= ~_SOFT_RESET_CLEARS
        self._status_low = 0
        self._enter_idle()

    def _enter_idle(self) -> None:
        if self._mode == _M.TRAPEZOID:
            self._flags &= ~_F0                     # the profile ends with the mode
        self._set_mode(_M.INIT_IDLE)
        self._x_prev = self._mc_prev = 0           # filter history discarded (datasheet)
        self._prof_vel = 0
        if self.IDLE_SYNCS_COMMAND:
            self._cmd_pos, self._cmd_frac = self._act_pos, 0
        if self.IDLE_ZEROES_MOTOR:
            self.regs[_R.MOTOR_COMMAND] = 0x80
            self.regs[_R.PWM] = 0x00
            self._update_pwm()

    def _enter_control_mode(self) -> None:
        selected = self._flags & _MODE_FLAGS
        if selected not in (0, Flag.F0, Flag.F3, Flag.F5):
            self._report("multiple-mode-flags", flags=int(selected))
            return
        target = {0: _M.POSITION, Flag.F0: _M.POSITION, Flag.F3: _M.PROPORTIONAL_VELOCITY,
                  Flag.F5: _M.INTEGRAL_VELOCITY}[selected]
        self._set_mode(target)
        if selected == Flag.F0:
            self._start_profile()

    def _set_mode(self, mode: Mode) -> None:
        self._mode = mode
        if mode == _M.INIT_IDLE:
            self._flags |= _F1
        else:
            self._flags &= ~_F1

    # =========================================================================================
    # sample timer and control algorithms
    # =========================================================================================
    def _start_timer(self) -> None:
        self.sched.cancel(self._sample_handle)
        self._timer_origin_ns = self.sched.now
        self._timer_ticks = 0
        self._schedule_sample()

    def _schedule_sample(self) -> None:
        # T is re-read at every period boundary; clock ticks are summed so no rounding drifts.
        self._timer_ticks += SAMPLE_CLOCKS_PER_T * (self.regs[_R.SAMPLE_TIMER] + 1)
        t_ns = self._timer_origin_ns + self._timer_ticks * 1_000_000_000 // self.clock_hz
        self._sample_handle = self.sched.schedule_at(t_ns, self._on_sample)

    def sample_period_ns(self) -> int:
        """The period the next sample will use, from the current R0FH."""
        return SAMPLE_CLOCKS_PER_T * (self.regs[_R.SAMPLE_TIMER] + 1) * 1_000_000_000 \
            // self.clock_hz

    def _on_sample(self) -> None:
        self._sample_handle = None
        self.stats["samples"] += 1
        mode = self._mode
        self._sample_dispatch[mode]()
        self._prev_act = self._act_pos
        if mode in self._pins_after:
            self._update_pins()
        self._schedule_sample()

    def _build_sample_table(self, fast: bool) -> dict:
        """`fast`: integral velocity (the listing's mode) in one body, and the pins looked at
        only after the samples that can change flags (Align ending, a profile's last point;
        every other flag change updates them where it happens)."""
        self._pins_after = frozenset((_M.ALIGN, _M.TRAPEZOID) if fast else Mode)
        return {_M.INIT_IDLE: self._sample_idle, _M.ALIGN: self._sample_align,
                _M.POSITION: self._sample_position,
                _M.PROPORTIONAL_VELOCITY: self._sample_proportional_velocity,
                _M.TRAPEZOID: self._sample_trapezoid,
                _M.INTEGRAL_VELOCITY: (self._sample_integral_velocity_fast if fast
                                       else self._sample_integral_velocity)}

    def _sample_idle(self) -> None:
        """Servo loop open: the motor command stays as the host wrote it."""

    def _sample_align(self) -> None:
        self._align_samples += 1
        if self._align_samples >= 2 * ALIGN_SAMPLES_PER_PHASE:
            self._enter_control_mode()

    def _sample_position(self) -> None:
        self._output(self._filter(s24(self._cmd_pos - self._act_pos)))

    def _sample_proportional_velocity(self) -> None:
        act_vel = s24(self._act_pos - self._prev_act)
        self._act_vel = act_vel & 0xFFFF
        r = self.regs
        cmd_raw = s16(r[_R.CMD_VEL_MSB] << 8 | r[_R.CMD_VEL_LSB])     # 12.4
        mc = r[_R.FILTER_GAIN_K] * (cmd_raw - 16 * act_vel) // 64      # (K/4) * Y[n]
        self._output(clamp(mc, -128, 127))

    def _sample_integral_velocity(self) -> None:
        target = s8(self.regs[_R.INT_CMD_VEL]) << 8
        accel = self._accel()
        if self._prof_vel < target:
            self._prof_vel = min(self._prof_vel + accel, target)
        elif self._prof_vel > target:
            self._prof_vel = max(self._prof_vel - accel, target)
        self._advance_command(self._prof_vel)
        self._sample_position()

    def _sample_integral_velocity_fast(self) -> None:
        """`_sample_integral_velocity` (ramp, command advance, filter, output) written out in
        one body on plain ints; tests/test_hctl1100_samples.py holds it to the reference."""
        r = self.regs
        target = r[_INT_CMD_VEL]
        target = (target - 0x100 if target & 0x80 else target) << 8
        vel = self._prof_vel
        if vel != target:
            accel = (r[_ACCEL_MSB] & 0x7F) << 8 | r[_ACCEL_LSB]
            if vel < target:
                vel = vel + accel if vel + accel < target else target
            else:
                vel = vel - accel if vel - accel > target else target
            self._prof_vel = vel
        total = (self._cmd_pos << 8) + self._cmd_frac + vel
        cmd = (total >> 8) & MASK24
        cmd = self._cmd_pos = cmd - 0x1000000 if cmd & 0x800000 else cmd
        self._cmd_frac = total & 0xFF
        x = (cmd - self._act_pos) & MASK24
        x = x - 0x1000000 if x & 0x800000 else x
        mc = (r[_FILTER_GAIN_K] * (256 * x - r[_FILTER_ZERO_A] * self._x_prev)
              - 4 * r[_FILTER_POLE_B] * self._mc_prev) // 1024
        mc = -128 if mc < -128 else 127 if mc > 127 else mc
        self._x_prev, self._mc_prev = x, mc
        if self._flags & _F2:
            r[_MOTOR_COMMAND] = 0x80 + (mc if mc >= 0 else -mc if mc > -128 else 127)
        else:
            r[_MOTOR_COMMAND] = (mc + 0x80) & 0xFF
        r[_PWM] = mc & 0xFF
        self._update_pwm()

    def _sample_trapezoid(self) -> None:
        p = self._profile
        p.travelled += self._profile_step(p)
        if p.phase == _P.DECEL and p.k == 0 and p.travelled >= p.distance:
            self._cmd_pos, self._cmd_frac = p.final, 0     # the final point, exactly
            self._flags &= ~_F0
            self._mode = _M.POSITION
        else:
            self._cmd_pos = s24(p.start + p.direction * (p.travelled >> 8))
        self._sample_position()

    def _accel(self) -> int:
        r = self.regs
        return (r[_R.ACCEL_MSB] & 0x7F) << 8 | r[_R.ACCEL_LSB]

    def _advance_command(self, velocity: int) -> None:
        total = (self._cmd_pos << 8) + self._cmd_frac + velocity
        self._cmd_pos, self._cmd_frac = s24(total >> 8), total & 0xFF

    def _start_profile(self) -> None:
        r = self.regs
        final = s24(r[_R.FINAL_POS_MSB] << 16 | r[_R.FINAL_POS_MID] << 8
                    | r[_R.FINAL_POS_LSB])
        delta = s24(final - self._cmd_pos)
        self._profile = _Profile(start=self._cmd_pos, final=final,
                                 direction=1 if delta >= 0 else -1, distance=abs(delta) << 8,
                                 accel=self._accel(), vmax=(r[_R.MAX_VEL] & 0x7F) << 8)
        if delta and not (self._profile.accel and self._profile.vmax):
            self._report("profile-zero-rate", accel=self._profile.accel,
                         vmax=r[_R.MAX_VEL])
        self._flags |= _F0
        self._mode = _M.TRAPEZOID

    @staticmethod
    def _profile_step(p: _Profile) -> int:
        """Distance (1/256 count) for this sample: ramp up by `accel`, cruise at `vmax`, then
        replay the ramp backwards, so the profile is symmetric and ends exactly at the final
        point. A triangle is a trapezoid whose cruise is at most two samples at the peak."""
        if p.phase == _P.ACCEL:
            v = (p.k + 1) * p.accel
            if 0 < v <= p.vmax and 2 * (p.ramp + v) <= p.distance:
                p.k += 1
                p.ramp += v
                return v
            p.phase, p.cruise_left, p.cap = _P.CRUISE, p.distance - 2 * p.ramp, min(p.vmax, v)
        if p.phase == _P.CRUISE:
            if p.cruise_left > 0 and p.cap > 0:
                step = min(p.cap, p.cruise_left)
                p.cruise_left -= step
                return step
            p.phase = _P.DECEL
        if p.k > 0:
            v = p.k * p.accel
            p.k -= 1
            return v
        return 0

    def _filter(self, x: int) -> int:
        """MC[n] = (K/4)(X[n] - (A/256)X[n-1]) - (B/256)MC[n-1], exact integers, 8-bit clamp."""
        r = self.regs
        a, b, k = r[_R.FILTER_ZERO_A], r[_R.FILTER_POLE_B], r[_R.FILTER_GAIN_K]
        mc = (k * (256 * x - a * self._x_prev) - 4 * b * self._mc_prev) // 1024
        mc = clamp(mc, -128, 127)
        self._x_prev, self._mc_prev = x, mc
        return mc

    def _output(self, mc: int) -> None:
        if self._flags & _F2:
            self.regs[_R.MOTOR_COMMAND] = 0x80 + min(abs(mc), 127)
        else:
            self.regs[_R.MOTOR_COMMAND] = (mc + 0x80) & 0xFF
        self.regs[_R.PWM] = mc & 0xFF
        self._update_pwm()

    # =========================================================================================
    # output pins
    # =========================================================================================
    def _update_pwm(self) -> None:
        command = s8(self.regs[_R.PWM])
        duty = min(abs(command), PWM_PERIOD_CLOCKS)
        sign = self.SIGN_NEGATIVE_LEVEL if command < 0 else 1 - self.SIGN_NEGATIVE_LEVEL
        now = self.sched.now
        reversed_ = sign != self._cmd_sign
        self._cmd_sign = sign
        if self._status_low & _SIGN_REVERSAL_INHIBIT and reversed_:
            # PULSE held low for one PWM period before the new polarity is driven.
            self._inhibit_until = now + PWM_PERIOD_CLOCKS * 1_000_000_000 // self.clock_hz
            self.sched.cancel(self._refresh_handle)
            self._refresh_handle = self.sched.schedule_at(self._inhibit_until, self._update_pwm)
        if now < self._inhibit_until:
            duty, sign = 0, self.sign
        if (duty, sign) != (self.pwm_duty, self.sign):
            self.pwm_duty, self.sign = duty, sign
            if self.on_pwm:
                self.on_pwm(duty, sign)

    def _update_pins(self) -> None:
        prof = 1 if self._flags & _F0 else 0
        idle = 1 if self._flags & _F1 else 0
        if prof != self.PROF:
            self.PROF = prof
            if self.on_prof:
                self.on_prof(prof)
        if idle != self.INIT_IDLE:
            self.INIT_IDLE = idle
            if self.on_init_idle:
                self.on_init_idle(idle)

    # =========================================================================================
    # encoder, reset, inspection
    # =========================================================================================
    def set_encoder(self, count: int) -> None:
        """Absolute quadrature count of the wheel's encoder; the chip counts the change."""
        count = int(count)
        pos = (self._act_pos + count - self._enc_last) & MASK24      # s24, written out: 2 per ms
        self._act_pos = pos - 0x1000000 if pos & 0x800000 else pos
        self._enc_last = count

    def reset(self) -> None:
        """RESET pin: every register to its reset value, Init/Idle, sample timer restarted."""
        self._hard_reset_state()
        self._update_pwm()
        self._update_pins()
        self._check_contention()
        self._start_timer()

    def _hard_reset_state(self) -> None:
        self.regs = bytearray(64)
        for reg, value in self.reset_values.items():
            self.regs[reg] = value
        self.regs[_R.MOTOR_COMMAND] = 0x80
        self._flags = _F1                     # plain int, see _F0
        self._mode = _M.INIT_IDLE
        self._status_low = 0
        self._cmd_pos = self._cmd_frac = 0
        self._act_pos = self._prev_act = 0
        self._act_vel = 0
        self._pos_latch: int | None = None
        self._x_prev = self._mc_prev = 0
        self._prof_vel = 0
        self._profile = _Profile()
        self._align_samples = 0
        self._inhibit_until = 0
        self._cmd_sign = 1 - self.SIGN_NEGATIVE_LEVEL
        self._addr: int | None = None
        self._out_latch = 0xFF
        self._read_armed = False
        self._contention = False

    def snapshot(self) -> dict:
        return {
            "name": self.name, "mode": self._mode.name, "flags": int(self._flags),
            "status": self._status_value(), "command_position": self._cmd_pos,
            "actual_position": self._act_pos, "motor_command": s8(self.regs[Reg.PWM]),
            "pwm_duty": self.pwm_duty, "sign": self.sign, "PROF": self.PROF,
            "INIT_IDLE": self.INIT_IDLE, "profile_velocity_8_8": self._prof_vel,
            "address_latch": self._addr, "ad_out": self.ad_out, "strobes": self.strobes,
            "sample_period_ns": self.sample_period_ns(), **self.stats,
            "regs": bytes(self.regs).hex(),
        }

    @property
    def strobes(self) -> dict:
        """The strobe levels the chip sees now."""
        return dict(zip(STROBE_PINS, self.strobe_levels))

    @property
    def mode(self) -> Mode:
        return self._mode

    def _report(self, what: str, **detail) -> None:
        if self.events is None or (what in STRICT_ONLY and self.policy != "strict"):
            return
        self.events({"kind": "protocol", "wire": self.name, "what": what, **detail})
