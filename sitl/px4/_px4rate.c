/* The PX4-like's inner loops in C: sitl/px4/mc_rate_control.py RateControl.update (400 Hz; upstream
 * src/lib/rate_control/rate_control.cpp at PX4 02e73e3b) with sitl/px4/control_allocator.py
 * Px4Allocator.allocate (ControlAllocationSequentialDesaturation.cpp), as sitl/px4/stack.py
 * Px4Stack._rate_and_allocate calls them past its spool-up test, and sitl/px4/mc_att_control.py
 * AttitudeControl.update (200 Hz; AttitudeControl.cpp),
 * with the same operations in the same order, so the motor commands, integrators, saturation flags
 * and rate setpoints are the Python ones bit for bit.
 *
 * rate_and_allocate(rate_sp, gyro_f, ang_acc, rk, rp, rd, rff, rate_int, ri, rlim, integrate, dt,
 *                   thrust, mr, mp, my, mt, sat_pos, sat_neg, out) -> (rate_int, motors)
 * 3 floats each for the controller, 4 for the allocation matrix columns; sat_pos, sat_neg
 * (3 bools) and out (4 floats) are the allocator's lists, written in place as allocate writes them.
 * rate_int is returned as given when `integrate` is false (the Python keeps the same tuple).
 *
 * attitude(q, q_sp, yaw_w, att_p, yawspeed_sp, rate_max) -> rate_sp (the 3 clamped body-rate setpoints).
 *
 * Why the values are the same: doubles with -ffp-contract=off, Python's left-to-right evaluation
 * written out (x * 0.0 terms kept: they are not 0 for inf and NaN), comparisons as Python's (false
 * with NaN), the same branch structure, glibc's cos / sin / acos / asin / sqrt as math's.
 * tests/test_flight_stacks.py runs both on flown and on saturating inputs and compares the bits.
 */
#include "native.h"
#include <math.h>

/* control_allocator.py Px4Allocator._gain */
static double gain(const double *v, const double *sp, double lo, double hi)
{
    double kmin = 0.0, kmax = 0.0;
    for (int i = 0; i < 4; i++) {
        double d = v[i];
        if (-1e-7 < d && d < 1e-7)
            continue;
        double s = sp[i], k;
        if (s < lo) {
            k = (lo - s) / d;
            if (k < kmin)
                kmin = k;
            if (k > kmax)
                kmax = k;
        }
        if (s > hi) {
            k = (hi - s) / d;
            if (k < kmin)
                kmin = k;
            if (k > kmax)
                kmax = k;
        }
    }
    return kmin + kmax;
}

/* Px4Allocator._desat */
static void desat(double *sp, const double *v, double lo, double hi, int reduce_only)
{
    double g = gain(v, sp, lo, hi);
    if (reduce_only && g > 0.0)
        return;
    for (int i = 0; i < 4; i++)
        sp[i] += g * v[i];
    g = 0.5 * gain(v, sp, lo, hi);
    if (reduce_only && g > 0.0)
        return;
    for (int i = 0; i < 4; i++)
        sp[i] += g * v[i];
}

static int in01(double x)
{
    return 0.0 <= x && x <= 1.0;
}

static double clip1(double t)
{
    return t < -1.0 ? -1.0 : (t > 1.0 ? 1.0 : t);
}

