/*
 * Native streaming Welch worker of fatigue_node/spectral.py (CPython extension, buffer
 * protocol, no numpy headers).
 *
 * One object per StreamingWelch estimator (power-of-two nperseg >= 8, 50 % overlap): push(x)
 * copies a block of samples (m, P) and queues it for the object's own pthread worker, which
 * never takes the GIL. The worker handles the blocks in order, exactly as an eager estimator
 * would: it appends the block to its rows, computes every segment the block completes (mean
 * removal, Hann window, real FFT, |X|^2 scaled, one-sided doubling), sums their periodograms
 * in order into the block's sum and adds that to the PSD sum (the grouping of
 * welch_accumulate in _kernels.c), keeps the rows not consumed yet, and adds the block's
 * static-mean sum (first row, then the other rows in order: numpy's x.sum(axis=0)) to the
 * mean sum.
 *
 * FFT: the n-point real FFT is an n/2-point complex radix-2 FFT (iterative, bit-reversed
 * load, twiddles from cos/sin of each index: no recurrence) of z[k] = y[2k] + i y[2k+1] and the
 * split X[k] = A[k] + exp(-2 pi i k / n) B[k], A = (Z[k] + conj Z[h-k]) / 2,
 * B = -i (Z[k] - conj Z[h-k]) / 2. Probes are transformed W = 4 at a time (the lanes of a
 * vector); each lane's arithmetic is that of a scalar transform and the file is built with
 * -ffp-contract=off, so the result bits do not depend on the lane, the AVX2 clone or how
 * the samples were split into blocks.
 *
 * API (Welch type): Welch(P, nperseg, window, scale); push(x); wait(); psd_sum(), mean_sum(),
 * rows() -> bytes of float64 ((nperseg/2+1, P), (P,), (rows, P)); load(psd_sum, mean_sum, rows).
 * Errors: ValueError naming the argument, MemoryError, RuntimeError in a forked child.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define W 4            /* probes per transform (vector lanes) */

typedef struct chunk {
    struct chunk *next;
    Py_ssize_t m;      /* rows */
    Py_ssize_t cap;    /* items allocated in x */
    int has_sum;       /* x[cap - P .. cap) holds the block's sum given by the caller */
    double x[];        /* (m, P) */
} chunk_t;

typedef struct {
    PyObject_HEAD
    Py_ssize_t P, Pp, n, h, nf, step;
    double scale;
    double *win;                 /* (n,) */
    double *tw_re, *tw_im;       /* (h/2,) exp(-2 pi i m / h) */
    double *sp_re, *sp_im;       /* (h+1,) exp(-2 pi i k / n) */
    Py_ssize_t *rev;             /* (h,) bit reversal */
    /* owned by the worker while it runs, by the caller while it is idle */
    double *store;               /* (cap, Pp) rows not consumed, padded columns are 0 */
    Py_ssize_t rows, cap;
    double *psd, *acc;           /* (nf, Pp) */
    double *msum, *tmp;          /* (P,) */
    double *zre, *zim;           /* (h, W) */
    /* shared, under mu */
    pthread_mutex_t mu;
    pthread_cond_t work, idle;
    chunk_t *head, *tail;
    chunk_t *spare;              /* processed chunks kept for reuse (no page faults per push) */
    int nspare;
    int busy, stop, failed, started;
    pthread_t thread;
    pid_t pid;
} WelchObject;

/* ---- the transform (worker side) ---- */

/* W lanes of doubles (GCC vector extension: element-wise IEEE operations, the same bits as
 * scalar code; two SSE2 or one AVX register); aligned(8): loads and stores need no alignment. */
typedef double vd __attribute__((vector_size(8 * W), aligned(8)));

