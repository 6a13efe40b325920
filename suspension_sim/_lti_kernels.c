/*
 * Compiled kernel of suspension_sim/lti.py (CPython extension, buffer protocol).
 *
 * modal_recursion: the strictly causal FOH recurrence in modal coordinates,
 *   xi[t] = lam * xi[t-1] + d[t]   (t = 1 .. n-1, complex, every mode at once),
 * done in place on a (n, r) complex128 array whose row 0 holds xi[0] and rows 1.. the drive
 * d[t] = Gp u[t-1]. Plain complex multiply-adds in order (built with -ffp-contract=off). The
 * loop runs without the GIL.
 *
 * modal_block: a whole block of the modal FOH step in one pass (drive, recurrence, outputs),
 * reading the inputs straight from a strided 2-D array by column index and writing the outputs
 * into a strided 2-D array, plus a constant row. Sample by sample, in a fixed order:
 *   y[t, c] = sum_q xr[q] M[q, c] + sum_j u[t, oc[j]] F[j, c] + bias[c]   (q = 0 .. 2r-1,
 *             xr = xi[t] as interleaved re/im),
 *   xi[t+1] = Gp u[t] + lam * xi[t],  Gp u[t] = sum_j u[t, ic[j]] Gpi[j, :]   (re/im pairs).
 * The carried state is xi at the next sample (in/out), so one call on a stream and any split of
 * it into calls give the same bits. Each output element is its own chain of multiply-adds; the
 * loops over output columns only vectorise across independent elements (same bits).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

static PyObject *modal_recursion(PyObject *self, PyObject *args)
{
    PyObject *oseg, *olam;
    Py_ssize_t n, r;
    if (!PyArg_ParseTuple(args, "OnnO", &oseg, &n, &r, &olam))
        return NULL;
    if (n < 0 || r < 1) {
        PyErr_SetString(PyExc_ValueError, "modal_recursion: bad size");
        return NULL;
    }
    Py_buffer s, l;
    if (PyObject_GetBuffer(oseg, &s, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) < 0) {
        PyErr_Clear();
        PyErr_SetString(PyExc_ValueError,
                        "seg: expected a C-contiguous writable complex128 array");
        return NULL;
    }
    if (PyObject_GetBuffer(olam, &l, PyBUF_C_CONTIGUOUS) < 0) {
        PyBuffer_Release(&s);
        PyErr_Clear();
        PyErr_SetString(PyExc_ValueError, "lam: expected a C-contiguous complex128 array");
        return NULL;
    }
    if (s.len < n * r * 16 || l.len < r * 16 || s.itemsize != 16 || l.itemsize != 16) {
        PyBuffer_Release(&s);
        PyBuffer_Release(&l);
        PyErr_SetString(PyExc_ValueError,
                        "modal_recursion: expected complex128 seg (n, r) and lam (r,)");
        return NULL;
    }
    double *z = s.buf;
    const double *lam = l.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t t = 1; t < n; t++) {
        const double *p = z + 2 * (t - 1) * r;
        double *q = z + 2 * t * r;
        for (Py_ssize_t i = 0; i < r; i++) {
            double a = lam[2 * i], b = lam[2 * i + 1], c = p[2 * i], d = p[2 * i + 1];
            q[2 * i] += a * c - b * d;
            q[2 * i + 1] += a * d + b * c;
        }
    }
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&s);
    PyBuffer_Release(&l);
    Py_RETURN_NONE;
}

/* --- modal_block ------------------------------------------------------------------------ */

/* format check: numpy gives "d", "Zd", "l"/"q" (optionally with a byte-order prefix) */
static int format_is(const char *fmt, const char *want)
{
    if (fmt == NULL)
        return strcmp(want, "B") == 0;
    if (*fmt == '<' || *fmt == '=' || *fmt == '@')
        fmt++;
    if (strcmp(want, "q") == 0)
        return strcmp(fmt, "q") == 0 || (strcmp(fmt, "l") == 0 && sizeof(long) == 8);
    return strcmp(fmt, want) == 0;
}

/* Acquire a buffer of ndim dimensions and element format want ('d' float64, 'Zd' complex128,
 * 'q' int64); strided when strided != 0, else C-contiguous. On failure: ValueError naming the
 * argument and what was expected, and -1. */
