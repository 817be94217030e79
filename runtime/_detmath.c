/*
 * Deterministic elementary functions: sin, cos, atan2, exp and log in IEEE-754 double arithmetic alone.
 *
 * Why: a run must be the same bits on every machine (docs/architecture.md, "Determinism"). The C library's
 * functions are not: glibc picks an FMA build of sin, cos, atan2, exp and log by the CPU, and about one call in
 * 1500 differs in the last bit from its plain build; numpy's own loops differ again by SIMD level. These are
 * the FDLIBM 5.3 algorithms (below), written with +, -, *, / and exact bit operations only, and compiled with
 * floating-point contraction off (setup.py), so that the same input gives the same bits on any CPU.
 *
 * One library for both sides of the bus: the robots call it through the Python functions of this module
 * (runtime/detmath.py), the world's compiled kernels call the exported C symbols (world/kernels.py).
 *
 * ====================================================
 * Copyright (C) 1993 by Sun Microsystems, Inc. All rights reserved.
 *
 * Developed at SunSoft, a Sun Microsystems, Inc. business.
 * Permission to use, copy, modify, and distribute this
 * software is freely granted, provided that this notice
 * is preserved.
 * ====================================================
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <string.h>

#if defined(__FP_FAST_FMA) && !defined(DETMATH_ALLOW_CONTRACTION)
/* not an error: an FMA instruction is available, which is harmless as long as contraction is off (setup.py) */
#endif

static inline int32_t high_word(double x) {
    uint64_t u;
    memcpy(&u, &x, sizeof u);
    return (int32_t)(u >> 32);
}

static inline uint32_t low_word(double x) {
    uint64_t u;
    memcpy(&u, &x, sizeof u);
    return (uint32_t)u;
}

static inline double from_words(uint32_t hi, uint32_t lo) {
    uint64_t u = ((uint64_t)hi << 32) | lo;
    double x;
    memcpy(&x, &u, sizeof x);
    return x;
}

static inline double with_high_word(double x, uint32_t hi) {
    return from_words(hi, low_word(x));
}

/* ------------------------------------------------------------------ sin, cos: k_sin.c, k_cos.c, e_rem_pio2.c */

static const double S1 = -1.66666666666666324348e-01, S2 = 8.33333333332248946124e-03,
                    S3 = -1.98412698298579493134e-04, S4 = 2.75573137070700676789e-06,
                    S5 = -2.50507602534068634195e-08, S6 = 1.58969099521155010221e-10;

/* sin(x + y) for |x| <= pi/4, y the tail of x (iy = 0: y is 0) */
static double kernel_sin(double x, double y, int iy) {
    double z = x * x, w = z * z, r, v;
    r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    v = z * x;
    if (iy == 0) return x + v * (S1 + z * r);
    return x - ((z * (0.5 * y - v * r) - y) - v * S1);
}

static const double C1 = 4.16666666666666019037e-02, C2 = -1.38888888888741095749e-03,
                    C3 = 2.48015872894767294178e-05, C4 = -2.75573143513906633035e-07,
                    C5 = 2.08757232129817482790e-09, C6 = -1.13596475577881948265e-11;

/* cos(x + y) for |x| <= pi/4 */
static double kernel_cos(double x, double y) {
    double z = x * x, w = z * z, r, hz;
    r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    hz = 0.5 * z;
    w = 1.0 - hz;
    return w + (((1.0 - w) - hz) + (z * r - x * y));
}

static const double invpio2 = 6.36619772367581382433e-01, pio2_1 = 1.57079632673412561417e+00,
                    pio2_1t = 6.07710050650619224932e-11, pio2_2 = 6.07710050630396597660e-11,
                    pio2_2t = 2.02226624879595063154e-21, pio2_3 = 2.02226624871116645580e-21,
                    pio2_3t = 8.47842766036889956997e-32;
static const double two_pi_hi = 6.28318530717958623200e+00; /* 2 pi rounded to double */

