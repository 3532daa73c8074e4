/*
 * The fuzzy-logic navigator of thesis chapter 5 (5.3.1-5.3.5) as a MicroC/OS-II task, in C.
 *
 * The thesis ran this controller only in simulation (5.3.6) and printed no code for it; this is
 * the Python rendering's navigator (controller/fuzzy.py for the maths, controller/behaviours/
 * fuzzy_navigator.py for the task), function for function, with the same defaults, policies and
 * protocol events (wire "fuzzy"); the reasons for each are argued in those docstrings and named
 * here where they act. Task set (fuzzy_navigator.py create_tasks): Acquire_Sonar_Data at 11 and
 * Fuzzy_Navigator at 16 (TASK_TARGET_PRIO, the slot of the listing's Goto_Target), every 50 ms:
 * dead-reckon, decide, drive with Set_Integral_Velocity.
 *
 * Exactness: only I/O costs virtual time, so the bus cycles are the Python's when every decision
 * gives the same wheel velocities. The arithmetic is done as the Python does it, in double and in
 * its order: numpy's sums are its pairwise summation (Np_Sum), np.mod / Python's % keep the
 * divisor's sign (Py_Mod), np.unwrap and np.linspace / np.arange are written out, math.hypot is
 * CPython's vector_norm (Py_Hypot; glibc's hypot differs in the last bit), round() is half to even.
 *
 * Not here: the decision plots (OUT/fuzzy/decision_*.png, drawn by matplotlib in the Python
 * host). OUT/fuzzy/decisions.jsonl is written line for line as the Python writes it.
 */
#include "includes.h"
#include <math.h>
#include <stdarg.h>
#include <strings.h>
#include <sys/stat.h>

#include "thesis.h"

/* The Python's roundings, operation by operation: no a * b + c fused into one rounding, whatever
 * -march the program is built with (numpy's own loops contract nothing for these operations). */
#pragma GCC optimize ("fp-contract=off")

#define LEFT    1
#define RIGHT   0
#define FORWARD 0
#define REVERSE 1

#define PERIOD_MS 50
#define COUNTS_PER_REV 2000
#define IN_PER_REV 8.29576
#define M_PER_IN 0.0254
#define SAMPLE_S 0.004096
#define COUNTER_BITS 24
#define BASE_VELOCITY 8
#define MAX_VELOCITY 16
#define ACCELERATION 15
#define STEER_TIME_S 1.0
#define MAX_TURN 3
#define KEEP_OFF_IN 10.0
#define KEEP_OFF_GAIN 4.0
#define SONAR_STALE_S 1.5
#define CLA_HOLD 0.1
#define TARGET_RADIUS_M 0.10
#define BODY_RADIUS_M 0.15
#define PATH_HALF_WIDTH_M 0.15
#define BEAM_HALF_DEG 15.0
#define BEAM_SAMPLES 7
#define CONTACT_IN 8.0
#define CONTACT_BEARING_DEG 0.0
#define PATH_LOOK_M 1.0
#define PATH_SWEEP_DEG 90.0
#define PATH_STEP_M 0.02
#define STOP_M 0.12
#define GO_M 0.45
#define DETOUR_LEVEL 0.5
#define DETOUR_OPEN_M GO_M
#define DETOUR_SIDE_MARGIN_IN 2.0
#define FINAL_APPROACH_M 0.40
#define FAR_IN 255.0
#define EPS 1e-12

#define IN_PER_COUNT (IN_PER_REV / COUNTS_PER_REV)
#define TRACK_IN (31.0 / M_PI)            /* Goto_Target's 31.0 in spin circumference */
#define DEG_TO_RAD (M_PI / 180.0)         /* math.radians, np.radians */
#define RAD_TO_DEG (180.0 / M_PI)         /* math.degrees, np.degrees */

#define NDIR 360                          /* DIRECTIONS: -179..180, 1 deg apart */
#define NSENS 8

/* The fuzzy inputs in the order sensor_inputs() builds them (its dict order), their bearings
 * (thesis convention, negative = left; the left diagonal at -60, robot.md section 6) and the
 * distance[] each reads. */
enum { FWD, RF, RT, RR, REAR, LR, LT, LF };
static const char *sensor_name[NSENS] = { "Forward", "Right_Forward", "Right", "Right_Rear",
                                          "Rear", "Left_Rear", "Left", "Left_Forward" };
static const double sensor_bearing[NSENS] = { 0.0, 45.0, 90.0, 135.0, 180.0, -135.0, -90.0, -60.0 };
static const int sensor_index[NSENS] = { -1, 1, 2, 3, 4, 5, 6, 7 };

/* Output terms and centres (5.3.5's table), indexed as DIRECTION_CENTRES names. */
enum { T_FORWARD, T_LEFT_FORWARD, T_RIGHT_FORWARD, T_LEFT, T_RIGHT, T_LEFT_REAR, T_RIGHT_REAR, T_REAR };
static const double term_centre[8] = { 0.0, -45.0, 45.0, -90.0, 90.0, -135.0, 135.0, 180.0 };
static const double target_centres[8] = { 0.0, -45.0, 45.0, -90.0, 90.0, -135.0, 135.0, 180.0 };

struct rule { double centre; int term; };
static const struct rule rules_as_printed[8] = {
    { 0.0, T_FORWARD }, { -45.0, T_LEFT }, { 45.0, T_RIGHT }, { -90.0, T_LEFT_FORWARD },
    { 90.0, T_RIGHT_FORWARD }, { -135.0, T_LEFT_REAR }, { 135.0, T_RIGHT_REAR }, { 180.0, T_REAR } };
static const struct rule rules_consistent[8] = {
    { 0.0, T_FORWARD }, { -45.0, T_LEFT_FORWARD }, { 45.0, T_RIGHT_FORWARD }, { -90.0, T_LEFT },
    { 90.0, T_RIGHT }, { -135.0, T_LEFT_REAR }, { 135.0, T_RIGHT_REAR }, { 180.0, T_REAR } };
static const struct rule rules_example[2] = { { 0.0, T_FORWARD }, { -45.0, T_LEFT_FORWARD } };

/* OBSTACLE_RULES: sensor -> Disallowed term, in the table's order. */
static const int obstacle_rule_sensor[8] = { FWD, LT, RT, LF, RF, LR, RR, REAR };
static const int obstacle_rule_term[8] = { T_FORWARD, T_LEFT, T_RIGHT, T_LEFT_FORWARD,
                                           T_RIGHT_FORWARD, T_LEFT_REAR, T_RIGHT_REAR, T_REAR };

