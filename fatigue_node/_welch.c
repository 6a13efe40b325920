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
 * FFT: the n-point real FFT is an n/2-point complex FFT (radix-4 DIT on a bit-reversed load
 * fused with the first stage, radix 2 there when log2(n/2) is odd; per-stage contiguous twiddle
 * tables from cos/sin of each index: no recurrence) of z[k] = y[2k] + i y[2k+1], its last
 * stage fused with the split X[k] = A[k] + exp(-2 pi i k / n) B[k], A = (Z[k] + conj Z[h-k]) / 2,
 * B = -i (Z[k] - conj Z[h-k]) / 2, and |X|^2. Probes are transformed V at a time (the lanes of
 * a vector); each lane's arithmetic is that of a scalar transform and the file is built with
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
    int borrowed;      /* data is the caller's buffer (view held until released, GIL side) */
    const double *data;  /* (m, P): x, or the borrowed buffer */
    Py_buffer view;
    double x[];        /* (m, P) when copied */
} chunk_t;

typedef struct {
    PyObject_HEAD
    Py_ssize_t P, Pp, n, h, nf, step;
    double scale;
    double *win;                 /* (n,) */
    double *tw;                  /* radix-4 stages q = 4^a or 2 4^a (4q <= h): for each j < q,
                                    w^2j, w^j, w^3j (re, im), w = exp(-2 pi i / 4q) */
    int odd;                     /* log2 h is odd: the first stage is radix 2 */
    double *sp_re, *sp_im;       /* (h+1,) exp(-2 pi i k / n) */
    Py_ssize_t *rev;             /* (h,) bit reversal */
    /* owned by the worker while it runs, by the caller while it is idle */
    double *store;               /* (cap, Pp) rows not consumed, padded columns are 0 */
    Py_ssize_t rows, cap;
    double *psd;                 /* (nf, Pp) */
    double *acc;                 /* (Pp / V, nf, V): a block's periodograms, by lane group */
    double *msum, *tmp;          /* (P,) */
    double *z;                   /* (h, 2, W) working array, re and im interleaved */
    double *mbuf;                /* (Pp,) means of a segment */
    /* shared, under mu */
    pthread_mutex_t mu;
    pthread_cond_t work, idle;
    chunk_t *head, *tail;
    chunk_t *spare;              /* processed chunks kept for reuse (no page faults per push) */
    chunk_t *done;               /* processed borrowed chunks: views to release (GIL side) */
    int nspare;
    int busy, stop, failed, started;
    pthread_t thread;
    pid_t pid;
} WelchObject;

/* ---- the transform (worker side) ---- */

/* V lanes of doubles (GCC vector extension: element-wise IEEE operations, the same bits as
 * scalar code); aligned(8): loads and stores need no alignment. The transform works on V = 2
 * probes at a time (one SSE2 register; the AVX2 clone uses the VEX forms): the working array
 * is then (h, 2, 2) doubles = 16 KB for nperseg = 1024, half an L1 cache (4 lanes filled it
 * and were slower). */
#ifndef WELCH_V
#define WELCH_V 4
#endif
#define V WELCH_V
typedef double vk __attribute__((vector_size(8 * V), aligned(8)));

/* One complex value of V lanes, re and im interleaved (the working array is (h, 2, V)). */
typedef struct { vk re, im; } cv;

/* A windowed, mean-removed complex input z[k] = y[2k] + i y[2k+1] of V probes. */
static inline __attribute__((always_inline)) cv load_z(const double *b, Py_ssize_t Pp,
                                                       const double *win, Py_ssize_t k, vk mean)
{
    cv r;
    r.re = (*(const vk *)(b + 2 * k * Pp) - mean) * win[2 * k];
    r.im = (*(const vk *)(b + (2 * k + 1) * Pp) - mean) * win[2 * k + 1];
    return r;
}

/* Bin k of the real FFT from Z1 = Z[k mod h], Z2 = Z[(h - k) mod h]: the periodogram value
 * into a[k] (a = acc of the lane group, (nf, V)). With A' = Z1 + conj Z2 = 2A and
 * B' = -i (Z1 - conj Z2) = 2B, X' = A' + exp(-i pi k/h) B' = 2X exactly (scaling by 2 is
 * exact), so |X'|^2 sk with sk = scale / 2 (one-sided bins) or scale / 4 (k = 0, h) has the
 * bits of |X|^2 scale (times 2): powers of two commute with rounding. */