/* Px4Allocator.allocate: out (4 doubles) and the saturation flags (3 + 3 ints) */
static void allocate(double roll, double pitch, double yaw, double thrust, const double *mr, const double *mp,
                     const double *my, const double *mt, double *out, int *sat_pos, int *sat_neg)
{
    double s[4];
    for (int i = 0; i < 4; i++)
        s[i] = mr[i] * roll + mp[i] * pitch + mt[i] * thrust;
    if (in01(s[0]) && in01(s[1]) && in01(s[2]) && in01(s[3])) {
        double y[4];
        for (int i = 0; i < 4; i++)
            y[i] = s[i] + my[i] * yaw;
        if (in01(y[0]) && in01(y[1]) && in01(y[2]) && in01(y[3])) {
            for (int i = 0; i < 4; i++)
                out[i] = y[i];
            for (int a = 0; a < 3; a++)
                sat_pos[a] = sat_neg[a] = 0;
            return;
        }
    }
    double sp[4] = {s[0], s[1], s[2], s[3]};
    desat(sp, mt, 0.0, 1.0, 1);
    desat(sp, mr, 0.0, 1.0, 0);
    desat(sp, mp, 0.0, 1.0, 0);
    for (int i = 0; i < 4; i++)
        sp[i] += my[i] * yaw;
    desat(sp, my, 0.0, 1.15, 0);
    desat(sp, mt, 0.0, 1.0, 1);
    for (int a = 0; a < 3; a++)
        sat_pos[a] = sat_neg[a] = 0;
    const double *cols[3] = {mr, mp, my};
    for (int i = 0; i < 4; i++) {
        double v = sp[i];
        if (v > 1.0)
            v = 1.0;
        else if (v < 0.0)
            v = 0.0;
        else {
            out[i] = v;
            continue;
        }
        out[i] = v;
        int hi = sp[i] >= 1.0;
        for (int a = 0; a < 3; a++) {
            double c = cols[a][i];
            if (c > 1e-6) {
                if (hi)
                    sat_pos[a] = 1;
                else
                    sat_neg[a] = 1;
            } else if (c < -1e-6) {
                if (hi)
                    sat_neg[a] = 1;
                else
                    sat_pos[a] = 1;
            }
        }
    }
}

/* mc_rate_control.py integrate_axis: one axis of the integrator update */
static double integrate_axis(double i_, double e, double ri, double lim, int sat_p, int sat_n, double dt)
{
    if (sat_p && e > 0.0)
        e = 0.0;
    if (sat_n && e < 0.0)
        e = 0.0;
    double f = e / 6.981317;
    f = 1.0 - f * f;
    if (f < 0.0)
        f = 0.0;
    double v = i_ + f * ri * e * dt;
    return v > lim ? lim : (v < -lim ? -lim : v);
}

static int read_flags(PyObject *l, int *out, const char *what)
{
    if (!PyList_Check(l) || PyList_GET_SIZE(l) != 3) {
        PyErr_Format(PyExc_TypeError, "rate_and_allocate: %s must be a list of 3 bools", what);
        return -1;
    }
    for (int a = 0; a < 3; a++) {
        int b = PyObject_IsTrue(PyList_GET_ITEM(l, a));
        if (b < 0)
            return -1;
        out[a] = b;
    }
    return 0;
}

static int write_flags(PyObject *l, const int *f)
{
    for (int a = 0; a < 3; a++) {
        PyObject *b = f[a] ? Py_True : Py_False;
        Py_INCREF(b);
        if (PyList_SetItem(l, a, b) < 0)
            return -1;
    }
    return 0;
}