/* NEAR_SHAPES (full, zero) per sensor, in sensor order; "5.3.2" has the forward (20, 50). */
static double near_full[NSENS] = { 18.0, 16.0, 14.0, 12.0, 10.0, 12.0, 14.0, 16.0 };
static double near_zero[NSENS] = { 36.0, 36.0, 30.0, 26.0, 22.0, 26.0, 30.0, 36.0 };

/* KEEP_OFF_SENSORS in its order, with their sides. */
static const int keep_off_sensor[4] = { LF, LT, RF, RT };
static const int keep_off_side[4] = { -1, -1, 1, 1 };

static double X[NDIR];                   /* DIRECTIONS */

/* ---------------------------------------------------------------- numerics as Python/numpy */

/* Python's float % and np.mod: the result has the divisor's sign. */
static double Py_Mod(double a, double b)
{
    double m = fmod(a, b);
    if (m != 0.0) { if ((b < 0) != (m < 0)) m += b; }
    else m = copysign(0.0, b);
    return m;
}

static double Wrap180(double a)
{
    double w = Py_Mod(a + 180.0, 360.0) - 180.0;
    return w == -180.0 ? 180.0 : w;
}

/* numpy's pairwise summation of doubles (np.sum, np.add.reduce). */
static double Np_Sum(const double *a, int n)
{
    if (n < 8) {
        double res = -0.0;
        int i;
        for (i = 0; i < n; i++) res += a[i];
        return res;
    }
    if (n <= 128) {
        double r[8], res;
        int i, j;
        for (j = 0; j < 8; j++) r[j] = a[j];
        for (i = 8; i < n - (n % 8); i += 8)
            for (j = 0; j < 8; j++) r[j] += a[i + j];
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) res += a[i];
        return res;
    }
    {
        int n2 = n / 2;
        n2 -= n2 % 8;
        return Np_Sum(a, n2) + Np_Sum(a + n2, n - n2);
    }
}

/* CPython's math.hypot (vector_norm: lossless squares and sums, one differential correction). */
static double Py_Hypot(double a, double b)
{
    double vec[2], max, scale, csum = 1.0, frac1 = 0.0, frac2 = 0.0, x, h, hi, lo, s;
    int max_e, i;

    vec[0] = fabs(a);
    vec[1] = fabs(b);
    max = vec[0] > vec[1] ? vec[0] : vec[1];
    if (isinf(max)) return max;
    if (isnan(a) || isnan(b)) return NAN;
    if (max == 0.0) return max;
    frexp(max, &max_e);
    if (max_e < -1023) return hypot(a, b);    /* subnormal coordinates: never met here */
    scale = ldexp(1.0, -max_e);
    for (i = 0; i < 2; i++) {
        x = vec[i] * scale;
        hi = x * x; lo = fma(x, x, -hi);
        s = csum + hi; frac2 += (csum - s) + hi;
        csum = s;
        frac1 += lo;
    }
    h = sqrt(csum - 1.0 + (frac1 + frac2));
    hi = -h * h; lo = fma(-h, h, -hi);
    s = csum + hi; frac2 += (csum - s) + hi;
    csum = s;
    frac1 += lo;
    x = csum - 1.0 + (frac1 + frac2);
    h += x / (2.0 * h);
    return h / scale;
}

/* Python's round(x) of a float: half to even (the default rounding mode's nearbyint). */
static int Py_Round(double x) { return (int)nearbyint(x); }

/* Python's round(x, n): the decimal nearest the exact value, read back. */
static double Py_Round_N(double x, int n)
{
    char buf[64];
    snprintf(buf, sizeof buf, "%.*f", n, x);
    return strtod(buf, NULL);
}

/* Python's repr of a float (json.dumps): the shortest digits that read back, in repr's layout. */
static void Py_Repr(char *out, size_t size, double v)
{
    char digits[40], *e;
    int p, exp10, nd, i;
    size_t o = 0;

    if (isnan(v)) { snprintf(out, size, "NaN"); return; }
    if (isinf(v)) { snprintf(out, size, v > 0 ? "Infinity" : "-Infinity"); return; }
    if (v == 0.0) { snprintf(out, size, signbit(v) ? "-0.0" : "0.0"); return; }
    for (p = 1; p <= 17; p++) {
        snprintf(digits, sizeof digits, "%.*e", p - 1, v);
        if (strtod(digits, NULL) == v) break;
    }
    e = strchr(digits, 'e');
    exp10 = atoi(e + 1);
    *e = '\0';
    {   /* the significant digits, without sign and point */
        char sig[40];
        int k = 0;
        for (i = 0; digits[i]; i++) if (isdigit((unsigned char)digits[i])) sig[k++] = digits[i];
        sig[k] = '\0';
        nd = k;
        if (v < 0) out[o++] = '-';
        if (exp10 >= -4 && exp10 < 16) {      /* repr: fixed notation for 1e-4 <= |v| < 1e16 */
            if (exp10 < 0) {
                o += (size_t)snprintf(out + o, size - o, "0.");
                for (i = 0; i < -exp10 - 1; i++) out[o++] = '0';
                o += (size_t)snprintf(out + o, size - o, "%s", sig);
            } else if (exp10 + 1 >= nd) {
                o += (size_t)snprintf(out + o, size - o, "%s", sig);
                for (i = 0; i < exp10 + 1 - nd; i++) out[o++] = '0';
                o += (size_t)snprintf(out + o, size - o, ".0");
            } else {
                for (i = 0; i <= exp10; i++) out[o++] = sig[i];
                out[o++] = '.';
                o += (size_t)snprintf(out + o, size - o, "%s", sig + exp10 + 1);
            }
        } else {
            out[o++] = sig[0];
            if (nd > 1) { out[o++] = '.'; o += (size_t)snprintf(out + o, size - o, "%s", sig + 1); }
            o += (size_t)snprintf(out + o, size - o, "e%c%02d", exp10 < 0 ? '-' : '+', abs(exp10));
        }
        out[o] = '\0';
    }
}

static double Clip01(double v) { return v < 0.0 ? 0.0 : (v > 1.0 ? 1.0 : v); }
static double Py_Max(double a, double b) { return b > a ? b : a; }   /* max(a, b): a unless b > a */
static double Py_Min(double a, double b) { return b < a ? b : a; }