static int get_buf(PyObject *obj, Py_buffer *b, const char *name, int ndim, const char *want,
                   int strided, int writable)
{
    int flags = (strided ? PyBUF_STRIDES : PyBUF_C_CONTIGUOUS) | PyBUF_FORMAT;
    if (writable)
        flags |= PyBUF_WRITABLE;
    const char *what = strcmp(want, "d") == 0 ? "float64" : strcmp(want, "Zd") == 0 ?
                       "complex128" : "int64";
    if (PyObject_GetBuffer(obj, b, flags) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_ValueError, "modal_block: %s: expected a %s%s %d-D %s array", name,
                     strided ? "" : "C-contiguous ", writable ? "writable " : "", ndim, what);
        return -1;
    }
    if (b->ndim != ndim || !format_is(b->format, want) || b->itemsize != (strcmp(want, "Zd") ?
                                                                          8 : 16)) {
        PyErr_Format(PyExc_ValueError, "modal_block: %s: expected a %d-D %s array, got %d-D "
                     "format %s", name, ndim, what, b->ndim, b->format ? b->format : "B");
        PyBuffer_Release(b);
        return -1;
    }
    return 0;
}

static void release_all(Py_buffer *bufs, int n)
{
    for (int i = 0; i < n; i++)
        PyBuffer_Release(&bufs[i]);
}

enum { B_U, B_IC, B_GPI, B_LAM, B_XI, B_M, B_OC, B_F, B_BIAS, B_OUT, B_XIL, B_COUNT };

/* The block loop (see the header). Each output element is x[0] A[0, c] + x[1] A[1, c] + ...
 * in that order, then the feedthrough terms y[j] B[j, c] in order, then bias[c]; columns are
 * done four at a time in vector registers (GCC vector extensions: elementwise IEEE multiply and
 * add, no FMA: the same bits as the scalar tail would give). Built twice, for AVX2 and for
 * baseline x86-64 (chosen at load time), with the same bits. */
typedef double v4 __attribute__((vector_size(32), aligned(8)));

struct block_args {
    Py_ssize_t k, r, w, ma, me, us0, us1, os0, os1;
    const char *ub;
    char *ob;
    const long long *ic, *oc;
    const double *Gpi, *lam, *M, *F, *bias;
    double *xio, *xil, *work;
};

/* Rows i = 0 .. R-1, columns c = 0 .. 4 NV - 1 (A, B, bias offset to the first column):
 * out_i[c] (row stride os0, column stride os1 bytes) = sum_q x_i[q] A[q, c]
 * + sum_j y_i[j] B[j, c] + bias[c], x_i = x + i ldx, y_i = y + i ldy; nx >= 1. The R NV
 * accumulators are independent chains (several rows at once keep the adder busy). */
static inline __attribute__((always_inline)) void
pass(const int R, const int NV, char *out, Py_ssize_t os0, Py_ssize_t os1, const double *x,
     Py_ssize_t ldx, Py_ssize_t nx, const double *A, Py_ssize_t lda, const double *y,
     Py_ssize_t ldy, Py_ssize_t ny, const double *B, Py_ssize_t ldb, const double *bias)
{
    v4 acc[4][3];
    for (int i = 0; i < R; i++) {
        v4 s = {x[i * ldx], x[i * ldx], x[i * ldx], x[i * ldx]};
        for (int v = 0; v < NV; v++)
            acc[i][v] = s * *(const v4 *)(A + 4 * v);
    }
    for (Py_ssize_t q = 1; q < nx; q++)
        for (int i = 0; i < R; i++) {
            const double xq = x[i * ldx + q];
            v4 s = {xq, xq, xq, xq};
            for (int v = 0; v < NV; v++)
                acc[i][v] += s * *(const v4 *)(A + q * lda + 4 * v);
        }
    for (Py_ssize_t j = 0; j < ny; j++)
        for (int i = 0; i < R; i++) {
            const double yj = y[i * ldy + j];
            v4 s = {yj, yj, yj, yj};
            for (int v = 0; v < NV; v++)
                acc[i][v] += s * *(const v4 *)(B + j * ldb + 4 * v);
        }
    if (bias)
        for (int i = 0; i < R; i++)
            for (int v = 0; v < NV; v++)
                acc[i][v] += *(const v4 *)(bias + 4 * v);
    for (int i = 0; i < R; i++) {
        char *o = out + i * os0;
        if (os1 == (Py_ssize_t)sizeof(double)) {
            for (int v = 0; v < NV; v++)
                *(v4 *)(o + 32 * v) = acc[i][v];
        } else {
            for (int v = 0; v < NV; v++)
                for (int c = 0; c < 4; c++)
                    *(double *)(o + (4 * v + c) * os1) = acc[i][v][c];
        }
    }
}