static PyObject *rate_and_allocate(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 20) {
        PyErr_SetString(PyExc_TypeError, "rate_and_allocate takes 20 arguments");
        return NULL;
    }
    double sp[3], gf[3], aa[3], rk[3], rp[3], rd[3], rff[3], ri_[3], ri[3], lim[3], mr[4], mp[4], my[4], mt[4];
    if (cps_doubles(args[0], 3, 1, sp) || cps_doubles(args[1], 3, 1, gf) || cps_doubles(args[2], 3, 1, aa)
        || cps_doubles(args[3], 3, 1, rk) || cps_doubles(args[4], 3, 1, rp) || cps_doubles(args[5], 3, 1, rd)
        || cps_doubles(args[6], 3, 1, rff) || cps_doubles(args[7], 3, 1, ri_) || cps_doubles(args[8], 3, 1, ri)
        || cps_doubles(args[9], 3, 1, lim) || cps_doubles(args[13], 4, 1, mr) || cps_doubles(args[14], 4, 1, mp)
        || cps_doubles(args[15], 4, 1, my) || cps_doubles(args[16], 4, 1, mt))
        return NULL;
    int integrate = PyObject_IsTrue(args[10]);
    if (integrate < 0)
        return NULL;
    double dt, thrust;
    if (cps_double(args[11], &dt) < 0 || cps_double(args[12], &thrust) < 0)
        return NULL;
    PyObject *sat_pos_l = args[17], *sat_neg_l = args[18], *out_l = args[19];
    int sat_p[3], sat_n[3];
    if (read_flags(sat_pos_l, sat_p, "sat_pos") || read_flags(sat_neg_l, sat_n, "sat_neg"))
        return NULL;
    if (!PyList_Check(out_l) || PyList_GET_SIZE(out_l) != 4) {
        PyErr_SetString(PyExc_TypeError, "rate_and_allocate: out must be a list of 4 floats");
        return NULL;
    }
    double e[3], t[3];
    for (int a = 0; a < 3; a++)
        e[a] = sp[a] - gf[a];
    for (int a = 0; a < 3; a++)
        t[a] = rk[a] * (rp[a] * e[a] + ri_[a] - rd[a] * aa[a]) + rff[a] * sp[a];
    PyObject *rate_int;
    if (integrate) {
        double in[3] = {ri_[0], ri_[1], ri_[2]};
        for (int a = 0; a < 3; a++) {
            if (ri[a] != 0.0)
                in[a] = integrate_axis(in[a], e[a], ri[a], lim[a], sat_p[a], sat_n[a], dt);
        }
        rate_int = Py_BuildValue("(ddd)", in[0], in[1], in[2]);
        if (rate_int == NULL)
            return NULL;
    } else {
        rate_int = args[7];
        Py_INCREF(rate_int);
    }
    double out[4];
    for (int i = 0; i < 4; i++) {
        if (cps_double(PyList_GET_ITEM(out_l, i), &out[i]) < 0) {
            Py_DECREF(rate_int);
            return NULL;
        }
    }
    allocate(clip1(t[0]), clip1(t[1]), clip1(t[2]), thrust, mr, mp, my, mt, out, sat_p, sat_n);
    for (int i = 0; i < 4; i++) {
        PyObject *f = PyFloat_FromDouble(out[i]);
        if (f == NULL || PyList_SetItem(out_l, i, f) < 0) {
            Py_DECREF(rate_int);
            return NULL;
        }
    }
    if (write_flags(sat_pos_l, sat_p) < 0 || write_flags(sat_neg_l, sat_n) < 0) {
        Py_DECREF(rate_int);
        return NULL;
    }
    PyObject *motors = PyList_AsTuple(out_l);
    if (motors == NULL) {
        Py_DECREF(rate_int);
        return NULL;
    }
    PyObject *r = PyTuple_Pack(2, rate_int, motors);
    Py_DECREF(rate_int);
    Py_DECREF(motors);
    return r;
}

/* q_from_two_vectors of sitl/control/mathutil.py */
static void q_from_two(double ax, double ay, double az, double bx, double by, double bz, double *q)
{
    double cx = ay * bz - az * by, cy = az * bx - ax * bz, cz = ax * by - ay * bx;
    double d = ax * bx + ay * by + az * bz;
    if (d < -0.99999) {
        double ox, oy, oz;
        if (fabs(ax) < 0.9)
            ox = 0.0, oy = az, oz = -ay;
        else
            ox = -az, oy = 0.0, oz = ax;
        double n = sqrt(ox * ox + oy * oy + oz * oz);
        q[0] = 0.0, q[1] = ox / n, q[2] = oy / n, q[3] = oz / n;
        return;
    }
    double w = 1.0 + d;
    double n = sqrt(w * w + cx * cx + cy * cy + cz * cz);
    q[0] = w / n, q[1] = cx / n, q[2] = cy / n, q[3] = cz / n;
}

static double clampm(double r, double m)
{
    return r < -m ? -m : (r > m ? m : r);
}

