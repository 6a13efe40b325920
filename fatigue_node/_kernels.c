/*
 * Compiled kernels of fatigue_node (CPython extension, buffer protocol, no numpy headers).
 *
 * - rainflow_block / provisional_half: the sequential ASTM E1049-85 rainflow algorithm of
 *   fatigue_node/rainflow.py (reversals with plateaus collapsed onto their last sample, the
 *   three-point stack with the starting point kept in the residue), for P signals in lockstep;
 *   the state lives in caller-owned arrays (fatigue_node/rainflow_bank.py).
 * - stress_equivalent: the influence product f H^T and the signed von Mises or absolute-maximum
 *   principal stress of every probe, fused per sample (no (n, 3P) intermediate); the product
 *   accumulates in force-channel order with fma(), so every CPU gives the same bits (the
 *   FMA-capable clone is vectorised); the equivalent stress does the operations of
 *   fatigue_node/stress.py:_equivalent_kernel in its order (the file is built with
 *   -ffp-contract=off: no other fused operations).
 *
 * - welch_segments / welch_accumulate: the per-segment work of fatigue_node/spectral.py's
 *   streaming Welch estimator around the FFT (mean removal and window; |X|^2, scaling and the
 *   per-call sums).
 *
 * Every function checks the buffers it is given (C-contiguous, item type and size) and raises
 * ValueError naming the argument otherwise; the loops run without the GIL.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    Py_buffer view;
    int held;
} buf_t;

/* Get a C-contiguous buffer of doubles ('d') or 64-bit ints ('q'/'l') holding >= n items. */
static int get_buf(PyObject *obj, buf_t *b, char kind, int writable, Py_ssize_t n,
                   const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    b->held = 0;
    if (PyObject_GetBuffer(obj, &b->view, flags) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_ValueError, "%s: expected a C-contiguous%s array", name,
                     writable ? " writable" : "");
        return -1;
    }
    b->held = 1;
    const char *f = b->view.format ? b->view.format : "B";
    if (*f == '<' || *f == '=' || *f == '@') f++;
    int ok;
    if (kind == 'd')
        ok = (strcmp(f, "d") == 0) && b->view.itemsize == 8;
    else
        ok = (strcmp(f, "q") == 0 || strcmp(f, "l") == 0) && b->view.itemsize == 8;
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "%s: expected %s items, got format '%s'", name,
                     kind == 'd' ? "float64" : "int64", f);
        return -1;
    }
    if (b->view.len / 8 < n) {
        PyErr_Format(PyExc_ValueError, "%s: expected at least %zd items, got %zd", name, n,
                     b->view.len / 8);
        return -1;
    }
    return 0;
}

static void release(buf_t *bs, int n)
{
    for (int i = 0; i < n; i++)
        if (bs[i].held) PyBuffer_Release(&bs[i].view);
}

/* rainflow_block(x, m, P, k0, x_last, d_last, rv, ri, rlen, cap, cyc, own, head_v, ncap)
 *   x (m, P); x_last, d_last (P,); rv, ri (P, cap); rlen (P,); cyc (ncap, 5); own, head_v (ncap,)
 * Returns the number of cycles written, or raises if ncap or cap would be exceeded. */
