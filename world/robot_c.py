"""`Robot.drive_fast` in C (world/robot_kernel.c): the drive train of one physics step, the same floats.

`bind(robot)` returns a drop-in for the robot's `drive_fast`, or None when the kernel cannot be
built (no cffi or compiler: the Python drive_fast runs, with one line on stderr) or pymunk's C
accessors are not reachable. The robot's state stays where the Python path keeps it (the motor
currents, `u`, `travelled`, ...): each call passes it in and takes it back, and the speed is
`math.hypot` of the velocity as in Python. tests/test_physics_fast.py holds both drives to the
reference path every millisecond.
"""
from __future__ import annotations

import math
from pathlib import Path

from world import ckernel

SOURCE = Path(__file__).with_name("robot_kernel.c")
PREFIX = "_robot_kernel_"
CDEF = """
typedef struct {
    void *body;
    void *get_angle, *get_velocity, *get_angular_velocity, *set_force, *set_torque;
} rk_body;
void rk_drive(const rk_body *B, const double *K, double *S);
double rk_libm(int which, double x);
"""
ACCESSORS = ("cpBodyGetAngle", "cpBodyGetVelocity", "cpBodyGetAngularVelocity", "cpBodySetForce",
             "cpBodySetTorque")
_loaded: list = []


def load():
    """The kernel module, or None (one line on stderr says why)."""
    return ckernel.load_checked(_loaded, PREFIX, SOURCE, CDEF, ckernel.CFLAGS, ckernel.BUILD_DIR,
                                _check, "the drive train in Python")


def _check(mod) -> str | None:
    """The kernel's cos, sin and tanh must be the ones Python's math module calls."""
    xs = [i * 0.37 - 11.0 for i in range(60)] + [1e-9, -3e-4, 0.5, 710.0]
    for which, fn in enumerate((math.cos, math.sin, math.tanh)):
        if any(mod.lib.rk_libm(which, x) != fn(x) for x in xs):
            return f"its {fn.__name__} is not Python's"
    return None


def bind(robot):
    """A `drive_fast(dt, t_s)` for this robot running in C, or None."""
    mod = load()
    if mod is None or robot._bp is None:
        return None
    try:
        from pymunk._chipmunk_cffi import ffi as pffi
        from pymunk._chipmunk_cffi import lib as cp
        address = [int(pffi.cast("uintptr_t", pffi.addressof(cp, name))) for name in ACCESSORS]
        body = int(pffi.cast("uintptr_t", robot._bp))
    except (ImportError, AttributeError, TypeError):
        return None
    ffi, lib = mod.ffi, mod.lib
    b = ffi.new("rk_body *")
    b.body = ffi.cast("void *", body)
    (b.get_angle, b.get_velocity, b.get_angular_velocity, b.set_force,
     b.set_torque) = (ffi.cast("void *", a) for a in address)
    s = ffi.new("double[16]")
    k_of = [None, None]                    # (robot._fast_k it was made from, its C copy)
    drive = lib.rk_drive
    hypot = math.hypot

    def drive_fast(dt: float, t_s: float) -> float:
        if dt != robot._dt:
            robot._constants(dt)
        if k_of[0] is not robot._fast_k:
            k_of[0], k_of[1] = robot._fast_k, ffi.new("double[29]", robot._fast_k)
        ml, mr = robot.motors
        u, duty, sign = robot.u, robot.duty, robot.sign
        s[0], s[1], s[2], s[3], s[4], s[5] = t_s, dt, ml.current, mr.current, u[0], u[1]
        s[6], s[7], s[8], s[9] = duty[0], duty[1], sign[0], sign[1]
        drive(b, k_of[1], s)
        il = ml.current = s[2]
        ir = mr.current = s[3]
        u0 = u[0] = s[4]
        u1 = u[1] = s[5]
        om = robot._om = s[12]
        speed = robot._speed = hypot(s[10], s[11])
        # post_step
        travelled = robot.travelled
        travelled[0] += u0 * dt
        travelled[1] += u1 * dt
        robot._resting = (abs(u0) < 1e-7 and abs(u1) < 1e-7 and speed < 1e-7 and abs(om) < 1e-7
                          and abs(il) < 1e-7 and abs(ir) < 1e-7)
        return speed * dt

    drive_fast._keep = (b, s, k_of)        # the C structures live as long as the function
    return drive_fast