/* ---------------------------------------------------------------- controller/fuzzy.py */

static double Trapezoid(double x, double centre)
{
    return Clip01((45.0 - fabs(Wrap180(x - centre))) / (45.0 - 22.5));
}

static double Triangle(double x, double centre)
{
    return Clip01((45.0 - fabs(Wrap180(x - centre))) / 45.0);
}

static double Near(double d, double full, double zero)
{
    if (d <= full) return 1.0;
    if (d >= zero) return 0.0;
    return (zero - d) / (zero - full);
}

#define MAX_RUNS 180
struct runs { int n, start[MAX_RUNS + 1], idx[NDIR]; };   /* run k: idx[start[k] .. start[k+1]) */

struct decision {
    double target_angle;
    double readings[NSENS];
    double desired[NDIR], disallowed[NDIR], fused[NDIR];
    double target_strengths[8], near[NSENS];
    int has[3];                          /* MOM, COA, CLA: an angle? */
    double angle[3];
    int tie, hold;                       /* flags "cla-tie", "cla-hold" (CLA only) */
    int none;                            /* flag "no-allowed-direction" */
};

enum { MOM, COA, CLA };
static const char *method_name[3] = { "MOM", "COA", "CLA" };

static void Subsets(const double *mu, struct runs *r)
{
    int on_all = 1, start = 0, step, i, k, open = 0;
    for (i = 0; i < NDIR; i++) if (!(mu[i] > EPS)) { on_all = 0; break; }
    r->n = 0;
    r->start[0] = 0;
    if (on_all) {
        for (i = 0; i < NDIR; i++) r->idx[i] = i;
        r->n = 1;
        r->start[1] = NDIR;
        return;
    }
    for (i = 0; i < NDIR; i++) if (!(mu[i] > EPS)) { start = i; break; }   /* argmin(on) */
    k = 0;
    for (step = 1; step <= NDIR; step++) {
        i = (start + step) % NDIR;
        if (mu[i] > EPS) { r->idx[k++] = i; open = 1; }
        else if (open) { r->n++; r->start[r->n] = k; open = 0; }
    }
    if (open) { r->n++; r->start[r->n] = k; }
}

/* subset_centroid: COA of one run, its angles unwrapped (np.unwrap) across +-180. */
static double Subset_Centroid(const double *mu, const struct runs *r, int k)
{
    double m[NDIR], p[NDIR], w[NDIR], cum = 0.0;
    int n = r->start[k + 1] - r->start[k], j;
    const int *idx = r->idx + r->start[k];

    for (j = 0; j < n; j++) { m[j] = mu[idx[j]]; p[j] = X[idx[j]] * DEG_TO_RAD; }
    for (j = 1; j < n; j++) {            /* np.unwrap(p): period 2 pi, discont pi */
        double dd = p[j] - p[0 + j - 1], ddmod, corr;
        ddmod = Py_Mod(dd - (-M_PI), 2 * M_PI) + (-M_PI);
        if (ddmod == -M_PI && dd > 0) ddmod = M_PI;
        corr = ddmod - dd;
        if (fabs(dd) < M_PI) corr = 0.0;
        cum = (j == 1) ? corr : cum + corr;
        w[j] = cum;
    }
    {
        double ang[NDIR];
        ang[0] = p[0];
        for (j = 1; j < n; j++) ang[j] = p[j] + w[j];
        for (j = 0; j < n; j++) p[j] = m[j] * ang[j];
    }
    return Wrap180((Np_Sum(p, n) / Np_Sum(m, n)) * RAD_TO_DEG);
}

static int Nearest_Direction(double angle)   /* argmin |wrap180(x - angle)| */
{
    int i, best = 0;
    double b = fabs(Wrap180(X[0] - angle));
    for (i = 1; i < NDIR; i++) {
        double v = fabs(Wrap180(X[i] - angle));
        if (v < b) { b = v; best = i; }
    }
    return best;
}

static int Run_Contains(const struct runs *r, int k, int i)
{
    int j;
    for (j = r->start[k]; j < r->start[k + 1]; j++) if (r->idx[j] == i) return 1;
    return 0;
}

/* cla_parts: 1 and the crisp angle, or 0 when mu is empty; *tie and *hold are its flags. */
static int Cla_Parts(const double *mu, const double *prefer, double hold, double *angle,
                     int *tie, int *held)
{
    static struct runs r;
    double areas[MAX_RUNS] = { 0 }, best, vals[NDIR], c, bestc = 0;
    int k, j, chosen = -1, tied = 0;

    *tie = *held = 0;
    Subsets(mu, &r);
    if (r.n == 0) return 0;
    for (k = 0; k < r.n; k++) {
        int n = r.start[k + 1] - r.start[k];
        for (j = 0; j < n; j++) vals[j] = mu[r.idx[r.start[k] + j]];
        areas[k] = Np_Sum(vals, n);
    }
    best = areas[0];
    for (k = 1; k < r.n; k++) if (areas[k] > best) best = areas[k];
    for (k = 0; k < r.n; k++) {
        if (areas[k] >= best - 1e-9) {
            tied++;
            c = fabs(Subset_Centroid(mu, &r, k));
            if (chosen < 0 || c < bestc) { chosen = k; bestc = c; }
        }
    }
    if (tied > 1) *tie = 1;
    if (prefer != NULL && hold > 0.0) {
        int i = Nearest_Direction(*prefer);
        for (k = 0; k < r.n; k++)
            if (Run_Contains(&r, k, i) && areas[k] >= hold * best && k != chosen) {
                chosen = k;
                *tie = 0;
                *held = 1;
            }
    }
    *angle = Subset_Centroid(mu, &r, chosen);
    return 1;
}

static int Defuzz_Cla(const double *mu, double *angle)
{
    int tie, held;
    return Cla_Parts(mu, NULL, 0.0, angle, &tie, &held);
}

static int Defuzz_Mom(const double *mu, double *angle)
{
    double top = mu[0], sel[NDIR];
    int i, n = 0;
    for (i = 1; i < NDIR; i++) if (mu[i] > top) top = mu[i];
    if (top <= EPS) return 0;
    for (i = 0; i < NDIR; i++) if (mu[i] >= top - 1e-9) sel[n++] = X[i];
    *angle = Np_Sum(sel, n) / n;
    return 1;
}