/* The periodograms of one segment (rows x[0..n-1] of Pp columns) into acc (set when first). */
__attribute__((target_clones("avx2", "default")))
static void segment(WelchObject *o, const double *x, int first)
{
    const Py_ssize_t n = o->n, h = o->h, Pp = o->Pp;
    const double *restrict win = o->win;
    const double *restrict twr = o->tw_re, *restrict twi = o->tw_im;
    const double *restrict spr = o->sp_re, *restrict spi = o->sp_im;
    const Py_ssize_t *restrict rev = o->rev;
    const vd scale = (vd){0} + o->scale, half_ = (vd){0} + 0.5;
    vd *restrict zr = (vd *)o->zre, *restrict zi = (vd *)o->zim;
    double *restrict acc = o->acc;
    const vd nd = (vd){0} + (double)n;
    for (Py_ssize_t p0 = 0; p0 < Pp; p0 += W) {
        const double *b = x + p0;
        vd mean = (vd){0};
        for (Py_ssize_t i = 0; i < n; i++) mean += *(const vd *)(b + i * Pp);
        mean /= nd;
        for (Py_ssize_t k = 0; k < h; k++) {
            const vd e = *(const vd *)(b + 2 * k * Pp), od = *(const vd *)(b + (2 * k + 1) * Pp);
            zr[rev[k]] = (e - mean) * win[2 * k];
            zi[rev[k]] = (od - mean) * win[2 * k + 1];
        }
        for (Py_ssize_t len = 2; len <= h; len <<= 1) {
            const Py_ssize_t hl = len >> 1, ts = h / len;
            for (Py_ssize_t s = 0; s < h; s += len) {
                vd *ar = zr + s, *ai = zi + s, *br = ar + hl, *bi = ai + hl;
                {                                       /* j = 0: twiddle 1 */
                    vd tr = br[0], ti = bi[0];
                    br[0] = ar[0] - tr; bi[0] = ai[0] - ti;
                    ar[0] += tr; ai[0] += ti;
                }
                for (Py_ssize_t j = 1; j < hl; j++) {
                    const double wr = twr[j * ts], wi = twi[j * ts];
                    vd dr = br[j], di = bi[j];
                    vd tr = dr * wr - di * wi;
                    vd ti = dr * wi + di * wr;
                    br[j] = ar[j] - tr; bi[j] = ai[j] - ti;
                    ar[j] += tr; ai[j] += ti;
                }
            }
        }
        for (Py_ssize_t k = 0; k <= h; k++) {
            const Py_ssize_t k1 = k == h ? 0 : k, k2 = k == 0 ? 0 : h - k;
            const double c = spr[k], sn = spi[k];
            const vd z1r = zr[k1], z1i = zi[k1], z2r = zr[k2], z2i = zi[k2];
            /* A = (Z1 + conj Z2) / 2, B = -i (Z1 - conj Z2) / 2, X = A + exp(-i pi k/h) B */
            vd Ar = half_ * (z1r + z2r), Ai = half_ * (z1i - z2i);
            vd Br = half_ * (z1i + z2i), Bi = half_ * (z2r - z1r);
            vd Xr = Ar + (Br * c - Bi * sn);
            vd Xi = Ai + (Bi * c + Br * sn);
            vd v = Xr * Xr;
            v += Xi * Xi;
            v *= scale;
            if (k >= 1 && k < h) v *= 2.0;                  /* one-sided */
            vd *a = (vd *)(acc + k * Pp + p0);
            if (first) *a = v; else *a += v;
        }
    }
}

/* numpy's pairwise sum of n doubles at stride s (numpy/_core/src/umath/loops_utils.h.src):
 * what x.sum(axis=0) does when the summed axis is the contiguous one (P = 1). */
static double pairwise_sum(const double *a, Py_ssize_t n, Py_ssize_t s)
{
    if (n < 8) {
        double r = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) r += a[i * s];
        return r;
    }
    if (n <= 128) {
        double r[8], res;
        Py_ssize_t i;
        for (int j = 0; j < 8; j++) r[j] = a[j * s];
        for (i = 8; i < n - (n % 8); i += 8)
            for (int j = 0; j < 8; j++) r[j] += a[(i + j) * s];
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) res += a[i * s];
        return res;
    }
    Py_ssize_t n2 = n / 2;
    n2 -= n2 % 8;
    return pairwise_sum(a, n2, s) + pairwise_sum(a + n2 * s, n - n2, s);
}