/* x = n pi/2 + y[0] + y[1], |y| <= pi/4; returns n (mod 4 is what matters). Cody and Waite's reduction in two
 * or three steps, FDLIBM's medium case, for every |x| < 2^20 pi/2. Larger arguments (none in this project:
 * its angles stay within a few thousand radians) are first brought below it by the exact fmod with 2 pi as a
 * double: deterministic, and accurate to about |x| * 2.4e-16 absolute. */
static int rem_pio2(double x, double *y) {
    int32_t hx = high_word(x), ix = hx & 0x7fffffff, n, j, i;
    double r, w, t, fn;
    if (ix >= 0x413921fb) {
        x = fmod(x, two_pi_hi); /* exact: fmod's result is representable */
        hx = high_word(x);
        ix = hx & 0x7fffffff;
    }
    /* round x * 2/pi to the nearest integer by adding 1.5 * 2^52 (round-to-nearest arithmetic) */
    fn = x * invpio2 + 6755399441055744.0;
    fn = fn - 6755399441055744.0;
    n = (int32_t)fn;
    r = x - fn * pio2_1;
    w = fn * pio2_1t; /* first round, good to 85 bits */
    j = ix >> 20;
    y[0] = r - w;
    i = j - ((high_word(y[0]) >> 20) & 0x7ff);
    if (i > 16) { /* second iteration, good to 118 bits */
        t = r;
        w = fn * pio2_2;
        r = t - w;
        w = fn * pio2_2t - ((t - r) - w);
        y[0] = r - w;
        i = j - ((high_word(y[0]) >> 20) & 0x7ff);
        if (i > 49) { /* third iteration, 151 bits */
            t = r;
            w = fn * pio2_3;
            r = t - w;
            w = fn * pio2_3t - ((t - r) - w);
            y[0] = r - w;
        }
    }
    y[1] = (r - y[0]) - w;
    return n;
}

double swarmsplit_sin(double x) {
    double y[2];
    int32_t ix = high_word(x) & 0x7fffffff;
    if (ix <= 0x3fe921fb) { /* |x| <= pi/4 */
        if (ix < 0x3e500000) return x; /* |x| < 2^-26: sin x = x to the last bit */
        return kernel_sin(x, 0.0, 0);
    }
    if (ix >= 0x7ff00000) return x - x; /* NaN or infinity: NaN */
    switch (rem_pio2(x, y) & 3) {
        case 0: return kernel_sin(y[0], y[1], 1);
        case 1: return kernel_cos(y[0], y[1]);
        case 2: return -kernel_sin(y[0], y[1], 1);
        default: return -kernel_cos(y[0], y[1]);
    }
}

double swarmsplit_cos(double x) {
    double y[2];
    int32_t ix = high_word(x) & 0x7fffffff;
    if (ix <= 0x3fe921fb) {
        if (ix < 0x3e46a09e) return 1.0; /* |x| < 2^-27 sqrt(2) */
        return kernel_cos(x, 0.0);
    }
    if (ix >= 0x7ff00000) return x - x;
    switch (rem_pio2(x, y) & 3) {
        case 0: return kernel_cos(y[0], y[1]);
        case 1: return -kernel_sin(y[0], y[1], 1);
        case 2: return -kernel_cos(y[0], y[1]);
        default: return kernel_sin(y[0], y[1], 1);
    }
}

/* ------------------------------------------------------------------ atan, atan2: s_atan.c, e_atan2.c */

static const double atanhi[] = {4.63647609000806093515e-01, 7.85398163397448278999e-01,
                                9.82793723247329054082e-01, 1.57079632679489655800e+00};
static const double atanlo[] = {2.26987774529616870924e-17, 3.06161699786838301793e-17,
                                1.39033110312309984516e-17, 6.12323399573676603587e-17};
static const double aT[] = {3.33333333333329318027e-01, -1.99999999998764832476e-01, 1.42857142725034663711e-01,
                            -1.11111104054623557880e-01, 9.09088713343650656196e-02, -7.69187620504482999495e-02,
                            6.66107313738753120669e-02, -5.83357013379057348645e-02, 4.97687799461593236017e-02,
                            -3.65315727442169155270e-02, 1.62858201153657823623e-02};

