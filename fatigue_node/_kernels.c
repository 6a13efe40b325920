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
 * - cycle_damage / miner_accumulate: the Miner damage of each rainflow cycle
 *   (fatigue_node/sn.py) and one block's accounting (fatigue_node/miner.py), the same
 *   operations in the same order.
 *
 * - welch_segments / welch_accumulate: the per-segment work of fatigue_node/spectral.py's
 *   streaming Welch estimator around the FFT (mean removal and window; |X|^2, scaling and the
 *   per-call sums).
 *
 * - block_check: finite values and a regular time column in one pass.
 * - StressWorker: stress_equivalent on a persistent native thread (start, then wait).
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
#include <pthread.h>
#include <unistd.h>
#if defined(__x86_64__)
#include <immintrin.h>
#endif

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

typedef struct {
    const double *x;
    Py_ssize_t m, P;
    long long k0;
    double *x_last, *d_last, *rv_all;
    int64_t *ri_all, *rlen;
    Py_ssize_t cap;
    double *cyc;
    int64_t *own;
    double *head_v;
    Py_ssize_t ncap;
    double *dd;
    int overflow;
} rf_job_t;

/* Signal p turns at sample j (k0 + j): its last point xl (sample j - 1) is a reversal.
 * Push it and close the cycles it completes (the three-point rule; ASTM E1049-85 5.4.4).
 * Returns nonzero on a capacity overflow (a caller bug). */