static inline __attribute__((always_inline)) void bin(vk *restrict a, Py_ssize_t k, Py_ssize_t h,
                                                      const double *spr, const double *spi,
                                                      cv z1, cv z2, double s2, double s4,
                                                      int first)
{
    const double c = spr[k], sn = spi[k];
    vk Ar = z1.re + z2.re, Ai = z1.im - z2.im;
    vk Br = z1.im + z2.im, Bi = z2.re - z1.re;
    vk Xr = Ar + (Br * c - Bi * sn);
    vk Xi = Ai + (Bi * c + Br * sn);
    vk v = Xr * Xr;
    v += Xi * Xi;
    v *= (k >= 1 && k < h) ? s2 : s4;
    if (first) a[k] = v; else a[k] += v;
}

/* The radix-4 DIT butterfly of g[0], g[q], g[2q], g[3q] (natural-order sub-DFTs of the
 * samples 4m, 4m+2, 4m+1, 4m+3) with twiddles w = (w^2j, w^j, w^3j), or none (w NULL). */
static inline __attribute__((always_inline)) void bfly4(cv *o0, cv *o1, cv *o2, cv *o3,
                                                        cv a0, cv a1, cv a2, cv a3,
                                                        const double *w)
{
    vk u1r, u1i, u2r, u2i, u3r, u3i;
    if (!w) {
        u1r = a1.re; u1i = a1.im; u2r = a2.re; u2i = a2.im; u3r = a3.re; u3i = a3.im;
    } else {
        u1r = a1.re * w[0] - a1.im * w[1]; u1i = a1.re * w[1] + a1.im * w[0];
        u2r = a2.re * w[2] - a2.im * w[3]; u2i = a2.re * w[3] + a2.im * w[2];
        u3r = a3.re * w[4] - a3.im * w[5]; u3i = a3.re * w[5] + a3.im * w[4];
    }
    vk t0r = a0.re + u1r, t0i = a0.im + u1i, t1r = a0.re - u1r, t1i = a0.im - u1i;
    vk t2r = u2r + u3r, t2i = u2i + u3i, t3r = u2r - u3r, t3i = u2i - u3i;
    o0->re = t0r + t2r; o0->im = t0i + t2i;
    o2->re = t0r - t2r; o2->im = t0i - t2i;
    o1->re = t1r + t3i; o1->im = t1i - t3r;
    o3->re = t1r - t3i; o3->im = t1i + t3r;
}

/* The periodograms of one segment (rows x[0..n-1] of Pp columns) into acc (set when first;
 * acc is (Pp / V, nf, V)).
 * Complex FFT of h = n/2: bit-reversed load fused with the first stage (radix 2 when log2 h
 * is odd, else radix 4, both without twiddles), radix-4 DIT stages with contiguous per-stage
 * twiddle tables (w^2j, w^j, w^3j per j), the last one (q = h/4) fused with the real split
 * and |X|^2: its butterflies j and q - j give Z[k] and Z[h - k] of 8 bins. */