static PyObject *rainflow_block(PyObject *self, PyObject *args)
{
    PyObject *ox, *oxl, *odl, *orv, *ori, *orl, *oc, *oo, *oh;
    Py_ssize_t m, P, cap, ncap;
    long long k0;
    if (!PyArg_ParseTuple(args, "OnnLOOOOOnOnOO", &ox, &m, &P, &k0, &oxl, &odl, &orv, &ori,
                          &orl, &cap, &oc, &ncap, &oo, &oh))
        return NULL;
    if (m < 0 || P < 1 || cap < 1 || ncap < 0) {
        PyErr_SetString(PyExc_ValueError, "rainflow_block: negative size");
        return NULL;
    }
    buf_t b[9];
    memset(b, 0, sizeof b);
    if (get_buf(ox, &b[0], 'd', 0, m * P, "x") || get_buf(oxl, &b[1], 'd', 1, P, "x_last") ||
        get_buf(odl, &b[2], 'd', 1, P, "d_last") || get_buf(orv, &b[3], 'd', 1, P * cap, "rv") ||
        get_buf(ori, &b[4], 'q', 1, P * cap, "ri") || get_buf(orl, &b[5], 'q', 1, P, "rlen") ||
        get_buf(oc, &b[6], 'd', 1, ncap * 5, "cyc") || get_buf(oo, &b[7], 'q', 1, ncap, "own") ||
        get_buf(oh, &b[8], 'd', 1, ncap, "head_v")) {
        release(b, 9);
        return NULL;
    }
    const double *x = b[0].view.buf;
    double *x_last = b[1].view.buf, *d_last = b[2].view.buf;
    double *rv_all = b[3].view.buf;
    int64_t *ri_all = b[4].view.buf, *rlen = b[5].view.buf;
    double *cyc = b[6].view.buf, *head_v = b[8].view.buf;
    int64_t *own = b[7].view.buf;
    Py_ssize_t nc = 0;
    int overflow = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t p = 0; p < P && !overflow; p++) {
        double xl = x_last[p], dl = d_last[p];
        double *rv = rv_all + p * cap;
        int64_t *ri = ri_all + p * cap;
        Py_ssize_t n = (Py_ssize_t)rlen[p];
        for (Py_ssize_t j = 0; j < m; j++) {
            double v = x[j * P + p];
            double d = v - xl;
            if (d == 0.0)
                continue;
            if (dl * d < 0.0) {
                /* xl is a reversal; its last sample is the one before v. */
                if (n >= cap) { overflow = 1; break; }
                rv[n] = xl;
                ri[n] = k0 + j - 1;
                n++;
                while (n >= 3) {
                    double x2 = rv[n - 2], x1 = rv[n - 3];
                    double X = fabs(xl - x2), Y = fabs(x2 - x1);
                    if (X < Y)
                        break;
                    if (nc >= ncap) { overflow = 1; break; }
                    double *c = cyc + 5 * nc;
                    c[0] = Y;
                    c[1] = 0.5 * (x1 + x2);
                    own[nc] = p;
                    if (n == 3) {
                        /* Y holds the starting point: half cycle, drop the starting point. */
                        c[2] = 0.5;
                        c[3] = (double)ri[0];
                        c[4] = (double)ri[1];
                        head_v[nc] = rv[0];
                        rv[0] = rv[1]; ri[0] = ri[1];
                        rv[1] = rv[2]; ri[1] = ri[2];
                        n = 2;
                    } else {
                        c[2] = 1.0;
                        c[3] = (double)ri[n - 3];
                        c[4] = (double)ri[n - 2];
                        rv[n - 3] = rv[n - 1];
                        ri[n - 3] = ri[n - 1];
                        n -= 2;
                    }
                    nc++;
                }
                if (overflow) break;
            }
            dl = d;
            xl = v;
        }
        x_last[p] = xl;
        d_last[p] = dl;
        rlen[p] = n;
    }
    Py_END_ALLOW_THREADS
    release(b, 9);
    if (overflow) {
        PyErr_SetString(PyExc_RuntimeError,
                        "rainflow_block: output or residue capacity exceeded (caller bug)");
        return NULL;
    }
    return PyLong_FromSsize_t(nc);
}

/* provisional_half(n_seen, P, x_last, rv, rlen, cap, out, own, ncap) -> rows written:
 *   x_last (P,); rv (P, cap); rlen (P,); out (ncap, 3); own (ncap,).
 * Cycles that ending every stream now would add (residue as ASTM half cycles); the last sample
 * (pending point) is pushed on a virtual copy of each stack when n_seen >= 3. */
