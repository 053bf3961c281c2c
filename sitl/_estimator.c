/* The built-ins' estimator update in C: sitl/estimator.py Estimator.update with the same operations
 * in the same order, so every Estimate is the Python one bit for bit.
 *
 * Filter(gains, imu_raw, baro_alt, sensors, gps_due, home, ned_from_geodetic, estimate_cls): the
 * filter gains per second (3/tc, 3/tc^2, 1/tc^3, horizontal then vertical), the sensor model's
 * callables (the IMU and barometer readings stay Python: their noise draws are numpy's), whether
 * it says when the next GPS fix is due, and the Estimate class. Filter.update(state) -> Estimate;
 * Filter.last_gps is the latest GPS sample (None before the first).
 *
 * Why the values are the same: doubles with -ffp-contract=off (no fused multiply-add), every
 * expression in Python's left-to-right order, the sensor readings and GPS fixes from the same
 * Python calls in the same order (so the same noise draws). tests/test_flight_stacks.py runs both on
 * flown states and compares every Estimate field's bits.
 */
#include "native.h"
#include <structmember.h>

#define G0 9.80665

typedef struct {
    PyObject_HEAD
    double k[6], g[6], x[15], gve[2], t, gdt, baro_ref;
    int init, gps_due;
    PyObject *imu_raw, *baro_alt, *gps, *sensors, *home, *ned, *estimate_cls, *last_gps;
} Filter;

static PyObject *s_gps_due_s, *s_fix_type, *s_lat, *s_lon, *s_alt, *s_vel_ned, *s_time, *s_quat, *s_euler,
    *s_pos_ned;