static double det_atan(double x) {
    double w, s1, s2, z;
    int32_t hx = high_word(x), ix = hx & 0x7fffffff, id;
    if (ix >= 0x44100000) { /* |x| >= 2^66 */
        if (ix > 0x7ff00000 || (ix == 0x7ff00000 && low_word(x) != 0)) return x + x; /* NaN */
        return hx > 0 ? atanhi[3] + atanlo[3] : -atanhi[3] - atanlo[3];
    }
    if (ix < 0x3fdc0000) { /* |x| < 0.4375 */
        if (ix < 0x3e400000) return x; /* |x| < 2^-27 */
        id = -1;
    } else {
        x = fabs(x);
        if (ix < 0x3ff30000) { /* |x| < 1.1875 */
            if (ix < 0x3fe60000) { /* 7/16 <= |x| < 11/16 */
                id = 0;
                x = (2.0 * x - 1.0) / (2.0 + x);
            } else { /* 11/16 <= |x| < 19/16 */
                id = 1;
                x = (x - 1.0) / (x + 1.0);
            }
        } else if (ix < 0x40038000) { /* |x| < 2.4375 */
            id = 2;
            x = (x - 1.5) / (1.0 + 1.5 * x);
        } else { /* 2.4375 <= |x| < 2^66 */
            id = 3;
            x = -1.0 / x;
        }
    }
    z = x * x;
    w = z * z;
    s1 = z * (aT[0] + w * (aT[2] + w * (aT[4] + w * (aT[6] + w * (aT[8] + w * aT[10])))));
    s2 = w * (aT[1] + w * (aT[3] + w * (aT[5] + w * (aT[7] + w * aT[9]))));
    if (id < 0) return x - x * (s1 + s2);
    z = atanhi[id] - ((x * (s1 + s2) - atanlo[id]) - x);
    return hx < 0 ? -z : z;
}

static const double pi_o_4 = 7.8539816339744827900e-01, pi_o_2 = 1.5707963267948965580e+00,
                    pi = 3.1415926535897931160e+00, pi_lo = 1.2246467991473531772e-16;

double swarmsplit_atan2(double y, double x) {
    double z;
    int32_t k, m, hx = high_word(x), hy = high_word(y), ix = hx & 0x7fffffff, iy = hy & 0x7fffffff;
    uint32_t lx = low_word(x), ly = low_word(y);
    if ((ix | ((lx | (0u - lx)) >> 31)) > 0x7ff00000 || (iy | ((ly | (0u - ly)) >> 31)) > 0x7ff00000)
        return x + y; /* x or y is NaN */
    if (hx == 0x3ff00000 && lx == 0) return det_atan(y); /* x = 1 */
    m = ((hy >> 31) & 1) | ((hx >> 30) & 2);             /* 2 sign(x) + sign(y) */
    if ((iy | ly) == 0) { /* y = 0 */
        switch (m) {
            case 0:
            case 1: return y;
            case 2: return pi;
            default: return -pi;
        }
    }
    if ((ix | lx) == 0) return hy < 0 ? -pi_o_2 : pi_o_2; /* x = 0 */
    if (ix == 0x7ff00000) { /* x infinite */
        if (iy == 0x7ff00000) {
            switch (m) {
                case 0: return pi_o_4;
                case 1: return -pi_o_4;
                case 2: return 3.0 * pi_o_4;
                default: return -3.0 * pi_o_4;
            }
        }
        switch (m) {
            case 0: return 0.0;
            case 1: return -0.0;
            case 2: return pi;
            default: return -pi;
        }
    }
    if (iy == 0x7ff00000) return hy < 0 ? -pi_o_2 : pi_o_2; /* y infinite */
    k = (iy - ix) >> 20;
    if (k > 60) { /* |y / x| > 2^60 */
        z = pi_o_2 + 0.5 * pi_lo;
        m &= 1;
    } else if (hx < 0 && k < -60) {
        z = 0.0; /* 0 > |y| / x > -2^-60 */
    } else {
        z = det_atan(fabs(y / x));
    }
    switch (m) {
        case 0: return z;
        case 1: return -z;
        case 2: return pi - (z - pi_lo);
        default: return (z - pi_lo) - pi;
    }
}

