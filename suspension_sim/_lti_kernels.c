/*
 * Compiled kernel of suspension_sim/lti.py (CPython extension, buffer protocol).
 *
 * modal_recursion: the strictly causal FOH recurrence in modal coordinates,
 *   xi[t] = lam * xi[t-1] + d[t]   (t = 1 .. n-1, complex, every mode at once),
 * done in place on a (n, r) complex128 array whose row 0 holds xi[0] and rows 1.. the drive
 * d[t] = Gp u[t-1]. Plain complex multiply-adds in order (built with -ffp-contract=off). The
 * loop runs without the GIL.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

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

static PyMethodDef methods[] = {
    {"modal_recursion", modal_recursion, METH_VARARGS, "In-place modal FOH recurrence."},
    {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_lti_kernels", "Compiled kernel of suspension_sim.lti.", -1, methods,
    NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC PyInit__lti_kernels(void) { return PyModule_Create(&module); }
