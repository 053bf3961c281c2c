/* The sensor model's per-step readings in C: aircraft/sensors.py Sensors.imu_raw, baro_raw,
 * baro_alt_m and mag_raw with the same operations in the same order and the same noise draws (the
 * numpy blocks of _Normals, taken as the Python takes them), so every reading is the Python one bit
 * for bit.
 *
 * imu_raw(sensors, state), baro_raw(sensors, state), baro_alt_m(sensors, state), mag_raw(sensors,
 * state): what the methods of the same names return. A barometer at 30 km or above (where the ISA
 * formula's powers leave the reals) and a magnetometer without its field yet are handed to the
 * Python methods before any draw is taken.
 *
 * Why the values are the same: doubles with -ffp-contract=off, Python's left-to-right evaluation,
 * glibc's pow as Python's float ** calls it (finite positive bases only), the ISA constants with the
 * digits of sensors.py. tests/test_aircraft_sensors.py compares both on flown states.
 */
#include "native.h"
#include <math.h>

static const double P0_HPA = 1013.25, T0_K = 288.15, LAPSE = 0.0065, EXP_ = 5.255876113278518;
static PyObject *s_imu, *s_baro, *s_mag, *s_i, *s_len, *s_buf, *s_take, *s_ab, *s_gb, *s_an, *s_gn, *s_bn, *s_mn,
    *s_field, *s_accel, *s_gyro, *s_alt, *s_quat;

/* n draws of the _Normals `nz` into out: `take()` always (always_take), or the imu_raw / baro_raw fast
 * path: i = nz._i; if i + n > nz._len: i = nz.take() else: nz._i = i + n */
static int draws(PyObject *nz, Py_ssize_t n, int always_take, double *out)
{
    Py_ssize_t i;
    if (!always_take) {
        PyObject *io = PyObject_GetAttr(nz, s_i), *lo = io ? PyObject_GetAttr(nz, s_len) : NULL;
        if (lo == NULL) {
            Py_XDECREF(io);
            return -1;
        }
        i = PyLong_AsSsize_t(io);
        Py_ssize_t len = PyLong_AsSsize_t(lo);
        Py_DECREF(io);
        Py_DECREF(lo);
        if (PyErr_Occurred())
            return -1;
        if (i + n > len) {
            always_take = 1;
        } else {
            PyObject *ni = PyLong_FromSsize_t(i + n);
            int r = ni == NULL ? -1 : PyObject_SetAttr(nz, s_i, ni);
            Py_XDECREF(ni);
            if (r < 0)
                return -1;
        }
    }
    if (always_take) {
        PyObject *io = PyObject_CallMethodNoArgs(nz, s_take);
        if (io == NULL)
            return -1;
        i = PyLong_AsSsize_t(io);
        Py_DECREF(io);
        if (i == -1 && PyErr_Occurred())
            return -1;
    }
    PyObject *buf = PyObject_GetAttr(nz, s_buf);
    if (buf == NULL)
        return -1;
    if (!PyList_Check(buf) || i < 0 || i + n > PyList_GET_SIZE(buf)) {
        Py_DECREF(buf);
        PyErr_SetString(PyExc_ValueError, "sensor noise buffer too short");
        return -1;
    }
    for (Py_ssize_t k = 0; k < n; k++) {
        if (cps_double(PyList_GET_ITEM(buf, i + k), &out[k]) < 0) {
            Py_DECREF(buf);
            return -1;
        }
    }
    Py_DECREF(buf);
    return 0;
}

static PyObject *imu_raw(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "imu_raw(sensors, state)");
        return NULL;
    }
    PyObject *sens = args[0], *state = args[1];
    double b[6], a[3], g[3], ab[3], gb[3], sa, sg;
    PyObject *nz = PyObject_GetAttr(sens, s_imu);
    if (nz == NULL)
        return NULL;
    int bad = draws(nz, 6, 0, b);
    Py_DECREF(nz);
    if (bad || cps_attr_doubles(state, s_accel, 3, 1, a) || cps_attr_doubles(state, s_gyro, 3, 1, g) || cps_attr_doubles(sens, s_ab, 3, 1, ab)
        || cps_attr_doubles(sens, s_gb, 3, 1, gb) || cps_attr_double(sens, s_an, &sa) || cps_attr_double(sens, s_gn, &sg))
        return NULL;
    return Py_BuildValue("((ddd)(ddd))", a[0] + ab[0] + sa * b[0], a[1] + ab[1] + sa * b[1], a[2] + ab[2] + sa * b[2],
                         g[0] + gb[0] + sg * b[3], g[1] + gb[1] + sg * b[4], g[2] + gb[2] + sg * b[5]);
}

/* the ISA pressure of altitude h with its noise draw: p (hPa); 1 (nothing drawn) at 30 km or above */
static int pressure(PyObject *sens, PyObject *state, double *h_out, double *p_out)
{
    double h, noise, b;
    if (cps_attr_double(state, s_alt, &h) < 0)
        return -1;
    if (!(h < 30000.0))
        return 1;
    PyObject *nz = PyObject_GetAttr(sens, s_baro);
    if (nz == NULL)
        return -1;
    int bad = draws(nz, 1, 0, &b);
    Py_DECREF(nz);
    if (bad || cps_attr_double(sens, s_bn, &noise) < 0)
        return -1;
    *h_out = h;
    *p_out = P0_HPA * pow(1.0 - LAPSE * h / T0_K, EXP_) + noise * b;
    return 0;
}