static void Filter_dealloc(Filter *self)
{
    Py_XDECREF(self->imu_raw);
    Py_XDECREF(self->baro_alt);
    Py_XDECREF(self->gps);
    Py_XDECREF(self->sensors);
    Py_XDECREF(self->home);
    Py_XDECREF(self->ned);
    Py_XDECREF(self->estimate_cls);
    Py_XDECREF(self->last_gps);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int Filter_init(Filter *self, PyObject *args, PyObject *kwds)
{
    PyObject *imu, *baro, *sens, *home, *ned, *cls;
    int gps_due;
    if (self->imu_raw != NULL) {
        PyErr_SetString(PyExc_TypeError, "Filter: already initialised");
        return -1;
    }
    if (!PyArg_ParseTuple(args, "(dddddd)OOOpOOO:Filter", &self->k[0], &self->k[1], &self->k[2], &self->k[3],
                          &self->k[4], &self->k[5], &imu, &baro, &sens, &gps_due, &home, &ned, &cls))
        return -1;
    PyObject *gps = PyObject_GetAttrString(sens, "gps");
    if (gps == NULL)
        return -1;
    self->gps = gps;
    self->imu_raw = Py_NewRef(imu);
    self->baro_alt = Py_NewRef(baro);
    self->sensors = Py_NewRef(sens);
    self->home = Py_NewRef(home);
    self->ned = Py_NewRef(ned);
    self->estimate_cls = Py_NewRef(cls);
    self->last_gps = Py_NewRef(Py_None);
    self->gps_due = gps_due;
    self->gdt = -1.0;
    return 0;
}

/* f(arg) as a double (the barometer's altitude) */
/* One axis of the predict step, in estimator.py's order: the GPS (or baro) error e feeds the
 * acceleration correction ac, the velocity v and the position correction c (gains k1..k3), then
 * position and velocity integrate the corrected acceleration acc + ac over dt (hdt2 = dt^2 / 2). */
static inline void predict(double *p, double *v, double *c, double *ac, double e, double k1, double k2, double k3,
                           double acc, double dt, double hdt2)
{
    *ac += e * k3;
    *v += e * k2;
    *c += e * k1;
    double a = acc + *ac;
    *p += *v * dt + a * hdt2;
    *v += a * dt;
}

static int call_double(PyObject *f, PyObject *arg, double *out)
{
    PyObject *v = PyObject_CallOneArg(f, arg);
    if (v == NULL)
        return -1;
    int r = cps_double(v, out);
    Py_DECREF(v);
    return r;
}

static PyObject *triple(double a, double b, double c)
{
    return Py_BuildValue("(ddd)", a, b, c);
}

static PyObject *Filter_update(Filter *self, PyObject *state)
{
    PyObject *q = NULL, *acc = NULL, *gyro = NULL, *tobj = NULL, *imu = NULL, *out = NULL;
    PyObject *quat = PyObject_GetAttr(state, s_quat);
    if (quat == NULL)
        return NULL;
    q = PySequence_Tuple(quat);               /* tuple(state.quat) */
    Py_DECREF(quat);
    if (q == NULL)
        return NULL;
    imu = PyObject_CallOneArg(self->imu_raw, state);
    if (imu == NULL)
        goto done;
    if (!PyTuple_Check(imu) || PyTuple_GET_SIZE(imu) != 2) {
        PyErr_SetString(PyExc_TypeError, "imu_raw must return (accel_body, gyro)");
        goto done;
    }
    acc = Py_NewRef(PyTuple_GET_ITEM(imu, 0));
    gyro = Py_NewRef(PyTuple_GET_ITEM(imu, 1));
    tobj = PyObject_GetAttr(state, s_time);
    if (tobj == NULL)
        goto done;
    double t;
    if (cps_double(tobj, &t) < 0)
        goto done;
    double *x = self->x;
    if (!self->init) {
        double p0[3], v0[3], b;
        if (cps_attr_doubles(state, s_pos_ned, 3, 0, p0) < 0 || cps_attr_doubles(state, s_vel_ned, 3, 0, v0) < 0)
            goto done;
        self->init = 1;
        self->t = t;
        for (int i = 0; i < 15; i++)
            x[i] = 0.0;
        x[0] = p0[0], x[1] = p0[1], x[2] = p0[2], x[3] = v0[0], x[4] = v0[1], x[5] = v0[2];
        if (call_double(self->baro_alt, state, &b) < 0)
            goto done;
        self->baro_ref = b + p0[2];
    }
    double dt = t - self->t;
    self->t = t;
    double pn = x[0], pe = x[1], pd = x[2], vn = x[3], ve = x[4], vd = x[5], cn = x[6], ce = x[7], cd = x[8],
           an_c = x[9], ae_c = x[10], ad_c = x[11], en = x[12], ee = x[13], ed = x[14];
    if (dt > 0.0) {
        double qq[4], f[3];
        if (cps_doubles(q, 4, 0, qq) < 0 || cps_doubles(acc, 3, 0, f) < 0)
            goto done;
        double w = qq[0], qx = qq[1], y = qq[2], z = qq[3], fx = f[0], fy = f[1], fz = f[2];
        double an = (1.0 - 2.0 * (y * y + z * z)) * fx + 2.0 * (qx * y - w * z) * fy + 2.0 * (qx * z + w * y) * fz;
        double ae = 2.0 * (qx * y + w * z) * fx + (1.0 - 2.0 * (qx * qx + z * z)) * fy + 2.0 * (y * z - w * qx) * fz;
        double ad = 2.0 * (qx * z - w * y) * fx + 2.0 * (y * z + w * qx) * fy + (1.0 - 2.0 * (qx * qx + y * y)) * fz
            + G0;
        if (dt != self->gdt) {
            self->gdt = dt;
            for (int i = 0; i < 6; i++)
                self->g[i] = self->k[i] * dt;
        }
        double g1 = self->g[0], g2 = self->g[1], g3 = self->g[2], h1 = self->g[3], h2 = self->g[4], h3 = self->g[5];
        double hdt2 = 0.5 * dt * dt;
        predict(&pn, &vn, &cn, &an_c, en, g1, g2, g3, an, dt, hdt2);
        predict(&pe, &ve, &ce, &ae_c, ee, g1, g2, g3, ae, dt, hdt2);
        predict(&pd, &vd, &cd, &ad_c, ed, h1, h2, h3, ad, dt, hdt2);
        double gve0 = self->gve[0], gve1 = self->gve[1];
        int ask = !self->gps_due;
        if (!ask) {
            double due;
            if (cps_attr_double(self->sensors, s_gps_due_s, &due) < 0)
                goto done;
            ask = t + 1e-9 >= due;
        }
        if (ask) {
            PyObject *gps = PyObject_CallOneArg(self->gps, state);
            if (gps == NULL)
                goto done;
            if (gps != Py_None) {
                Py_SETREF(self->last_gps, gps);       /* takes the reference */
                PyObject *fix = PyObject_GetAttr(gps, s_fix_type);
                if (fix == NULL) {
                    if (!PyErr_ExceptionMatches(PyExc_AttributeError))
                        goto done;
                    PyErr_Clear();
                    fix = PyLong_FromLong(3);
                    if (fix == NULL)
                        goto done;
                }
                PyObject *three = PyLong_FromLong(3);
                int full = three == NULL ? -1 : PyObject_RichCompareBool(fix, three, Py_GE);
                Py_XDECREF(three);
                Py_DECREF(fix);
                if (full < 0)
                    goto done;
                if (full) {
                    PyObject *lat = PyObject_GetAttr(gps, s_lat), *lon = NULL, *alt = NULL, *r = NULL;
                    if (lat != NULL)
                        lon = PyObject_GetAttr(gps, s_lon);
                    if (lon != NULL)
                        alt = PyObject_GetAttr(gps, s_alt);
                    if (alt != NULL) {
                        PyObject *a4[4] = {self->home, lat, lon, alt};
                        r = PyObject_Vectorcall(self->ned, a4, 4, NULL);
                    }
                    Py_XDECREF(lat);
                    Py_XDECREF(lon);
                    Py_XDECREF(alt);
                    double ned[3], gv[2];
                    int bad = r == NULL || cps_doubles(r, 3, 0, ned) < 0;
                    Py_XDECREF(r);
                    if (bad || cps_attr_doubles(gps, s_vel_ned, 2, 0, gv) < 0)
                        goto done;
                    en = ned[0] - (pn + cn);
                    ee = ned[1] - (pe + ce);
                    gve0 = gv[0] - vn;
                    gve1 = gv[1] - ve;
                }
            } else {
                Py_DECREF(gps);
            }
        }
        double k = dt * 2.0 * 0.2;
        vn += gve0 * k;
        ve += gve1 * k;
        self->gve[0] = gve0 - gve0 * k;
        self->gve[1] = gve1 - gve1 * k;
        double b;
        if (call_double(self->baro_alt, state, &b) < 0)
            goto done;
        ed = (self->baro_ref - b) - (pd + cd);
        double nx[15] = {pn, pe, pd, vn, ve, vd, cn, ce, cd, an_c, ae_c, ad_c, en, ee, ed};
        memcpy(x, nx, sizeof nx);
    }
    PyObject *euler = PyObject_GetAttr(state, s_euler), *eu = NULL;
    if (euler == NULL)
        goto done;
    eu = PySequence_Tuple(euler);
    Py_DECREF(euler);
    if (eu == NULL)
        goto done;
    PyObject *pos = triple(pn + cn, pe + ce, pd + cd), *vel = triple(vn, ve, vd);
    if (pos != NULL && vel != NULL) {
        PyObject *a7[7] = {tobj, pos, vel, q, eu, gyro, acc};
        out = PyObject_Vectorcall(self->estimate_cls, a7, 7, NULL);
    }
    Py_XDECREF(pos);
    Py_XDECREF(vel);
    Py_DECREF(eu);
done:
    Py_XDECREF(q);
    Py_XDECREF(imu);
    Py_XDECREF(acc);
    Py_XDECREF(gyro);
    Py_XDECREF(tobj);
    return out;
}

static PyMethodDef Filter_methods[] = {
    {"update", (PyCFunction)Filter_update, METH_O, "update(state) -> Estimate: Estimator.update's, in C"},
    {NULL, NULL, 0, NULL},
};

static PyMemberDef Filter_members[] = {
    {"last_gps", T_OBJECT, offsetof(Filter, last_gps), READONLY, "the latest GPS sample, None before the first"},
    {NULL, 0, 0, 0, NULL},
};

static PyTypeObject FilterType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "sitl._estimator.Filter",
    .tp_basicsize = sizeof(Filter),
    .tp_dealloc = (destructor)Filter_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Filter(gains, imu_raw, baro_alt, sensors, gps_due, home, ned_from_geodetic, estimate_cls): "
              "Estimator.update in C",
    .tp_methods = Filter_methods,
    .tp_members = Filter_members,
    .tp_init = (initproc)Filter_init,
    .tp_new = PyType_GenericNew,
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_estimator",
                                    "The built-ins' estimator update in C (see sitl/estimator.py).", -1, NULL};

PyMODINIT_FUNC PyInit__estimator(void)
{
    const CpsName names[] = {
        {&s_gps_due_s, "gps_due_s"}, {&s_fix_type, "fix_type"}, {&s_lat, "lat_deg"}, {&s_lon, "lon_deg"},
        {&s_alt, "alt_m"}, {&s_vel_ned, "vel_ned"}, {&s_time, "time_s"}, {&s_quat, "quat"},
        {&s_euler, "euler"}, {&s_pos_ned, "pos_ned"},
    };
    if (cps_intern(names, sizeof names / sizeof names[0]) < 0)
        return NULL;
    return cps_module_with_type(&module, "Filter", &FilterType);
}