/* Process one block; -1 when out of memory (nothing changed then). */
static int process_chunk(WelchObject *o, const chunk_t *c)
{
    const Py_ssize_t P = o->P, Pp = o->Pp, m = c->m, n = o->n, step = o->step;
    if (o->rows + m > o->cap) {
        Py_ssize_t cap = o->rows + m + n;
        double *s = realloc(o->store, sizeof(double) * cap * Pp);
        if (!s) return -1;
        o->store = s;
        o->cap = cap;
    }
    /* static-mean sum: as numpy's x.sum(axis=0) of a C-contiguous (m, P) array (pairwise for
     * P = 1, else row after row from 0), then added; or the caller's sum of the block */
    if (c->has_sum) {
        for (Py_ssize_t p = 0; p < P; p++) o->msum[p] += c->x[c->cap - P + p];
    } else if (P == 1) {
        o->msum[0] += 0.0 + pairwise_sum(c->x, m, 1);
    } else {
        for (Py_ssize_t p = 0; p < P; p++) o->tmp[p] = 0.0;
        for (Py_ssize_t i = 0; i < m; i++)
            for (Py_ssize_t p = 0; p < P; p++) o->tmp[p] += c->x[i * P + p];
        for (Py_ssize_t p = 0; p < P; p++) o->msum[p] += o->tmp[p];
    }
    double *dst = o->store + o->rows * Pp;
    if (Pp == P) {
        memcpy(dst, c->x, sizeof(double) * m * P);
    } else {
        for (Py_ssize_t i = 0; i < m; i++) {
            memcpy(dst + i * Pp, c->x + i * P, sizeof(double) * P);
            memset(dst + i * Pp + P, 0, sizeof(double) * (Pp - P));
        }
    }
    Py_ssize_t L = o->rows + m;
    Py_ssize_t count = L < n ? 0 : (L - n) / step + 1;
    for (Py_ssize_t s = 0; s < count; s++) segment(o, o->store + s * step * Pp, s == 0);
    if (count) {
        Py_ssize_t tot = o->nf * Pp;
        for (Py_ssize_t i = 0; i < tot; i++) o->psd[i] += o->acc[i];
        Py_ssize_t left = L - count * step;
        memmove(o->store, o->store + count * step * Pp, sizeof(double) * left * Pp);
        o->rows = left;
    } else {
        o->rows = L;
    }
    return 0;
}

static void *worker_main(void *arg)
{
    WelchObject *o = arg;
    pthread_mutex_lock(&o->mu);
    for (;;) {
        while (!o->head && !o->stop) {
            if (o->busy) {
                o->busy = 0;
                pthread_cond_broadcast(&o->idle);
            }
            pthread_cond_wait(&o->work, &o->mu);
        }
        if (o->stop) break;
        chunk_t *c = o->head;
        o->head = c->next;
        if (!o->head) o->tail = NULL;
        o->busy = 1;
        int failed = o->failed;
        pthread_mutex_unlock(&o->mu);
        int rc = failed ? 0 : process_chunk(o, c);    /* after a failure: drain, drop */
        pthread_mutex_lock(&o->mu);
        if (rc < 0) o->failed = 1;
        if (o->nspare < 16) {
            c->next = o->spare;
            o->spare = c;
            o->nspare++;
        } else {
            free(c);
        }
    }
    pthread_mutex_unlock(&o->mu);
    return NULL;
}

/* ---- the Python side (GIL held) ---- */

static int check_process(WelchObject *o, const char *what)
{
    if (o->pid != getpid()) {
        PyErr_Format(PyExc_RuntimeError, "Welch.%s: the native worker does not exist in a "
                     "forked child process (create the estimator after the fork)", what);
        return -1;
    }
    return 0;
}

/* Join the pending blocks (GIL released while waiting). */
static int join(WelchObject *o, const char *what)
{
    if (check_process(o, what)) return -1;
    int failed;
    Py_BEGIN_ALLOW_THREADS
    pthread_mutex_lock(&o->mu);
    while (o->head || o->busy) pthread_cond_wait(&o->idle, &o->mu);
    failed = o->failed;
    pthread_mutex_unlock(&o->mu);
    Py_END_ALLOW_THREADS
    if (failed) {
        PyErr_Format(PyExc_MemoryError, "Welch.%s: the native worker ran out of memory "
                     "(blocks were dropped; the estimator is unusable)", what);
        return -1;
    }
    return 0;
}

