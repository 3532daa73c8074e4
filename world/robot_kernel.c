/* Robot.drive_fast in C (world/robot_c.py builds it; world/robot.py calls it).

The same floating-point operations in the same order as drive_fast (and so as the reference
pre_step/post_step), compiled with -ffp-contract=off: cos, sin and tanh are libm's, which
Python's math module calls too; abs is fabs. The body is read and written through Chipmunk's
own accessors (cpBodyGetAngle, ...), whose addresses the caller passes. The speed's hypot stays
with the caller: Python's math.hypot is its own algorithm, not libm's. */
#include <math.h>

#define V_SMOOTH 1e-3            /* world/robot.py V_SMOOTH */

typedef struct { double x, y; } cpVect;
typedef double (*get_d)(void *);
typedef cpVect (*get_v)(void *);
typedef void (*set_v)(void *, cpVect);
typedef void (*set_d)(void *, double);

typedef struct {
    void *body;
    void *get_angle, *get_velocity, *get_angular_velocity, *set_force, *set_torque;
} rk_body;

/* K: Robot._fast_k, in its order. S in: t_s, dt, il, ir, u0, u1, duty_l, duty_r, sign_l,
   sign_r; out: S[2..5] the currents and tyre speeds, S[10..12] vx, vy, om. */
void rk_drive(const rk_body *B, const double *K, double *S)
{
    double h = K[0], v0 = K[1], sag = K[2], r_bat = K[3], drop_v = K[4], drop_ohm = K[5];
    double gear_per_r = K[6], decay = K[7], tq = K[8], roll = K[9];
    double ke_l = K[10], r_l_ohm = K[11], kt_l = K[12], fr_l = K[13];
    double ke_r = K[14], r_r_ohm = K[15], kt_r = K[16], fr_r = K[17];
    double cc = K[18], lever = K[19], cc_lever = K[20], a = K[21], p = K[22], e = K[23];
    double den_sum = K[24], den_dif = K[25], fmax = K[26], lat_max = K[27], neg_mass = K[28];
    double t_s = S[0], dt = S[1], il = S[2], ir = S[3], u0 = S[4], u1 = S[5];
    double duty_l = S[6], duty_r = S[7];
    int sign_l = S[8] != 0.0, sign_r = S[9] != 0.0;

    double th = ((get_d)B->get_angle)(B->body);
    double c = cos(th), s = sin(th);
    cpVect vel = ((get_v)B->get_velocity)(B->body);
    double vx = vel.x, vy = vel.y;
    double v = vx * c + vy * s;
    double vlat = -vx * s + vy * c;
    double om = ((get_d)B->get_angular_velocity)(B->body);
    double supply = v0 - sag * t_s / 3600.0 - r_bat * (fabs(il) + fabs(ir));
    supply = supply > 0.0 ? supply : 0.0;
    /* left wheel */
    double omega_m = u0 * gear_per_r;
    double dv = supply - drop_v - drop_ohm * fabs(il);
    dv = dv > 0.0 ? dv : 0.0;
    double volts = (sign_l ? -dv : dv) * duty_l;
    double i_ss = (volts - ke_l * omega_m) / r_l_ohm;
    il = i_ss + (il - i_ss) * decay;
    double d0 = (kt_l * il - fr_l * tanh(omega_m)) * tq - roll * tanh(u0 / V_SMOOTH);
    /* right wheel */
    omega_m = u1 * gear_per_r;
    dv = supply - drop_v - drop_ohm * fabs(ir);
    dv = dv > 0.0 ? dv : 0.0;
    volts = (sign_r ? -dv : dv) * duty_r;
    i_ss = (volts - ke_r * omega_m) / r_r_ohm;
    ir = i_ss + (ir - i_ss) * decay;
    double d1 = (kt_r * ir - fr_r * tanh(omega_m)) * tq - roll * tanh(u1 / V_SMOOTH);
    /* castors, no-slip tyre forces within the friction limit, lateral grip */
    double c_v = cc * tanh(v / V_SMOOTH);
    double c_om = cc_lever * tanh(om * lever / V_SMOOTH);
    double r_l = u0 + a * d0 - v + p * c_v + h * om - e * c_om;
    double r_r = u1 + a * d1 - v + p * c_v - h * om + e * c_om;
    double f_sum = (r_l + r_r) / den_sum;
    double f_dif = (r_l - r_r) / den_dif;
    double f_l = (f_sum + f_dif) / 2;
    double f_r = (f_sum - f_dif) / 2;
    f_l = f_l > fmax ? fmax : (f_l < -fmax ? -fmax : f_l);
    f_r = f_r > fmax ? fmax : (f_r < -fmax ? -fmax : f_r);
    u0 = u0 + a * (d0 - f_l);
    u1 = u1 + a * (d1 - f_r);
    double f_lat = neg_mass * vlat / dt;
    f_lat = f_lat > lat_max ? lat_max : (f_lat < -lat_max ? -lat_max : f_lat);
    double f_fwd = f_l + f_r - c_v;
    cpVect force = {f_fwd * c - f_lat * s, f_fwd * s + f_lat * c};
    ((set_v)B->set_force)(B->body, force);
    ((set_d)B->set_torque)(B->body, (f_r - f_l) * h - c_om);
    S[2] = il;
    S[3] = ir;
    S[4] = u0;
    S[5] = u1;
    S[10] = vx;
    S[11] = vy;
    S[12] = om;
}

/* for robot_c.py's check at load: libm's functions, which Python's math module calls */
double rk_libm(int which, double x) { return which == 0 ? cos(x) : which == 1 ? sin(x) : tanh(x); }
