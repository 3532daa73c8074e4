"""The HCTL-1100's fast samples (`fast_samples=True`, the default: integral velocity in one body,
the pins looked at only after samples that can change flags) against the composed reference
(`fast_samples=False`), on random programs of register writes, encoder counts and time: the
PWM/SIGN, PROF and INIT/IDLE pin changes with their times, the snapshot and the filter and ramp
state must be equal after every step."""
import random

import pytest

from emulators.chips.hctl1100 import Hctl1100, Mode, Reg
from wire.sched import Scheduler

WRITES = [  # (register, values) the program draws from
    (Reg.INT_CMD_VEL, None), (Reg.ACCEL_LSB, None), (Reg.ACCEL_MSB, [0, 1, 2, 0x7F, 0x80, None]),
    (Reg.FILTER_ZERO_A, None), (Reg.FILTER_POLE_B, None), (Reg.FILTER_GAIN_K, None),
    (Reg.SAMPLE_TIMER, [0x07, 0x10, 0x40, 0xFF]),
    (Reg.FLAG, [0x0A, 0x02, 0x0D, 0x05, 0x08, 0x00, 0x0B, 0x03]),    # F2, F5, F0, F3 set/clear
    (Reg.PROGRAM_COUNTER, [0x00, 0x01, 0x02, 0x03, 0x03, 0x03]),
    (Reg.STATUS, [0x00, 0x01]),                                      # sign-reversal inhibit
    (Reg.FINAL_POS_LSB, None), (Reg.MAX_VEL, [0x10, 0x7F]), (Reg.ACT_POS_MID, [0]),
]


def chip(fast: bool):
    sched, seen = Scheduler(), []
    hctl = Hctl1100(sched, "hctl", fast_samples=fast,
                    on_pwm=lambda d, s: seen.append(("pwm", sched.now, d, s)),
                    on_prof=lambda v: seen.append(("prof", sched.now, v)),
                    on_init_idle=lambda v: seen.append(("idle", sched.now, v)))
    return sched, hctl, seen


def state(hctl):
    return (hctl.snapshot(), hctl._prof_vel, hctl._x_prev, hctl._mc_prev, hctl._cmd_frac,
            hctl._prev_act)


@pytest.mark.parametrize("seed", range(6))
def test_fast_samples_give_what_the_reference_gives(seed):
    rng = random.Random(seed)
    fast, ref = chip(True), chip(False)
    count, modes = 0, set()
    for _ in range(1500):
        op = rng.random()
        if op < 0.04:       # the listing's way into integral velocity, or into a profile
            seq = [(0x05, 0x01), (0x00, 0x00), (0x00, 0x03), (0x00, 0x0D), (0x05, 0x03)] \
                if rng.random() < 0.7 else [(0x05, 0x01), (0x00, 0x03), (0x00, 0x05),
                                            (0x05, 0x03), (0x00, 0x08)]
            calls = [lambda h, r=r, v=v: h.write(r, v) for r, v in seq]
        elif op < 0.25:
            reg, values = rng.choice(WRITES)
            value = rng.randrange(256) if values is None else rng.choice(values)
            value = rng.randrange(256) if value is None else value
            calls = [lambda h: h.write(reg, value)]
        elif op < 0.5:
            count += rng.randint(-300, 300)
            calls = [lambda h: h.set_encoder(count)]
        else:
            dt = rng.choice([10_000, 300_000, 1_000_000, 4_096_000])
            calls = [lambda h, dt=dt: h.sched.run_until(h.sched.now + dt)]
        for sched, hctl, _ in (fast, ref):
            for call in calls:
                call(hctl)
        modes.add(fast[1].mode)
        assert state(fast[1]) == state(ref[1]) and fast[2] == ref[2]
    assert {Mode.INTEGRAL_VELOCITY, Mode.TRAPEZOID, Mode.INIT_IDLE} <= modes
    assert fast[1].stats["samples"] > 1000 and len({e[2] for e in fast[2] if e[0] == "pwm"}) > 20
