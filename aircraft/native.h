/* What the C modules share (aircraft/native.py loads them; setup.py builds them with this folder on
 * the include path): numbers out of Python objects, with Python's conversions (PyFloat_AsDouble: a
 * float, or anything with __float__ / __index__, as the Python code's arithmetic would take it).
 * Each returns 0, or -1 with the exception set; and the pieces every module's init repeats. */
#ifndef CPSDIFF_NATIVE_H
#define CPSDIFF_NATIVE_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>

/* float(o) */
static inline int cps_double(PyObject *o, double *out)
{
    *out = PyFloat_AsDouble(o);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

/* the first n items of a sequence as doubles; `exact`: it must have n items (as unpacking does) */
static inline int cps_doubles(PyObject *seq, Py_ssize_t n, int exact, double *out)
{
    PyObject *f = PySequence_Fast(seq, "a sequence of floats was expected");
    if (f == NULL)
        return -1;
    Py_ssize_t have = PySequence_Fast_GET_SIZE(f);
    if (exact ? have != n : have < n) {
        Py_DECREF(f);
        PyErr_Format(PyExc_ValueError, "%zd floats expected, got %zd", n, have);
        return -1;
    }
    PyObject **it = PySequence_Fast_ITEMS(f);
    for (Py_ssize_t i = 0; i < n; i++) {
        if (cps_double(it[i], &out[i]) < 0) {
            Py_DECREF(f);
            return -1;
        }
    }
    Py_DECREF(f);
    return 0;
}

/* float(getattr(o, name)) */
static inline int cps_attr_double(PyObject *o, PyObject *name, double *out)
{
    PyObject *v = PyObject_GetAttr(o, name);
    if (v == NULL)
        return -1;
    int r = cps_double(v, out);
    Py_DECREF(v);
    return r;
}

/* cps_doubles of getattr(o, name) */
static inline int cps_attr_doubles(PyObject *o, PyObject *name, Py_ssize_t n, int exact, double *out)
{
    PyObject *v = PyObject_GetAttr(o, name);
    if (v == NULL)
        return -1;
    int r = cps_doubles(v, n, exact, out);
    Py_DECREF(v);
    return r;
}

/* Interned attribute names for a module's init: each `*p` set from its `s`. */
typedef struct {
    PyObject **p;
    const char *s;
} CpsName;

static inline int cps_intern(const CpsName *names, size_t n)
{
    for (size_t k = 0; k < n; k++) {
        if ((*names[k].p = PyUnicode_InternFromString(names[k].s)) == NULL)
            return -1;
    }
    return 0;
}

/* The module of `def` holding one type, as `name`: a module init's usual ending (NULL on error). */
static inline PyObject *cps_module_with_type(PyModuleDef *def, const char *name, PyTypeObject *type)
{
    if (PyType_Ready(type) < 0)
        return NULL;
    PyObject *m = PyModule_Create(def);
    if (m == NULL)
        return NULL;
    Py_INCREF(type);
    if (PyModule_AddObject(m, name, (PyObject *)type) < 0) {
        Py_DECREF(type);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}

#endif
