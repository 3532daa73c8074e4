/* The sonar ping of world/sonar.py's ReferenceAcoustics in C (world/sonar_c.py builds and drives it).

Every path kind, in the reference's order, with the reference's expressions, one candidate at a
time: the same floats, the same kept paths, so the noise draws (made by the caller, numpy's
generators) meet the same candidates. Exactness rests on three things:
  - elementwise + - * / sqrt are IEEE-exact; this file is compiled with -O2 -ffp-contract=off
    (no fused multiply-add where numpy rounds twice, no -ffast-math);
  - arccos, degrees, log10, exp, arctan2, cos, sin are numpy's own inner loops (their float64 entry
    in the ufunc's loop table, called on one element): numpy may use SIMD versions that differ from
    libm in the last bit, so libm is used only for the culling bounds, which have slack;
  - the two dot products numpy hands to BLAS (the floor ray's `d @ n`, the circles' `cp @ d`) are
    rounded as that BLAS rounds them on this CPU (OpenBLAS's kernels differ: one fused
    multiply-add, one way or the other, or none), which sonar_c.py finds out when it loads the
    kernel; it checks all of this against numpy then and falls back to numpy if anything differs.
Candidates whose level bound (the pattern's best value over a face, the least path) cannot pass
the keep test are skipped before their exact evaluation, as in SonarAcoustics. */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define EPS 1e-6
#define MAX_RANGE_M 10.7
#define FLOOR_BOUNCES 2
#define MULTIPLES 20
#define MULTIPLE_MAX_M 0.6
#define MULTI_ECHO_NS 444000
#define CULL_DEG 0.2
#define NEAR_M 0.01
#define BOX_TOL_M 1e-3

/* ---- numpy's inner loops */
typedef void (*loop_t)(char **, const ptrdiff_t *, const ptrdiff_t *, void *);
enum { F_ACOS, F_DEG, F_LOG10, F_EXP, F_ATAN2, F_COS, F_SIN, NF };
static loop_t LOOP[NF];
static void *LDATA[NF];

typedef struct {            /* the head of numpy's PyUFuncObject (numpy/ufuncobject.h) */
    ptrdiff_t ob_refcnt;
    void *ob_type;
    int nin, nout, nargs, identity;
    void **functions;
    void *const *data;
    int ntypes, reserved1;
    const char *name;
    const char *types;
} ufunc_head;

#define NPY_DOUBLE_NUM 12

int sk_set_loop(int which, void *ufunc, const char *name, int nin)
{
    ufunc_head *uf = (ufunc_head *)ufunc;
    if (which < 0 || which >= NF || strcmp(uf->name, name) != 0 || uf->nin != nin
        || uf->nout != 1 || uf->nargs != nin + 1)
        return 0;
    for (int i = 0; i < uf->ntypes; i++) {
        const char *t = uf->types + (ptrdiff_t)i * uf->nargs;
        int ok = 1;
        for (int j = 0; j < uf->nargs; j++)
            ok &= t[j] == NPY_DOUBLE_NUM;
        if (ok && uf->functions[i]) {
            LOOP[which] = (loop_t)uf->functions[i];
            LDATA[which] = uf->data ? uf->data[i] : NULL;
            return 1;
        }
    }
    return 0;
}

static double f1(int k, double x)
{
    double y;
    char *a[2] = {(char *)&x, (char *)&y};
    ptrdiff_t n = 1, s[2] = {8, 8};
    LOOP[k](a, &n, s, LDATA[k]);
    return y;
}

static double f2(int k, double x, double x2)
{
    double y;
    char *a[3] = {(char *)&x, (char *)&x2, (char *)&y};
    ptrdiff_t n = 1, s[3] = {8, 8, 8};
    LOOP[k](a, &n, s, LDATA[k]);
    return y;
}

/* numpy's loop over n contiguous elements (in place allowed: numpy's loops accept it) */
static void fn(int k, const double *x, double *y, ptrdiff_t n)
{
    if (n <= 0)
        return;
    char *a[2] = {(char *)x, (char *)y};
    ptrdiff_t s[2] = {8, 8};
    LOOP[k](a, &n, s, LDATA[k]);
}

/* ---- 2-vector dot products rounded as numpy's BLAS rounds them: 0 a0 b0 + a1 b1, 1 one fused
   multiply-add onto a0 b0, 2 onto a1 b1 (sk_set_dots: for `d @ n`, and `cp @ d` of 1 and of
   more rows) */
static int DOT_MODE, MV1_MODE, MVN_MODE;

static inline double dot2(int mode, double ax, double ay, double bx, double by)
{
    return mode == 1 ? fma(ay, by, ax * bx) : mode == 2 ? fma(ax, bx, ay * by) : ax * bx + ay * by;
}

void sk_set_dots(int dot, int mv1, int mvn)
{
    DOT_MODE = dot;
    MV1_MODE = mv1;
    MVN_MODE = mvn;
}

/* ---- the model (arrays owned by the Python object) */
typedef struct {
    int nw, nv, nc;
    const double *a, *b, *e, *n, *refl, *lo, *hi, *len2;   /* faces: (nw, 2) or (nw,) */
    const uint8_t *rough;
    int any_rough;
    const double *verts;                                   /* (nv, 2) */
    const double *cc, *cr, *crefl;                         /* circles */
    int ntheta;
    const double *theta, *pat, *pat_sup;                   /* the pattern table */
    const double *pat_slope;
    double theta_inv_step;
    int nrays;
    const double *rays;
    int nrho;
    const double *rho;
    const double *rho_path, *rho_level, *rho_keep;  /* per rho: path, level less the loss, keep test's bar */
    int nm;
    const double *m_logr, *m_db;                           /* M(r) table: log10 r, dB */
    int nneed;
    const double *need_tab;
    double need_inv_step, cull_db;
    const double *edge_tab;        /* (nneed,): the edge level bound at each grid half length */
    const double *cyl_tab;         /* (nc, nneed): 10 log10(r / (r + half)) at each grid half length */
    double edge_db, diffuse_db, floor_db, height;
    int has_floor;
    double five_sigma, sigma, mult_db, mult_range, rsig, rfrac, c, carrier;
} sk_model;

typedef struct sk_work {
    int cap, len, n;               /* candidates kept; the ping's fired transducers */
    int *code, *slot;              /* code = receiver + n * sender; slot = receiver */
    double *path, *level;
    uint8_t *floor;
    uint8_t *near;
    /* per sensor and face: least distance, best one-way pattern, least angle (bounds only) */
    int rcap;
    double *rdist, *rbest, *rtheta;
    /* scratch */
    int scap;
    double *s1, *s2, *s3;
    int *i1, *i2, *i3;
    int *pairs, npairs, pcap;      /* the corner kind's (face 1, face 2) rows of the ping */
    double *sel;
    double *chalf, *vdist;         /* per ping: circle half-path bounds (n*n, nc), sensor-vertex distances */
    int ccap, vcap;
    double *bt;                    /* batches of a kind's candidates: 8 rows of bcap */
    int bcap;
} sk_work;

static int grow(void **p, size_t want, size_t size)
{
    void *q = realloc(*p, want * size);
    if (!q)
        return 0;
    *p = q;
    return 1;
}

sk_work *sk_work_new(void) { return calloc(1, sizeof(sk_work)); }