/* ------------------------------------------------------------------ exp: e_exp.c */

static const double o_threshold = 7.09782712893383973096e+02, u_threshold = -7.45133219101941108420e+02,
                    ln2HI[2] = {6.93147180369123816490e-01, -6.93147180369123816490e-01},
                    ln2LO[2] = {1.90821492927058770002e-10, -1.90821492927058770002e-10},
                    invln2 = 1.44269504088896338700e+00, P1 = 1.66666666666666019037e-01,
                    P2 = -2.77777777770155933842e-03, P3 = 6.61375632143793436117e-05,
                    P4 = -1.65339022054652515390e-06, P5 = 4.13813679705723846039e-08,
                    twom1000 = 9.33263618503218878990e-302; /* 2^-1000 */

double swarmsplit_exp(double x) {
    double y, hi = 0.0, lo = 0.0, c, t, twopk;
    int32_t k = 0, xsb;
    uint32_t hx = (uint32_t)high_word(x);
    xsb = (hx >> 31) & 1;
    hx &= 0x7fffffff;
    if (hx >= 0x40862E42) { /* |x| >= 709.78... */
        if (hx >= 0x7ff00000) {
            if (((hx & 0xfffff) | low_word(x)) != 0) return x + x; /* NaN */
            return xsb == 0 ? x : 0.0;                             /* exp(+-inf) = inf, 0 */
        }
        if (x > o_threshold) return HUGE_VAL;
        if (x < u_threshold) return 0.0;
    }
    if (x == 1.0) return 2.718281828459045235360; /* FDLIBM's preferred value at 1 */
    if (hx > 0x3fd62e42) { /* |x| > 0.5 ln2 */
        if (hx < 0x3FF0A2B2) { /* and |x| < 1.5 ln2 */
            hi = x - ln2HI[xsb];
            lo = ln2LO[xsb];
            k = 1 - xsb - xsb;
        } else {
            k = (int32_t)(invln2 * x + (xsb ? -0.5 : 0.5));
            t = k;
            hi = x - t * ln2HI[0]; /* t * ln2HI is exact here */
            lo = t * ln2LO[0];
        }
        x = hi - lo;
    } else if (hx < 0x3e300000) { /* |x| < 2^-28 */
        return 1.0 + x;
    } else {
        k = 0;
    }
    t = x * x;
    if (k >= -1021)
        twopk = from_words(0x3ff00000u + ((uint32_t)k << 20), 0);
    else
        twopk = from_words(0x3ff00000u + ((uint32_t)(k + 1000) << 20), 0);
    c = x - t * (P1 + t * (P2 + t * (P3 + t * (P4 + t * P5))));
    if (k == 0) return 1.0 - ((x * c) / (c - 2.0) - x);
    y = 1.0 - ((lo - (x * c) / (2.0 - c)) - hi);
    if (k >= -1021) {
        if (k == 1024) return y * 2.0 * 8.98846567431157953865e+307; /* 2^1023 */
        return y * twopk;
    }
    return y * twopk * twom1000;
}

/* ------------------------------------------------------------------ log: e_log.c */

static const double ln2_hi = 6.93147180369123816490e-01, ln2_lo = 1.90821492927058770002e-10,
                    two54 = 1.80143985094819840000e+16, Lg1 = 6.666666666666735130e-01,
                    Lg2 = 3.999999999940941908e-01, Lg3 = 2.857142874366239149e-01, Lg4 = 2.222219843214978396e-01,
                    Lg5 = 1.818357216161805012e-01, Lg6 = 1.531383769920937332e-01, Lg7 = 1.479819860511658591e-01;