/* the same for one row and one column (the tail w % 4) */
static inline void pass1(char *out, const double *x, Py_ssize_t nx, const double *A,
                         Py_ssize_t lda, const double *y, Py_ssize_t ny, const double *B,
                         Py_ssize_t ldb, const double *bias)
{
    double acc = x[0] * A[0];
    for (Py_ssize_t q = 1; q < nx; q++)
        acc += x[q] * A[q * lda];
    for (Py_ssize_t j = 0; j < ny; j++)
        acc += y[j] * B[j * ldb];
    if (bias)
        acc += bias[0];
    *(double *)out = acc;
}

/* R rows (R = 1 or 4) of out[:, 0:w] = X A + Y B + bias, A (nx, w), B (ny, w), bias or NULL */
static inline __attribute__((always_inline)) void
rowmat(const int R, char *out, Py_ssize_t os0, Py_ssize_t os1, Py_ssize_t w, const double *x,
       Py_ssize_t ldx, Py_ssize_t nx, const double *A, const double *y, Py_ssize_t ldy,
       Py_ssize_t ny, const double *B, const double *bias)
{
    Py_ssize_t c = 0;
#define PASS(NV) pass(R, NV, out + c * os1, os0, os1, x, ldx, nx, A + c, w, y, ldy, ny, B + c, \
                      w, bias ? bias + c : NULL)
    for (; w - c >= 12; c += 12)
        PASS(3);
    switch ((w - c) / 4) {
    case 2: PASS(2); c += 8; break;
    case 1: PASS(1); c += 4; break;
    default: break;
    }
#undef PASS
    for (; c < w; c++)
        for (int i = 0; i < R; i++)
            pass1(out + i * os0 + c * os1, x + i * ldx, nx, A + c, w, y + i * ldy, ny, B + c, w,
                  bias ? bias + c : NULL);
}

/* samples per chunk: the recurrence runs over a chunk (states kept), then its outputs */
#define CHUNK 64

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define BLOCK_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define BLOCK_CLONES
#endif

BLOCK_CLONES
static void block_loop(const struct block_args *P)
{
    const Py_ssize_t k = P->k, r = P->r, w = P->w, ma = P->ma, me = P->me;
    const Py_ssize_t r2 = 2 * r, us0 = P->us0, us1 = P->us1, os0 = P->os0, os1 = P->os1;
    const long long *ic = P->ic, *oc = P->oc;
    const double *lam = P->lam;
    /* work: d (2r), drive inputs (ma), states X (CHUNK + 1, 2r), feedthrough UF (CHUNK, me) */
    double *d = P->work, *ud = d + r2, *X = ud + ma, *UF = X + (CHUNK + 1) * r2;
    memcpy(X, P->xio, sizeof(double) * (size_t)r2);
    for (Py_ssize_t t0 = 0; t0 < k; t0 += CHUNK) {
        const Py_ssize_t n = k - t0 < CHUNK ? k - t0 : CHUNK;
        if (t0 > 0)
            memcpy(X, X + CHUNK * r2, sizeof(double) * (size_t)r2);
        /* the recurrence over the chunk, X[i] = xi[t0 + i] (i = 0 .. n), and the outputs of
         * each four samples as soon as their states are known (no dependency between the two:
         * the CPU overlaps them) */
        char *o = P->ob + t0 * os0;
        Py_ssize_t done = 0;
        for (Py_ssize_t i = 0; i < n; i++) {
            const char *urow = P->ub + (t0 + i) * us0;
            const double *x = X + i * r2;
            double *xn = X + (i + 1) * r2;
            for (Py_ssize_t j = 0; j < me; j++)
                UF[i * me + j] = *(const double *)(urow + oc[j] * us1);
            /* xi[t+1] = Gp u[t] + lam xi[t] */
            if (ma > 0) {
                for (Py_ssize_t j = 0; j < ma; j++)
                    ud[j] = *(const double *)(urow + ic[j] * us1);
                rowmat(1, (char *)d, 0, sizeof(double), r2, ud, 0, ma, P->Gpi, NULL, 0, 0, NULL,
                       NULL);
            } else {
                memset(d, 0, sizeof(double) * (size_t)r2);
            }
            for (Py_ssize_t m = 0; m < r; m++) {
                double a = lam[2 * m], b = lam[2 * m + 1], c = x[2 * m], e = x[2 * m + 1];
                xn[2 * m] = d[2 * m] + (a * c - b * e);
                xn[2 * m + 1] = d[2 * m + 1] + (a * e + b * c);
            }
            if (i + 1 - done == 4) {
                rowmat(4, o + done * os0, os0, os1, w, X + done * r2, r2, r2, P->M,
                       UF + done * me, me, me, P->F, P->bias);
                done += 4;
            }
        }
        for (; done < n; done++)
            rowmat(1, o + done * os0, os0, os1, w, X + done * r2, r2, r2, P->M, UF + done * me,
                   me, me, P->F, P->bias);
        if (t0 + n == k) {
            memcpy(P->xil, X + (n - 1) * r2, sizeof(double) * (size_t)r2);
            memcpy(P->xio, X + n * r2, sizeof(double) * (size_t)r2);
        }
    }
}