static int Defuzz_Coa(const double *mu, double *angle)
{
    double total = Np_Sum(mu, NDIR), mx[NDIR];
    int i;
    if (total <= EPS) return 0;
    for (i = 0; i < NDIR; i++) mx[i] = mu[i] * X[i];
    *angle = Np_Sum(mx, NDIR) / total;
    return 1;
}

/* The navigator's options (params) */
static int method = CLA;
static const struct rule *rules = rules_as_printed;
static int n_rules = 8;
static int front_policy;                 /* 0 min, 1 right (distance[0]), 2 left (distance[8]) */
static double cla_hold = CLA_HOLD;

/* decide(): fuzzify, infer, fuse, defuzzify once. */
static void Decide(double ta, const double *readings, const double *prefer, struct decision *d)
{
    double a = Wrap180(ta);
    int i, k, tie = 0, held = 0;

    d->target_angle = Wrap180(ta);
    memcpy(d->readings, readings, sizeof d->readings);
    for (k = 0; k < 8; k++) d->target_strengths[k] = Triangle(a, target_centres[k]);
    for (i = 0; i < NDIR; i++) d->desired[i] = 0.0;
    for (k = 0; k < n_rules; k++) {
        int c;
        double w = 0.0;
        for (c = 0; c < 8; c++) if (target_centres[c] == rules[k].centre) w = d->target_strengths[c];
        if (w > 0.0)
            for (i = 0; i < NDIR; i++)
                d->desired[i] = d->desired[i] + w * Trapezoid(X[i], term_centre[rules[k].term]);
    }
    for (i = 0; i < NDIR; i++) d->desired[i] = Clip01(d->desired[i]);

    for (k = 0; k < NSENS; k++) d->near[k] = Near(readings[k], near_full[k], near_zero[k]);
    for (i = 0; i < NDIR; i++) d->disallowed[i] = 0.0;
    for (k = 0; k < 8; k++) {
        double w = d->near[obstacle_rule_sensor[k]];
        if (w > 0.0)
            for (i = 0; i < NDIR; i++) {
                double t = Trapezoid(X[i], term_centre[obstacle_rule_term[k]]);
                double m = w < t ? w : t;                      /* np.minimum */
                d->disallowed[i] = d->disallowed[i] > m ? d->disallowed[i] : m;   /* np.maximum */
            }
    }
    for (i = 0; i < NDIR; i++) {
        double nd = 1.0 - d->disallowed[i];
        d->fused[i] = d->desired[i] < nd ? d->desired[i] : nd;
    }
    d->has[CLA] = Cla_Parts(d->fused, prefer, cla_hold, &d->angle[CLA], &tie, &held);
    d->has[MOM] = Defuzz_Mom(d->fused, &d->angle[MOM]);
    d->has[COA] = Defuzz_Coa(d->fused, &d->angle[COA]);
    d->tie = method == CLA ? tie : 0;
    d->hold = method == CLA ? held : 0;
    d->none = !d->has[method];
}

/* ---------------------------------------------------------------- fuzzy_navigator.py */

static long long Counts_Delta(long long new_c, long long old_c)
{
    long long span = 1LL << COUNTER_BITS, v = (new_c - old_c + span / 2) % span;
    if (v < 0) v += span;
    return v - span / 2;
}

static struct {
    double x, y, heading, travelled_m;
    int have_last;
    long last_l, last_r;
} odo;

static void Odometry_Update(long left_counts, long right_counts)
{
    double dl, dr, ds, dtheta, mid;
    if (!odo.have_last) {
        odo.have_last = 1;
        odo.last_l = left_counts;
        odo.last_r = right_counts;
        return;
    }
    dl = (double)Counts_Delta(left_counts, odo.last_l) * IN_PER_COUNT * M_PER_IN;
    dr = (double)Counts_Delta(right_counts, odo.last_r) * IN_PER_COUNT * M_PER_IN;
    odo.last_l = left_counts;
    odo.last_r = right_counts;
    ds = (dl + dr) / 2.0;
    dtheta = (dr - dl) / (TRACK_IN * M_PER_IN);
    mid = odo.heading * DEG_TO_RAD + dtheta / 2.0;
    odo.x += ds * cos(mid);
    odo.y += ds * sin(mid);
    odo.heading = Py_Mod(odo.heading + dtheta * RAD_TO_DEG, 360.0);
    odo.travelled_m += fabs(ds);
}

static double Target_Angle(double tx, double ty)
{
    double bearing = atan2(ty - odo.y, tx - odo.x) * RAD_TO_DEG;
    return Wrap180(odo.heading - bearing);
}

/* wheel_velocities(): (left, right) signed counts per sample towards steer (positive = right). */
static void Wheel_Velocities(double steer_deg, double speed, int *left, int *right)
{
    double theta = steer_deg * DEG_TO_RAD;
    double forward = BASE_VELOCITY * Py_Max(0.0, cos(theta)) * speed;
    double wheel_in_s = (theta / STEER_TIME_S) * TRACK_IN / 2.0;
    double turn = Py_Max(-MAX_TURN, Py_Min(MAX_TURN, wheel_in_s / IN_PER_COUNT * SAMPLE_S));
    *left = Py_Round(Py_Max(-MAX_VELOCITY, Py_Min(MAX_VELOCITY, forward + turn)));
    *right = Py_Round(Py_Max(-MAX_VELOCITY, Py_Min(MAX_VELOCITY, forward - turn)));
    if (*left == 0 && *right == 0 && fabs(steer_deg) >= 1.0) {
        *left = steer_deg > 0 ? 1 : -1;
        *right = -*left;
    }
}

#define ARC_MAX 51                        /* np.arange(0, 1 + 1e-9, 0.02) */

/* swept_arc(): the centre's positions along the arc at full forward speed; its length. */
static int Swept_Arc(double steer_deg, double ax[ARC_MAX], double ay[ARC_MAX])
{
    int left, right, n = 0, i;
    double v, kappa, s;
    Wheel_Velocities(steer_deg, 1.0, &left, &right);
    v = (left + right) / 2.0;
    if (v <= 0) return 0;
    kappa = (right - left) / (TRACK_IN * M_PER_IN) / v;
    for (i = 0; i < ARC_MAX; i++) {
        s = i * PATH_STEP_M;
        if (fabs(kappa) > 1e-9) {
            double phi;
            if (!(s * fabs(kappa) <= PATH_SWEEP_DEG * DEG_TO_RAD)) break;
            phi = s * kappa;
            ax[n] = sin(phi) / kappa;
            ay[n] = (1.0 - cos(phi)) / kappa;
        } else {
            ax[n] = s;
            ay[n] = 0.0;
        }
        n++;
    }
    return n;
}