/* A C-contiguous float64 buffer; its item count in *count. */
static int get_doubles(PyObject *obj, Py_buffer *v, const char *name)
{
    if (PyObject_GetBuffer(obj, v, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_ValueError, "Welch: %s: expected a C-contiguous float64 array, "
                     "got %.100s", name, Py_TYPE(obj)->tp_name);
        return -1;
    }
    const char *f = v->format ? v->format : "B";
    if (*f == '<' || *f == '=' || *f == '@') f++;
    if (strcmp(f, "d") != 0 || v->itemsize != 8) {
        PyErr_Format(PyExc_ValueError, "Welch: %s: expected float64 items, got format '%s'",
                     name, f);
        PyBuffer_Release(v);
        return -1;
    }
    return 0;
}

static void free_all(WelchObject *o)
{
    free(o->win); free(o->tw_re); free(o->tw_im); free(o->sp_re); free(o->sp_im);
    free(o->rev); free(o->store); free(o->psd); free(o->acc); free(o->msum); free(o->tmp);
    free(o->zre); free(o->zim);
    chunk_t *c = o->head;
    while (c) { chunk_t *nx = c->next; free(c); c = nx; }
    c = o->spare;
    while (c) { chunk_t *nx = c->next; free(c); c = nx; }
    o->head = o->tail = o->spare = NULL;
}

static PyObject *Welch_new(PyTypeObject *type, PyObject *args, PyObject *kw)
{
    static char *names[] = {"n_channels", "nperseg", "window", "scale", NULL};
    Py_ssize_t P, n;
    PyObject *ow;
    double scale;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "nnOd", names, &P, &n, &ow, &scale))
        return NULL;
    if (P < 1) {
        PyErr_Format(PyExc_ValueError, "Welch: n_channels: expected >= 1, got %zd", P);
        return NULL;
    }
    if (n < 8 || (n & (n - 1)) || n > ((Py_ssize_t)1 << 30)) {
        PyErr_Format(PyExc_ValueError, "Welch: nperseg: expected a power of two >= 8, got %zd",
                     n);
        return NULL;
    }
    if (!(scale > 0.0) || !isfinite(scale)) {
        PyErr_Format(PyExc_ValueError, "Welch: scale: expected a positive finite number, "
                     "got %g", scale);
        return NULL;
    }
    Py_buffer wv;
    if (get_doubles(ow, &wv, "window")) return NULL;
    if (wv.len / 8 != n) {
        PyErr_Format(PyExc_ValueError, "Welch: window: expected %zd items, got %zd", n,
                     wv.len / 8);
        PyBuffer_Release(&wv);
        return NULL;
    }
    WelchObject *o = (WelchObject *)type->tp_alloc(type, 0);
    if (!o) { PyBuffer_Release(&wv); return NULL; }
    o->P = P;
    o->Pp = (P + W - 1) / W * W;
    o->n = n;
    o->h = n / 2;
    o->nf = n / 2 + 1;
    o->step = n - n / 2;
    o->scale = scale;
    Py_ssize_t h = o->h, Pp = o->Pp;
    o->win = malloc(sizeof(double) * n);
    o->tw_re = malloc(sizeof(double) * (h / 2));
    o->tw_im = malloc(sizeof(double) * (h / 2));
    o->sp_re = malloc(sizeof(double) * (h + 1));
    o->sp_im = malloc(sizeof(double) * (h + 1));
    o->rev = malloc(sizeof(Py_ssize_t) * h);
    o->cap = n + 1;
    o->store = malloc(sizeof(double) * o->cap * Pp);
    o->psd = calloc(o->nf * Pp, sizeof(double));
    o->acc = calloc(o->nf * Pp, sizeof(double));
    o->msum = calloc(P, sizeof(double));
    o->tmp = calloc(P, sizeof(double));
    o->zre = malloc(sizeof(double) * h * W);
    o->zim = malloc(sizeof(double) * h * W);
    if (!o->win || !o->tw_re || !o->tw_im || !o->sp_re || !o->sp_im || !o->rev || !o->store ||
        !o->psd || !o->acc || !o->msum || !o->tmp || !o->zre || !o->zim) {
        PyBuffer_Release(&wv);
        Py_DECREF(o);
        return PyErr_NoMemory();
    }
    memcpy(o->win, wv.buf, sizeof(double) * n);
    PyBuffer_Release(&wv);
    for (Py_ssize_t j = 0; j < h / 2; j++) {
        double a = 2.0 * M_PI * (double)j / (double)h;
        o->tw_re[j] = cos(a);
        o->tw_im[j] = -sin(a);
    }
    if (h >= 4) { o->tw_re[h / 4] = 0.0; o->tw_im[h / 4] = -1.0; }
    for (Py_ssize_t k = 0; k <= h; k++) {
        double a = M_PI * (double)k / (double)h;
        o->sp_re[k] = cos(a);
        o->sp_im[k] = -sin(a);
    }
    o->sp_re[0] = 1.0; o->sp_im[0] = 0.0;
    o->sp_re[h / 2] = 0.0; o->sp_im[h / 2] = -1.0;
    o->sp_re[h] = -1.0; o->sp_im[h] = 0.0;
    int bits = 0;
    while (((Py_ssize_t)1 << bits) < h) bits++;
    for (Py_ssize_t k = 0; k < h; k++) {
        Py_ssize_t r = 0;
        for (int b = 0; b < bits; b++) if (k & ((Py_ssize_t)1 << b)) r |= (Py_ssize_t)1 << (bits - 1 - b);
        o->rev[k] = r;
    }
    o->pid = getpid();
    pthread_mutex_init(&o->mu, NULL);
    pthread_cond_init(&o->work, NULL);
    pthread_cond_init(&o->idle, NULL);
    int rc = pthread_create(&o->thread, NULL, worker_main, o);
    if (rc) {
        Py_DECREF(o);
        PyErr_Format(PyExc_RuntimeError, "Welch: cannot start the worker thread (error %d)", rc);
        return NULL;
    }
    o->started = 1;
    return (PyObject *)o;
}