static PyObject *provisional_half(PyObject *self, PyObject *args)
{
    long long n_seen;
    Py_ssize_t P, cap, ncap;
    PyObject *oxl, *orv, *orl, *oout, *oown;
    if (!PyArg_ParseTuple(args, "LnOOOnOOn", &n_seen, &P, &oxl, &orv, &orl, &cap, &oout, &oown,
                          &ncap))
        return NULL;
    if (P < 1 || cap < 1 || ncap < 0) {
        PyErr_SetString(PyExc_ValueError, "provisional_half: negative size");
        return NULL;
    }
    buf_t b[5];
    memset(b, 0, sizeof b);
    if (get_buf(oxl, &b[0], 'd', 0, P, "x_last") || get_buf(orv, &b[1], 'd', 0, P * cap, "rv") ||
        get_buf(orl, &b[2], 'q', 0, P, "rlen") || get_buf(oout, &b[3], 'd', 1, ncap * 3, "out") ||
        get_buf(oown, &b[4], 'q', 1, ncap, "own")) {
        release(b, 5);
        return NULL;
    }
    const double *x_last = b[0].view.buf, *rv_all = b[1].view.buf;
    const int64_t *rlen = b[2].view.buf;
    double *out = b[3].view.buf;
    int64_t *own = b[4].view.buf;
    Py_ssize_t nc = 0;
    int overflow = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t p = 0; p < P; p++) {
        const double *rv = rv_all + p * cap;
        Py_ssize_t lo = 0, hi = (Py_ssize_t)rlen[p];
        if (hi > cap) { overflow = 1; break; }
        if (nc + hi + 2 > ncap) { overflow = 1; break; }
        if (n_seen >= 3) {
            double v = x_last[p];
            Py_ssize_t n = hi - lo + 1;
            while (n >= 3) {
                double x2 = rv[hi - 1], x1 = rv[hi - 2];
                double X = fabs(v - x2), Y = fabs(x2 - x1);
                if (X < Y)
                    break;
                double *c = out + 3 * nc;
                c[0] = Y;
                c[1] = 0.5 * (x1 + x2);
                own[nc] = p;
                if (n == 3) {
                    c[2] = 0.5;
                    lo++;
                    n = 2;
                } else {
                    c[2] = 1.0;
                    hi -= 2;
                    n -= 2;
                }
                nc++;
            }
        }
        for (Py_ssize_t j = lo; j + 1 < hi; j++) {
            double a = rv[j], bb = rv[j + 1];
            double *c = out + 3 * nc;
            c[0] = fabs(a - bb);
            c[1] = 0.5 * (a + bb);
            c[2] = 0.5;
            own[nc++] = p;
        }
        if (n_seen >= 3 && hi > lo) {
            double a = rv[hi - 1], bb = x_last[p];
            double *c = out + 3 * nc;
            c[0] = fabs(a - bb);
            c[1] = 0.5 * (a + bb);
            c[2] = 0.5;
            own[nc++] = p;
        }
    }
    Py_END_ALLOW_THREADS
    release(b, 5);
    if (overflow) {
        PyErr_SetString(PyExc_RuntimeError, "provisional_half: capacity exceeded (caller bug)");
        return NULL;
    }
    return PyLong_FromSsize_t(nc);
}

/* welch_segments(store, rows, P, total, n, step, win, out): the detrended (constant), windowed
 * segments s = 0..total-1 of store (rows, P), segment s being rows s*step .. s*step+n-1, laid
 * out probe-major for a contiguous FFT: out[s, p, i] = (x[s*step+i, p] - mean_sp) * win[i],
 * mean_sp = (sum_i x[s*step+i, p]) / n summed in order i = 0..n-1. */