static inline __attribute__((always_inline)) int
rf_reversal(rf_job_t *J, Py_ssize_t p, double xl, Py_ssize_t j, Py_ssize_t *pnc)
{
    const Py_ssize_t cap = J->cap;
    double *rv = J->rv_all + p * cap;
    int64_t *ri = J->ri_all + p * cap;
    Py_ssize_t n = (Py_ssize_t)J->rlen[p], nc = *pnc;
    int overflow = 0;
    if (n >= cap) return 1;
    rv[n] = xl;
    ri[n] = J->k0 + j - 1;
    n++;
    while (n >= 3) {
        double x2 = rv[n - 2], x1 = rv[n - 3];
        double X = fabs(xl - x2), Y = fabs(x2 - x1);
        if (X < Y)
            break;
        if (nc >= J->ncap) { overflow = 1; break; }
        double *c = J->cyc + 5 * nc;
        c[0] = Y;
        c[1] = 0.5 * (x1 + x2);
        J->own[nc] = p;
        if (n == 3) {
            /* Y holds the starting point: half cycle, drop the starting point. */
            c[2] = 0.5;
            c[3] = (double)ri[0];
            c[4] = (double)ri[1];
            J->head_v[nc] = rv[0];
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
    J->rlen[p] = n;
    *pnc = nc;
    return overflow;
}

/* Sample by sample, all signals at once: each signal sees exactly its sequential algorithm
 * (a zero slope is a plateau sample, collapsed onto the last; a slope of the other sign than
 * the last one makes the last point a reversal), so its cycles come out in the reference's
 * order; the signals interleave in the output, in signal order within a sample. */
static Py_ssize_t rainflow_rows_plain(rf_job_t *J)
{
    const Py_ssize_t m = J->m, P = J->P;
    double *x_last = J->x_last, *d_last = J->d_last, *dd = J->dd;
    Py_ssize_t nc = 0;
    for (Py_ssize_t j = 0; j < m; j++) {
        const double *row = J->x + j * P;
        for (Py_ssize_t p = 0; p < P; p++)
            dd[p] = row[p] - x_last[p];
        for (Py_ssize_t p = 0; p < P; p++) {
            double d = dd[p];
            if (d == 0.0)
                continue;
            if (d_last[p] * d < 0.0 && rf_reversal(J, p, x_last[p], j, &nc)) {
                J->overflow = 1;
                return nc;
            }
            d_last[p] = d;
            x_last[p] = row[p];
        }
    }
    return nc;
}

/* One signal after the other (faster when there are fewer signals than a vector holds):
 * each signal's cycles in the same order as above, the signals one after the other. */
static Py_ssize_t rainflow_rows_by_signal(rf_job_t *J)
{
    const Py_ssize_t m = J->m, P = J->P;
    Py_ssize_t nc = 0;
    for (Py_ssize_t p = 0; p < P; p++) {
        double xl = J->x_last[p], dl = J->d_last[p];
        for (Py_ssize_t j = 0; j < m; j++) {
            double v = J->x[j * P + p];
            double d = v - xl;
            if (d == 0.0)
                continue;
            if (dl * d < 0.0 && rf_reversal(J, p, xl, j, &nc)) {
                J->overflow = 1;
                return nc;
            }
            dl = d;
            xl = v;
        }
        J->x_last[p] = xl;
        J->d_last[p] = dl;
    }
    return nc;
}

#if defined(__x86_64__)
/* The same with AVX2: four signals per vector for the slopes and the update; the signals
 * turning at a sample come from a bit mask (64 signals per word), in signal order. The
 * products and comparisons are those of the plain loop (no FMA). */
__attribute__((target("avx2")))
static Py_ssize_t rainflow_rows_avx2(rf_job_t *J)
{
    const Py_ssize_t m = J->m, P = J->P, P4 = P - P % 4;
    double *x_last = J->x_last, *d_last = J->d_last, *xold = J->dd;
    Py_ssize_t nc = 0;
    const __m256d zero = _mm256_setzero_pd();
    for (Py_ssize_t j = 0; j < m; j++) {
        const double *row = J->x + j * P;
        for (Py_ssize_t g = 0; g < P; g += 64) {
            const Py_ssize_t ge = g + 64 < P ? g + 64 : P;
            const Py_ssize_t ge4 = ge < P4 ? ge : P4;
            uint64_t mask = 0;
            Py_ssize_t p = g;
            for (; p < ge4; p += 4) {
                __m256d v = _mm256_loadu_pd(row + p);
                __m256d xl = _mm256_loadu_pd(x_last + p);
                __m256d dl = _mm256_loadu_pd(d_last + p);
                __m256d d = _mm256_sub_pd(v, xl);
                __m256d rev = _mm256_cmp_pd(_mm256_mul_pd(dl, d), zero, _CMP_LT_OQ);
                __m256d move = _mm256_cmp_pd(d, zero, _CMP_NEQ_UQ);
                mask |= (uint64_t)_mm256_movemask_pd(rev) << (p - g);
                _mm256_storeu_pd(xold + p, xl);
                _mm256_storeu_pd(x_last + p, _mm256_blendv_pd(xl, v, move));
                _mm256_storeu_pd(d_last + p, _mm256_blendv_pd(dl, d, move));
            }
            for (; p < ge; p++) {
                double d = row[p] - x_last[p];
                xold[p] = x_last[p];
                if (d == 0.0)
                    continue;
                if (d_last[p] * d < 0.0)
                    mask |= (uint64_t)1 << (p - g);
                d_last[p] = d;
                x_last[p] = row[p];
            }
            while (mask) {
                Py_ssize_t q = g + __builtin_ctzll(mask);
                mask &= mask - 1;
                if (rf_reversal(J, q, xold[q], j, &nc)) {
                    J->overflow = 1;
                    return nc;
                }
            }
        }
    }
    return nc;
}
#endif

/* 0: the plain builds everywhere (set by _simd(False), for tests of the plain loops). */
static int simd_allowed = 1;

static int have_avx2(void)
{
    if (!simd_allowed) return 0;
#if defined(__x86_64__)
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2");
#else
    return 0;
#endif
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
    double *dd = malloc(sizeof(double) * (size_t)P);
    if (!dd) {
        release(b, 9);
        return PyErr_NoMemory();
    }
    rf_job_t rs = {x, m, P, k0, x_last, d_last, rv_all, ri_all, rlen, cap, cyc, own, head_v,
                   ncap, dd, 0};
    Py_BEGIN_ALLOW_THREADS
#if defined(__x86_64__)
    nc = P < 4 ? rainflow_rows_by_signal(&rs)
        : have_avx2() ? rainflow_rows_avx2(&rs) : rainflow_rows_plain(&rs);
#else
    nc = P < 4 ? rainflow_rows_by_signal(&rs) : rainflow_rows_plain(&rs);
#endif
    overflow = rs.overflow;
    Py_END_ALLOW_THREADS
    free(dd);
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
 * multiply-adds (fma(): the same bits on every CPU; the AVX2+FMA build does the same fma
 * chains four columns at a time, see stress_rows_fma), then the equivalent stress of each
 * probe as in equivalent_stress. Every output element is the chain
 * acc = fma(f[k], HC[k, j], acc), k = 0..F-1, from acc = 0: its bits do not depend on the
 * tiling, the row grouping or the thread that computes it. */

/* Equivalent stress of one row from its components c (3P values) into o (P values). */
static inline __attribute__((always_inline)) void
stress_row_equivalent(const double *c, Py_ssize_t P, int method, double *o)
{
    const double *sx = c, *sy = c + P, *txy = c + 2 * P;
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

/* Components of one row by the scalar chains (any CPU; libm's fma is correctly rounded). */
static inline __attribute__((always_inline)) void
stress_row_components(const double *f, const double *HC, Py_ssize_t F, Py_ssize_t W,
                      Py_ssize_t j0, double *c)
{
    for (Py_ssize_t j = j0; j < W; j++) {
        double a = 0.0;
        for (Py_ssize_t k = 0; k < F; k++) a = fma(f[k], HC[k * W + j], a);
        c[j] = a;
    }
}

typedef struct {
    const double *f;        /* row i starts at f + i * ld */
    Py_ssize_t ld, F, P;
    const double *HC;
    int method;
    double *out;            /* (n, P) */
    Py_ssize_t i0, i1;      /* rows of this part */
    int fail;
} stress_job_t;

static void stress_rows_plain(stress_job_t *j)
{
    const Py_ssize_t W = 3 * j->P;
    double *c = malloc(sizeof(double) * W);
    if (!c) { j->fail = 1; return; }
    for (Py_ssize_t i = j->i0; i < j->i1; i++) {
        stress_row_components(j->f + i * j->ld, j->HC, j->F, W, 0, c);
        stress_row_equivalent(c, j->P, j->method, j->out + i * j->P);
    }
    free(c);
}

#if defined(__x86_64__)
/* Three rows at a time, 16 columns per tile: 12 accumulators, 4 influence loads and 3
 * broadcasts per channel. _mm256_fmadd_pd is fma() lane by lane. */
__attribute__((target("avx2,fma")))
static void stress_rows_fma(stress_job_t *j)
{
    const Py_ssize_t F = j->F, P = j->P, W = 3 * P, ld = j->ld;
    const double *HC = j->HC;
    const Py_ssize_t W16 = W - W % 16;
    double *c = malloc(sizeof(double) * 3 * W);
    if (!c) { j->fail = 1; return; }
    Py_ssize_t i = j->i0;
    for (; i + 3 <= j->i1; i += 3) {
        const double *f0 = j->f + i * ld, *f1 = f0 + ld, *f2 = f1 + ld;
        for (Py_ssize_t jb = 0; jb < W16; jb += 16) {
            __m256d a00 = _mm256_setzero_pd(), a01 = a00, a02 = a00, a03 = a00;
            __m256d a10 = a00, a11 = a00, a12 = a00, a13 = a00;
            __m256d a20 = a00, a21 = a00, a22 = a00, a23 = a00;
            const double *h = HC + jb;
            for (Py_ssize_t k = 0; k < F; k++, h += W) {
                __m256d h0 = _mm256_loadu_pd(h), h1 = _mm256_loadu_pd(h + 4);
                __m256d h2 = _mm256_loadu_pd(h + 8), h3 = _mm256_loadu_pd(h + 12);
                __m256d x = _mm256_broadcast_sd(f0 + k);
                a00 = _mm256_fmadd_pd(x, h0, a00); a01 = _mm256_fmadd_pd(x, h1, a01);
                a02 = _mm256_fmadd_pd(x, h2, a02); a03 = _mm256_fmadd_pd(x, h3, a03);
                x = _mm256_broadcast_sd(f1 + k);
                a10 = _mm256_fmadd_pd(x, h0, a10); a11 = _mm256_fmadd_pd(x, h1, a11);
                a12 = _mm256_fmadd_pd(x, h2, a12); a13 = _mm256_fmadd_pd(x, h3, a13);
                x = _mm256_broadcast_sd(f2 + k);
                a20 = _mm256_fmadd_pd(x, h0, a20); a21 = _mm256_fmadd_pd(x, h1, a21);
                a22 = _mm256_fmadd_pd(x, h2, a22); a23 = _mm256_fmadd_pd(x, h3, a23);
            }
            double *c0 = c + jb, *c1 = c0 + W, *c2 = c1 + W;
            _mm256_storeu_pd(c0, a00); _mm256_storeu_pd(c0 + 4, a01);
            _mm256_storeu_pd(c0 + 8, a02); _mm256_storeu_pd(c0 + 12, a03);
            _mm256_storeu_pd(c1, a10); _mm256_storeu_pd(c1 + 4, a11);
            _mm256_storeu_pd(c1 + 8, a12); _mm256_storeu_pd(c1 + 12, a13);
            _mm256_storeu_pd(c2, a20); _mm256_storeu_pd(c2 + 4, a21);
            _mm256_storeu_pd(c2 + 8, a22); _mm256_storeu_pd(c2 + 12, a23);
        }
        for (int r = 0; r < 3; r++) {
            stress_row_components(j->f + (i + r) * ld, HC, F, W, W16, c + r * W);
            stress_row_equivalent(c + r * W, P, j->method, j->out + (i + r) * P);
        }
    }
    for (; i < j->i1; i++) {
        stress_row_components(j->f + i * ld, HC, F, W, 0, c);
        stress_row_equivalent(c, P, j->method, j->out + i * P);
    }
    free(c);
}
#endif

static int have_fma(void)
{
    if (!simd_allowed) return 0;
#if defined(__x86_64__)
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
    return 0;
#endif
}

static void stress_run(stress_job_t *j)
{
#if defined(__x86_64__)
    if (have_fma()) { stress_rows_fma(j); return; }
#endif
    stress_rows_plain(j);
}

static void *stress_thread(void *arg)
{
    stress_run((stress_job_t *)arg);
    return NULL;
}

/* Rows below which one thread does all (starting a thread costs ~50 us here: a split pays
 * off from a few thousand rows). */
#define STRESS_SPLIT_ROWS 4096

static int n_cpus(void)
{
    static int n = 0;
    if (n == 0) {
        long v = sysconf(_SC_NPROCESSORS_ONLN);
        n = v > 0 ? (int)v : 1;
    }
    return n;
}

/* Parse (f, n, F, ld, HC, P, method[, threads], out) into a job over all n rows, holding the
 * three buffers in b (released by the caller); threads NULL: no threads argument. */
static int stress_job_args(PyObject *args, const char *what, int *threads, stress_job_t *job,
                           buf_t b[3])
{
    PyObject *of, *oh, *oout;
    Py_ssize_t n, F, ld, P;
    int method, ok;
    if (threads)
        ok = PyArg_ParseTuple(args, "OnnnOniiO", &of, &n, &F, &ld, &oh, &P, &method, threads,
                              &oout);
    else
        ok = PyArg_ParseTuple(args, "OnnnOniO", &of, &n, &F, &ld, &oh, &P, &method, &oout);
    if (!ok) return -1;
    if (n < 0 || F < 1 || ld < F || P < 1 || method < 0 || method > 1) {
        PyErr_Format(PyExc_ValueError, "%s: bad size, stride or method", what);
        return -1;
    }
    memset(b, 0, 3 * sizeof(buf_t));
    if (get_buf(of, &b[0], 'd', 0, n ? (n - 1) * ld + F : 0, "forces") ||
        get_buf(oh, &b[1], 'd', 0, F * 3 * P, "influence") ||
        get_buf(oout, &b[2], 'd', 1, n * P, "out")) {
        release(b, 3);
        return -1;
    }
    *job = (stress_job_t){b[0].view.buf, ld, F, P, b[1].view.buf, method, b[2].view.buf, 0, n,
                          0};
    return 0;
}

/* stress_equivalent(f, n, F, ld, HC, P, method, threads, out): forces row i at f[i ld ..
 * i ld + F) [N] (ld >= F: e.g. the force columns of a block with a time column, f passed from
 * its first force column), HC (F, 3P) [Pa/N], method 0 signed von Mises, 1 absolute-maximum
 * principal; out (n, P) [Pa]. threads 2: the rows are split between the caller and one more
 * thread when the block is long and the machine has 2+ CPUs (the same bits either way). */
static PyObject *stress_equivalent(PyObject *self, PyObject *args)
{
    buf_t b[3];
    stress_job_t job[2];
    int threads = 1;
    if (stress_job_args(args, "stress_equivalent", &threads, &job[0], b)) return NULL;
    const Py_ssize_t n = job[0].i1;
    int fail;
    Py_BEGIN_ALLOW_THREADS
    pthread_t th;
    int split = threads > 1 && n >= STRESS_SPLIT_ROWS && n_cpus() > 1;
    if (split) {
        job[1] = job[0];
        job[0].i1 = job[1].i0 = n / 2;
        if (pthread_create(&th, NULL, stress_thread, &job[1]) != 0) {
            split = 0;
            job[0].i1 = n;          /* no thread: do it all here */
        }
    }
    stress_run(&job[0]);
    if (split) pthread_join(th, NULL);
    fail = job[0].fail || (split && job[1].fail);
    Py_END_ALLOW_THREADS
    release(b, 3);
    if (fail) return PyErr_NoMemory();
    Py_RETURN_NONE;
}

/* StressWorker: the same stress_equivalent computation run by a persistent native thread,
 * so a caller can start a block's stress and do other work (e.g. the previous block's
 * rainflow) meanwhile: submit(f, n, F, ld, HC, P, method, out) holds the buffers and returns
 * at once; wait() (GIL released) returns when out is written. One job at a time; the thread
 * never touches Python objects. In a forked child (the thread does not exist there) submit
 * computes synchronously. */
typedef struct {
    PyObject_HEAD
    pthread_t th;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int started, busy, quit, fail;
    pid_t pid;
    stress_job_t job;
    buf_t b[3];
} StressWorkerObject;

static void *stress_worker_main(void *arg)
{
    StressWorkerObject *w = arg;
    pthread_mutex_lock(&w->mu);
    for (;;) {
        while (!w->quit && w->busy != 1)
            pthread_cond_wait(&w->cv, &w->mu);
        if (w->quit) break;
        stress_job_t job = w->job;
        pthread_mutex_unlock(&w->mu);
        stress_run(&job);
        pthread_mutex_lock(&w->mu);
        w->fail = job.fail;
        w->busy = 2;                    /* done */
        pthread_cond_broadcast(&w->cv);
    }
    pthread_mutex_unlock(&w->mu);
    return NULL;
}

static PyObject *StressWorker_new(PyTypeObject *type, PyObject *args, PyObject *kw)
{
    if (!PyArg_ParseTuple(args, ""))
        return NULL;
    StressWorkerObject *w = (StressWorkerObject *)type->tp_alloc(type, 0);
    if (!w) return NULL;
    pthread_mutex_init(&w->mu, NULL);
    pthread_cond_init(&w->cv, NULL);
    w->pid = getpid();
    if (pthread_create(&w->th, NULL, stress_worker_main, w) == 0)
        w->started = 1;
    return (PyObject *)w;
}

/* Join the running job (if any) and release its buffers; returns the job's fail flag. */
static int stress_worker_join(StressWorkerObject *w)
{
    int fail = 0;
    if (w->busy) {
        Py_BEGIN_ALLOW_THREADS
        pthread_mutex_lock(&w->mu);
        while (w->busy != 2)
            pthread_cond_wait(&w->cv, &w->mu);
        w->busy = 0;
        fail = w->fail;
        pthread_mutex_unlock(&w->mu);
        Py_END_ALLOW_THREADS
        release(w->b, 3);
    }
    return fail;
}

static void StressWorker_dealloc(StressWorkerObject *w)
{
    if (w->started && w->pid == getpid()) {
        stress_worker_join(w);
        pthread_mutex_lock(&w->mu);
        w->quit = 1;
        pthread_cond_broadcast(&w->cv);
        pthread_mutex_unlock(&w->mu);
        Py_BEGIN_ALLOW_THREADS
        pthread_join(w->th, NULL);
        Py_END_ALLOW_THREADS
    }
    pthread_mutex_destroy(&w->mu);
    pthread_cond_destroy(&w->cv);
    Py_TYPE(w)->tp_free((PyObject *)w);
}

static PyObject *StressWorker_submit(StressWorkerObject *w, PyObject *args)
{
    if (w->busy) {
        PyErr_SetString(PyExc_RuntimeError, "StressWorker.submit: a job is running (wait first)");
        return NULL;
    }
    buf_t b[3];
    stress_job_t job;
    if (stress_job_args(args, "StressWorker.submit", NULL, &job, b)) return NULL;
    if (!w->started || w->pid != getpid()) {
        int fail;
        Py_BEGIN_ALLOW_THREADS
        stress_run(&job);
        Py_END_ALLOW_THREADS
        fail = job.fail;
        release(b, 3);
        if (fail) return PyErr_NoMemory();
        Py_RETURN_NONE;
    }
    memcpy(w->b, b, sizeof b);
    pthread_mutex_lock(&w->mu);
    w->job = job;
    w->fail = 0;
    w->busy = 1;
    pthread_cond_broadcast(&w->cv);
    pthread_mutex_unlock(&w->mu);
    Py_RETURN_NONE;
}

static PyObject *StressWorker_wait(StressWorkerObject *w, PyObject *noargs)
{
    if (stress_worker_join(w)) return PyErr_NoMemory();
    Py_RETURN_NONE;
}

static PyMethodDef StressWorker_methods[] = {
    {"submit", (PyCFunction)StressWorker_submit, METH_VARARGS,
     "submit(f, n, F, ld, HC, P, method, out): start stress_equivalent on the worker."},
    {"wait", (PyCFunction)StressWorker_wait, METH_NOARGS,
     "Wait for the submitted job (out is then written); no-op when none."},
    {NULL, NULL, 0, NULL}
};

static PyTypeObject StressWorkerType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "fatigue_node._kernels.StressWorker",
    .tp_basicsize = sizeof(StressWorkerObject),
    .tp_dealloc = (destructor)StressWorker_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "A native thread computing stress_equivalent jobs one at a time.",
    .tp_methods = StressWorker_methods,
    .tp_new = StressWorker_new,
};

/* Miner damage of rainflow cycles: fatigue_node/sn.py SNCurve.cycle_damage, operation for
 * operation (equivalent_amplitude then inverse_life, then times the count), so the same bits
 * as its numpy code. Codes: method 0 goodman, 1 gerber, 2 morrow, 3 swt, 4 none; extension 0
 * none, 1 endurance limit, 2 Haibach. pow() is the C library's, as numpy's power loop. */
typedef struct {
    int method, cmb, ext;
    double Su, sf, k, se, kh, Ne;
} sn_t;

static inline double sn_cycle_damage(const sn_t *c, double range, double mean, double count)
{
    double Sa = 0.5 * range, Sm = mean, s;
    if (c->method == 4) {
        s = Sa;
    } else {
        if (!c->cmb || c->method == 1)
            Sm = (Sm >= 0.0) ? Sm : 0.0;        /* np.maximum(Sm, 0.0) for finite Sm */
        if (c->method == 3) {
            double smax = Sm + Sa;
            double m = (smax >= 0.0) ? smax : 0.0;
            s = smax > 0.0 ? sqrt(m * Sa) : 0.0;
        } else {
            double denom, lim;
            if (c->method == 0) { double q = Sm / c->Su; denom = 1.0 - q; lim = c->Su; }
            else if (c->method == 1) { double q = Sm / c->Su; denom = 1.0 - q * q; lim = c->Su; }
            else { double q = Sm / c->sf; denom = 1.0 - q; lim = c->sf; }
            s = (Sm >= lim) ? INFINITY : Sa / denom;
        }
    }
    double d = 2.0 * pow(s / c->sf, c->k);
    if (c->ext != 0 && s < c->se)
        d = (c->ext == 1) ? 0.0 : pow(s / c->se, c->kh) / c->Ne;
    return count * d;
}

/* cycle_damage(cycles, nc, ncol, method, cmb, ext, Su, sf, k, se, kh, Ne, out):
 *   cycles (nc, ncol >= 3) range [Pa], mean [Pa], count; out (nc,) damage [-]. */
static PyObject *cycle_damage(PyObject *self, PyObject *args)
{
    PyObject *oc, *oout;
    Py_ssize_t nc, ncol;
    sn_t c;
    if (!PyArg_ParseTuple(args, "OnniiiddddddO", &oc, &nc, &ncol, &c.method, &c.cmb, &c.ext,
                          &c.Su, &c.sf, &c.k, &c.se, &c.kh, &c.Ne, &oout))
        return NULL;
    if (nc < 0 || ncol < 3 || c.method < 0 || c.method > 4 || c.ext < 0 || c.ext > 2) {
        PyErr_SetString(PyExc_ValueError, "cycle_damage: bad size, method or extension");
        return NULL;
    }
    buf_t b[2];
    memset(b, 0, sizeof b);
    if (get_buf(oc, &b[0], 'd', 0, nc * ncol, "cycles") ||
        get_buf(oout, &b[1], 'd', 1, nc, "out")) {
        release(b, 2);
        return NULL;
    }
    const double *cy = b[0].view.buf;
    double *out = b[1].view.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < nc; i++) {
        const double *r = cy + i * ncol;
        out[i] = sn_cycle_damage(&c, r[0], r[1], r[2]);
    }
    Py_END_ALLOW_THREADS
    release(b, 2);
    Py_RETURN_NONE;
}

/* miner_accumulate(cyc, nc, ncol, own, res, nr, res_own, P, <sn args>, cf, ch, fc, hc, prov):
 * the accounting of fatigue_node/miner.py MinerDamage._process_checked_provisional for one
 * block, in its operation order: the closed cycles cyc (nc, ncol >= 3; range, mean, count) of
 * probes own (nc,) add their damage to cf (full cycles) or ch (half cycles) and 1 to fc or hc
 * (P,) -- per probe and kind the damages summed in cycle order from 0, then added, as
 * bincount does; prov (P,) = (cf + ch) + the damage of the residue cycles res (nr, 3) of
 * probes res_own, summed the same way. */
static PyObject *miner_accumulate(PyObject *self, PyObject *args)
{
    PyObject *oc, *oo, *orr, *oro, *ocf, *och, *ofc, *ohc, *opr;
    Py_ssize_t nc, ncol, nr, P;
    sn_t c;
    if (!PyArg_ParseTuple(args, "OnnOOnOniiiddddddOOOOO", &oc, &nc, &ncol, &oo, &orr, &nr,
                          &oro, &P, &c.method, &c.cmb, &c.ext, &c.Su, &c.sf, &c.k, &c.se,
                          &c.kh, &c.Ne, &ocf, &och, &ofc, &ohc, &opr))
        return NULL;
    if (nc < 0 || nr < 0 || ncol < 3 || P < 1 || c.method < 0 || c.method > 4 || c.ext < 0
            || c.ext > 2) {
        PyErr_SetString(PyExc_ValueError, "miner_accumulate: bad size, method or extension");
        return NULL;
    }
    buf_t b[9];
    memset(b, 0, sizeof b);
    if (get_buf(oc, &b[0], 'd', 0, nc * ncol, "cycles") ||
        get_buf(oo, &b[1], 'q', 0, nc, "owner") ||
        get_buf(orr, &b[2], 'd', 0, nr * 3, "residue") ||
        get_buf(oro, &b[3], 'q', 0, nr, "residue_owner") ||
        get_buf(ocf, &b[4], 'd', 1, P, "closed_full") ||
        get_buf(och, &b[5], 'd', 1, P, "closed_half") ||
        get_buf(ofc, &b[6], 'd', 1, P, "full_cycles") ||
        get_buf(ohc, &b[7], 'd', 1, P, "half_cycles") ||
        get_buf(opr, &b[8], 'd', 1, P, "provisional")) {
        release(b, 9);
        return NULL;
    }
    const double *cy = b[0].view.buf, *rs = b[2].view.buf;
    const int64_t *own = b[1].view.buf, *rown = b[3].view.buf;
    double *cf = b[4].view.buf, *ch = b[5].view.buf, *fc = b[6].view.buf;
    double *hc = b[7].view.buf, *prov = b[8].view.buf;
    double *acc = calloc((size_t)(5 * P), sizeof(double));
    int bad = 0;
    if (acc) {
        double *dsum = acc, *cnt = acc + 2 * P, *rsum = acc + 4 * P;
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t i = 0; i < nc && !bad; i++) {
            const double *r = cy + i * ncol;
            int64_t p = own[i];
            if (p < 0 || p >= P) { bad = 1; break; }
            Py_ssize_t key = 2 * p + (r[2] != 1.0);
            dsum[key] += sn_cycle_damage(&c, r[0], r[1], r[2]);
            cnt[key] += 1.0;
        }
        for (Py_ssize_t i = 0; i < nr && !bad; i++) {
            const double *r = rs + 3 * i;
            int64_t p = rown[i];
            if (p < 0 || p >= P) { bad = 1; break; }
            rsum[p] += sn_cycle_damage(&c, r[0], r[1], r[2]);
        }
        if (!bad) {
            for (Py_ssize_t p = 0; p < P; p++) {
                cf[p] += dsum[2 * p];
                ch[p] += dsum[2 * p + 1];
                fc[p] += cnt[2 * p];
                hc[p] += cnt[2 * p + 1];
                prov[p] = (cf[p] + ch[p]) + rsum[p];
            }
        }
        Py_END_ALLOW_THREADS
        free(acc);
    }
    release(b, 9);
    if (!acc) return PyErr_NoMemory();
    if (bad) {
        PyErr_SetString(PyExc_ValueError, "miner_accumulate: owner index out of range");
        return NULL;
    }
    Py_RETURN_NONE;
}

/* block_check(samples, n, ncol, dt, tol) -> 0 when every value of the (n, ncol) block is
 * finite and (dt > 0) every step of its column 0 (time) is within tol of dt, i.e.
 * |(t[i+1] - t[i]) - dt| <= tol (as msg_tools.blocks checks it); 1 for a non-finite value,
 * 2 for a bad step (the caller then finds and names the culprit). dt <= 0: values only. */
static PyObject *block_check(PyObject *self, PyObject *args)
{
    PyObject *os;
    Py_ssize_t n, ncol;
    double dt, tol;
    if (!PyArg_ParseTuple(args, "Onndd", &os, &n, &ncol, &dt, &tol))
        return NULL;
    if (n < 0 || ncol < 1) {
        PyErr_SetString(PyExc_ValueError, "block_check: bad size");
        return NULL;
    }
    buf_t b[1];
    memset(b, 0, sizeof b);
    if (get_buf(os, &b[0], 'd', 0, n * ncol, "samples")) {
        release(b, 1);
        return NULL;
    }
    const double *v = b[0].view.buf;
    int code = 0;
    Py_BEGIN_ALLOW_THREADS
    /* x - x is 0 for a finite x and NaN for inf or NaN: four independent sums of those. */
    double a0 = 0.0, a1 = 0.0, a2 = 0.0, a3 = 0.0;
    const Py_ssize_t N = n * ncol;
    Py_ssize_t i = 0;
    for (; i + 4 <= N; i += 4) {
        a0 += v[i] - v[i];
        a1 += v[i + 1] - v[i + 1];
        a2 += v[i + 2] - v[i + 2];
        a3 += v[i + 3] - v[i + 3];
    }
    for (; i < N; i++)
        a0 += v[i] - v[i];
    if ((a0 + a1) + (a2 + a3) != 0.0)
        code = 1;
    else if (dt > 0.0)
        for (Py_ssize_t i = 0; i + 1 < n; i++)
            if (!(fabs((v[(i + 1) * ncol] - v[i * ncol]) - dt) <= tol)) { code = 2; break; }
    Py_END_ALLOW_THREADS
    release(b, 1);
    return PyLong_FromLong(code);
}

/* _simd(flag) -> previous: allow (1) or forbid (0) the AVX2/FMA builds of the loops. Both
 * give the same bits; tests use it to run the plain loops on an AVX2 machine. */
static PyObject *set_simd(PyObject *self, PyObject *args)
{
    int flag;
    if (!PyArg_ParseTuple(args, "p", &flag)) return NULL;
    int previous = simd_allowed;
    simd_allowed = flag;
    return PyBool_FromLong(previous);
}

static PyMethodDef methods[] = {
    {"rainflow_block", rainflow_block, METH_VARARGS, "Rainflow of P signals, one block."},
    {"provisional_half", provisional_half, METH_VARARGS, "Residue half cycles if ended now."},
    {"stress_equivalent", stress_equivalent, METH_VARARGS, "Fused stress product + equivalent."},
    {"_simd", set_simd, METH_VARARGS, "Allow or forbid the AVX2/FMA loops (tests)."},
    {"block_check", block_check, METH_VARARGS, "Finite values and time steps of a block."},
    {"cycle_damage", cycle_damage, METH_VARARGS, "Miner damage of rainflow cycles (S-N)."},
    {"miner_accumulate", miner_accumulate, METH_VARARGS, "Miner accounting of one block."},
    {"welch_segments", welch_segments, METH_VARARGS, "Detrended, windowed Welch segments."},
    {"welch_accumulate", welch_accumulate, METH_VARARGS, "Sum of periodograms per group."},
    {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_kernels",
    "Compiled kernels of fatigue_node (rainflow, stress, Welch).", -1, methods,
    NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC PyInit__kernels(void)
{
    if (PyType_Ready(&StressWorkerType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (!m) return NULL;
    Py_INCREF(&StressWorkerType);
    if (PyModule_AddObject(m, "StressWorker", (PyObject *)&StressWorkerType) < 0) {
        Py_DECREF(&StressWorkerType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