static PyObject *modal_block(PyObject *self, PyObject *args)
{
    PyObject *o[B_COUNT];
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOO", &o[B_U], &o[B_IC], &o[B_GPI], &o[B_LAM],
                          &o[B_XI], &o[B_M], &o[B_OC], &o[B_F], &o[B_BIAS], &o[B_OUT],
                          &o[B_XIL]))
        return NULL;
    static const char *names[B_COUNT] = {"u", "in_cols", "Gpi", "lam", "xi", "M", "out_cols",
                                         "F", "bias", "out", "xi_last"};
    static const int ndims[B_COUNT] = {2, 1, 2, 1, 1, 2, 1, 2, 1, 2, 1};
    static const char *fmts[B_COUNT] = {"d", "q", "d", "Zd", "Zd", "d", "q", "d", "d", "d",
                                        "Zd"};
    static const int strided[B_COUNT] = {1, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0};
    static const int writable[B_COUNT] = {0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 1};
    Py_buffer b[B_COUNT];
    int got = 0;
    for (; got < B_COUNT; got++) {
        if (got == B_BIAS && o[B_BIAS] == Py_None) {
            memset(&b[got], 0, sizeof(Py_buffer));
            continue;
        }
        if (get_buf(o[got], &b[got], names[got], ndims[got], fmts[got], strided[got],
                    writable[got]) < 0) {
            release_all(b, got);
            return NULL;
        }
    }
    const Py_ssize_t k = b[B_U].shape[0], nu = b[B_U].shape[1];
    const Py_ssize_t r = b[B_LAM].shape[0], w = b[B_M].shape[1];
    const Py_ssize_t ma = b[B_IC].shape[0], me = b[B_OC].shape[0];
    const char *bad = NULL;
    if (r < 1 || b[B_XI].shape[0] != r || b[B_XIL].shape[0] != r)
        bad = "lam, xi and xi_last must have the same length r >= 1";
    else if (b[B_M].shape[0] != 2 * r)
        bad = "M must have shape (2 r, w)";
    else if (b[B_GPI].shape[0] != ma || b[B_GPI].shape[1] != 2 * r)
        bad = "Gpi must have shape (len(in_cols), 2 r)";
    else if (b[B_F].shape[0] != me || b[B_F].shape[1] != w)
        bad = "F must have shape (len(out_cols), w)";
    else if (b[B_BIAS].buf != NULL && b[B_BIAS].shape[0] != w)
        bad = "bias must have shape (w,)";
    else if (b[B_OUT].shape[0] != k || b[B_OUT].shape[1] != w)
        bad = "out must have shape (len(u), w)";
    else {
        const long long *ic = b[B_IC].buf, *oc = b[B_OC].buf;
        for (Py_ssize_t j = 0; j < ma && !bad; j++)
            if (ic[j] < 0 || ic[j] >= nu)
                bad = "in_cols: a column index outside u";
        for (Py_ssize_t j = 0; j < me && !bad; j++)
            if (oc[j] < 0 || oc[j] >= nu)
                bad = "out_cols: a column index outside u";
    }
    if (bad) {
        release_all(b, B_COUNT);
        PyErr_Format(PyExc_ValueError, "modal_block: %s", bad);
        return NULL;
    }
    double *work = PyMem_Malloc(sizeof(double) *
                                 (size_t)(2 * r + ma + (CHUNK + 1) * 2 * r + CHUNK * me + 1));
    if (work == NULL) {
        release_all(b, B_COUNT);
        return PyErr_NoMemory();
    }
    struct block_args A = {k, r, w, ma, me, b[B_U].strides[0], b[B_U].strides[1],
                           b[B_OUT].strides[0], b[B_OUT].strides[1], b[B_U].buf, b[B_OUT].buf,
                           b[B_IC].buf, b[B_OC].buf, b[B_GPI].buf, b[B_LAM].buf, b[B_M].buf,
                           b[B_F].buf, b[B_BIAS].buf, b[B_XI].buf, b[B_XIL].buf, work};
    Py_BEGIN_ALLOW_THREADS
    block_loop(&A);
    Py_END_ALLOW_THREADS
    PyMem_Free(work);
    release_all(b, B_COUNT);
    Py_RETURN_NONE;
}