static void Welch_dealloc(WelchObject *o)
{
    if (o->started) {
        if (o->pid == getpid()) {
            Py_BEGIN_ALLOW_THREADS
            pthread_mutex_lock(&o->mu);
            o->stop = 1;
            pthread_cond_signal(&o->work);
            pthread_mutex_unlock(&o->mu);
            pthread_join(o->thread, NULL);
            Py_END_ALLOW_THREADS
        }
        pthread_cond_destroy(&o->work);
        pthread_cond_destroy(&o->idle);
        pthread_mutex_destroy(&o->mu);
    }
    free_all(o);
    Py_TYPE(o)->tp_free((PyObject *)o);
}

static PyObject *Welch_push(WelchObject *o, PyObject *args)
{
    PyObject *ox, *osum = Py_None;
    if (!PyArg_ParseTuple(args, "O|O:push", &ox, &osum)) return NULL;
    if (check_process(o, "push")) return NULL;
    const Py_ssize_t P = o->P;
    Py_buffer v, vs;
    if (get_doubles(ox, &v, "x")) return NULL;
    Py_ssize_t items = v.len / 8;
    if (items % P) {
        PyErr_Format(PyExc_ValueError, "Welch: x: expected a multiple of n_channels = %zd "
                     "items, got %zd", P, items);
        PyBuffer_Release(&v);
        return NULL;
    }
    int has_sum = osum != Py_None;
    if (has_sum) {
        if (get_doubles(osum, &vs, "block_sum")) { PyBuffer_Release(&v); return NULL; }
        if (vs.len / 8 != P) {
            PyErr_Format(PyExc_ValueError, "Welch: block_sum: expected n_channels = %zd items, "
                         "got %zd", P, vs.len / 8);
            PyBuffer_Release(&vs);
            PyBuffer_Release(&v);
            return NULL;
        }
    }
    if (items == 0) {
        /* an empty block adds numpy's empty sum, zeros (or the caller's): no work queued */
        if (has_sum) {
            if (join(o, "push")) { PyBuffer_Release(&vs); PyBuffer_Release(&v); return NULL; }
            for (Py_ssize_t p = 0; p < P; p++) o->msum[p] += ((double *)vs.buf)[p];
            PyBuffer_Release(&vs);
        }
        PyBuffer_Release(&v);
        Py_RETURN_NONE;
    }
    Py_ssize_t need = items + (has_sum ? P : 0);
    chunk_t *c = NULL;
    pthread_mutex_lock(&o->mu);
    if (o->spare && o->spare->cap >= need) {
        c = o->spare;
        o->spare = c->next;
        o->nspare--;
    }
    pthread_mutex_unlock(&o->mu);
    if (!c) {
        c = malloc(sizeof(chunk_t) + sizeof(double) * need);
        if (!c) {
            if (has_sum) PyBuffer_Release(&vs);
            PyBuffer_Release(&v);
            return PyErr_NoMemory();
        }
        c->cap = need;
    }
    c->next = NULL;
    c->m = items / P;
    c->has_sum = has_sum;
    memcpy(c->x, v.buf, sizeof(double) * items);
    PyBuffer_Release(&v);
    if (has_sum) {
        memcpy(c->x + c->cap - P, vs.buf, sizeof(double) * P);
        PyBuffer_Release(&vs);
    }
    pthread_mutex_lock(&o->mu);
    int failed = o->failed;
    if (!failed) {
        if (o->tail) o->tail->next = c; else o->head = c;
        o->tail = c;
        o->busy = 1;
        pthread_cond_signal(&o->work);
    }
    pthread_mutex_unlock(&o->mu);
    if (failed) {
        free(c);
        PyErr_SetString(PyExc_MemoryError, "Welch.push: the native worker ran out of memory "
                        "(blocks were dropped; the estimator is unusable)");
        return NULL;
    }
    Py_RETURN_NONE;
}