static PyObject *welch_segments(PyObject *self, PyObject *args)
{
    PyObject *ost, *ow, *oout;
    Py_ssize_t rows, P, total, n, step;
    if (!PyArg_ParseTuple(args, "OnnnnnOO", &ost, &rows, &P, &total, &n, &step, &ow, &oout))
        return NULL;
    if (P < 1 || total < 0 || n < 1 || step < 1 || (total > 0 && (total - 1) * step + n > rows)) {
        PyErr_SetString(PyExc_ValueError, "welch_segments: segments exceed the stored rows");
        return NULL;
    }
    buf_t b[3];
    memset(b, 0, sizeof b);
    if (get_buf(ost, &b[0], 'd', 0, rows * P, "store") || get_buf(ow, &b[1], 'd', 0, n, "win") ||
        get_buf(oout, &b[2], 'd', 1, total * P * n, "out")) {
        release(b, 3);
        return NULL;
    }
    const double *x = b[0].view.buf, *w = b[1].view.buf;
    double *out = b[2].view.buf;
    double *mean = NULL;
    Py_BEGIN_ALLOW_THREADS
    mean = malloc(sizeof(double) * P);
    if (mean) {
        for (Py_ssize_t s = 0; s < total; s++) {
            const double *seg = x + s * step * P;
            for (Py_ssize_t p = 0; p < P; p++) mean[p] = 0.0;
            for (Py_ssize_t i = 0; i < n; i++)
                for (Py_ssize_t p = 0; p < P; p++) mean[p] += seg[i * P + p];
            for (Py_ssize_t p = 0; p < P; p++) mean[p] /= (double)n;
            /* transpose in tiles of 8 samples x all probes: contiguous writes per probe */
            double *o = out + s * P * n;
            for (Py_ssize_t i0 = 0; i0 < n; i0 += 8) {
                Py_ssize_t i1 = i0 + 8 < n ? i0 + 8 : n;
                for (Py_ssize_t p = 0; p < P; p++) {
                    double mp = mean[p];
                    double *op = o + p * n;
                    for (Py_ssize_t i = i0; i < i1; i++) op[i] = (seg[i * P + p] - mp) * w[i];
                }
            }
        }
        free(mean);
    }
    Py_END_ALLOW_THREADS
    release(b, 3);
    if (!mean) return PyErr_NoMemory();
    Py_RETURN_NONE;
}

/* welch_accumulate(spec, total, P, nf, counts, scale, last_doubled, psd_sum): spec (total, P, nf)
 * complex128 periodograms' spectra; counts (g,) int64 segments per group (sum = total); for each
 * group, sum_s |X|^2 * scale (x 2 for bins 1..last_doubled: one-sided) over its segments in
 * order, then add the group's sum to psd_sum (nf, P). */
static PyObject *welch_accumulate(PyObject *self, PyObject *args)
{
    PyObject *osp, *ocn, *ops;
    Py_ssize_t total, P, nf, last_doubled;
    double scale;
    if (!PyArg_ParseTuple(args, "OnnnOdnO", &osp, &total, &P, &nf, &ocn, &scale, &last_doubled,
                          &ops))
        return NULL;
    if (P < 1 || nf < 1 || total < 0) {
        PyErr_SetString(PyExc_ValueError, "welch_accumulate: bad size");
        return NULL;
    }
    buf_t b[3];
    memset(b, 0, sizeof b);
    /* complex128 arrays export format 'Zd': take the bytes as pairs of doubles */
    if (PyObject_GetBuffer(osp, &b[0].view, PyBUF_C_CONTIGUOUS) < 0) {
        PyErr_Clear();
        PyErr_SetString(PyExc_ValueError, "spec: expected a C-contiguous complex128 array");
        return NULL;
    }
    b[0].held = 1;
    if (b[0].view.len < total * P * nf * 16) {
        release(b, 1);
        PyErr_SetString(PyExc_ValueError, "spec: expected total * P * nf complex items");
        return NULL;
    }
    if (get_buf(ocn, &b[1], 'q', 0, 0, "counts") ||
        get_buf(ops, &b[2], 'd', 1, nf * P, "psd_sum")) {
        release(b, 3);
        return NULL;
    }
    const double *sp = b[0].view.buf;
    const int64_t *counts = b[1].view.buf;
    Py_ssize_t groups = b[1].view.len / 8;
    double *psd = b[2].view.buf;
    Py_ssize_t used = 0;
    for (Py_ssize_t g = 0; g < groups; g++) used += counts[g];
    if (used != total) {
        release(b, 3);
        PyErr_SetString(PyExc_ValueError, "counts: expected segments per group summing to total");
        return NULL;
    }
    double *acc = NULL;
    Py_BEGIN_ALLOW_THREADS
    acc = malloc(sizeof(double) * P * nf);
    if (acc) {
        Py_ssize_t s0 = 0;
        for (Py_ssize_t g = 0; g < groups; g++) {
            Py_ssize_t c = counts[g];
            if (!c) continue;
            for (Py_ssize_t s = s0; s < s0 + c; s++) {
                const double *z = sp + s * P * nf * 2;
                for (Py_ssize_t p = 0; p < P; p++) {
                    const double *zp = z + p * nf * 2;
                    double *ap = acc + p * nf;
                    for (Py_ssize_t f = 0; f < nf; f++) {
                        double v = zp[2 * f] * zp[2 * f];
                        v += zp[2 * f + 1] * zp[2 * f + 1];
                        v *= scale;
                        if (f >= 1 && f <= last_doubled) v *= 2.0;
                        if (s == s0) ap[f] = v; else ap[f] += v;
                    }
                }
            }
            for (Py_ssize_t p = 0; p < P; p++)
                for (Py_ssize_t f = 0; f < nf; f++) psd[f * P + p] += acc[p * nf + f];
            s0 += c;
        }
        free(acc);
    }
    Py_END_ALLOW_THREADS
    release(b, 3);
    if (!acc && total) return PyErr_NoMemory();
    Py_RETURN_NONE;
}