static double path_half_width = PATH_HALF_WIDTH_M;

/* free_length(): how far the centre may follow the arc before the body's strip meets an
 * obstacle placed by any reading, and the side it lies on (+1 right, -1 left, 0 none). */
static double Free_Length(const double *readings, double steer_deg, double half_width, int *side)
{
    double ax[ARC_MAX], ay[ARC_MAX], px[NSENS * BEAM_SAMPLES], py[NSENS * BEAM_SAMPLES];
    int n = Swept_Arc(steer_deg, ax, ay), np_ = 0, k, b, i, j;

    *side = 0;
    if (n == 0) return 0.0;
    for (k = 0; k < NSENS; k++) {
        double r = readings[k], bearing = sensor_bearing[k], rad;
        int touching;
        if (!(r * M_PER_IN + BODY_RADIUS_M <= PATH_LOOK_M + half_width)) continue;
        touching = r <= CONTACT_IN && fabs(bearing) <= CONTACT_BEARING_DEG;
        rad = touching ? BODY_RADIUS_M : r * M_PER_IN + BODY_RADIUS_M;
        for (b = 0; b < BEAM_SAMPLES; b++) {        /* np.linspace(-15, 15, 7) = -15 + 5 b */
            double spread = (-(bearing + (b * 5.0 + -BEAM_HALF_DEG))) * DEG_TO_RAD;
            px[np_] = rad * cos(spread);
            py[np_] = rad * sin(spread);
            np_++;
        }
    }
    if (np_ == 0) return PATH_LOOK_M;
    for (i = 0; i < n; i++) {
        for (j = 0; j < np_; j++) {
            double dx = ax[i] - px[j], dy = ay[i] - py[j];
            if (sqrt(dx * dx + dy * dy) < half_width - 1e-9) break;
        }
        if (j < np_) break;
    }
    if (i == n) return PATH_LOOK_M;
    {
        int jn = i + 1 < n - 1 ? i + 1 : n - 1, best = 0;
        double hx, hy, g, bg = 0, rx, ry, cross;
        if (jn > i) { hx = ax[jn] - ax[i]; hy = ay[jn] - ay[i]; }
        else { int p = i - 1 > 0 ? i - 1 : 0; hx = ax[i] - ax[p]; hy = ay[i] - ay[p]; }
        if (hx == 0.0 && hy == 0.0) { hx = 1.0; hy = 0.0; }
        for (j = 0; j < np_; j++) {
            double dx = ax[i] - px[j], dy = ay[i] - py[j];
            g = sqrt(dx * dx + dy * dy);
            if (j == 0 || g < bg) { bg = g; best = j; }
        }
        rx = px[best] - ax[i];
        ry = py[best] - ay[i];
        cross = hx * ry - hy * rx;
        *side = cross > 0 ? -1 : 1;
    }
    return i * PATH_STEP_M;
}

static double Speed_Factor(double free_m)
{
    return Py_Min(1.0, Py_Max(0.0, (free_m - STOP_M) / (GO_M - STOP_M)));
}

static int Way_Shut(const struct decision *d, const double *readings)
{
    int side;
    double ta = d->target_angle;
    if (d->disallowed[Nearest_Direction(ta)] >= DETOUR_LEVEL) return 1;
    return fabs(ta) < 90.0 && Free_Length(readings, ta, path_half_width, &side) < DETOUR_OPEN_M;
}

static int Detour_Side(const double *readings, double off_deg)
{
    double fl = Py_Min(readings[LF], readings[LT]), fr = Py_Min(readings[RF], readings[RT]);
    if (fabs(fl - fr) >= DETOUR_SIDE_MARGIN_IN) return fl < fr ? 1 : -1;
    return off_deg < 0 ? -1 : 1;
}

/* detour_steering(): 1 and the angle (*edge: found on the obstacle's edge), or 0. */
static int Detour_Steering(const struct decision *d, int side, double *angle, int *edge)
{
    double half[NDIR], off, bo = 0;
    int i, found = 0, best = 0;
    for (i = 0; i < NDIR; i++) {
        off = Wrap180(X[i] - d->target_angle);
        half[i] = off * side > 0 ? d->fused[i] : 0.0;
    }
    *edge = 0;
    if (Defuzz_Cla(half, angle)) return 1;
    *edge = 1;
    for (i = 0; i < NDIR; i++) {
        off = Wrap180(X[i] - d->target_angle);
        if (off * side > 0 && d->disallowed[i] < DETOUR_LEVEL) {
            if (!found || fabs(off) < bo) { bo = fabs(off); best = i; }
            found = 1;
        }
    }
    if (!found) return 0;
    *angle = X[best];
    return 1;
}

static double Keep_Off(const double *readings, double limit)
{
    double bias = 0.0;
    int k;
    for (k = 0; k < 4; k++)
        bias -= keep_off_side[k] * KEEP_OFF_GAIN * Py_Max(0.0, limit - readings[keep_off_sensor[k]]);
    return bias;
}

static double Least_Disallowed(const struct decision *d)
{
    double m = d->disallowed[0], bo = 0, best = 0;
    int i, first = 1;
    for (i = 1; i < NDIR; i++) if (d->disallowed[i] < m) m = d->disallowed[i];
    for (i = 0; i < NDIR; i++)
        if (d->disallowed[i] <= m + 1e-9) {
            double off = fabs(Wrap180(X[i] - d->target_angle));
            if (first || off < bo) { bo = off; best = X[i]; first = 0; }
        }
    return best;
}

/* ---------------------------------------------------------------- the navigator's state */

static struct {
    double tx, ty;
    int has_goal;
    double goal;
    int holding, waiting, stale, keeping_off, blocked, approaching, done;
    int on_edge, side;                   /* side: 0 none, -1 left, +1 right */
    int detour_off;
    double radius, keep_off_in, final_approach;
    long long stale_ns;
    int has_packet;
    unsigned long long last_packet_ns;
    int have_velocities, vl, vr;
    FILE *log;
    long decisions;
} nav;