static PyObject *Welch_wait(WelchObject *o, PyObject *unused)
{
    if (join(o, "wait")) return NULL;
    Py_RETURN_NONE;
}

/* (rows, P) of a padded (rows, Pp) array, as bytes */
static PyObject *unpad(WelchObject *o, const double *a, Py_ssize_t rows)
{
    PyObject *b = PyBytes_FromStringAndSize(NULL, sizeof(double) * rows * o->P);
    if (!b) return NULL;
    double *d = (double *)PyBytes_AS_STRING(b);
    for (Py_ssize_t i = 0; i < rows; i++)
        memcpy(d + i * o->P, a + i * o->Pp, sizeof(double) * o->P);
    return b;
}

static PyObject *Welch_psd_sum(WelchObject *o, PyObject *unused)
{
    if (join(o, "psd_sum")) return NULL;
    return unpad(o, o->psd, o->nf);
}

static PyObject *Welch_mean_sum(WelchObject *o, PyObject *unused)
{
    if (join(o, "mean_sum")) return NULL;
    return PyBytes_FromStringAndSize((const char *)o->msum, sizeof(double) * o->P);
}

static PyObject *Welch_rows(WelchObject *o, PyObject *unused)
{
    if (join(o, "rows")) return NULL;
    return unpad(o, o->store, o->rows);
}