/* The fused stress kernel: per sample, the components c = f_i HC (F force channels, 3P
 * component-major columns [sxx(P) | syy(P) | sxy(P)]) accumulated in k order with fused
 * multiply-adds (fma(): the same bits on every CPU; vectorised where the CPU has FMA, see
 * target_clones), then the equivalent stress of each probe as in equivalent_stress. */
#define STRESS_TILE 16

/* Components of rows i0 .. i0+R-1 (R = 1 or 2: two rows share the influence loads and give
 * the FMA units independent chains); c holds R x 3P values. Each element is the same fma()
 * chain in k order whatever R is, so a row's bits do not depend on its neighbours. */
static inline __attribute__((always_inline)) void
stress_components(const double *f, const double *HC, Py_ssize_t i0, int R, Py_ssize_t F,
                  Py_ssize_t W, double *c)
{
    const double *f0 = f + i0 * F, *f1 = f0 + F;
    Py_ssize_t jb = 0;
    for (; jb + STRESS_TILE <= W; jb += STRESS_TILE) {
        double a0[STRESS_TILE], a1[STRESS_TILE];
        for (int jj = 0; jj < STRESS_TILE; jj++) { a0[jj] = 0.0; a1[jj] = 0.0; }
        if (R == 2) {
            for (Py_ssize_t k = 0; k < F; k++) {
                const double x0 = f0[k], x1 = f1[k];
                const double *h = HC + k * W + jb;
                for (int jj = 0; jj < STRESS_TILE; jj++) {
                    a0[jj] = fma(x0, h[jj], a0[jj]);
                    a1[jj] = fma(x1, h[jj], a1[jj]);
                }
            }
            for (int jj = 0; jj < STRESS_TILE; jj++) c[W + jb + jj] = a1[jj];
        } else {
            for (Py_ssize_t k = 0; k < F; k++) {
                const double x0 = f0[k];
                const double *h = HC + k * W + jb;
                for (int jj = 0; jj < STRESS_TILE; jj++) a0[jj] = fma(x0, h[jj], a0[jj]);
            }
        }
        for (int jj = 0; jj < STRESS_TILE; jj++) c[jb + jj] = a0[jj];
    }
    for (; jb < W; jb++) {
        for (int r = 0; r < R; r++) {
            const double *fr = f0 + r * F;
            double a = 0.0;
            for (Py_ssize_t k = 0; k < F; k++) a = fma(fr[k], HC[k * W + jb], a);
            c[r * W + jb] = a;
        }
    }
}