static char fbuf[4096];

static void Protocol(const char *what, const char *fields)
{
    snprintf(fbuf, sizeof fbuf, "\"wire\": \"fuzzy\", \"what\": \"%s\"%s%s", what,
             fields && *fields ? ", " : "", fields ? fields : "");
    rt_event("protocol", fbuf);
}

static void Num(char *out, size_t size, double v)   /* a JSON number the host reads back as v */
{
    Py_Repr(out, size, v);
}

static int Parse_Floats(const char *text, double *v, int n)
{
    int k = 0;
    char *end;
    while (text && *text && k < n) {
        v[k++] = strtod(text, &end);
        if (end == text) return 0;
        text = end;
        while (*text == ',' || *text == ' ' || *text == '(' || *text == ')') text++;
    }
    return k == n;
}

int Fuzzy_Init(void)
{
    const char *s;
    double start[3], target[2];
    int i;

    for (i = 0; i < NDIR; i++) X[i] = -179 + i;
    if (!Parse_Floats(Param("target", NULL), target, 2)) {
        fprintf(stderr, "fuzzy navigator: params['target'] must be 2 numbers, got %s\n",
                Param("target", "None"));
        return 0;
    }
    if (!Parse_Floats(Param("start", NULL), start, 3)) {
        fprintf(stderr, "fuzzy navigator: params['start'] must be 3 numbers, got %s\n",
                Param("start", "None"));
        return 0;
    }
    nav.tx = target[0];
    nav.ty = target[1];
    odo.x = start[0];
    odo.y = start[1];
    odo.heading = start[2];
    s = Param("defuzz", "CLA");
    for (method = 0; method < 3; method++) if (strcasecmp(s, method_name[method]) == 0) break;
    if (method == 3) { fprintf(stderr, "defuzz='%s': not one of MOM, COA, CLA\n", s); return 0; }
    s = Param("fuzzy_rules", "as-printed");
    if (strcmp(s, "consistent") == 0) rules = rules_consistent;
    else if (strcmp(s, "example") == 0) { rules = rules_example; n_rules = 2; }
    else if (strcmp(s, "as-printed") != 0) { fprintf(stderr, "fuzzy_rules='%s'?\n", s); return 0; }
    if (strcmp(Param("near_shapes", "5.3.5"), "5.3.2") == 0) { near_full[FWD] = 20.0; near_zero[FWD] = 50.0; }
    s = Param("front_sensor", "min");
    front_policy = strcmp(s, "right") == 0 ? 1 : (strcmp(s, "left") == 0 ? 2 : 0);
    cla_hold = atof(Param("cla_hold", "0.1"));
    nav.radius = atof(Param("target_radius_m", "0.10"));
    nav.keep_off_in = atof(Param("keep_off_in", "10.0"));
    nav.stale_ns = (long long)(atof(Param("sonar_stale_s", "1.5")) * 1e9);
    s = Param("detour", "side");
    if (strcmp(s, "off") == 0) nav.detour_off = 1;
    else if (strcmp(s, "side") != 0) { fprintf(stderr, "detour='%s': not one of side, off\n", s); return 0; }
    path_half_width = atof(Param("path_half_width_m", "0.15"));
    nav.final_approach = atof(Param("final_approach_m", "0.40"));
    return 1;
}

void Fuzzy_Packet(void)
{
    nav.has_packet = 1;
    nav.last_packet_ns = rt_now_ns();
}

static void Read_Odometry(void)
{
    long l = Read_Actual_Counts(LEFT);
    long r = Read_Actual_Counts(RIGHT);
    Odometry_Update(l, r);
}

/* drive(): integral-velocity commands, only when they change. */
static void Drive(int left, int right)
{
    if (nav.have_velocities && nav.vl == left && nav.vr == right) return;
    Set_Integral_Velocity(LEFT, (unsigned char)abs(left), ACCELERATION, left < 0 ? REVERSE : FORWARD);
    Set_Integral_Velocity(RIGHT, (unsigned char)abs(right), ACCELERATION, right < 0 ? REVERSE : FORWARD);
    nav.have_velocities = 1;
    nav.vl = left;
    nav.vr = right;
}

static void Arrive(double dist)
{
    char reason[200], a[40], b[40], c[40], f[200];
    Drive(0, 0);
    nav.done = 1;
    snprintf(reason, sizeof reason, "reached target (%.3f, %.3f) m: %.3f m by odometry (radius %.2f m)",
             nav.tx, nav.ty, dist, nav.radius);
    rt_result("success", reason);
    Num(a, sizeof a, Py_Round_N(odo.x, 4));
    Num(b, sizeof b, Py_Round_N(odo.y, 4));
    Num(c, sizeof c, Py_Round_N(dist, 4));
    snprintf(f, sizeof f, "\"what\": \"reached\", \"x\": %s, \"y\": %s, \"distance_m\": %s", a, b, c);
    rt_event("target", f);
    if (nav.log) { fclose(nav.log); nav.log = NULL; }
}

static int Sonar_Stale(void)
{
    int stale;
    if (!nav.has_packet) return 0;
    stale = (long long)(rt_now_ns() - nav.last_packet_ns) > nav.stale_ns;
    if (stale) {
        Drive(0, 0);
        if (!nav.stale) {
            char v[40], f[160];
            Num(v, sizeof v, Py_Round_N(nav.last_packet_ns / 1e9, 6));
            snprintf(f, sizeof f, "\"last_packet_s\": %s, \"detail\": \"no sonar packet: standing still\"", v);
            Protocol("sonar-stale", f);
        }
    }
    nav.stale = stale;
    return stale;
}

static void Beyond_Target(double *readings, double dist)
{
    int near = dist <= nav.final_approach, k;
    if (near && !nav.approaching) {
        char v[40], f[80];
        Num(v, sizeof v, Py_Round_N(dist, 4));
        snprintf(f, sizeof f, "\"distance_m\": %s", v);
        Protocol("final-approach", f);
    }
    nav.approaching = near;
    if (!near) return;
    for (k = 0; k < NSENS; k++) if (readings[k] * M_PER_IN > dist) readings[k] = FAR_IN;
}

/* detour_steer(): params["detour"] = "side" keeps to one side of the target while it is shut.
 * Returns whether there is a steering angle. */
