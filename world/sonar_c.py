"""The sonar ping in C: `CompiledAcoustics`, the same echoes as `SonarAcoustics` at a fraction of the cost.

world/sonar_kernel.c evaluates every path kind one candidate at a time, in the reference's order
and with its expressions (see the top of that file for why the floats are the same); the noise
draws stay with numpy's per-transducer generators, made here in the reference's order and shape.
The kernel is compiled with cffi on first use into build/ (world/ckernel.py), and checked against
numpy when it loads: if cffi or a C compiler is missing, or a check fails, `load()` returns None
with one line on stderr and the world uses `SonarAcoustics` (numpy).
tests/test_acoustics_compiled.py drives both on the same pings.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from world import ckernel, sonar

SOURCE = Path(__file__).with_name("sonar_kernel.c")
PREFIX = "_sonar_kernel_"
CFLAGS = list(ckernel.CFLAGS)
BUILD_DIR = ckernel.BUILD_DIR

CDEF = """
typedef struct {
    int nw, nv, nc;
    const double *a, *b, *e, *n, *refl, *lo, *hi, *len2;
    const uint8_t *rough;
    int any_rough;
    const double *verts;
    const double *cc, *cr, *crefl;
    int ntheta;
    const double *theta, *pat, *pat_sup;
    const double *pat_slope;
    double theta_inv_step;
    int nrays;
    const double *rays;
    int nrho;
    const double *rho;
    const double *rho_path, *rho_level, *rho_keep;
    int nm;
    const double *m_logr, *m_db;
    int nneed;
    const double *need_tab;
    double need_inv_step, cull_db;
    const double *edge_tab;
    const double *cyl_tab;
    double edge_db, diffuse_db, floor_db, height;
    int has_floor;
    double five_sigma, sigma, mult_db, mult_range, rsig, rfrac, c, carrier;
} sk_model;
typedef struct sk_work sk_work;
int sk_set_loop(int which, void *ufunc, const char *name, int nin);
sk_work *sk_work_new(void);
void sk_work_free(sk_work *w);
int sk_ping(const sk_model *m, sk_work *w, const double *sensors, int n, int *counts);
int sk_detect(const sk_model *m, sk_work *w, int n, int s, const double *noise, int64_t *out);
int sk_detect_all(const sk_model *m, sk_work *w, int n, const int *counts, const double *noise,
                  int64_t *out, int *ns);
double sk_pattern(const sk_model *m, double px, double py, double fx, double fy, double tx, double ty);
double sk_threshold(const sk_model *m, double r);
double sk_interp(double x, const double *xp, const double *fp, int n, double inv_step, const double *slopes);
double sk_call(int which, double x, double x2);
double sk_dot2(int mode, double ax, double ay, double bx, double by);
void sk_set_dots(int dot, int mv1, int mvn);
"""
# the kernel's slots for numpy's loops (enum in sonar_kernel.c)
UFUNCS = [("arccos", 1), ("degrees", 1), ("log10", 1), ("exp", 1), ("arctan2", 2), ("cos", 1), ("sin", 1)]

_loaded: list = []            # [module] once built and checked, [None] once refused


def _module_name() -> str:
    return ckernel.module_name(PREFIX, SOURCE, CDEF, CFLAGS)


def load():
    """The compiled kernel module (ffi, lib), or None (one line on stderr says why)."""
    return ckernel.load_checked(_loaded, PREFIX, SOURCE, CDEF, CFLAGS, BUILD_DIR, _bind_and_check,
                                "sonar acoustics on numpy")


def _bind_and_check(mod) -> str | None:
    """Point the kernel at numpy's own float64 loops and check its primitives against numpy."""
    ffi, lib = mod.ffi, mod.lib
    for i, (uname, nin) in enumerate(UFUNCS):
        if not lib.sk_set_loop(i, ffi.cast("void *", id(getattr(np, uname))), uname.encode(), nin):
            return f"no float64 loop found in numpy.{uname}"
    rng = np.random.default_rng(11)
    modes = [_dot_mode(lib, rng, rows) for rows in (0, 1, 2)]
    if None in modes:
        return "numpy's BLAS rounds 2-vector dot products in none of the ways the kernel knows"
    lib.sk_set_dots(*modes)
    return check(mod, rng, 100)


def _dot_mode(lib, rng, rows: int) -> int | None:
    """How numpy rounds `a @ b` of 2-vectors (rows 0), or `M @ b` for M of 1 row (rows 1) or of
    2 to 33 rows (rows 2): the kernel's mode for it, None if none of them."""
    b = rng.uniform(-1, 1, 2)
    shapes = {0: (2, 3, 7, 33) * 10, 1: (1,) * 40, 2: (2, 3, 7, 33) * 10}[rows]
    mats = [rng.uniform(-5, 5, (n, 2)) for n in shapes]
    if rows == 0:
        want = [[float(a @ b) for a in mat] for mat in mats]
    else:
        want = [(mat @ b).tolist() for mat in mats]
    for mode in (0, 1, 2):
        if all([lib.sk_dot2(mode, a[0], a[1], b[0], b[1]) for a in mat] == w for mat, w in zip(mats, want)):
            return mode
    return None