static inline __attribute__((always_inline)) void
stress_rows_body(const double *f, const double *HC, Py_ssize_t n, Py_ssize_t F, Py_ssize_t P,
                 int method, double *out, double *c)
{
    const Py_ssize_t W = 3 * P;
    for (Py_ssize_t i0 = 0; i0 < n; i0 += 2) {
        int R = i0 + 1 < n ? 2 : 1;
        stress_components(f, HC, i0, R, F, W, c);
        for (int r = 0; r < R; r++) {
            const double *sx = c + r * W, *sy = sx + P, *txy = sy + P;
            double *o = out + (i0 + r) * P;
            if (method == 0) {
                for (Py_ssize_t j = 0; j < P; j++) {
                    double a = sx[j], bb = sy[j], t = txy[j];
                    double trace = (a + bb) + 0.0;
                    double vm = a * a;
                    vm -= a * bb;
                    vm += bb * bb;
                    vm += (3.0 * t) * t;
                    vm = vm < 0.0 ? 0.0 : vm;
                    o[j] = copysign(sqrt(vm), trace);
                }
            } else {
                for (Py_ssize_t j = 0; j < P; j++) {
                    double a = sx[j], bb = sy[j], t = txy[j];
                    double trace = (a + bb) + 0.0;
                    o[j] = copysign(hypot(0.5 * (a - bb), t), trace) + 0.5 * trace;
                }
            }
        }
    }
}

/* The body compiled twice: for CPUs with AVX2 + FMA (fma() becomes vectorised vfmadd) and
 * plain x86-64 (fma() is libm's, correctly rounded too: the same bits, slower). */
__attribute__((target("avx2,fma")))
static void stress_rows_fma(const double *f, const double *HC, Py_ssize_t n, Py_ssize_t F,
                            Py_ssize_t P, int method, double *out, double *c)
{
    stress_rows_body(f, HC, n, F, P, method, out, c);
}

static void stress_rows_plain(const double *f, const double *HC, Py_ssize_t n, Py_ssize_t F,
                              Py_ssize_t P, int method, double *out, double *c)
{
    stress_rows_body(f, HC, n, F, P, method, out, c);
}

static int have_fma(void)
{
#if defined(__x86_64__) || defined(__i386__)
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
    return 0;
#endif
}

/* stress_equivalent(f, n, F, HC, P, method, out): forces f (n, F) [N], HC (F, 3P) [Pa/N],
 * method 0 signed von Mises, 1 absolute-maximum principal; out (n, P) [Pa]. */
static PyObject *stress_equivalent(PyObject *self, PyObject *args)
{
    PyObject *of, *oh, *oout;
    Py_ssize_t n, F, P;
    int method;
    if (!PyArg_ParseTuple(args, "OnnOniO", &of, &n, &F, &oh, &P, &method, &oout))
        return NULL;
    if (n < 0 || F < 1 || P < 1 || method < 0 || method > 1) {
        PyErr_SetString(PyExc_ValueError, "stress_equivalent: bad size or method");
        return NULL;
    }
    buf_t b[3];
    memset(b, 0, sizeof b);
    if (get_buf(of, &b[0], 'd', 0, n * F, "forces") ||
        get_buf(oh, &b[1], 'd', 0, F * 3 * P, "influence") ||
        get_buf(oout, &b[2], 'd', 1, n * P, "out")) {
        release(b, 3);
        return NULL;
    }
    double *c = NULL;
    Py_BEGIN_ALLOW_THREADS
    c = malloc(sizeof(double) * 6 * P);
    if (c) {
        if (have_fma())
            stress_rows_fma(b[0].view.buf, b[1].view.buf, n, F, P, method, b[2].view.buf, c);
        else
            stress_rows_plain(b[0].view.buf, b[1].view.buf, n, F, P, method, b[2].view.buf, c);
        free(c);
    }
    Py_END_ALLOW_THREADS
    release(b, 3);
    if (!c) return PyErr_NoMemory();
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"rainflow_block", rainflow_block, METH_VARARGS, "Rainflow of P signals, one block."},
    {"provisional_half", provisional_half, METH_VARARGS, "Residue half cycles if ended now."},
    {"stress_equivalent", stress_equivalent, METH_VARARGS, "Fused stress product + equivalent."},
    {"welch_segments", welch_segments, METH_VARARGS, "Detrended, windowed Welch segments."},
    {"welch_accumulate", welch_accumulate, METH_VARARGS, "Sum of periodograms per group."},
    {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_kernels",
    "Compiled kernels of fatigue_node (rainflow, stress, Welch).", -1, methods,
    NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }
