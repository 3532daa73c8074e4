"""The robot's body and drive train: Maxon 12 V motors, L293D bridge, 12 V battery, wheels, encoders.

Parts and sources (thesis; spec/robot.md §5):
  body      30 cm cylinder, 3 kg (3.2, App. 1); two driven wheels on an axle through the centre,
            castors front and back on the centre line (3.1, 3.2); a pymunk circle for contact
  wheels    8.29576 in travel per revolution (App. 4 odometry; the text's 1.5 in radius would give
            9.42 in), 9.87 in track (31.0 in spin circumference, App. 4 Goto_Target), 30:1 reduction
  motor     Maxon 12 V, App. 2: R 10.4 ohm, L 1.27 mH, kt 27.7 mNm/A, 345 rpm/V, rotor 24.8 g cm^2,
            no-load current 12.3 mA (-> friction torque kt * I0)
  L293D     3.8.7-3.8.8 truth table: PWM low -> IN1 = IN2 = 0 (fast stop, motor shorted);
            PWM high -> (1, 0) or (0, 1) by SIGN. SIGN 0 = forward.
  encoders  HEDS-5600 on the wheel: 2000 quadrature counts per wheel revolution (3.8.3), so a wheel
            spinning against a wall still counts

Supported: duty-averaged 10 kHz PWM (its period, 100 us, is below the winding's L/R = 122 us);
  exact first-order current update per step; wheel-ground traction with friction limit (wheels slip
  when the body is blocked); castor and rolling resistance; battery internal resistance and sag.
Deliberate choices (documented, configurable in DEFAULTS):
  L293D saturation drop = 1.4 V + 2.0 ohm * |I| (datasheet typical VOH + VOL: 2.6 V at 0.6 A,
  about 1.4 V at the few tens of mA this robot draws); transmission efficiency 0.8.
Not modelled: pulley slip between motor and wheel, motor heating, PWM ripple within a step.

Two implementations of a step's drive-train sums: `pre_step` + `post_step`, the reference, composed
of the part models through pymunk's public Body API; `drive_fast`, both in one call, the same
floating-point operations in the same order on locals, reading and writing the body through
Chipmunk's C getters and setters (no Vec2d per access). They give bit-identical bodies, currents and
counts (tests/test_physics_fast.py).
"""
from __future__ import annotations

import math

import pymunk

try:            # Chipmunk's C functions under pymunk's Body properties (pymunk 6.x/7.x internals)
    from pymunk._chipmunk_cffi import lib as _cp
    _GET_ANGLE, _GET_VEL, _GET_W = _cp.cpBodyGetAngle, _cp.cpBodyGetVelocity, _cp.cpBodyGetAngularVelocity
    _SET_FORCE, _SET_TORQUE = _cp.cpBodySetForce, _cp.cpBodySetTorque
    FAST_BODY_ACCESS = True
except (ImportError, AttributeError):      # the reference path still works
    FAST_BODY_ACCESS = False

INCH = 0.0254
G_ACCEL = 9.81

DEFAULTS = {
    # body and geometry
    "mass_kg": 3.0,
    "body_radius_m": 0.15,
    "wheel_travel_in": 8.29576,
    "track_in": 9.87,
    "gear_ratio": 30.0,
    "drive_load_fraction": 0.8,       # share of the weight on the two driven wheels
    "castor_offset_m": 0.12,          # castors front and back on the centre line
    "wheel_mu": 0.8,                  # rubber on floor
    "rolling_coeff": 0.015,           # drive wheels
    "castor_coeff": 0.04,             # castor rolling + swivel scrub
    "wall_friction": 0.4,
    "transmission_efficiency": 0.8,
    "wheel_inertia_kgm2": 2.0e-5,
    # Maxon motor (App. 2)
    "motor_r_ohm": 10.4,
    "motor_l_h": 1.27e-3,
    "motor_kt_nm_per_a": 0.0277,
    "motor_speed_const_rpm_per_v": 345.0,
    "motor_no_load_current_a": 0.0123,
    "motor_rotor_inertia_kgm2": 24.8e-7,
    # L293D and battery
    "l293d_drop_v": 1.4,
    "l293d_drop_ohm": 2.0,
    "battery_v": 12.0,
    "battery_r_ohm": 0.05,
    "battery_sag_v_per_h": 0.0,
    # sonar ring mounting (spec/robot.md §6)
    "front_sensor_offset_m": 0.05,
}