void sk_work_free(sk_work *w)
{
    if (!w)
        return;
    free(w->code); free(w->slot); free(w->path); free(w->level); free(w->floor); free(w->near);
    free(w->rdist); free(w->rbest); free(w->rtheta);
    free(w->s1); free(w->s2); free(w->s3); free(w->i1); free(w->i2); free(w->i3); free(w->pairs); free(w->sel);
    free(w->chalf); free(w->vdist); free(w->bt);
    free(w);
}

/* ---- numpy's elementwise semantics */
static inline double npmax(double x, double y) { return (x >= y || x != x) ? x : y; }
static inline double npmin(double x, double y) { return (x <= y || x != x) ? x : y; }
static inline double npclip(double x, double lo, double hi) { return npmin(npmax(x, lo), hi); }
static inline double norm2(double x, double y) { return sqrt(x * x + y * y); }

/* np.interp over an increasing table; inv_step > 0: a first guess of the interval for a table of
   about equal steps (then found exactly: the j with xp[j] <= x < xp[j + 1], as numpy's search);
   slopes: the table's (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]), as numpy forms them, or NULL */
static double interp_g(double x, const double *xp, const double *fp, int n, double inv_step,
                       const double *slopes)
{
    if (x != x)
        return x;
    if (x < xp[0])
        return fp[0];
    if (x > xp[n - 1])
        return fp[n - 1];
    if (x == xp[n - 1])
        return fp[n - 1];
    int j;
    if (inv_step > 0) {
        double g = (x - xp[0]) * inv_step;
        j = g < (double)(n - 2) ? (int)g : n - 2;
        while (j > 0 && xp[j] > x)
            j--;
        while (j < n - 2 && xp[j + 1] <= x)
            j++;
    } else {
        int lo = 0, hi = n - 1;          /* xp[lo] <= x < xp[hi] */
        while (hi - lo > 1) {
            int mid = (lo + hi) >> 1;
            if (xp[mid] <= x)
                lo = mid;
            else
                hi = mid;
        }
        j = lo;
    }
    if (xp[j] == x)
        return fp[j];
    double slope = slopes ? slopes[j] : (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
    double r = slope * (x - xp[j]) + fp[j];
    if (r != r) {
        r = slope * (x - xp[j + 1]) + fp[j + 1];
        if (r != r && fp[j] == fp[j + 1])
            r = fp[j];
    }
    return r;
}

static double interp(double x, const double *xp, const double *fp, int n) { return interp_g(x, xp, fp, n, 0.0, NULL); }

/* the pattern table (theta in equal steps) */
static inline double pattern_at(const sk_model *m, double deg)
{
    return interp_g(deg, m->theta, m->pat, m->ntheta, m->theta_inv_step, m->pat_slope);
}

/* ReferenceAcoustics.pattern up to the arccos: the clipped cosine off the axis */
static inline double pattern_cos(double px, double py, double fx, double fy, double tx, double ty)
{
    double dx = tx - px, dy = ty - py;
    double nrm = npmax(norm2(dx, dy), 1e-12);
    return npclip((dx * fx + dy * fy) / nrm, -1.0, 1.0);
}

/* ReferenceAcoustics.pattern */
static double pattern(const sk_model *m, double px, double py, double fx, double fy, double tx, double ty)
{
    double dx = tx - px, dy = ty - py;
    double nrm = npmax(norm2(dx, dy), 1e-12);
    double c = npclip((dx * fx + dy * fy) / nrm, -1.0, 1.0);
    return pattern_at(m, f1(F_DEG, f1(F_ACOS, c)));
}

/* threshold_db: M(r) */
static double threshold(const sk_model *m, double r)
{
    double v = interp(f1(F_LOG10, npmax(r, 0.10)), m->m_logr, m->m_db, m->nm);
    return r > MAX_RANGE_M ? 1e3 : v;
}

static inline int need_i(const sk_model *m, double r);

/* ReferenceAcoustics._audible. A level at or below the level-bound table (M at the grid point
   below, less the keep test's 5 sigma + 1 dB: M rises with r) cannot pass: 1e-9 dB of margin
   against rounding, where M over the gap of >= 1e-9 m to the grid point rises by more. */
static int audible(const sk_model *m, double path, double level)
{
    if (level <= m->need_tab[need_i(m, path / 2)] + m->cull_db - 1e-9)
        return 0;
    return level > threshold(m, path / 2) - m->five_sigma - 1.0;
}

/* SonarAcoustics._need: the level a path of half length >= r must beat (bounds only), by the
   grid point at or below r */
static inline int need_i(const sk_model *m, double r)
{
    double x = r * m->need_inv_step;
    if (!(x < (double)(m->nneed - 1)))
        return m->nneed - 1;
    return x > 0 ? (int)x : 0;
}
static inline double need(const sk_model *m, double r) { return m->need_tab[need_i(m, r)]; }

/* ReferenceAcoustics.blocked for one leg, testing only faces whose box meets the leg's */
static int blocked(const sk_model *m, double px, double py, double qx, double qy)
{
    double lox = npmin(px, qx), hix = npmax(px, qx), loy = npmin(py, qy), hiy = npmax(py, qy);
    double dx = qx - px, dy = qy - py;
    for (int j = 0; j < m->nw; j++) {
        if (!(lox <= m->hi[2 * j] && hix >= m->lo[2 * j] && loy <= m->hi[2 * j + 1] && hiy >= m->lo[2 * j + 1]))
            continue;
        double ex = m->e[2 * j], ey = m->e[2 * j + 1];
        double apx = m->a[2 * j] - px, apy = m->a[2 * j + 1] - py;
        double den = dx * ey - dy * ex;
        int ok = fabs(den) > 1e-12;
        if (!ok)
            continue;
        double t = (apx * ey - apy * ex) / den;
        double u = (apx * dy - apy * dx) / den;
        if (t > 1e-4 && t < 1 - 1e-4 && u >= -EPS && u <= 1 + EPS)
            return 1;
    }
    if (m->nc) {
        double l2 = npmax(dx * dx + dy * dy, 1e-12);
        for (int c = 0; c < m->nc; c++) {
            double cpx = m->cc[2 * c] - px, cpy = m->cc[2 * c + 1] - py;
            double tc = npclip((cpx * dx + cpy * dy) / l2, 0.0, 1.0);
            double nx = px + tc * dx, ny = py + tc * dy;
            double dist = norm2(nx - m->cc[2 * c], ny - m->cc[2 * c + 1]);
            if (dist < m->cr[c] - 1e-6 && tc > 1e-4 && tc < 1 - 1e-4)
                return 1;
        }
    }
    return 0;
}

static int push(sk_work *w, int code, double path, double level, int floor)
{
    if (w->len == w->cap) {
        int cap = w->cap ? 2 * w->cap : 256;
        if (!grow((void **)&w->code, cap, sizeof(int)) || !grow((void **)&w->slot, cap, sizeof(int))
            || !grow((void **)&w->path, cap, sizeof(double))
            || !grow((void **)&w->level, cap, sizeof(double)) || !grow((void **)&w->floor, cap, 1)
            || !grow((void **)&w->near, cap, 1))
            return 0;
        w->cap = cap;
    }
    w->code[w->len] = code;
    w->slot[w->len] = code % w->n;
    w->path[w->len] = path;
    w->level[w->len] = level;
    w->floor[w->len] = (uint8_t)floor;
    w->len++;
    return 1;
}

/* a candidate: kept if audible and none of its legs (x0, y0, x1, y1 each) is blocked */
static int offer(const sk_model *m, sk_work *w, int code, double path, double level, const double *legs, int nlegs)
{
    if (!audible(m, path, level))
        return 1;
    for (int i = 0; i < nlegs; i++)
        if (blocked(m, legs[4 * i], legs[4 * i + 1], legs[4 * i + 2], legs[4 * i + 3]))
            return 1;
    return push(w, code, path, level, 0);
}

#define LEG(L, i, x0, y0, x1, y1) do { (L)[4*(i)] = (x0); (L)[4*(i)+1] = (y0); (L)[4*(i)+2] = (x1); (L)[4*(i)+3] = (y1); } while (0)

/* ---- per ping */
typedef struct {
    const sk_model *m;
    sk_work *w;
    int n;                              /* fired transducers */
    const double *s;                    /* (n, 4): x, y, cos, sin */
} ping_t;

#define PX(P, i) ((P)->s[4 * (i)])
#define PY(P, i) ((P)->s[4 * (i) + 1])
#define FX(P, i) ((P)->s[4 * (i) + 2])
#define FY(P, i) ((P)->s[4 * (i) + 3])
#define RD(P, s_, j) ((P)->w->rdist[(s_) * (P)->m->nw + (j)])
#define RB(P, s_, j) ((P)->w->rbest[(s_) * (P)->m->nw + (j)])
#define RT(P, s_, j) ((P)->w->rtheta[(s_) * (P)->m->nw + (j)])

static double off_axis(double vx, double vy, double fx, double fy)
{
    double nv = npmax(hypot(vx, vy), 1e-12);
    return acos(npclip((vx * fx + vy * fy) / nv, -1.0, 1.0)) * (180.0 / M_PI);
}

/* SonarAcoustics._reach_rows, per fired transducer (bounds only: libm) */
static int reach(ping_t *P)
{
    const sk_model *m = P->m;
    sk_work *w = P->w;
    int need_n = P->n * m->nw;
    if (need_n > w->rcap) {
        if (!grow((void **)&w->rdist, need_n, sizeof(double)) || !grow((void **)&w->rbest, need_n, sizeof(double))
            || !grow((void **)&w->rtheta, need_n, sizeof(double)))
            return 0;
        w->rcap = need_n;
    }
    double step = m->theta[1] - m->theta[0];
    for (int s = 0; s < P->n; s++) {
        double px = PX(P, s), py = PY(P, s), fx = FX(P, s), fy = FY(P, s);
        for (int j = 0; j < m->nw; j++) {
            double apx = m->a[2 * j] - px, apy = m->a[2 * j + 1] - py;
            double bpx = m->b[2 * j] - px, bpy = m->b[2 * j + 1] - py;
            double ex = m->e[2 * j], ey = m->e[2 * j + 1];
            double sp = npclip(-(apx * ex + apy * ey) / m->len2[j], 0.0, 1.0);
            double dist = hypot(apx + sp * ex, apy + sp * ey);
            double th = npmin(off_axis(apx, apy, fx, fy), off_axis(bpx, bpy, fx, fy));
            double den = fx * ey - fy * ex;
            int ok = fabs(den) > 1e-12;
            if (!ok)
                den = 1.0;
            double along = (apx * ey - apy * ex) / den;
            double u = (apx * fy - apy * fx) / den;
            if ((ok && along >= 0 && u >= -1e-9 && u <= 1 + 1e-9) || dist < NEAR_M)
                th = 0.0;
            double x = (th - CULL_DEG) / step;
            long idx = (x > 0) ? (long)npmin(x, (double)m->ntheta) : 0;
            if (idx > m->ntheta - 1)
                idx = m->ntheta - 1;
            RD(P, s, j) = dist;
            RB(P, s, j) = m->pat_sup[idx];
            RT(P, s, j) = th;
        }
    }
    int nk = P->n * P->n;
    if (nk * m->nc > w->ccap) {
        if (!grow((void **)&w->chalf, nk * m->nc, sizeof(double)))
            return 0;
        w->ccap = nk * m->nc;
    }
    if (P->n * m->nv > w->vcap) {
        if (!grow((void **)&w->vdist, P->n * m->nv, sizeof(double)))
            return 0;
        w->vcap = P->n * m->nv;
    }
    for (int c = 0; c < m->nc; c++) {             /* _circle_half: gaps to the circle, both ends */
        double g[16];
        for (int s = 0; s < P->n; s++)
            g[s] = hypot(m->cc[2 * c] - PX(P, s), m->cc[2 * c + 1] - PY(P, s)) - m->cr[c];
        for (int k = 0; k < nk; k++)
            w->chalf[k * m->nc + c] = npmax((g[k / P->n] + g[k % P->n]) / 2, 0.0);
    }
    for (int s = 0; s < P->n; s++)
        for (int v = 0; v < m->nv; v++)
            w->vdist[s * m->nv + v] = hypot(m->verts[2 * v] - PX(P, s), m->verts[2 * v + 1] - PY(P, s));
    return 1;
}

static int plane(ping_t *P)
{
    const sk_model *m = P->m;
    double legs[8];
    for (int k = 0; k < P->n * P->n; k++) {
        int ti = k / P->n, ri = k % P->n;
        double ptx = PX(P, ti), pty = PY(P, ti), prx = PX(P, ri), pry = PY(P, ri);
        for (int j = 0; j < m->nw; j++) {
            if (!(RB(P, ti, j) + RB(P, ri, j) + m->refl[j] > need(m, (RD(P, ti, j) + RD(P, ri, j)) / 2)))
                continue;
            double ax = m->a[2 * j], ay = m->a[2 * j + 1], nx = m->n[2 * j], ny = m->n[2 * j + 1];
            double ex = m->e[2 * j], ey = m->e[2 * j + 1];
            double dist_t = (ptx - ax) * nx + (pty - ay) * ny;
            double dist_r = (prx - ax) * nx + (pry - ay) * ny;
            double ix = ptx - 2 * dist_t * nx, iy = pty - 2 * dist_t * ny;
            double dx = prx - ix, dy = pry - iy;
            double den = dx * ey - dy * ex;
            if (!(fabs(den) > 1e-12 && dist_t * dist_r > 0 && fabs(dist_t) > EPS))
                continue;
            double aix = ax - ix, aiy = ay - iy;
            double t = (aix * ey - aiy * ex) / den;
            double u = (aix * dy - aiy * dx) / den;
            if (!(u >= 0 && u <= 1 && t > 0 && t < 1))
                continue;
            double qx = ix + t * dx, qy = iy + t * dy;
            double path = norm2(dx, dy);
            double level = pattern(m, ptx, pty, FX(P, ti), FY(P, ti), qx, qy)
                           + pattern(m, prx, pry, FX(P, ri), FY(P, ri), qx, qy) + m->refl[j];
            LEG(legs, 0, ptx, pty, qx, qy);
            LEG(legs, 1, qx, qy, prx, pry);
            if (!offer(m, P->w, k, path, level, legs, 2))
                return 0;
        }
    }
    return 1;
}

/* the reference's facing table at (i, j): part of face j strictly on the +normal / -normal side of i */
static void facing(const sk_model *m, int i, int j, int *pos, int *neg)
{
    double ax = m->a[2 * i], ay = m->a[2 * i + 1], nx = m->n[2 * i], ny = m->n[2 * i + 1];
    double s0 = (m->a[2 * j] - ax) * nx + (m->a[2 * j + 1] - ay) * ny;
    double s1 = (m->b[2 * j] - ax) * nx + (m->b[2 * j + 1] - ay) * ny;
    *pos = s0 > EPS || s1 > EPS;
    *neg = s0 < -EPS || s1 < -EPS;
}

/* ReferenceAcoustics._two_bounce for one (pair, face 1, face 2) */
static int two_bounce(ping_t *P, int k, int w1, int w2)
{
    const sk_model *m = P->m;
    int ti = k / P->n, ri = k % P->n;
    double p0x = PX(P, ti), p0y = PY(P, ti), q0x = PX(P, ri), q0y = PY(P, ri);
    double a1x = m->a[2 * w1], a1y = m->a[2 * w1 + 1], n1x = m->n[2 * w1], n1y = m->n[2 * w1 + 1];
    double e1x = m->e[2 * w1], e1y = m->e[2 * w1 + 1];
    double a2x = m->a[2 * w2], a2y = m->a[2 * w2 + 1], n2x = m->n[2 * w2], n2y = m->n[2 * w2 + 1];
    double e2x = m->e[2 * w2], e2y = m->e[2 * w2 + 1];
    double d1 = (p0x - a1x) * n1x + (p0y - a1y) * n1y;
    double im1x = p0x - 2 * d1 * n1x, im1y = p0y - 2 * d1 * n1y;
    double d2 = (im1x - a2x) * n2x + (im1y - a2y) * n2y;
    double im2x = im1x - 2 * d2 * n2x, im2y = im1y - 2 * d2 * n2y;
    double ddx = q0x - im2x, ddy = q0y - im2y;
    double den = ddx * e2y - ddy * e2x;
    if (!(fabs(den) > 1e-12))
        return 1;
    double bx = a2x - im2x, by = a2y - im2y;
    double t2 = (bx * e2y - by * e2x) / den;
    double u2 = (bx * ddy - by * ddx) / den;
    if (!(u2 >= -EPS && u2 <= 1 + EPS && t2 > 0 && t2 < 1))
        return 1;
    double p2x = im2x + t2 * ddx, p2y = im2y + t2 * ddy;
    double dex = p2x - im1x, dey = p2y - im1y;
    double den1 = dex * e1y - dey * e1x;
    if (!(fabs(den1) > 1e-12))
        return 1;
    double cx = a1x - im1x, cy = a1y - im1y;
    double t1 = (cx * e1y - cy * e1x) / den1;
    double u1 = (cx * dey - cy * dex) / den1;
    if (!(u1 >= -EPS && u1 <= 1 + EPS && t1 > 0 && t1 < 1 + EPS))
        return 1;
    double p1x = im1x + t1 * dex, p1y = im1y + t1 * dey;
    if (!(fabs(d1) > EPS && d1 * ((p2x - a1x) * n1x + (p2y - a1y) * n1y) >= -EPS))
        return 1;
    double sq = (q0x - a2x) * n2x + (q0y - a2y) * n2y;
    if (!(((p1x - a2x) * n2x + (p1y - a2y) * n2y) * sq >= -EPS))
        return 1;
    int pos12, neg12, pos21, neg21;
    facing(m, w1, w2, &pos12, &neg12);
    facing(m, w2, w1, &pos21, &neg21);
    if (!((d1 > 0 ? pos12 : neg12) && (sq > 0 ? pos21 : neg21)))
        return 1;
    double path = norm2(ddx, ddy);
    double level = pattern(m, p0x, p0y, FX(P, ti), FY(P, ti), p1x, p1y)
                   + pattern(m, q0x, q0y, FX(P, ri), FY(P, ri), p2x, p2y) + m->refl[w1] + m->refl[w2];
    double legs[12];
    LEG(legs, 0, p0x, p0y, p1x, p1y);
    LEG(legs, 1, p1x, p1y, p2x, p2y);
    LEG(legs, 2, p2x, p2y, q0x, q0y);
    return offer(m, P->w, k, path, level, legs, 3);
}

static int ensure_scratch(sk_work *w, int n)
{
    if (n <= w->scap)
        return 1;
    if (!grow((void **)&w->s1, n, sizeof(double)) || !grow((void **)&w->s2, n, sizeof(double))
        || !grow((void **)&w->s3, n, sizeof(double)))
        return 0;
    w->scap = n;
    return 1;
}

/* The (face 1, face 2) pairs of pair k the level bound lets through, in the reference's order
   (face 1, then face 2, ascending), appended to w->pairs. */
static int corner_pairs(ping_t *P, int k)
{
    const sk_model *m = P->m;
    sk_work *w = P->w;
    int nw = m->nw, ti = k / P->n, ri = k % P->n;
    int mono = PX(P, ti) == PX(P, ri) && PY(P, ti) == PY(P, ri);
    double *b1 = w->s1, *b2 = w->s2, *d2v = w->s3;
    int *f1 = w->i1, *f2 = w->i2;
    double m1 = -INFINITY, m2 = -INFINITY;
    for (int j = 0; j < nw; j++) {
        b1[j] = RB(P, ti, j) + m->refl[j];
        b2[j] = RB(P, ri, j) + m->refl[j];
        m1 = npmax(m1, b1[j]);
        m2 = npmax(m2, b2[j]);
    }
    int n1 = 0, n2 = 0;                          /* faces that can be first / last */
    for (int j = 0; j < nw; j++) {
        if (b1[j] + m2 > need(m, RD(P, ti, j) / 2))
            f1[n1++] = j;
        if (b2[j] + m1 > need(m, RD(P, ri, j) / 2))
            f2[n2++] = j;
    }
    for (int b = 0; b < n2; b++) {               /* face 2's bound and distance, packed */
        d2v[b] = RD(P, ri, f2[b]);
        b2[nw + b] = b2[f2[b]];
    }
    const double *b2v = b2 + nw, *tab = m->need_tab;
    double inv = m->need_inv_step / 2, lastf = (double)(m->nneed - 1);
    int last = m->nneed - 1, start = 0;
    for (int a = 0; a < n1; a++) {
        int i = f1[a];
        double bi = b1[i], di = RD(P, ti, i);
        if (mono)                                /* one order of a monostatic pair: j > i */
            while (start < n2 && f2[start] <= i)
                start++;
        for (int b = start; b < n2; b++) {
            double x = (di + d2v[b]) * inv;      /* need((d1 + d2) / 2) */
            int q = x < lastf ? (int)x : last;
            if (!(bi + b2v[b] > tab[q]) || f2[b] == i)
                continue;
            if (w->npairs == w->pcap) {
                int cap = w->pcap ? 2 * w->pcap : 1024;
                if (!grow((void **)&w->pairs, 2 * (size_t)cap, sizeof(int)))
                    return 0;
                w->pcap = cap;
            }
            w->pairs[2 * w->npairs] = i;
            w->pairs[2 * w->npairs + 1] = f2[b];
            w->npairs++;
        }
    }
    return 1;
}

static int corner(ping_t *P)
{
    const sk_model *m = P->m;
    sk_work *w = P->w;
    int nw = m->nw, n = P->n;
    if (nw < 2)
        return 1;
    if (!ensure_scratch(w, 2 * nw) || !grow((void **)&w->i1, nw + 1, sizeof(int))
        || !grow((void **)&w->i2, nw + 1, sizeof(int)) || !grow((void **)&w->i3, nw + 1, sizeof(int)))
        return 0;
    int from[16 * 16];                           /* pair k's rows in w->pairs: [from, to) */
    int to[16 * 16];
    w->npairs = 0;
    for (int k = 0; k < n * n; k++) {
        int ti = k / n, ri = k % n;
        int rev = ri * n + ti;
        from[k] = w->npairs;
        if (ri < ti && !(PX(P, ti) == PX(P, ri) && PY(P, ti) == PY(P, ri))) {
            /* the reverse pair's rows with the faces swapped (its bound is the same sum): ordered
               by the new face 1 with a stable counting sort, face 2 stays ascending */
            int cnt = to[rev] - from[rev], *c = w->i3;
            if (w->npairs + cnt > w->pcap) {
                int cap = 2 * (w->npairs + cnt);
                if (!grow((void **)&w->pairs, 2 * (size_t)cap, sizeof(int)))
                    return 0;
                w->pcap = cap;
            }
            memset(c, 0, (nw + 1) * sizeof(int));
            for (int q = from[rev]; q < to[rev]; q++)
                c[w->pairs[2 * q + 1] + 1]++;
            for (int j = 0; j < nw; j++)
                c[j + 1] += c[j];
            int *dst = w->pairs + 2 * (size_t)w->npairs;
            for (int q = from[rev]; q < to[rev]; q++) {
                int at = c[w->pairs[2 * q + 1]]++;
                dst[2 * at] = w->pairs[2 * q + 1];
                dst[2 * at + 1] = w->pairs[2 * q];
            }
            w->npairs += cnt;
        } else if (!corner_pairs(P, k)) {
            return 0;
        }
        to[k] = w->npairs;
        for (int q = from[k]; q < to[k]; q++)
            if (!two_bounce(P, k, w->pairs[2 * q], w->pairs[2 * q + 1]))
                return 0;
    }
    return 1;
}

static int edges(ping_t *P)
{
    const sk_model *m = P->m;
    double legs[8];
    for (int k = 0; k < P->n * P->n; k++) {
        int ti = k / P->n, ri = k % P->n;
        double ptx = PX(P, ti), pty = PY(P, ti), prx = PX(P, ri), pry = PY(P, ri);
        for (int v = 0; v < m->nv; v++) {
            double vx = m->verts[2 * v], vy = m->verts[2 * v + 1];
            int i = need_i(m, (P->w->vdist[ti * m->nv + v] + P->w->vdist[ri * m->nv + v]) / 2);
            if (!(m->edge_tab[i] > m->need_tab[i]))
                continue;
            double path = norm2(vx - ptx, vy - pty) + norm2(vx - prx, vy - pry);
            double r = npmax(path / 2, 0.1);
            double level = pattern(m, ptx, pty, FX(P, ti), FY(P, ti), vx, vy)
                           + pattern(m, prx, pry, FX(P, ri), FY(P, ri), vx, vy)
                           + m->edge_db - 20.0 * f1(F_LOG10, r / 0.3);
            LEG(legs, 0, ptx, pty, vx, vy);
            LEG(legs, 1, vx, vy, prx, pry);
            if (!offer(m, P->w, k, path, level, legs, 2))
                return 0;
        }
    }
    return 1;
}

/* ReferenceAcoustics._cylinder_core for one source, receiver and circle */
static void cylinder_core(const sk_model *m, int c, double psx, double psy, double fsx, double fsy,
                          double pqx, double pqy, double fqx, double fqy, double *px, double *py,
                          double *path, double *level)
{
    double cx = m->cc[2 * c], cy = m->cc[2 * c + 1], rad = m->cr[c];
    double utx = psx - cx, uty = psy - cy, urx = pqx - cx, ury = pqy - cy;
    double nt = norm2(utx, uty), nr = norm2(urx, ury);
    double bx = utx / nt + urx / nr, by = uty / nt + ury / nr;
    double nb = npmax(norm2(bx, by), 1e-12);
    bx /= nb;
    by /= nb;
    *px = cx + rad * bx;
    *py = cy + rad * by;
    *path = norm2(*px - psx, *py - psy) + norm2(*px - pqx, *py - pqy);
    *level = pattern(m, psx, psy, fsx, fsy, *px, *py) + pattern(m, pqx, pqy, fqx, fqy, *px, *py)
             + m->crefl[c] + 10.0 * f1(F_LOG10, rad / (rad + *path / 2));
}

static int cylinders(ping_t *P)
{
    const sk_model *m = P->m;
    double legs[8];
    for (int k = 0; k < P->n * P->n; k++) {
        int ti = k / P->n, ri = k % P->n;
        double ptx = PX(P, ti), pty = PY(P, ti), prx = PX(P, ri), pry = PY(P, ri);
        for (int c = 0; c < m->nc; c++) {
            double px, py, path, level;
            cylinder_core(m, c, ptx, pty, FX(P, ti), FY(P, ti), prx, pry, FX(P, ri), FY(P, ri),
                          &px, &py, &path, &level);
            LEG(legs, 0, ptx, pty, px, py);
            LEG(legs, 1, px, py, prx, pry);
            if (!offer(m, P->w, k, path, level, legs, 2))
                return 0;
        }
    }
    return 1;
}

/* _mirror_faces: the image of a position and a facing in face w's line, and the distance */
static void mirror(const sk_model *m, int w, double px, double py, double fx, double fy,
                   double *ix, double *iy, double *ifx, double *ify, double *dist)
{
    double nx = m->n[2 * w], ny = m->n[2 * w + 1];
    double d = (px - m->a[2 * w]) * nx + (py - m->a[2 * w + 1]) * ny;
    double fd = fx * nx + fy * ny;
    *ix = px - 2 * d * nx;
    *iy = py - 2 * d * ny;
    *ifx = fx - 2 * fd * nx;
    *ify = fy - 2 * fd * ny;
    if (dist)
        *dist = d;
}

/* _crossing_faces: where src -> dst crosses face w; ok where inside the face */
static int crossing(const sk_model *m, int w, double sx, double sy, double tx, double ty, double *qx, double *qy)
{
    double dx = tx - sx, dy = ty - sy, ex = m->e[2 * w], ey = m->e[2 * w + 1];
    double den = dx * ey - dy * ex;
    int ok = fabs(den) > 1e-12;
    if (!ok)
        den = 1.0;
    double apx = m->a[2 * w] - sx, apy = m->a[2 * w + 1] - sy;
    double t = (apx * ey - apy * ex) / den;
    double u = (apx * dy - apy * dx) / den;
    *qx = sx + t * dx;
    *qy = sy + t * dy;
    return ok && t > 0 && t < 1 && u >= 0 && u <= 1;
}

/* _circle_half: a lower bound of half of any path from transducer s to circle c and on to r */
static inline double circle_half(ping_t *P, int s, int r, int c)
{
    return P->w->chalf[(s * P->n + r) * P->m->nc + c];
}

/* the circle's spreading term at half length >= half: its value at the grid point below */
static inline int cyl_ok(const sk_model *m, int c, double best, double half)
{
    int i = need_i(m, half);
    return best + m->cyl_tab[c * m->nneed + i] > m->need_tab[i];
}

static int wall_cylinders(ping_t *P)
{
    const sk_model *m = P->m;
    if (m->nc == 0 || m->nw == 0)
        return 1;
    static const int VAR[3][2] = {{1, 0}, {0, 1}, {1, 1}};
    double top = m->pat_sup[0], legs[16];
    for (int v = 0; v < 3; v++) {
        int img_t = VAR[v][0], img_r = VAR[v][1];
        for (int k = 0; k < P->n * P->n; k++) {
            int ti = k / P->n, ri = k % P->n;
            double ptx = PX(P, ti), pty = PY(P, ti), prx = PX(P, ri), pry = PY(P, ri);
            double ftx = FX(P, ti), fty = FY(P, ti), frx = FX(P, ri), fry = FY(P, ri);
            for (int w = 0; w < m->nw; w++) {
                double itx, ity, iftx, ifty, dt, irx, iry, ifrx, ifry, dr;
                int mirrored = 0;
                for (int c = 0; c < m->nc; c++) {
                    double half = npmax(circle_half(P, ti, ri, c),
                                        (RD(P, ti, w) * img_t + RD(P, ri, w) * img_r) / 2);
                    double best = (img_t ? RB(P, ti, w) : top) + (img_r ? RB(P, ri, w) : top)
                                  + m->refl[w] * (img_t + img_r) + m->crefl[c];
                    if (!cyl_ok(m, c, best, half))
                        continue;
                    if (!mirrored) {
                        mirror(m, w, ptx, pty, ftx, fty, &itx, &ity, &iftx, &ifty, &dt);
                        mirror(m, w, prx, pry, frx, fry, &irx, &iry, &ifrx, &ifry, &dr);
                        mirrored = 1;
                    }
                    double psx = img_t ? itx : ptx, psy = img_t ? ity : pty;
                    double fsx = img_t ? iftx : ftx, fsy = img_t ? ifty : fty;
                    double pqx = img_r ? irx : prx, pqy = img_r ? iry : pry;
                    double fqx = img_r ? ifrx : frx, fqy = img_r ? ifry : fry;
                    double px, py, path, level;
                    cylinder_core(m, c, psx, psy, fsx, fsy, pqx, pqy, fqx, fqy, &px, &py, &path, &level);
                    double front = (m->cc[2 * c] - m->a[2 * w]) * m->n[2 * w]
                                   + (m->cc[2 * c + 1] - m->a[2 * w + 1]) * m->n[2 * w + 1];
                    int nl = 0, ok = 1;
                    double qx, qy;
                    if (img_t) {
                        ok &= crossing(m, w, itx, ity, px, py, &qx, &qy) && dt * front > 0;
                        LEG(legs, nl, ptx, pty, qx, qy); nl++;
                        LEG(legs, nl, qx, qy, px, py); nl++;
                    } else {
                        LEG(legs, nl, ptx, pty, px, py); nl++;
                    }
                    if (img_r) {
                        ok &= crossing(m, w, irx, iry, px, py, &qx, &qy) && dr * front > 0;
                        LEG(legs, nl, px, py, qx, qy); nl++;
                        LEG(legs, nl, qx, qy, prx, pry); nl++;
                    } else {
                        LEG(legs, nl, px, py, prx, pry); nl++;
                    }
                    if (!ok)
                        continue;
                    level = level + m->refl[w] * (double)(img_t + img_r);
                    if (!offer(m, P->w, k, path, level, legs, nl))
                        return 0;
                }
            }
        }
    }
    return 1;
}

/* ReferenceAcoustics._diffuse: first hits of each transmitter's beam rays, kept on rough faces */
static int diffuse(ping_t *P)
{
    const sk_model *m = P->m;
    if (!m->any_rough || m->nw == 0)
        return 1;
    int nh = P->n * m->nrays;
    if (!grow((void **)&P->w->sel, 3 * (size_t)nh + 1, sizeof(double)))
        return 0;
    double *hx = P->w->sel, *hy = hx + nh, *hw = hy + nh;    /* hit point and face (-1: none) */
    double fan = 30.0 + 0.5 + 1e-6;
    for (int s = 0; s < P->n; s++) {
        double p0x = PX(P, s), p0y = PY(P, s);
        double base = f2(F_ATAN2, FY(P, s), FX(P, s));
        for (int r = 0; r < m->nrays; r++) {
            double ang = base + m->rays[r];
            double dx = f1(F_COS, ang) * 2 * MAX_RANGE_M, dy = f1(F_SIN, ang) * 2 * MAX_RANGE_M;
            double tmin = INFINITY;
            int wi = -1;
            for (int j = 0; j < m->nw; j++) {
                if (!(RD(P, s, j) <= 2 * MAX_RANGE_M && RT(P, s, j) <= fan))
                    continue;
                double ex = m->e[2 * j], ey = m->e[2 * j + 1];
                double apx = m->a[2 * j] - p0x, apy = m->a[2 * j + 1] - p0y;
                double den = dx * ey - dy * ex;
                if (!(fabs(den) > 1e-12))
                    continue;
                double t = (apx * ey - apy * ex) / den;
                double u = (apx * dy - apy * dx) / den;
                if (u >= 0 && u <= 1 && t > 1e-6 && t < tmin) {
                    tmin = t;
                    wi = j;
                }
            }
            int h = s * m->nrays + r;
            hw[h] = -1;
            if (wi >= 0 && m->rough[wi]) {
                hx[h] = p0x + tmin * dx;
                hy[h] = p0y + tmin * dy;
                hw[h] = wi;
            }
        }
    }
    /* the candidates' arguments of the transcendentals first, then each function over all of
       them in one call of numpy's loop, then the levels: the same values in the same order */
    int nb = P->n * nh;
    if (nb > P->w->bcap) {
        if (!grow((void **)&P->w->bt, 8 * (size_t)nb, sizeof(double)))
            return 0;
        P->w->bcap = nb;
    }
    double *c1 = P->w->bt, *c2 = c1 + nb, *lg1 = c2 + nb, *lg2 = lg1 + nb, *pth = lg2 + nb;
    int *row = (int *)(pth + nb), *hit = row + nb;      /* two rows of ints in the sixth */
    int cnt = 0;
    for (int k = 0; k < P->n * P->n; k++) {
        int ti = k / P->n, ri = k % P->n;
        double psx = PX(P, ti), psy = PY(P, ti), pqx = PX(P, ri), pqy = PY(P, ri);
        for (int r = 0; r < m->nrays; r++) {
            int h = ti * m->nrays + r;
            if (hw[h] < 0)
                continue;
            int w = (int)hw[h];
            double qx = hx[h], qy = hy[h], nx = m->n[2 * w], ny = m->n[2 * w + 1];
            double tx = qx - psx, ty = qy - psy, rx = qx - pqx, ry = qy - pqy;
            double cos_t = fabs(tx * nx + ty * ny) / npmax(norm2(tx, ty), 1e-12);
            double cos_r = fabs(rx * nx + ry * ny) / npmax(norm2(rx, ry), 1e-12);
            double path = norm2(tx, ty) + norm2(rx, ry);
            double rr = npmax(path / 2, 0.1);
            c1[cnt] = pattern_cos(psx, psy, FX(P, ti), FY(P, ti), qx, qy);
            c2[cnt] = pattern_cos(pqx, pqy, FX(P, ri), FY(P, ri), qx, qy);
            lg1[cnt] = npmax(cos_t * cos_r, 1e-6);
            lg2[cnt] = rr / 0.3;
            pth[cnt] = path;
            row[cnt] = k;
            hit[cnt] = h;
            cnt++;
        }
    }
    fn(F_ACOS, c1, c1, cnt); fn(F_DEG, c1, c1, cnt);
    fn(F_ACOS, c2, c2, cnt); fn(F_DEG, c2, c2, cnt);
    fn(F_LOG10, lg1, lg1, cnt); fn(F_LOG10, lg2, lg2, cnt);
    double legs[4];
    for (int i = 0; i < cnt; i++) {
        int h = hit[i];
        double level = pattern_at(m, c1[i]) + pattern_at(m, c2[i]) + m->diffuse_db + 10 * lg1[i] - 10.0 * lg2[i];
        LEG(legs, 0, hx[h], hy[h], PX(P, row[i] % P->n), PY(P, row[i] % P->n));
        if (!offer(m, P->w, row[i], pth[i], level, legs, 1))
            return 0;
    }
    return 1;
}

static int wall_wall_cylinders(ping_t *P)
{
    const sk_model *m = P->m;
    int nw = m->nw, nc = m->nc;
    if (nc == 0 || nw < 2)
        return 1;
    if (!ensure_scratch(P->w, nw * nc))
        return 0;
    double *g = P->w->s1, *hk = P->w->s2, *pass = P->w->s3;     /* (nc, nw) each */
    double legs[24];
    for (int k = 0; k < P->n * P->n; k++) {
        int ti = k / P->n, ri = k % P->n;
        double ptx = PX(P, ti), pty = PY(P, ti), prx = PX(P, ri), pry = PY(P, ri);
        double ftx = FX(P, ti), fty = FY(P, ti), frx = FX(P, ri), fry = FY(P, ri);
        for (int c = 0; c < nc; c++) {
            double hc = circle_half(P, ti, ri, c);
            for (int w = 0; w < nw; w++) {
                double gg = RB(P, ti, w) + RB(P, ri, w) + 2 * m->refl[w] + m->crefl[c];
                double h = npmax((RD(P, ti, w) + RD(P, ri, w)) / 2, hc);
                g[c * nw + w] = gg;
                hk[c * nw + w] = h;
                pass[c * nw + w] = cyl_ok(m, c, gg, h);
            }
        }
        for (int w1 = 0; w1 < nw; w1++) {
            int any = 0;
            for (int c = 0; c < nc; c++)
                any |= pass[c * nw + w1] != 0;
            if (!any)
                continue;
            double it1x, it1y, ift1x, ift1y, ir1x, ir1y, ifr1x, ifr1y;
            mirror(m, w1, ptx, pty, ftx, fty, &it1x, &it1y, &ift1x, &ift1y, NULL);
            mirror(m, w1, prx, pry, frx, fry, &ir1x, &ir1y, &ifr1x, &ifr1y, NULL);
            for (int w2 = 0; w2 < nw; w2++) {
                if (w2 == w1)
                    continue;
                int mirrored = 0;
                double it2x, it2y, ift2x, ift2y, ir2x, ir2y, ifr2x, ifr2y;
                for (int c = 0; c < nc; c++) {
                    if (!pass[c * nw + w1])
                        continue;
                    double half = npmax(hk[c * nw + w1], hk[c * nw + w2]);
                    if (!cyl_ok(m, c, g[c * nw + w1] + 2 * m->refl[w2], half))
                        continue;
                    if (!mirrored) {
                        mirror(m, w2, it1x, it1y, ift1x, ift1y, &it2x, &it2y, &ift2x, &ift2y, NULL);
                        mirror(m, w2, ir1x, ir1y, ifr1x, ifr1y, &ir2x, &ir2y, &ifr2x, &ifr2y, NULL);
                        mirrored = 1;
                    }
                    double px, py, path, level;
                    cylinder_core(m, c, it2x, it2y, ift2x, ift2y, ir2x, ir2y, ifr2x, ifr2y,
                                  &px, &py, &path, &level);
                    double a2x = m->a[2 * w2], a2y = m->a[2 * w2 + 1], n2x = m->n[2 * w2], n2y = m->n[2 * w2 + 1];
                    int ok = ((m->cc[2 * c] - a2x) * n2x + (m->cc[2 * c + 1] - a2y) * n2y)
                             * ((it1x - a2x) * n2x + (it1y - a2y) * n2y) > 0;
                    double q1x, q1y, q2x, q2y;
                    ok &= crossing(m, w2, it2x, it2y, px, py, &q2x, &q2y);
                    ok &= crossing(m, w1, it1x, it1y, q2x, q2y, &q1x, &q1y);
                    LEG(legs, 0, ptx, pty, q1x, q1y);
                    LEG(legs, 1, q1x, q1y, q2x, q2y);
                    LEG(legs, 2, q2x, q2y, px, py);
                    ok &= crossing(m, w2, ir2x, ir2y, px, py, &q2x, &q2y);
                    ok &= crossing(m, w1, ir1x, ir1y, q2x, q2y, &q1x, &q1y);
                    LEG(legs, 3, prx, pry, q1x, q1y);
                    LEG(legs, 4, q1x, q1y, q2x, q2y);
                    LEG(legs, 5, q2x, q2y, px, py);
                    if (!ok)
                        continue;
                    level = level + 2 * (m->refl[w1] + m->refl[w2]);
                    if (!offer(m, P->w, k, path, level, legs, 6))
                        return 0;
                }
            }
        }
    }
    return 1;
}

/* ReferenceAcoustics._first_hit; the dot products as BLAS rounds them (see the top) */
static double first_hit(const sk_model *m, double px, double py, double dx, double dy, int *wi)
{
    double best = INFINITY;
    *wi = -1;
    if (m->nw) {
        int j0 = 0;
        double tb = INFINITY;
        for (int j = 0; j < m->nw; j++) {
            double ex = m->e[2 * j], ey = m->e[2 * j + 1];
            double apx = m->a[2 * j] - px, apy = m->a[2 * j + 1] - py;
            double den = dx * ey - dy * ex;
            int ok = fabs(den) > 1e-12;
            if (!ok)
                den = 1.0;
            double t = (apx * ey - apy * ex) / den;
            double u = (apx * dy - apy * dx) / den;
            if (!(ok && u >= 0 && u <= 1 && t > 1e-6))
                t = INFINITY;
            if (t < tb) {
                tb = t;
                j0 = j;
            }
        }
        best = tb;
        *wi = j0;
    }
    if (m->nc) {
        double tmin = INFINITY;
        for (int c = 0; c < m->nc; c++) {
            double cpx = m->cc[2 * c] - px, cpy = m->cc[2 * c + 1] - py;
            double tc = dot2(m->nc == 1 ? MV1_MODE : MVN_MODE, cpx, cpy, dx, dy);
            double disc = m->cr[c] * m->cr[c] - ((cpx * cpx + cpy * cpy) - tc * tc);
            double tt = disc > 0 ? tc - sqrt(npmax(disc, 0)) : INFINITY;
            if (!(tt > 1e-6))
                tt = INFINITY;
            tmin = npmin(tmin, tt);
        }
        if (tmin < best) {
            best = tmin;
            *wi = -1;
        }
    }
    return best;
}

static int floor_echo(ping_t *P)
{
    const sk_model *m = P->m;
    if (!m->has_floor)
        return 1;
    double last = m->rho[m->nrho - 1];
    for (int k = 0; k < P->n * P->n; k++) {
        int ti = k / P->n, ri = k % P->n;
        if (!(PX(P, ti) == PX(P, ri) && PY(P, ti) == PY(P, ri)))
            continue;
        double px = PX(P, ti), py = PY(P, ti), dx = FX(P, ti), dy = FY(P, ti);
        double done = 0.0, loss = 0.0;
        for (int b = 0; b < FLOOR_BOUNCES + 1; b++) {
            int w;
            double t_hit = first_hit(m, px, py, dx, dy, &w);
            for (int i = 0; i < m->nrho; i++) {
                double rho = m->rho[i];
                if (!(rho > done && rho <= done + t_hit))
                    continue;
                double level = m->rho_level[i] + loss;
                if (level > m->rho_keep[i] && !push(P->w, k, m->rho_path[i], level, 1))
                    return 0;
            }
            if (w < 0 || done + t_hit >= last)
                break;
            px = px + t_hit * dx;
            py = py + t_hit * dy;
            double nx = m->n[2 * w], ny = m->n[2 * w + 1];
            double dn = dot2(DOT_MODE, dx, dy, nx, ny);
            dx = dx - 2.0 * dn * nx;
            dy = dy - 2.0 * dn * ny;
            done += t_hit;
            loss += 2.0 * m->refl[w];
        }
    }
    return 1;
}

/* ReferenceAcoustics._multiples for the group of entries [start, len) */
static int multiples(ping_t *P, int start)
{
    sk_work *w = P->w;
    int end = w->len, n = P->n, any = 0;
    for (int i = start; i < end; i++) {
        w->near[i] = w->slot[i] == w->code[i] / n && w->path[i] / 2 <= P->m->mult_range;
        any |= w->near[i];
    }
    if (!any)
        return 1;
    for (int k = 2; k <= MULTIPLES; k++)
        for (int i = start; i < end; i++) {
            w->near[i] = w->near[i] && k * w->path[i] / 2 <= MULTIPLE_MAX_M;
            if (w->near[i] && !push(w, w->code[i], k * w->path[i], w->level[i] + (k - 1) * P->m->mult_db, 0))
                return 0;
        }
    return 1;
}

/* The kept candidates of a ping, in the reference's order (with multiples): sensors (n, 4) =
   x, y, cos, sin of each fired transducer; counts[s] = candidates heard by receiver s.
   Returns 1, or 0 when out of memory. */
int sk_ping(const sk_model *m, sk_work *w, const double *sensors, int n, int *counts)
{
    ping_t P = {m, w, n, sensors};
    w->len = 0;
    w->n = n;
    if (!reach(&P))
        return 0;
    int start;
    start = w->len; if (!plane(&P) || !multiples(&P, start)) return 0;
    if (!corner(&P)) return 0;
    start = w->len; if (!edges(&P) || !multiples(&P, start)) return 0;
    start = w->len; if (!cylinders(&P) || !multiples(&P, start)) return 0;
    if (!wall_cylinders(&P)) return 0;
    start = w->len; if (!diffuse(&P) || !multiples(&P, start)) return 0;
    if (!wall_wall_cylinders(&P)) return 0;
    if (!floor_echo(&P)) return 0;
    for (int s = 0; s < n; s++)
        counts[s] = 0;
    for (int i = 0; i < w->len; i++)
        counts[w->slot[i]]++;
    return 1;
}

static int cmp_i64(const void *x, const void *y)
{
    int64_t a = *(const int64_t *)x, b = *(const int64_t *)y;
    return (a > b) - (a < b);
}

/* ReferenceAcoustics._detect for receiver slot s of the last ping: noise (2, counts[s]) from the
   receiver's generator; delays out (room for counts[s]); returns how many. */
int sk_detect(const sk_model *m, sk_work *w, int n, int s, const double *noise, int64_t *out)
{
    (void)n;
    int cnt = 0;
    for (int i = 0; i < w->len; i++)
        cnt += w->slot[i] == s;
    const double *n0 = noise, *n1 = noise + cnt;
    if (!ensure_scratch(w, cnt + 1) || !grow((void **)&w->i1, cnt + 1, sizeof(int))
        || !grow((void **)&w->i2, cnt + 1, sizeof(int)))
        return -1;
    double *margin = w->s1, *lg = w->s2, *ex = w->s3;
    int *idx = w->i1, *heard = w->i2;
    int j = 0;
    for (int i = 0; i < w->len; i++)
        if (w->slot[i] == s) {
            idx[j] = i;
            lg[j++] = npmax(w->path[i] / 2, 0.10);        /* threshold()'s argument of log10 */
        }
    fn(F_LOG10, lg, lg, cnt);
    /* margins: the floor's first heard echo stands for the floor */
    int first = -1, any_floor = 0;
    double fbest = INFINITY;
    for (j = 0; j < cnt; j++) {
        int i = idx[j];
        double thr = w->path[i] / 2 > MAX_RANGE_M ? 1e3 : interp(lg[j], m->m_logr, m->m_db, m->nm);
        margin[j] = w->level[i] + m->sigma * n0[j] - thr;
        if (margin[j] > 0 && w->floor[i]) {
            any_floor = 1;
            if (w->path[i] < fbest) {
                fbest = w->path[i];
                first = j;
            }
        }
    }
    int nd = 0;
    for (j = 0; j < cnt; j++) {
        int i = idx[j], h = margin[j] > 0;
        if (any_floor)
            h = (h && !w->floor[i]) || j == first;
        if (h) {
            heard[nd] = j;
            ex[nd++] = -npmax(margin[j], 0) / 6.0;
        }
    }
    fn(F_EXP, ex, ex, nd);
    int64_t *d = out;
    for (int q = 0; q < nd; q++) {
        int jj = heard[q], i = idx[jj];
        double path = w->path[i], r = path / 2;
        double sd = m->rsig + m->rfrac * r;
        double t = (path + 2 * sd * n1[jj]) / m->c + m->carrier * (1.0 + 3.0 * ex[q]);
        double v = rint(t * 1e9);
        d[q] = (int64_t)npmax(0, v);
    }
    qsort(d, nd, sizeof(int64_t), cmp_i64);
    int k = 0;
    for (int q = 0; q < nd; q++)
        if (k == 0 || d[q] - d[k - 1] >= MULTI_ECHO_NS)
            d[k++] = d[q];
    return k;
}

/* sk_detect for every receiver: noise holds each receiver's (2, counts[s]) draws one after the
   other; the delays go to out one receiver after the other, how many of each to ns[s].
   out has room for the ping's candidates. Returns 1, or 0 when out of memory. */
int sk_detect_all(const sk_model *m, sk_work *w, int n, const int *counts, const double *noise,
                  int64_t *out, int *ns)
{
    for (int s = 0; s < n; s++) {
        int k = sk_detect(m, w, n, s, noise, out);
        if (k < 0)
            return 0;
        ns[s] = k;
        noise += 2 * (ptrdiff_t)counts[s];
        out += k;
    }
    return 1;
}

/* self-checks for sonar_c.py: the kernel's primitives on given inputs */
double sk_pattern(const sk_model *m, double px, double py, double fx, double fy, double tx, double ty)
{
    return pattern(m, px, py, fx, fy, tx, ty);
}
double sk_threshold(const sk_model *m, double r) { return threshold(m, r); }
double sk_interp(double x, const double *xp, const double *fp, int n, double inv_step, const double *slopes)
{
    return interp_g(x, xp, fp, n, inv_step, slopes);
}
double sk_call(int which, double x, double x2) { return which == F_ATAN2 ? f2(which, x, x2) : f1(which, x); }
double sk_dot2(int mode, double ax, double ay, double bx, double by) { return dot2(mode, ax, ay, bx, by); }