double swarmsplit_log(double x) {
    double hfsq, f, s, z, R, w, t1, t2, dk;
    int32_t k = 0, hx = high_word(x), i, j;
    uint32_t lx = low_word(x);
    if (hx < 0x00100000) { /* x < 2^-1022 */
        if (((hx & 0x7fffffff) | lx) == 0) return -HUGE_VAL; /* log(+-0) = -inf */
        if (hx < 0) return NAN;                             /* log(negative) = NaN */
        k -= 54;
        x *= two54; /* subnormal: scale up */
        hx = high_word(x);
    }
    if (hx >= 0x7ff00000) return x + x;
    k += (hx >> 20) - 1023;
    hx &= 0x000fffff;
    i = (hx + 0x95f64) & 0x100000;
    x = with_high_word(x, (uint32_t)(hx | (i ^ 0x3ff00000))); /* normalize x or x / 2 */
    k += (i >> 20);
    f = x - 1.0;
    if ((0x000fffff & (2 + hx)) < 3) { /* -2^-20 <= f < 2^-20 */
        if (f == 0.0) {
            if (k == 0) return 0.0;
            dk = (double)k;
            return dk * ln2_hi + dk * ln2_lo;
        }
        R = f * f * (0.5 - 0.33333333333333333 * f);
        if (k == 0) return f - R;
        dk = (double)k;
        return dk * ln2_hi - ((R - dk * ln2_lo) - f);
    }
    s = f / (2.0 + f);
    dk = (double)k;
    z = s * s;
    i = hx - 0x6147a;
    w = z * z;
    j = 0x6b851 - hx;
    t1 = w * (Lg2 + w * (Lg4 + w * Lg6));
    t2 = z * (Lg1 + w * (Lg3 + w * (Lg5 + w * Lg7)));
    i |= j;
    R = t2 + t1;
    if (i > 0) {
        hfsq = 0.5 * f * f;
        if (k == 0) return f - (hfsq - s * (hfsq + R));
        return dk * ln2_hi - ((hfsq - (s * (hfsq + R) + dk * ln2_lo)) - f);
    }
    if (k == 0) return f - s * (f - R);
    return dk * ln2_hi - ((s * (f - R) - dk * ln2_lo) - f);
}

/* ------------------------------------------------------------------ the Python module */

static int as_double(PyObject *o, double *out) {
    *out = PyFloat_AsDouble(o); /* a float, or anything with __float__ / __index__, as math's functions take */
    return !(*out == -1.0 && PyErr_Occurred());
}

#define UNARY(name)                                                     \
    static PyObject *py_##name(PyObject *self, PyObject *arg) {         \
        double x;                                                       \
        (void)self;                                                     \
        if (!as_double(arg, &x)) return NULL;                           \
        return PyFloat_FromDouble(swarmsplit_##name(x));                \
    }

UNARY(sin)
UNARY(cos)
UNARY(exp)

static PyObject *py_log(PyObject *self, PyObject *arg) {
    double x;
    (void)self;
    if (!as_double(arg, &x)) return NULL;
    if (x <= 0.0) { /* as math.log: an error, not -inf or NaN, for the robots' pure Python callers */
        PyErr_SetString(PyExc_ValueError, "math domain error");
        return NULL;
    }
    return PyFloat_FromDouble(swarmsplit_log(x));
}

static PyObject *py_atan2(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    double y, x;
    (void)self;
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "atan2 expected 2 arguments");
        return NULL;
    }
    if (!as_double(args[0], &y) || !as_double(args[1], &x)) return NULL;
    return PyFloat_FromDouble(swarmsplit_atan2(y, x));
}

static PyMethodDef methods[] = {
    {"sin", py_sin, METH_O, "sin(x), the same bits on every CPU."},
    {"cos", py_cos, METH_O, "cos(x), the same bits on every CPU."},
    {"exp", py_exp, METH_O, "exp(x), the same bits on every CPU."},
    {"log", py_log, METH_O, "log(x) for x > 0 (ValueError otherwise, as math.log), the same bits on every CPU."},
    {"atan2", (PyCFunction)(void (*)(void))py_atan2, METH_FASTCALL, "atan2(y, x), the same bits on every CPU."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_detmath",
    "Deterministic sin, cos, atan2, exp and log (FDLIBM's algorithms in plain IEEE-754 arithmetic).", -1, methods,
};

PyMODINIT_FUNC PyInit__detmath(void) { return PyModule_Create(&module); }