/* --- block_check ------------------------------------------------------------------------ */

/* block_check(u, cols, dt, tol) -> bool: every u[:, cols[j]] finite and every time step
 * |(u[i+1, cols[0]] - u[i, cols[0]]) - dt| <= tol (the same IEEE operations as numpy's
 * np.abs(np.diff(t) - dt) <= tol; NaN fails). The cheap common-path check of a block; the
 * caller's exact checks name the channel and sample when it is False. */
static PyObject *block_check(PyObject *self, PyObject *args)
{
    PyObject *ou, *oc;
    double dt, tol;
    if (!PyArg_ParseTuple(args, "OOdd", &ou, &oc, &dt, &tol))
        return NULL;
    Py_buffer u, c;
    if (get_buf(ou, &u, "u", 2, "d", 1, 0) < 0)
        return NULL;
    if (get_buf(oc, &c, "cols", 1, "q", 0, 0) < 0) {
        PyBuffer_Release(&u);
        return NULL;
    }
    const Py_ssize_t k = u.shape[0], nu = u.shape[1], nc = c.shape[0];
    const long long *cols = c.buf;
    for (Py_ssize_t j = 0; j < nc; j++)
        if (cols[j] < 0 || cols[j] >= nu) {
            PyBuffer_Release(&u);
            PyBuffer_Release(&c);
            PyErr_SetString(PyExc_ValueError, "block_check: cols: a column index outside u");
            return NULL;
        }
    int ok = 1;
    const char *ub = u.buf;
    const Py_ssize_t s0 = u.strides[0], s1 = u.strides[1];
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < k && ok; i++) {
        const char *row = ub + i * s0;
        for (Py_ssize_t j = 0; j < nc; j++)
            ok &= isfinite(*(const double *)(row + cols[j] * s1)) != 0;
        if (i > 0 && nc > 0) {
            double e = fabs((*(const double *)(row + cols[0] * s1) -
                             *(const double *)(row - s0 + cols[0] * s1)) - dt);
            ok &= e <= tol;
        }
    }
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&u);
    PyBuffer_Release(&c);
    return PyBool_FromLong(ok);
}

static PyMethodDef methods[] = {
    {"modal_recursion", modal_recursion, METH_VARARGS, "In-place modal FOH recurrence."},
    {"modal_block", modal_block, METH_VARARGS,
     "modal_block(u, in_cols, Gpi, lam, xi, M, out_cols, F, bias, out, xi_last): one block of "
     "the modal FOH step (outputs into out, xi advanced in place, xi_last = xi at the last "
     "sample)."},
    {"block_check", block_check, METH_VARARGS,
     "block_check(u, cols, dt, tol) -> bool: columns cols finite, steps of cols[0] within tol "
     "of dt."},
    {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_lti_kernels", "Compiled kernel of suspension_sim.lti.", -1, methods,
    NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC PyInit__lti_kernels(void) { return PyModule_Create(&module); }