V_SMOOTH = 1e-3          # m/s: width of the smoothed sign() used for Coulomb friction
ROBOT_COLLISION_TYPE = 1


def sensor_bearings(sensor7_deg: int = 300) -> list[float]:
    """Bearings in degrees clockwise from the heading, packet index 0..8 (robot.md §6)."""
    b = [45.0 * i for i in range(8)] + [0.0]
    b[7] = float(sensor7_deg)
    return b


def sensor_mounts(sensor7_deg: int = 300, radius: float = 0.15,
                  front_offset: float = 0.05) -> list[tuple[float, float, float]]:
    """(x forward, y left, facing angle rad CCW from heading) of each transducer on the ring.

    Index 0 (front-right) and 8 (front-left) both face 0 deg, mounted +-front_offset from the
    centre line; the others sit on the ring at their bearing.
    """
    out = []
    fx = math.sqrt(radius * radius - front_offset * front_offset)
    for i, bearing in enumerate(sensor_bearings(sensor7_deg)):
        if i == 0:
            out.append((fx, -front_offset, 0.0))
        elif i == 8:
            out.append((fx, front_offset, 0.0))
        else:
            a = math.remainder(-math.radians(bearing), 2 * math.pi)
            out.append((radius * math.cos(a), radius * math.sin(a), a))
    return out


class Battery:
    """12 V lead-acid battery: open-circuit voltage less internal drop and a linear sag."""

    def __init__(self, cfg: dict):
        self.v0 = cfg["battery_v"]
        self.r = cfg["battery_r_ohm"]
        self.sag = cfg["battery_sag_v_per_h"]

    def volts(self, t_s: float, current_a: float) -> float:
        return max(0.0, self.v0 - self.sag * t_s / 3600.0 - self.r * current_a)


class L293D:
    """One bridge pair with the 3.8.8 AND/inverter logic in front of it."""

    def __init__(self, cfg: dict):
        self.drop_v = cfg["l293d_drop_v"]
        self.drop_ohm = cfg["l293d_drop_ohm"]

    @staticmethod
    def inputs(pwm: int, sign: int) -> tuple[int, int]:
        """IN1, IN2 for the PWM and SIGN levels (the 3.8.8 truth table)."""
        if not pwm:
            return (0, 0)
        return (0, 1) if sign else (1, 0)

    def average_volts(self, duty: float, sign: int, supply_v: float, current_a: float) -> float:
        """Motor terminal voltage averaged over a PWM period: driven for `duty`, shorted otherwise."""
        drive = max(0.0, supply_v - self.drop_v - self.drop_ohm * abs(current_a))
        return (-drive if sign else drive) * duty


class MaxonMotor:
    """DC motor constants and winding current; torque kt*i less Coulomb friction kt*I0.

    The current follows L di/dt = V - R i - ke omega, integrated exactly over a step (`Robot`)."""

    def __init__(self, cfg: dict):
        self.r = cfg["motor_r_ohm"]
        self.l = cfg["motor_l_h"]
        self.kt = cfg["motor_kt_nm_per_a"]
        self.ke = 60.0 / (2 * math.pi * cfg["motor_speed_const_rpm_per_v"])
        self.friction = self.kt * cfg["motor_no_load_current_a"]
        self.current = 0.0