def check(mod, rng, n: int) -> str | None:
    """What differs between the kernel's primitives and numpy's on n random inputs each, or None."""
    ffi, lib = mod.ffi, mod.lib
    x = np.concatenate([rng.uniform(-1.0, 1.0, n), [-1.0, 1.0, 0.0, 0.5]])
    pos = np.concatenate([np.exp(rng.uniform(-12, 4, n)), [1e-6, 0.3, 1.0]])
    ang = rng.uniform(-7, 7, n)
    checks = [(0, np.arccos, x), (1, np.degrees, x * 3.2), (2, np.log10, pos), (3, np.exp, -pos),
              (5, np.cos, ang), (6, np.sin, ang)]
    for which, uf, xs in checks:
        want = uf(xs)
        if any(lib.sk_call(which, float(v), 0.0) != w for v, w in zip(xs.tolist(), want.tolist())):
            return f"numpy.{uf.__name__} through its loop differs from numpy"
    y = rng.uniform(-2, 2, n)
    if any(lib.sk_call(4, a, b) != w for a, b, w in zip(y.tolist(), x[:n].tolist(), np.arctan2(y, x[:n]).tolist())):
        return "numpy.arctan2 through its loop differs from numpy"
    v = rng.uniform(-5, 5, (max(n, 40), 2))
    d = rng.uniform(-1, 1, 2)
    dot, mv1, mvn = (_dot_mode(lib, rng, rows) for rows in (0, 1, 2))
    if any(lib.sk_dot2(dot, p[0], p[1], d[0], d[1]) != float(p @ d) for p in v):
        return "a 2-vector dot product does not round as numpy's does"
    for rows in (1, 2, 3, 7, 12, 33):
        got = [lib.sk_dot2(mv1 if rows == 1 else mvn, p[0], p[1], d[0], d[1]) for p in v[:rows]]
        if got != (v[:rows] @ d).tolist():
            return "a (rows, 2) @ 2 product does not round as numpy's does"
    xp, fp = np.linspace(0.0, 180.0, 3601), np.cumsum(rng.uniform(-1, 1, 3601))
    probe = np.concatenate([rng.uniform(-1, 181, n), xp[::97], [180.0, 0.0]])
    want = np.interp(probe, xp, fp)
    xp_c, fp_c = ffi.from_buffer("double[]", xp), ffi.from_buffer("double[]", fp)
    slopes = (fp[1:] - fp[:-1]) / (xp[1:] - xp[:-1])
    sl_c = ffi.from_buffer("double[]", slopes)
    for inv, sl in ((0.0, ffi.NULL), (20.0, sl_c)):
        if any(lib.sk_interp(p, xp_c, fp_c, len(xp), inv, sl) != w for p, w in zip(probe.tolist(), want.tolist())):
            return "np.interp's arithmetic is not reproduced"
    return None