__attribute__((target_clones("avx2", "default")))
static void segment(WelchObject *o, const double *x, int first)
{
    const Py_ssize_t n = o->n, h = o->h, Pp = o->Pp, nf = o->nf;
    const double *restrict win = o->win;
    const double *restrict spr = o->sp_re, *restrict spi = o->sp_im;
    const Py_ssize_t *restrict rev = o->rev;
    const double s2 = o->scale * 0.5, s4 = o->scale * 0.25;
    cv *restrict z = (cv *)o->z;
    const double nd = (double)n;
    /* the means of all columns in one sequential pass (each column summed in row order) */
    double *restrict mb = o->mbuf;
    for (Py_ssize_t p = 0; p < Pp; p++) mb[p] = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        const double *restrict row = x + i * Pp;
        for (Py_ssize_t p = 0; p < Pp; p++) mb[p] += row[p];
    }
    for (Py_ssize_t p = 0; p < Pp; p++) mb[p] /= nd;
    for (Py_ssize_t p0 = 0; p0 < Pp; p0 += V) {
        const double *b = x + p0;
        vk *restrict a = (vk *)o->acc + (p0 / V) * nf;
        const vk mean = *(const vk *)(mb + p0);
        Py_ssize_t q;
        if (o->odd) {
            for (Py_ssize_t t = 0; t < h; t += 2) {
                cv u = load_z(b, Pp, win, rev[t], mean), c = load_z(b, Pp, win, rev[t + 1], mean);
                z[t].re = u.re + c.re; z[t].im = u.im + c.im;
                z[t + 1].re = u.re - c.re; z[t + 1].im = u.im - c.im;
            }
            q = 2;
        } else {
            for (Py_ssize_t t = 0; t < h; t += 4)
                bfly4(z + t, z + t + 1, z + t + 2, z + t + 3,
                      load_z(b, Pp, win, rev[t], mean), load_z(b, Pp, win, rev[t + 1], mean),
                      load_z(b, Pp, win, rev[t + 2], mean), load_z(b, Pp, win, rev[t + 3], mean),
                      NULL);
            q = 4;
        }
        const double *tw = o->tw;
        for (; 4 * q < h; tw += 6 * q, q *= 4) {
            for (Py_ssize_t s = 0; s < h; s += 4 * q) {
                cv *restrict g = z + s;
                bfly4(g, g + q, g + 2 * q, g + 3 * q, g[0], g[q], g[2 * q], g[3 * q], NULL);
                for (Py_ssize_t j = 1; j < q; j++)
                    bfly4(g + j, g + j + q, g + j + 2 * q, g + j + 3 * q,
                          g[j], g[j + q], g[j + 2 * q], g[j + 3 * q], tw + 6 * j);
            }
        }
        if (4 * q == h) {                       /* the last stage fused with the split */
            cv r[4], u[4];
            bfly4(r, r + 1, r + 2, r + 3, z[0], z[q], z[2 * q], z[3 * q], NULL);
            bin(a, 0, h, spr, spi, r[0], r[0], s2, s4, first);
            bin(a, h, h, spr, spi, r[0], r[0], s2, s4, first);
            bin(a, q, h, spr, spi, r[1], r[3], s2, s4, first);
            bin(a, 2 * q, h, spr, spi, r[2], r[2], s2, s4, first);
            bin(a, 3 * q, h, spr, spi, r[3], r[1], s2, s4, first);
            for (Py_ssize_t j = 1; j <= q / 2; j++) {
                const Py_ssize_t m = q - j;
                bfly4(r, r + 1, r + 2, r + 3, z[j], z[j + q], z[j + 2 * q], z[j + 3 * q],
                      tw + 6 * j);
                if (m == j) {                   /* outputs j, j+q, j+2q, j+3q pair up */
                    bin(a, j, h, spr, spi, r[0], r[3], s2, s4, first);
                    bin(a, j + q, h, spr, spi, r[1], r[2], s2, s4, first);
                    bin(a, j + 2 * q, h, spr, spi, r[2], r[1], s2, s4, first);
                    bin(a, j + 3 * q, h, spr, spi, r[3], r[0], s2, s4, first);
                    break;
                }
                bfly4(u, u + 1, u + 2, u + 3, z[m], z[m + q], z[m + 2 * q], z[m + 3 * q],
                      tw + 6 * m);
                /* partners: j <-> h - j = m + 3q, j + q <-> m + 2q, j + 2q <-> m + q,
                 * j + 3q <-> m */
                bin(a, j, h, spr, spi, r[0], u[3], s2, s4, first);
                bin(a, j + q, h, spr, spi, r[1], u[2], s2, s4, first);
                bin(a, j + 2 * q, h, spr, spi, r[2], u[1], s2, s4, first);
                bin(a, j + 3 * q, h, spr, spi, r[3], u[0], s2, s4, first);
                bin(a, m, h, spr, spi, u[0], r[3], s2, s4, first);
                bin(a, m + q, h, spr, spi, u[1], r[2], s2, s4, first);
                bin(a, m + 2 * q, h, spr, spi, u[2], r[1], s2, s4, first);
                bin(a, m + 3 * q, h, spr, spi, u[3], r[0], s2, s4, first);
            }
        } else {                                /* h = 4: the first stage was the last */
            for (Py_ssize_t k = 0; k <= h; k++)
                bin(a, k, h, spr, spi, z[k == h ? 0 : k], z[k == 0 ? 0 : h - k], s2, s4, first);
        }
    }
}