static int Detour_Steer(const struct decision *d, const double *readings, int has, double *steer)
{
    double angle = 0;
    int edge, got;
    char a[40], b[40], f[200];
    if (nav.detour_off || method != CLA || (!has && nav.side == 0)) return has;
    if (!Way_Shut(d, readings)) {
        nav.side = 0;
        nav.on_edge = 0;
        return has;
    }
    if (nav.side == 0) {
        nav.side = Detour_Side(readings, Wrap180(*steer - d->target_angle));
        Num(a, sizeof a, Py_Round_N(d->target_angle, 3));
        Num(b, sizeof b, Py_Round_N(*steer, 3));
        snprintf(f, sizeof f, "\"side\": \"%s\", \"target_angle\": %s, \"steer\": %s",
                 nav.side > 0 ? "right" : "left", a, b);
        Protocol("detour", f);
    }
    got = Detour_Steering(d, nav.side, &angle, &edge);
    if (edge && !nav.on_edge) {
        if (got) Num(a, sizeof a, Py_Round_N(angle, 3));
        else snprintf(a, sizeof a, "null");
        snprintf(f, sizeof f, "\"side\": \"%s\", \"steer\": %s", nav.side > 0 ? "right" : "left", a);
        Protocol("detour-edge", f);
    }
    nav.on_edge = edge;
    if (got) *steer = angle;
    return got;
}

static void Forward_Speed(const double *readings, double steer, int *left, int *right)
{
    int side, blocked;
    double free_m = Free_Length(readings, steer, path_half_width, &side);
    Wheel_Velocities(steer, Speed_Factor(free_m), left, right);
    blocked = *left == 0 && *right == 0;
    if (blocked) {
        *left = side > 0 ? -1 : 1;
        *right = -*left;
        if (!nav.blocked) {
            char a[40], b[40], f[120];
            Num(a, sizeof a, Py_Round_N(steer, 3));
            Num(b, sizeof b, Py_Round_N(free_m, 3));
            snprintf(f, sizeof f, "\"steer\": %s, \"free_m\": %s", a, b);
            Protocol("path-blocked", f);
        }
    }
    nav.blocked = blocked;
}

static void Record(const struct decision *d, double steer, int left, int right);

/* step(): odometry, arrival, one fuzzy decision and its motor commands. */
static void Step(void)
{
    static struct decision d;
    double dist, readings[NSENS], prefer, steer = 0;
    int k, any = 0, left, right, has, holding;
    char a[40], b[40], f[200];

    Read_Odometry();
    if (nav.done) return;
    dist = Py_Hypot(nav.tx - odo.x, nav.ty - odo.y);
    if (dist <= nav.radius) { Arrive(dist); return; }
    for (k = 0; k < 9; k++) any |= distance[k] != 0;
    if (!any) {
        Drive(0, 0);
        if (!nav.waiting) Protocol("waiting-for-sonar", "\"detail\": \"distance[0..8] all 0: standing still\"");
        nav.waiting = 1;
        return;
    }
    nav.waiting = 0;
    if (Sonar_Stale()) return;

    /* sensor_inputs(): the front pair by the front policy, then the rest */
    readings[FWD] = front_policy == 1 ? distance[0] : front_policy == 2 ? distance[8]
                  : (distance[8] < distance[0] ? distance[8] : distance[0]);
    for (k = 1; k < NSENS; k++) readings[k] = distance[sensor_index[k]];
    Beyond_Target(readings, dist);

    if (nav.has_goal) prefer = Wrap180(odo.heading - nav.goal);
    Decide(Target_Angle(nav.tx, nav.ty), readings, nav.has_goal ? &prefer : NULL, &d);
    has = d.has[method];
    if (has) steer = d.angle[method];
    has = Detour_Steer(&d, readings, has, &steer);
    holding = d.hold && nav.side == 0;
    if (holding && !nav.holding) {
        double largest = 0;
        Defuzz_Cla(d.fused, &largest);
        Num(a, sizeof a, Py_Round_N(steer, 3));
        Num(b, sizeof b, Py_Round_N(largest, 3));
        snprintf(f, sizeof f, "\"kept\": %s, \"largest\": %s", a, b);
        Protocol("cla-hold", f);
    }
    nav.holding = holding;
    if (!has) {
        steer = Least_Disallowed(&d);
        Wheel_Velocities(steer >= 0 ? 90.0 : -90.0, 1.0, &left, &right);   /* spin in place */
        Num(a, sizeof a, steer);
        snprintf(f, sizeof f, "\"turn_towards\": %s", a);
        Protocol("no-allowed-direction", f);
    } else {
        double bias = Keep_Off(readings, nav.keep_off_in);
        if (bias != 0.0 && !nav.keeping_off) {
            Num(a, sizeof a, Py_Round_N(bias, 3));
            snprintf(f, sizeof f, "\"bias\": %s", a);
            Protocol("keep-off", f);
        }
        nav.keeping_off = bias != 0.0;
        steer = Wrap180(steer + bias);
        Forward_Speed(readings, steer, &left, &right);
    }
    if (d.tie && nav.side == 0) {
        Num(a, sizeof a, steer);
        snprintf(f, sizeof f, "\"chosen\": %s", a);
        Protocol("cla-tie", f);
    }
    nav.goal = Py_Mod(odo.heading - steer, 360.0);
    nav.has_goal = 1;
    Drive(left, right);
    Record(&d, steer, left, right);
}

void Fuzzy_Navigator(void *data)
{
    const char *out = Param("out_dir", NULL);
    data = data;
    /* begin(): the listing's motor start-up, then the first odometry reading */
    Clear_Motor_Flag_Registers();
    Reset_Motor_Counters();
    rt_behaviour("fuzzy");
    Read_Odometry();
    if (out != NULL) {                   /* the runtime made OUT the working directory */
        mkdir("fuzzy", 0777);
        nav.log = fopen("fuzzy/decisions.jsonl", "w");
    }
    while (1) {
        Step();
        OSTimeDlyHMSM(0, 0, 0, PERIOD_MS);
    }
}

/* ---------------------------------------------------------------- decisions.jsonl
 * One line per decision, as json.dumps(line, sort_keys=True, separators=(",", ":")) writes
 * the Python's (fuzzy_navigator.py record, fuzzy.py Decision.summary). */