/* attitude(q, q_sp, yaw_w, att_p, yawspeed_sp, rate_max) -> rate_sp: mc_att_control.py AttitudeControl.update */
static PyObject *attitude(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 6) {
        PyErr_SetString(PyExc_TypeError, "attitude(q, q_sp, yaw_w, att_p, yawspeed_sp, rate_max)");
        return NULL;
    }
    double q[4], qd[4], kp[3], rm[3];
    if (cps_doubles(args[0], 4, 1, q) || cps_doubles(args[1], 4, 1, qd) || cps_doubles(args[3], 3, 1, kp)
        || cps_doubles(args[5], 3, 1, rm))
        return NULL;
    double yw, ys;
    if (cps_double(args[2], &yw) < 0 || cps_double(args[4], &ys) < 0)
        return NULL;
    double qw = q[0], qx = q[1], qy = q[2], qz = q[3], dw = qd[0], dx = qd[1], dy = qd[2], dz = qd[3];
    double qr[4], red[4];
    q_from_two(2.0 * (qw * qy + qx * qz), 2.0 * (qy * qz - qw * qx), qw * qw - qx * qx - qy * qy + qz * qz,
               2.0 * (dw * dy + dx * dz), 2.0 * (dy * dz - dw * dx), dw * dw - dx * dx - dy * dy + dz * dz, qr);
    if (fabs(qr[1]) > 1.0 - 1e-5 || fabs(qr[2]) > 1.0 - 1e-5) {
        for (int i = 0; i < 4; i++)
            red[i] = qd[i];
    } else {                                  /* q_mul(qr, q) */
        red[0] = qr[0] * qw - qr[1] * qx - qr[2] * qy - qr[3] * qz;
        red[1] = qr[0] * qx + qr[1] * qw + qr[2] * qz - qr[3] * qy;
        red[2] = qr[0] * qy - qr[1] * qz + qr[2] * qw + qr[3] * qx;
        red[3] = qr[0] * qz + qr[1] * qy - qr[2] * qx + qr[3] * qw;
    }
    double rw = red[0], rx = red[1], ry = red[2], rz = red[3];
    double aw = rw, ax = -rx, ay = -ry, az = -rz;
    double w0 = aw * dw - ax * dx - ay * dy - az * dz;
    double w3 = aw * dz + ax * dy - ay * dx + az * dw;
    if (w0 < 0.0) {
        w0 = -w0;
        w3 = -w3;
    }
    w0 = w0 < -1.0 ? -1.0 : (w0 > 1.0 ? 1.0 : w0);
    w3 = w3 < -1.0 ? -1.0 : (w3 > 1.0 ? 1.0 : w3);
    double bw = cos(yw * acos(w0));
    double bz = sin(yw * asin(w3));
    double sw = rw * bw - rx * 0.0 - ry * 0.0 - rz * bz;
    double sx = rw * 0.0 + rx * bw + ry * bz - rz * 0.0;
    double sy = rw * 0.0 - rx * bz + ry * bw + rz * 0.0;
    double sz = rw * bz + rx * 0.0 - ry * 0.0 + rz * bw;
    aw = qw, ax = -qx, ay = -qy, az = -qz;
    double e0 = aw * sw - ax * sx - ay * sy - az * sz;
    double e1 = aw * sx + ax * sw + ay * sz - az * sy;
    double e2 = aw * sy - ax * sz + ay * sw + az * sx;
    double e3 = aw * sz + ax * sy - ay * sx + az * sw;
    if (e0 < 0.0) {
        e1 = -e1;
        e2 = -e2;
        e3 = -e3;
    }
    double r0 = 2.0 * e1 * kp[0], r1 = 2.0 * e2 * kp[1], r2 = 2.0 * e3 * kp[2];
    if (ys != 0.0) {                          /* `if ys:` (NaN is true) */
        r0 += 2.0 * (qw * -qy + -qx * -qz) * ys;
        r1 += 2.0 * (-qy * -qz - qw * -qx) * ys;
        r2 += (qw * qw - -qx * -qx - -qy * -qy + -qz * -qz) * ys;
    }
    return Py_BuildValue("(ddd)", clampm(r0, rm[0]), clampm(r1, rm[1]), clampm(r2, rm[2]));
}

static PyMethodDef methods[] = {
    {"attitude", (PyCFunction)(void (*)(void))attitude, METH_FASTCALL,
     "attitude(q, q_sp, yaw_w, att_p, yawspeed_sp, rate_max) -> rate_sp: sitl/px4/mc_att_control.py in C"},
    {"rate_and_allocate", (PyCFunction)(void (*)(void))rate_and_allocate, METH_FASTCALL,
     "rate_and_allocate(rate_sp, gyro_f, ang_acc, rk, rp, rd, rff, rate_int, ri, rlim, integrate, dt, thrust, "
     "mr, mp, my, mt, sat_pos, sat_neg, out) -> (rate_int, motors): sitl/px4/mc_rate_control.py and control_allocator.py in C"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_px4rate",
                                    "The PX4-like rate controller and allocation in C (see sitl/px4/).", -1,
                                    methods};

PyMODINIT_FUNC PyInit__px4rate(void)
{
    return PyModule_Create(&module);
}