class Robot:
    """The body in a pymunk space, its two drive trains and its encoders."""

    def __init__(self, space: pymunk.Space, cfg: dict, start: tuple[float, float, float]):
        self.cfg = cfg
        self.mass = cfg["mass_kg"]
        self.radius = cfg["body_radius_m"]
        self.travel = cfg["wheel_travel_in"] * INCH
        self.r_wheel = self.travel / (2 * math.pi)
        self.half_track = cfg["track_in"] * INCH / 2
        self.gear = cfg["gear_ratio"]
        self.eta = cfg["transmission_efficiency"]
        j = cfg["motor_rotor_inertia_kgm2"] * self.gear ** 2 + cfg["wheel_inertia_kgm2"]
        self.m_wheel = j / self.r_wheel ** 2           # wheel + rotor inertia seen at the tyre
        self.inertia = 0.5 * self.mass * self.radius ** 2
        weight = self.mass * G_ACCEL
        self.n_wheel = weight * cfg["drive_load_fraction"] / 2
        self.n_castor = weight * (1 - cfg["drive_load_fraction"])
        self.f_max = cfg["wheel_mu"] * self.n_wheel
        self.battery = Battery(cfg)
        self.bridge = L293D(cfg)
        self.motors = (MaxonMotor(cfg), MaxonMotor(cfg))
        self.u = [0.0, 0.0]            # tyre surface speeds (m/s), + = forward
        self.travelled = [0.0, 0.0]    # wheel surface travel (m) since power-up
        self.duty = [0.0, 0.0]
        self.sign = [0, 0]
        self._gear_per_r = self.gear / self.r_wheel
        self._dt = None
        self._resting = True
        self._speed = 0.0
        self._om = 0.0
        self.body = pymunk.Body(self.mass, self.inertia)
        self.body.position = (start[0], start[1])
        self.body.angle = math.radians(start[2])
        self.shape = pymunk.Circle(self.body, self.radius)
        self.shape.friction = cfg["wall_friction"]
        self.shape.elasticity = 0.0
        self.shape.collision_type = ROBOT_COLLISION_TYPE
        space.add(self.body, self.shape)
        self._bp = self.body._body if FAST_BODY_ACCESS else None    # the cpBody * for drive_fast

    # -- inputs and outputs
    def set_inputs(self, side: int, duty_pct: float, sign: int) -> None:
        self.duty[side] = duty_pct / 100.0
        self.sign[side] = 1 if sign else 0

    def counts(self, side: int) -> int:
        return math.floor(self.travelled[side] / self.travel * 2000.0)

    def at_rest(self) -> bool:
        """Nothing can move: motors off, tyres, body and winding currents at zero."""
        return self._resting and self.duty[0] == 0.0 and self.duty[1] == 0.0

    # -- one physics step
    def _constants(self, dt: float) -> None:
        m = self.motors[0]
        cfg = self.cfg
        self._dt = dt
        self._decay = math.exp(-dt * m.r / m.l)
        self._a = dt / self.m_wheel
        self._p = dt / self.mass
        self._e = dt * self.half_track / self.inertia
        self._tq = self.gear * self.eta / self.r_wheel
        self._roll = cfg["rolling_coeff"] * self.n_wheel
        self._cc = cfg["castor_coeff"] * self.n_castor
        self._lever = cfg["castor_offset_m"]
        # drive_fast's constants in one tuple (one load instead of thirty), the part models' among
        # them; the folded ones are the same products and sums pre_step forms every step
        ml, mr = self.motors
        bat, bridge = self.battery, self.bridge
        self._fast_k = (self.half_track, bat.v0, bat.sag, bat.r, bridge.drop_v, bridge.drop_ohm,
                        self._gear_per_r, self._decay, self._tq, self._roll,
                        ml.ke, ml.r, ml.kt, ml.friction, mr.ke, mr.r, mr.kt, mr.friction,
                        self._cc, self._lever, self._cc * self._lever, self._a, self._p, self._e,
                        self._a + 2 * self._p, self._a + 2 * self._e * self.half_track,
                        self.f_max, 2 * self.f_max, -self.mass)

    def pre_step(self, dt: float, t_s: float) -> None:
        """Motor currents, tyre forces (no-slip unless friction-limited), forces onto the body."""
        if dt != self._dt:
            self._constants(dt)
        b = self.body
        th = b.angle
        c, s = math.cos(th), math.sin(th)
        vx, vy = b.velocity
        v = vx * c + vy * s
        vlat = -vx * s + vy * c
        om = b.angular_velocity
        h = self.half_track
        ml, mr = self.motors
        supply = self.battery.volts(t_s, abs(ml.current) + abs(mr.current))
        drive = [0.0, 0.0]
        u = self.u
        for i, m in ((0, ml), (1, mr)):
            omega_m = u[i] * self._gear_per_r
            volts = self.bridge.average_volts(self.duty[i], self.sign[i], supply, m.current)
            i_ss = (volts - m.ke * omega_m) / m.r
            m.current = i_ss + (m.current - i_ss) * self._decay
            drive[i] = (m.kt * m.current - m.friction * math.tanh(omega_m)) * self._tq \
                - self._roll * math.tanh(u[i] / V_SMOOTH)
        c_v = self._cc * math.tanh(v / V_SMOOTH)
        lever = self._lever
        c_om = self._cc * lever * math.tanh(om * lever / V_SMOOTH)
        a, p, e = self._a, self._p, self._e
        r_l = u[0] + a * drive[0] - v + p * c_v + h * om - e * c_om
        r_r = u[1] + a * drive[1] - v + p * c_v - h * om + e * c_om
        f_sum = (r_l + r_r) / (a + 2 * p)
        f_dif = (r_l - r_r) / (a + 2 * e * h)
        fmax = self.f_max
        f_l = (f_sum + f_dif) / 2
        f_r = (f_sum - f_dif) / 2
        f_l = fmax if f_l > fmax else (-fmax if f_l < -fmax else f_l)
        f_r = fmax if f_r > fmax else (-fmax if f_r < -fmax else f_r)
        u[0] += a * (drive[0] - f_l)
        u[1] += a * (drive[1] - f_r)
        lat_max = 2 * fmax
        f_lat = -self.mass * vlat / dt
        f_lat = lat_max if f_lat > lat_max else (-lat_max if f_lat < -lat_max else f_lat)
        f_fwd = f_l + f_r - c_v
        b.force = (f_fwd * c - f_lat * s, f_fwd * s + f_lat * c)
        b.torque = (f_r - f_l) * h - c_om
        self._speed = math.hypot(vx, vy)
        self._om = om

    def set_drive(self, kind: str) -> str:
        """`drive_fast` in C ("c": world/robot_c.py, when it builds and pymunk's C accessors are
        there) or in Python ("python"); returns the one that runs. The same floats either way."""
        from world import robot_c
        fn = robot_c.bind(self) if kind == "c" and self._bp is not None else None
        if fn is None:
            self.__dict__.pop("drive_fast", None)         # the method below
        else:
            self.drive_fast = fn
        return "c" if fn is not None else "python"

    def drive_fast(self, dt: float, t_s: float) -> float:
        """`pre_step` then `post_step` (which needs nothing from the space's step) in one call, on
        locals through the C accessors: every floating-point operation and its order kept, the part
        models (Battery.volts, L293D.average_volts, the motors) inlined for both wheels."""
        if dt != self._dt:
            self._constants(dt)
        (h, v0, sag, r_bat, drop_v, drop_ohm, gear_per_r, decay, tq, roll,
         ke_l, r_l_ohm, kt_l, fr_l, ke_r, r_r_ohm, kt_r, fr_r,
         cc, lever, cc_lever, a, p, e, den_sum, den_dif, fmax, lat_max, neg_mass) = self._fast_k
        bp = self._bp
        tanh = math.tanh
        th = _GET_ANGLE(bp)
        c, s = math.cos(th), math.sin(th)
        vel = _GET_VEL(bp)
        vx, vy = vel.x, vel.y
        v = vx * c + vy * s
        vlat = -vx * s + vy * c
        om = _GET_W(bp)
        ml, mr = self.motors
        il, ir = ml.current, mr.current
        supply = v0 - sag * t_s / 3600.0 - r_bat * (abs(il) + abs(ir))
        supply = supply if supply > 0.0 else 0.0                       # max(0.0, ...)
        u = self.u
        u0, u1 = u
        duty_l, duty_r = self.duty
        sign_l, sign_r = self.sign
        # left wheel
        omega_m = u0 * gear_per_r
        dv = supply - drop_v - drop_ohm * abs(il)
        dv = dv if dv > 0.0 else 0.0
        volts = (-dv if sign_l else dv) * duty_l
        i_ss = (volts - ke_l * omega_m) / r_l_ohm
        il = ml.current = i_ss + (il - i_ss) * decay
        d0 = (kt_l * il - fr_l * tanh(omega_m)) * tq - roll * tanh(u0 / V_SMOOTH)
        # right wheel
        omega_m = u1 * gear_per_r
        dv = supply - drop_v - drop_ohm * abs(ir)
        dv = dv if dv > 0.0 else 0.0
        volts = (-dv if sign_r else dv) * duty_r
        i_ss = (volts - ke_r * omega_m) / r_r_ohm
        ir = mr.current = i_ss + (ir - i_ss) * decay
        d1 = (kt_r * ir - fr_r * tanh(omega_m)) * tq - roll * tanh(u1 / V_SMOOTH)
        # castors, no-slip tyre forces within the friction limit, lateral grip
        c_v = cc * tanh(v / V_SMOOTH)
        c_om = cc_lever * tanh(om * lever / V_SMOOTH)
        r_l = u0 + a * d0 - v + p * c_v + h * om - e * c_om
        r_r = u1 + a * d1 - v + p * c_v - h * om + e * c_om
        f_sum = (r_l + r_r) / den_sum
        f_dif = (r_l - r_r) / den_dif
        f_l = (f_sum + f_dif) / 2
        f_r = (f_sum - f_dif) / 2
        f_l = fmax if f_l > fmax else (-fmax if f_l < -fmax else f_l)
        f_r = fmax if f_r > fmax else (-fmax if f_r < -fmax else f_r)
        u[0] = u0 = u0 + a * (d0 - f_l)
        u[1] = u1 = u1 + a * (d1 - f_r)
        f_lat = neg_mass * vlat / dt
        f_lat = lat_max if f_lat > lat_max else (-lat_max if f_lat < -lat_max else f_lat)
        f_fwd = f_l + f_r - c_v
        _SET_FORCE(bp, (f_fwd * c - f_lat * s, f_fwd * s + f_lat * c))
        _SET_TORQUE(bp, (f_r - f_l) * h - c_om)
        speed = self._speed = math.hypot(vx, vy)
        self._om = om
        # post_step
        travelled = self.travelled
        travelled[0] += u0 * dt
        travelled[1] += u1 * dt
        self._resting = (abs(u0) < 1e-7 and abs(u1) < 1e-7 and speed < 1e-7 and abs(om) < 1e-7
                         and abs(il) < 1e-7 and abs(ir) < 1e-7)
        return speed * dt

    def post_step(self, dt: float) -> float:
        """Advance the encoders; returns the distance the centre moved (at the step's start speed)."""
        u = self.u
        self.travelled[0] += u[0] * dt
        self.travelled[1] += u[1] * dt
        self._resting = (abs(u[0]) < 1e-7 and abs(u[1]) < 1e-7 and self._speed < 1e-7 and abs(self._om) < 1e-7
                         and abs(self.motors[0].current) < 1e-7 and abs(self.motors[1].current) < 1e-7)
        return self._speed * dt

    def snapshot(self) -> dict:
        b = self.body
        return {"position": [b.position.x, b.position.y], "heading_deg": math.degrees(b.angle),
                "velocity": [b.velocity.x, b.velocity.y], "angular_velocity": b.angular_velocity,
                "tyre_speed": list(self.u), "motor_current_a": [m.current for m in self.motors],
                "duty": list(self.duty), "sign": list(self.sign),
                "bridge_inputs": [self.bridge.inputs(self.duty[i] > 0, self.sign[i]) for i in (0, 1)],
                "counts": [self.counts(0), self.counts(1)]}