static size_t Put(char *out, size_t o, size_t size, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
static size_t Put(char *out, size_t o, size_t size, const char *fmt, ...)
{
    va_list ap;
    if (o >= size) return o;
    va_start(ap, fmt);
    o += (size_t)vsnprintf(out + o, size - o, fmt, ap);
    va_end(ap);
    return o < size ? o : size;
}

static size_t Put_Num(char *out, size_t o, size_t size, double v)
{
    char n[40];
    Py_Repr(n, sizeof n, v);
    return Put(out, o, size, "%s", n);
}

static size_t Put_Angle(char *out, size_t o, size_t size, int has, double v)
{
    if (!has) return Put(out, o, size, "null");
    return Put_Num(out, o, size, Py_Round_N(v, 6));
}

static size_t Put_Digest(char *out, size_t o, size_t size, const double *mu)
{
    int i, at = 0;
    for (i = 1; i < NDIR; i++) if (mu[i] > mu[at]) at = i;          /* np.argmax: first max */
    o = Put(out, o, size, "{\"area\":");
    o = Put_Num(out, o, size, Py_Round_N(Np_Sum(mu, NDIR), 6));
    o = Put(out, o, size, ",\"at\":");
    o = Put_Num(out, o, size, X[at]);
    o = Put(out, o, size, ",\"max\":");
    o = Put_Num(out, o, size, Py_Round_N(mu[at], 6));
    return Put(out, o, size, "}");
}

/* The keys of a dict, sorted as json.dumps(sort_keys=True) sorts them (by code point). */
static int By_Name(const void *a, const void *b)
{
    return strcmp(sensor_name[*(const int *)a], sensor_name[*(const int *)b]);
}

static void Record(const struct decision *d, double steer, int left, int right)
{
    static char line[16384];
    static struct runs r;
    size_t o = 0, size = sizeof line;
    int order[NSENS], k, first;
    long n = nav.decisions++;
    char key[16];

    if (nav.log == NULL) return;
    for (k = 0; k < NSENS; k++) order[k] = k;
    qsort(order, NSENS, sizeof order[0], By_Name);

    o = Put(line, o, size, "{\"angles\":{");
    for (k = 0; k < 3; k++) {       /* keys COA, CLA, MOM sorted: CLA, COA, MOM */
        static const int sorted[3] = { CLA, COA, MOM };
        o = Put(line, o, size, "%s\"%s\":", k ? "," : "", method_name[sorted[k]]);
        o = Put_Angle(line, o, size, d->has[sorted[k]], d->angle[sorted[k]]);
    }
    o = Put(line, o, size, "},\"desired\":");
    o = Put_Digest(line, o, size, d->desired);
    o = Put(line, o, size, ",\"disallowed\":");
    o = Put_Digest(line, o, size, d->disallowed);
    o = Put(line, o, size, ",\"flags\":[");
    first = 1;
    if (d->tie) { o = Put(line, o, size, "\"cla-tie\""); first = 0; }
    if (d->hold) { o = Put(line, o, size, "%s\"cla-hold\"", first ? "" : ","); first = 0; }
    if (d->none) o = Put(line, o, size, "%s\"no-allowed-direction\"", first ? "" : ",");
    o = Put(line, o, size, "],\"fused\":");
    o = Put_Digest(line, o, size, d->fused);
    o = Put(line, o, size, ",\"method\":\"%s\",\"n\":%ld,\"near\":{", method_name[method], n);
    first = 1;
    for (k = 0; k < NSENS; k++) {
        int s = order[k];
        if (d->near[s] == 0.0) continue;
        o = Put(line, o, size, "%s\"%s\":", first ? "" : ",", sensor_name[s]);
        o = Put_Num(line, o, size, Py_Round_N(d->near[s], 6));
        first = 0;
    }
    o = Put(line, o, size, "},\"pose\":[");
    o = Put_Num(line, o, size, Py_Round_N(odo.x, 4));
    o = Put(line, o, size, ",");
    o = Put_Num(line, o, size, Py_Round_N(odo.y, 4));
    o = Put(line, o, size, ",");
    o = Put_Num(line, o, size, Py_Round_N(odo.heading, 4));
    o = Put(line, o, size, "],\"readings\":{");
    for (k = 0; k < NSENS; k++) {
        o = Put(line, o, size, "%s\"%s\":", k ? "," : "", sensor_name[order[k]]);
        o = Put_Num(line, o, size, d->readings[order[k]]);
    }
    o = Put(line, o, size, "},\"side\":");
    o = nav.side ? Put(line, o, size, "%d", nav.side) : Put(line, o, size, "null");
    o = Put(line, o, size, ",\"steer\":");
    o = Put_Num(line, o, size, Py_Round_N(steer, 3));
    Subsets(d->fused, &r);
    o = Put(line, o, size, ",\"subsets\":%d,\"t\":", r.n);
    o = Put_Num(line, o, size, Py_Round_N(rt_now_ns() / 1e9, 6));
    o = Put(line, o, size, ",\"target_angle\":");
    o = Put_Num(line, o, size, Py_Round_N(d->target_angle, 6));
    o = Put(line, o, size, ",\"target_strengths\":{");
    {   /* str(centre) keys, sorted as strings: "-135.0" < "-45.0" < "-90.0" < "0.0" < ... */
        static const char *names[8] = { "0.0", "-45.0", "45.0", "-90.0", "90.0", "-135.0", "135.0", "180.0" };
        int idx[8], i, j;
        for (i = 0; i < 8; i++) idx[i] = i;
        for (i = 1; i < 8; i++)
            for (j = i; j > 0 && strcmp(names[idx[j - 1]], names[idx[j]]) > 0; j--) {
                int t = idx[j]; idx[j] = idx[j - 1]; idx[j - 1] = t;
            }
        first = 1;
        for (i = 0; i < 8; i++) {
            int in_rules = 0;
            for (j = 0; j < n_rules; j++) in_rules |= rules[j].centre == target_centres[idx[i]];
            if (!in_rules || d->target_strengths[idx[i]] == 0.0) continue;
            snprintf(key, sizeof key, "%s", names[idx[i]]);
            o = Put(line, o, size, "%s\"%s\":", first ? "" : ",", key);
            o = Put_Num(line, o, size, Py_Round_N(d->target_strengths[idx[i]], 6));
            first = 0;
        }
    }
    o = Put(line, o, size, "},\"velocities\":[%d,%d]}\n", left, right);
    fputs(line, nav.log);
    fflush(nav.log);
}