/* the ISA altitude of pressure p (hPa), as _T0_OVER_LAPSE * (1.0 - (p / _P0_HPA) ** _INV_EXP) */
static int isa_alt(double p, double *alt)
{
    double q = p / P0_HPA;
    if (!(q > 0.0)) {                          /* not reached below 30 km (the noise is hundredths of hPa) */
        PyErr_Format(PyExc_ValueError, "barometer: pressure %g hPa", p);
        return -1;
    }
    *alt = (T0_K / LAPSE) * (1.0 - pow(q, 1.0 / EXP_));
    return 0;
}

static PyObject *python_method(PyObject *sens, const char *name, PyObject *state)
{
    PyObject *f = PyObject_GetAttrString((PyObject *)Py_TYPE(sens), name);
    if (f == NULL)
        return NULL;
    PyObject *r = PyObject_CallFunctionObjArgs(f, sens, state, NULL);
    Py_DECREF(f);
    return r;
}

/* baro_raw's (pressure, temperature, altitude) if `full`, else baro_alt_m's altitude; the Python
 * method `name` at 30 km or above */
static PyObject *barometer(PyObject *const *args, Py_ssize_t nargs, const char *name, int full)
{
    if (nargs != 2)
        return PyErr_Format(PyExc_TypeError, "%s(sensors, state)", name);
    double h, p, alt;
    int r = pressure(args[0], args[1], &h, &p);
    if (r < 0)
        return NULL;
    if (r > 0)
        return python_method(args[0], name, args[1]);
    if (isa_alt(p, &alt) < 0)
        return NULL;
    return full ? Py_BuildValue("(ddd)", p, T0_K - LAPSE * h - 273.15, alt) : PyFloat_FromDouble(alt);
}

static PyObject *baro_raw(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    return barometer(args, nargs, "baro_raw", 1);
}

static PyObject *baro_alt_m(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    return barometer(args, nargs, "baro_alt_m", 0);
}

static PyObject *mag_raw(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "mag_raw(sensors, state)");
        return NULL;
    }
    PyObject *sens = args[0], *state = args[1];
    PyObject *field = PyObject_GetAttr(sens, s_field);
    if (field == NULL)
        return NULL;
    int none = field == Py_None;
    Py_DECREF(field);
    if (none)                                  /* the field is fixed at the first call: the Python's */
        return python_method(sens, "mag_raw", state);
    double f[3], q[4], b[3], s;
    if (cps_attr_doubles(sens, s_field, 3, 1, f) || cps_attr_doubles(state, s_quat, 4, 1, q))
        return NULL;
    double fn = f[0], fe = f[1], fd = f[2], w = q[0], x = q[1], y = q[2], z = q[3];
    double xx = x * x, yy = y * y, zz = z * z, xy = x * y, xz = x * z, yz = y * z, wx = w * x, wy = w * y,
           wz = w * z;
    double bx = (1 - 2 * (yy + zz)) * fn + 2 * (xy + wz) * fe + 2 * (xz - wy) * fd;
    double by = 2 * (xy - wz) * fn + (1 - 2 * (xx + zz)) * fe + 2 * (yz + wx) * fd;
    double bz = 2 * (xz + wy) * fn + 2 * (yz - wx) * fe + (1 - 2 * (xx + yy)) * fd;
    PyObject *nz = PyObject_GetAttr(sens, s_mag);
    if (nz == NULL)
        return NULL;
    int bad = draws(nz, 3, 1, b);
    Py_DECREF(nz);
    if (bad || cps_attr_double(sens, s_mn, &s) < 0)
        return NULL;
    return Py_BuildValue("(ddd)", bx + s * b[0], by + s * b[1], bz + s * b[2]);
}

static PyMethodDef methods[] = {
    {"imu_raw", (PyCFunction)(void (*)(void))imu_raw, METH_FASTCALL, "Sensors.imu_raw in C"},
    {"baro_raw", (PyCFunction)(void (*)(void))baro_raw, METH_FASTCALL, "Sensors.baro_raw in C"},
    {"baro_alt_m", (PyCFunction)(void (*)(void))baro_alt_m, METH_FASTCALL, "Sensors.baro_alt_m in C"},
    {"mag_raw", (PyCFunction)(void (*)(void))mag_raw, METH_FASTCALL, "Sensors.mag_raw in C"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_sensors",
                                    "The sensor model's per-step readings in C (see aircraft/sensors.py).", -1,
                                    methods};

PyMODINIT_FUNC PyInit__sensors(void)
{
    const CpsName names[] = {
        {&s_imu, "_imu"}, {&s_baro, "_baro"}, {&s_mag, "_mag"}, {&s_i, "_i"}, {&s_len, "_len"}, {&s_buf, "_buf"},
        {&s_take, "take"}, {&s_ab, "accel_bias"}, {&s_gb, "gyro_bias"}, {&s_an, "accel_noise"},
        {&s_gn, "gyro_noise"}, {&s_bn, "baro_noise_hpa"}, {&s_mn, "mag_noise"}, {&s_field, "_mag_field"},
        {&s_accel, "accel_body"}, {&s_gyro, "gyro"}, {&s_alt, "alt_m"}, {&s_quat, "quat"},
    };
    if (cps_intern(names, sizeof names / sizeof names[0]) < 0)
        return NULL;
    return PyModule_Create(&module);
}