class CompiledAcoustics(sonar.SonarAcoustics):
    """`SonarAcoustics` whose ping runs in world/sonar_kernel.c (the same echoes and noise draws)."""

    def __init__(self, room, cfg: dict, seed: int, module=None):
        super().__init__(room, cfg, seed)
        mod = module or load()
        if mod is None:
            raise RuntimeError("the sonar C kernel is unavailable")
        self._ffi, self._lib = mod.ffi, mod.lib
        self._keep = []                                 # arrays the model points into
        self._m = self._model()
        self._w = self._ffi.gc(self._lib.sk_work_new(), self._lib.sk_work_free)
        if self._w == self._ffi.NULL:
            raise MemoryError("sonar kernel workspace")
        self._sens = self._ffi.new("double[64]")       # up to 16 transducers: x, y, cos, sin
        self._counts = self._ffi.new("int[16]")
        self._heard = self._ffi.new("int[16]")
        self._grow(256)

    def _grow(self, size: int) -> None:
        """Room for `size` candidates' noise (2 each) and delays."""
        self._noise = np.zeros(2 * size)
        self._noise_p = self._ffi.cast("const double *", self._ffi.from_buffer(self._noise))
        self._out = np.zeros(size, dtype=np.int64)
        self._out_p = self._ffi.cast("int64_t *", self._ffi.from_buffer(self._out))

    def _arr(self, x, dtype=float):
        a = np.ascontiguousarray(x, dtype=dtype)
        if a.size == 0:
            a = np.zeros(1, dtype=dtype)
        self._keep.append(a)
        return self._ffi.cast("const uint8_t *" if dtype == np.uint8 else "const double *",
                              self._ffi.from_buffer(a))

    def _model(self):
        room, cfg = self._room, self.cfg
        m = self._ffi.new("sk_model *")
        m.nw, m.nv, m.nc = len(room["a"]), len(room["verts"]), len(self.cr)
        for name in ("a", "b", "e", "n", "refl", "_lo", "_hi", "_len2", "verts"):
            setattr(m, name.lstrip("_"), self._arr(room[name]))
        m.rough = self._arr(room["rough"], np.uint8)
        m.any_rough = int(bool(room["rough"].any()))
        m.cc, m.cr, m.crefl = self._arr(self.cc), self._arr(self.cr), self._arr(self.crefl)
        m.ntheta = len(self._theta)
        m.theta, m.pat, m.pat_sup = self._arr(self._theta), self._arr(self._pat), self._arr(self._pat_sup)
        th, pat = self._theta, self._pat
        m.pat_slope = self._arr((pat[1:] - pat[:-1]) / (th[1:] - th[:-1]))    # as np.interp forms them
        m.theta_inv_step = (len(th) - 1) / (th[-1] - th[0])                  # a first guess only
        m.nrays, m.rays = len(self._rays), self._arr(self._rays)
        m.nrho, m.rho = len(self._floor_rho), self._arr(self._floor_rho)
        # the floor's candidates at each rho, as _floor and _audible form them (elementwise)
        rho, h = self._floor_rho, cfg["sonar_height_m"]
        path = 2.0 * np.sqrt(rho * rho + h * h)
        m.rho_path = self._arr(path)
        if cfg["sonar_floor_db"] is not None:
            dep = np.degrees(np.arctan2(h, rho))
            m.rho_level = self._arr(2.0 * np.interp(dep, self._theta, self._pat) + cfg["sonar_floor_db"])
        else:
            m.rho_level = self._arr(np.zeros_like(rho))
        m.rho_keep = self._arr(sonar.threshold_db(path / 2) - 5 * cfg["sonar_amp_sigma_db"] - 1.0)
        m.nm, m.m_logr, m.m_db = len(sonar._M_RANGE), self._arr(np.log10(sonar._M_RANGE)), self._arr(sonar._M_DB)
        m.nneed, m.need_tab = len(self._need_tab), self._arr(self._need_tab)
        m.need_inv_step = 1.0 / sonar.NEED_STEP_M
        m.cull_db = sonar.CULL_DB              # _need_tab = M - (5 sigma + 1 dB + CULL_DB)
        # bounds by grid point: a term that falls with the half length, at the grid point below
        half = np.arange(len(self._need_tab)) * sonar.NEED_STEP_M
        m.edge_tab = self._arr(2 * self._pat_sup[0] + cfg["sonar_edge_db"]
                               - 20.0 * np.log10(np.maximum(half, 0.1) / 0.3))
        rad = self.cr[:, None]
        m.cyl_tab = self._arr(10.0 * np.log10(rad / (rad + half[None, :])))
        m.edge_db, m.diffuse_db = cfg["sonar_edge_db"], cfg["sonar_diffuse_db"]
        m.has_floor = int(cfg["sonar_floor_db"] is not None)
        m.floor_db = cfg["sonar_floor_db"] if m.has_floor else 0.0
        m.height = cfg["sonar_height_m"]
        m.five_sigma = 5 * cfg["sonar_amp_sigma_db"]
        m.sigma = cfg["sonar_amp_sigma_db"]
        m.mult_db, m.mult_range = cfg["sonar_multiple_db"], cfg["sonar_multiple_range_m"]
        m.rsig, m.rfrac = cfg["sonar_range_sigma_m"], cfg["sonar_range_sigma_frac"]
        m.c, m.carrier = self.c, sonar.CARRIER_S
        return m

    def echoes(self, sensors: list[tuple[int, float, float, float]]) -> list[list[int]]:
        """As `ReferenceAcoustics.echoes`: echo delays (ns) per receiver."""
        n = len(sensors)
        if n == 0:
            return []
        if n > 16:
            return super().echoes(sensors)
        sens, counts, lib = self._sens, self._counts, self._lib
        for i, s in enumerate(sensors):
            j = 4 * i
            sens[j], sens[j + 1], sens[j + 2], sens[j + 3] = s[1], s[2], math.cos(s[3]), math.sin(s[3])
        if not lib.sk_ping(self._m, self._w, sens, n, counts):
            raise MemoryError("sonar kernel: out of memory")
        sizes = [counts[i] for i in range(n)]
        if sum(sizes) > len(self._out):
            self._grow(2 * sum(sizes))
        at = 0
        for s, cnt in zip(sensors, sizes):      # each receiver's draws, as _detect makes them
            self.rngs[s[0]].standard_normal(out=self._noise[at:at + 2 * cnt].reshape(2, cnt))
            at += 2 * cnt
        heard = self._heard
        if not lib.sk_detect_all(self._m, self._w, n, counts, self._noise_p, self._out_p, heard):
            raise MemoryError("sonar kernel: out of memory")
        delays = self._out[:sum(heard[i] for i in range(n))].tolist()
        out, at = [], 0
        for i in range(n):
            out.append(delays[at:at + heard[i]])
            at += heard[i]
        return out


def make_acoustics(room, cfg: dict, seed: int, kernel: str = "c"):
    """The world's acoustics: the C kernel when it is there (kernel="c"), else SonarAcoustics."""
    if kernel == "c" and load() is not None:
        return CompiledAcoustics(room, cfg, seed)
    return sonar.SonarAcoustics(room, cfg, seed)