/* psd (nf, Pp) += acc ((Pp / V, nf, V)) */
static void add_acc(WelchObject *o)
{
    const Py_ssize_t nf = o->nf, Pp = o->Pp;
    for (Py_ssize_t k = 0; k < nf; k++)
        for (Py_ssize_t g = 0; g < Pp / V; g++)
            for (int l = 0; l < V; l++)
                o->psd[k * Pp + g * V + l] += o->acc[(g * nf + k) * V + l];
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
    int copied = 0;
    if (c->has_sum) {
        for (Py_ssize_t p = 0; p < P; p++) o->msum[p] += c->x[c->cap - P + p];
    } else if (P == 1) {
        o->msum[0] += 0.0 + pairwise_sum(c->data, m, 1);
    } else {
        double *restrict tmp = o->tmp;          /* restrict: the row loop vectorises */
        const double *restrict d = c->data;
        for (Py_ssize_t p = 0; p < P; p++) tmp[p] = 0.0;
        double *restrict out = o->store + o->rows * Pp;
        if (Pp == P) {                          /* the copy fused with the sum: one pass */
            for (Py_ssize_t i = 0; i < m; i++)
                for (Py_ssize_t p = 0; p < P; p++) {
                    const double v = d[i * P + p];
                    tmp[p] += v;
                    out[i * P + p] = v;
                }
            copied = 1;
        } else {
            for (Py_ssize_t i = 0; i < m; i++)
                for (Py_ssize_t p = 0; p < P; p++) tmp[p] += d[i * P + p];
        }
        for (Py_ssize_t p = 0; p < P; p++) o->msum[p] += tmp[p];
    }
    double *dst = o->store + o->rows * Pp;
    if (copied) {
    } else if (Pp == P) {
        memcpy(dst, c->data, sizeof(double) * m * P);
    } else {
        for (Py_ssize_t i = 0; i < m; i++) {
            memcpy(dst + i * Pp, c->data + i * P, sizeof(double) * P);
            memset(dst + i * Pp + P, 0, sizeof(double) * (Pp - P));
        }
    }
    Py_ssize_t L = o->rows + m;
    Py_ssize_t count = L < n ? 0 : (L - n) / step + 1;
    for (Py_ssize_t s = 0; s < count; s++) segment(o, o->store + s * step * Pp, s == 0);
    if (count) {
        add_acc(o);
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
        if (c->borrowed) {
            c->next = o->done;
            o->done = c;
        } else if (o->nspare < 16) {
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

/* Release the borrowed buffers of processed chunks (GIL held). */
static void release_done(WelchObject *o)
{
    pthread_mutex_lock(&o->mu);
    chunk_t *c = o->done;
    o->done = NULL;
    pthread_mutex_unlock(&o->mu);
    while (c) {
        chunk_t *nx = c->next;
        PyBuffer_Release(&c->view);
        free(c);
        c = nx;
    }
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
    release_done(o);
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
    free(o->win); free(o->tw); free(o->sp_re); free(o->sp_im);
    free(o->rev); free(o->store); free(o->psd); free(o->acc); free(o->msum); free(o->tmp);
    free(o->z); free(o->mbuf);
    chunk_t *c = o->head;
    while (c) { chunk_t *nx = c->next; free(c); c = nx; }
    c = o->spare;
    while (c) { chunk_t *nx = c->next; free(c); c = nx; }
    o->head = o->tail = o->spare = NULL;
}

/* exp(-2 pi i m / N) into w[0], w[1], exact at multiples of pi/2 (0 <= m < N). */
static void unit_root(Py_ssize_t m, Py_ssize_t N, double *w)
{
    if (4 * m % N == 0) {
        static const double c[4] = {1.0, 0.0, -1.0, 0.0}, s[4] = {0.0, -1.0, 0.0, 1.0};
        w[0] = c[4 * m / N];
        w[1] = s[4 * m / N];
        return;
    }
    double a = 2.0 * M_PI * (double)m / (double)N;
    w[0] = cos(a);
    w[1] = -sin(a);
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
    o->tw = malloc(sizeof(double) * (2 * h + 6));
    o->sp_re = malloc(sizeof(double) * (h + 1));
    o->sp_im = malloc(sizeof(double) * (h + 1));
    o->rev = malloc(sizeof(Py_ssize_t) * h);
    o->cap = n + 1;
    o->store = malloc(sizeof(double) * o->cap * Pp);
    o->psd = calloc(o->nf * Pp, sizeof(double));
    o->acc = calloc(o->nf * Pp, sizeof(double));
    o->msum = calloc(P, sizeof(double));
    o->tmp = calloc(P, sizeof(double));
    o->z = malloc(sizeof(double) * h * 2 * W);
    o->mbuf = malloc(sizeof(double) * Pp);
    if (!o->win || !o->tw || !o->sp_re || !o->sp_im || !o->rev || !o->store ||
        !o->psd || !o->acc || !o->msum || !o->tmp || !o->z || !o->mbuf) {
        PyBuffer_Release(&wv);
        Py_DECREF(o);
        return PyErr_NoMemory();
    }
    memcpy(o->win, wv.buf, sizeof(double) * n);
    PyBuffer_Release(&wv);
    int bits = 0;
    while (((Py_ssize_t)1 << bits) < h) bits++;
    o->odd = bits & 1;
    double *tw = o->tw;
    for (Py_ssize_t q = o->odd ? 2 : 4; 4 * q <= h; q *= 4) {
        for (Py_ssize_t j = 0; j < q; j++) {
            static const int pw[3] = {2, 1, 3};
            for (int r = 0; r < 3; r++) unit_root(pw[r] * j, 4 * q, tw + 6 * j + 2 * r);
        }
        tw += 6 * q;
    }
    for (Py_ssize_t k = 0; k <= h; k++) {
        double a = M_PI * (double)k / (double)h;
        o->sp_re[k] = cos(a);
        o->sp_im[k] = -sin(a);
    }
    o->sp_re[0] = 1.0; o->sp_im[0] = 0.0;
    o->sp_re[h / 2] = 0.0; o->sp_im[h / 2] = -1.0;
    o->sp_re[h] = -1.0; o->sp_im[h] = 0.0;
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
        release_done(o);
        chunk_t *prev = NULL, *c = o->head;     /* queued, never processed */
        while (c) {
            chunk_t *nx = c->next;
            if (c->borrowed) {
                PyBuffer_Release(&c->view);
                if (prev) prev->next = nx; else o->head = nx;
                free(c);
            } else {
                prev = c;
            }
            c = nx;
        }
        pthread_cond_destroy(&o->work);
        pthread_cond_destroy(&o->idle);
        pthread_mutex_destroy(&o->mu);
    }
    free_all(o);
    Py_TYPE(o)->tp_free((PyObject *)o);
}

static PyObject *enqueue(WelchObject *o, chunk_t *c);

static PyObject *Welch_push(WelchObject *o, PyObject *args)
{
    PyObject *ox, *osum = Py_None;
    int borrow = 0;
    if (!PyArg_ParseTuple(args, "O|Op:push", &ox, &osum, &borrow)) return NULL;
    if (check_process(o, "push")) return NULL;
    release_done(o);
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
    if (borrow && !has_sum) {
        /* The caller's buffer itself (it promises not to change it): no copy here; the view
         * is held until the worker is done with it (released by the next call). */
        chunk_t *b = malloc(sizeof(chunk_t));
        if (!b) { PyBuffer_Release(&v); return PyErr_NoMemory(); }
        b->next = NULL;
        b->m = items / P;
        b->cap = 0;
        b->has_sum = 0;
        b->borrowed = 1;
        b->data = v.buf;
        b->view = v;
        return enqueue(o, b);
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
    c->borrowed = 0;
    c->data = c->x;
    memcpy(c->x, v.buf, sizeof(double) * items);
    PyBuffer_Release(&v);
    if (has_sum) {
        memcpy(c->x + c->cap - P, vs.buf, sizeof(double) * P);
        PyBuffer_Release(&vs);
    }
    return enqueue(o, c);
}

/* Queue chunk c for the worker (GIL held); on a failed worker drop it with MemoryError. */
static PyObject *enqueue(WelchObject *o, chunk_t *c)
{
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
        if (c->borrowed) PyBuffer_Release(&c->view);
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
     "push(x[, block_sum[, borrow]]): queue a block of samples (C-contiguous float64, a "
     "multiple of P items); block_sum (P,) replaces the worker's sum of the block for the "
     "mean; borrow: read x itself later (the caller does not change it), no copy."},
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