static PyObject *Welch_load(WelchObject *o, PyObject *args)
{
    PyObject *ops, *oms, *orw;
    if (!PyArg_ParseTuple(args, "OOO", &ops, &oms, &orw)) return NULL;
    if (join(o, "load")) return NULL;
    Py_buffer v[3];
    if (get_doubles(ops, &v[0], "psd_sum")) return NULL;
    if (get_doubles(oms, &v[1], "mean_sum")) { PyBuffer_Release(&v[0]); return NULL; }
    if (get_doubles(orw, &v[2], "rows")) {
        PyBuffer_Release(&v[0]); PyBuffer_Release(&v[1]);
        return NULL;
    }
    const Py_ssize_t P = o->P, Pp = o->Pp;
    Py_ssize_t rows = v[2].len / 8 / P;
    const char *bad = NULL;
    Py_ssize_t want = 0, got = 0;
    if (v[0].len / 8 != o->nf * P) { bad = "psd_sum"; want = o->nf * P; got = v[0].len / 8; }
    else if (v[1].len / 8 != P) { bad = "mean_sum"; want = P; got = v[1].len / 8; }
    else if (v[2].len / 8 != rows * P) { bad = "rows"; want = rows * P; got = v[2].len / 8; }
    double *store = NULL;
    if (!bad) {
        store = malloc(sizeof(double) * (rows + o->n + 1) * Pp);
        if (!store) {
            for (int i = 0; i < 3; i++) PyBuffer_Release(&v[i]);
            return PyErr_NoMemory();
        }
        const double *ps = v[0].buf, *rw = v[2].buf;
        memset(o->psd, 0, sizeof(double) * o->nf * Pp);
        for (Py_ssize_t k = 0; k < o->nf; k++)
            memcpy(o->psd + k * Pp, ps + k * P, sizeof(double) * P);
        memcpy(o->msum, v[1].buf, sizeof(double) * P);
        memset(store, 0, sizeof(double) * rows * Pp);
        for (Py_ssize_t i = 0; i < rows; i++)
            memcpy(store + i * Pp, rw + i * P, sizeof(double) * P);
        free(o->store);
        o->store = store;
        o->rows = rows;
        o->cap = rows + o->n + 1;
    }
    for (int i = 0; i < 3; i++) PyBuffer_Release(&v[i]);
    if (bad) {
        PyErr_Format(PyExc_ValueError, "Welch.load: %s: expected %zd float64 items, got %zd",
                     bad, want, got);
        return NULL;
    }
    Py_RETURN_NONE;
}

static PyObject *Welch_get_P(WelchObject *o, void *c) { return PyLong_FromSsize_t(o->P); }
static PyObject *Welch_get_n(WelchObject *o, void *c) { return PyLong_FromSsize_t(o->n); }

static PyMethodDef Welch_methods[] = {
    {"push", (PyCFunction)Welch_push, METH_VARARGS,
     "push(x[, block_sum]): queue a block of samples (C-contiguous float64, a multiple of P "
     "items); block_sum (P,) replaces the worker's sum of the block for the mean."},
    {"wait", (PyCFunction)Welch_wait, METH_NOARGS, "Join the queued blocks."},
    {"psd_sum", (PyCFunction)Welch_psd_sum, METH_NOARGS,
     "Sum of the periodograms, bytes of (nperseg/2+1, P) float64 (joins first)."},
    {"mean_sum", (PyCFunction)Welch_mean_sum, METH_NOARGS,
     "Sum of the samples of each channel, bytes of (P,) float64 (joins first)."},
    {"rows", (PyCFunction)Welch_rows, METH_NOARGS,
     "Rows not consumed by a segment yet, bytes of (rows, P) float64 (joins first)."},
    {"load", (PyCFunction)Welch_load, METH_VARARGS,
     "load(psd_sum, mean_sum, rows): replace the sums and the kept rows (joins first)."},
    {NULL, NULL, 0, NULL}
};

static PyGetSetDef Welch_getset[] = {
    {"n_channels", (getter)Welch_get_P, NULL, "Channels P.", NULL},
    {"nperseg", (getter)Welch_get_n, NULL, "Segment length.", NULL},
    {NULL, NULL, NULL, NULL, NULL}
};

static PyTypeObject WelchType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "fatigue_node._welch.Welch",
    .tp_basicsize = sizeof(WelchObject),
    .tp_dealloc = (destructor)Welch_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Welch(n_channels, nperseg, window, scale): streaming Welch sums on a native "
              "worker thread (power-of-two nperseg >= 8, 50 % overlap).",
    .tp_methods = Welch_methods,
    .tp_getset = Welch_getset,
    .tp_new = Welch_new,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_welch",
    "Native streaming Welch worker of fatigue_node.spectral.", -1, NULL,
    NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC PyInit__welch(void)
{
    if (PyType_Ready(&WelchType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (!m) return NULL;
    Py_INCREF(&WelchType);
    if (PyModule_AddObject(m, "Welch", (PyObject *)&WelchType) < 0) {
        Py_DECREF(&WelchType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
