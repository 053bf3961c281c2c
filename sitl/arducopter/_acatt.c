/* The ArduCopter-like's 400 Hz attitude controller and motor output in C: sitl/arducopter/attitude.py
 * AttitudeControl.update (the Euler input shaping, the attitude error, the square-root angle
 * controllers and the feed-forward; upstream AC_AttitudeControl.cpp at ArduPilot 90700977), and
 * sitl/arducopter/motors.py Motors.output (ardupilot_mix, the clip and the thrust linearisation;
 * AP_MotorsMatrix.cpp, AP_MotorsMulticopter.cpp), with the same
 * operations in the same order, so the rate targets, the shaped attitude, the limit flags and the
 * motor commands are the Python ones bit for bit.
 *
 * attitude(sq, ae, ar, tc_p, acc_max, roll_t, pitch_t, yaw_d, yaw_rate_d, slew_yaw, quat, ang_p, dt)
 *   -> (rt_p, rt_q, rt_r)
 * sq: the six (limit, offset, weight) triples of the square-root controllers (AttitudeControl._sq); ae, ar:
 * the shaped Euler angles and rates (lists of 3 floats, written in place as the Python writes them).
 *
 * Why the values are the same: doubles with -ffp-contract=off, Python's left-to-right evaluation
 * written out, glibc's sqrt / atan2 / cos / sin as math's (built with -fno-builtin-cos / -sin),
 * Python's float % written out (the sign of the divisor). tests/test_flight_stacks.py compares both.
 */
#include "native.h"
#include <math.h>

static const double PI = 3.141592653589793, TAU = 6.283185307179586;   /* math.pi, 2.0 * math.pi */

/* x % y for Python floats (Objects/floatobject.c float_rem) */
static double pymod(double x, double y)
{
    double m = fmod(x, y);
    if (m != 0.0) {
        if ((y < 0.0) != (m < 0.0))
            m += y;
    } else {
        m = copysign(0.0, y);
    }
    return m;
}

/* the angle wrapped to [-pi, pi) as `if not -pi <= x < pi: x = (x + pi) % tau - pi` */
static double wrap(double x)
{
    if (!(-PI <= x && x < PI))
        x = pymod(x + PI, TAU) - PI;
    return x;
}

/* sitl/control/mathutil.py sqrt_controller for a positive gain and limit: (l, h, w) of sq, the linear gain k */
static double sqrt_ctl(double x, double l, double h, double w, double k, double dt)
{
    double d;
    if (x > l)
        d = sqrt(w * (x - h));
    else if (x < -l)
        d = -sqrt(w * (-x - h));
    else
        d = x * k;
    double m = (x > 0.0 ? x : -x) / dt;
    if (d > m)
        d = m;
    else if (d < -m)
        d = -m;
    return d;
}

/* Python's min(a, b, c, d) and max(a, b, c, d): the first kept unless a later one is strictly beyond it */
static inline double min4(double a, double b, double c, double d)
{
    double m = b < a ? b : a;
    if (c < m)
        m = c;
    return d < m ? d : m;
}

static inline double max4(double a, double b, double c, double d)
{
    double m = b > a ? b : a;
    if (c > m)
        m = c;
    return d > m ? d : m;
}

/* d limited to r +- dv */
static double slew(double d, double r, double dv)
{
    return d > r + dv ? r + dv : (d < r - dv ? r - dv : d);
}

static int store(PyObject *list, double a, double b, double c)
{
    double v[3] = {a, b, c};
    for (int i = 0; i < 3; i++) {
        PyObject *f = PyFloat_FromDouble(v[i]);
        if (f == NULL || PyList_SetItem(list, i, f) < 0)
            return -1;
    }
    return 0;
}

static PyObject *attitude(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 13) {
        PyErr_SetString(PyExc_TypeError, "attitude takes 13 arguments");
        return NULL;
    }
    PyObject *sq_t = args[0], *ae_l = args[1], *ar_l = args[2];
    if (!PyTuple_Check(sq_t) || PyTuple_GET_SIZE(sq_t) != 6 || !PyList_Check(ae_l) || PyList_GET_SIZE(ae_l) != 3
        || !PyList_Check(ar_l) || PyList_GET_SIZE(ar_l) != 3) {
        PyErr_SetString(PyExc_TypeError, "attitude: sq a 6-tuple of triples, ae and ar lists of 3 floats");
        return NULL;
    }
    double sq[6][3], ae[3], ar[3], acc[3], q[4], kp[3], tc_p, roll_t, pitch_t, yaw_d, yaw_rate_d, sl, dt;
    for (int i = 0; i < 6; i++) {
        if (cps_doubles(PyTuple_GET_ITEM(sq_t, i), 3, 1, sq[i]) < 0)
            return NULL;
    }
    if (cps_doubles(ae_l, 3, 1, ae) || cps_doubles(ar_l, 3, 1, ar) || cps_double(args[3], &tc_p)
        || cps_doubles(args[4], 3, 1, acc) || cps_double(args[5], &roll_t) || cps_double(args[6], &pitch_t)
        || cps_double(args[7], &yaw_d) || cps_double(args[8], &yaw_rate_d) || cps_double(args[9], &sl)
        || cps_doubles(args[10], 4, 1, q) || cps_doubles(args[11], 3, 1, kp) || cps_double(args[12], &dt))
        return NULL;
    double ae0 = ae[0], ae1 = ae[1], ae2 = ae[2], ar0 = ar[0], ar1 = ar[1], ar2 = ar[2], d, x;
    /* roll, pitch: shaped toward their targets */
    d = sqrt_ctl(roll_t - ae0, sq[0][0], sq[0][1], sq[0][2], tc_p, dt);
    d = slew(d, ar0, acc[0] * dt);
    ar0 = d;
    ae0 += d * dt;
    d = sqrt_ctl(pitch_t - ae1, sq[1][0], sq[1][1], sq[1][2], tc_p, dt);
    d = slew(d, ar1, acc[1] * dt);
    ar1 = d;
    ae1 += d * dt;
    /* yaw: slew limited by ATC_SLEW_YAW, with the turn-rate feed-forward */
    d = sqrt_ctl(wrap(yaw_d - ae2), sq[2][0], sq[2][1], sq[2][2], tc_p, dt);
    d += yaw_rate_d;
    d = d > sl ? sl : (d < -sl ? -sl : d);
    d = slew(d, ar2, acc[2] * dt);
    ar2 = d;
    x = wrap(ae2 + d * dt);
    ae2 = x;
    if (store(ae_l, ae0, ae1, ae2) < 0 || store(ar_l, ar0, ar1, ar2) < 0)
        return NULL;
    /* attitude error conj(q) * target (q_from_euler, q_mul) */
    double cr = cos(0.5 * ae0), sr = sin(0.5 * ae0), cp = cos(0.5 * ae1), sp = sin(0.5 * ae1);
    double cy = cos(0.5 * ae2), sy = sin(0.5 * ae2);
    double bw = cr * cp * cy + sr * sp * sy;
    double bx = sr * cp * cy - cr * sp * sy;
    double by = cr * sp * cy + sr * cp * sy;
    double bz = cr * cp * sy - sr * sp * cy;
    double aw = q[0], ax = -q[1], ay = -q[2], az = -q[3];
    double ew = aw * bw - ax * bx - ay * by - az * bz;
    double ex = aw * bx + ax * bw + ay * bz - az * by;
    double ey = aw * by - ax * bz + ay * bw + az * bx;
    double ez = aw * bz + ax * by - ay * bx + az * bw;
    if (ew < 0.0) {
        ew = -ew;
        ex = -ex;
        ey = -ey;
        ez = -ez;
    }
    double vn = sqrt(ex * ex + ey * ey + ez * ez);
    if (vn > 1e-9) {
        double ang = 2.0 * atan2(vn, ew) / vn;
        ex *= ang;
        ey *= ang;
        ez *= ang;
    } else {
        ex *= 2.0;
        ey *= 2.0;
        ez *= 2.0;
    }
    /* feed-forward: Euler rate target -> body rates at the target attitude */
    sr = sin(ae0);
    cr = cos(ae0);
    sp = sin(ae1);
    cp = cos(ae1);
    double ff_p = ar0 - sp * ar2;
    double ff_q = cr * ar1 + sr * cp * ar2;
    double ff_r = -sr * ar1 + cr * cp * ar2;
    double rt_p = sqrt_ctl(ex, sq[3][0], sq[3][1], sq[3][2], kp[0], dt) + ff_p;
    double rt_q = sqrt_ctl(ey, sq[4][0], sq[4][1], sq[4][2], kp[1], dt) + ff_q;
    double rt_r = sqrt_ctl(ez, sq[5][0], sq[5][1], sq[5][2], kp[2], dt) + ff_r;
    return Py_BuildValue("(ddd)", rt_p, rt_q, rt_r);
}

/* ardupilot_mix of sitl/arducopter/motors.py: out (4) and the limit flags (rp, yaw, throttle lower, upper) */
static void mix(double throttle, double roll, double pitch, double yaw, double tam, double yaw_headroom,
                double *out, int *lim)
{
    int lim_rp = 0, lim_yaw = 0, lim_lo = 0, lim_hi = 0;
    if (throttle <= 0.0) {
        throttle = 0.0;
        lim_lo = 1;
    }
    if (throttle >= 1.0) {
        throttle = 1.0;
        lim_hi = 1;
    }
    if (tam < throttle)
        tam = throttle;
    else if (tam > 1.0)
        tam = 1.0;
    double r = 0.5 * roll, p = 0.5 * pitch;
    double m0 = -r + p, m1 = r - p, m2 = r + p, m3 = -r - p;
    double rp_low = min4(m0, m1, m2, m3), rp_high = max4(m0, m1, m2, m3);
    if (rp_high - rp_low > 1.0 || tam < -rp_low)
        lim_rp = 1;
    double best = tam > 0.5 ? 0.5 : tam;
    double yaw_allowed = yaw_headroom;
    double room = best + rp_low;
    double r2 = 1.0 - (best + rp_high);
    if (r2 < room)
        room = r2;
    if (room > yaw_allowed)
        yaw_allowed = room;
    double y = 0.5 * yaw;
    if (y > yaw_allowed) {
        y = yaw_allowed;
        lim_yaw = 1;
    } else if (y < -yaw_allowed) {
        y = -yaw_allowed;
        lim_yaw = 1;
    }
    m0 += y;
    m1 += y;
    m2 -= y;
    m3 -= y;
    double lo = min4(m0, m1, m2, m3), hi = max4(m0, m1, m2, m3);
    double scale = 1.0;
    if (hi - lo > 1.0)
        scale = 1.0 / (hi - lo);
    if (tam + lo < 0.0) {
        double s2 = -tam / lo;
        if (s2 < scale)
            scale = s2;
    }
    hi *= scale;
    lo *= scale;
    best = -lo;
    double adj = throttle - best;
    if (scale < 1.0) {
        lim_rp = lim_yaw = 1;
        if (adj > 0.0)
            lim_hi = 1;
        adj = 0.0;
    } else if (adj < 0.0) {
        adj = 0.0;
    } else if (adj > 1.0 - (best + hi)) {
        adj = 1.0 - (best + hi);
        lim_hi = 1;
    }
    double base = best + adj;
    out[0] = base + scale * m0;
    out[1] = base + scale * m1;
    out[2] = base + scale * m2;
    out[3] = base + scale * m3;
    lim[0] = lim_rp, lim[1] = lim_yaw, lim[2] = lim_lo, lim[3] = lim_hi;
}

/* motors(thr, roll, pitch, yaw, tam, headroom, out, expo_k, spin_min, spin_max) -> (limits, motors):
 * the tail of Motors.output: ardupilot_mix into out (a list of 4, written in
 * place), then the clip to 0..1 and the thrust linearisation (expo_k: (a, b, c, k) or None) */
static PyObject *motors(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 10 || !PyList_Check(args[6]) || PyList_GET_SIZE(args[6]) != 4) {
        PyErr_SetString(PyExc_TypeError, "motors(thr, roll, pitch, yaw, tam, headroom, out, expo_k, spin_min, "
                                         "spin_max), out a list of 4");
        return NULL;
    }
    double v[6], spin_min, spin_max, ek[4];
    for (int i = 0; i < 6; i++) {
        if (cps_double(args[i], &v[i]) < 0)
            return NULL;
    }
    if (cps_double(args[8], &spin_min) < 0 || cps_double(args[9], &spin_max) < 0)
        return NULL;
    int expo = args[7] != Py_None;
    if (expo && cps_doubles(args[7], 4, 1, ek) < 0)
        return NULL;
    double out[4], t[4], m[4];
    int lim[4];
    mix(v[0], v[1], v[2], v[3], v[4], v[5], out, lim);
    for (int i = 0; i < 4; i++) {
        PyObject *f = PyFloat_FromDouble(out[i]);
        if (f == NULL || PyList_SetItem(args[6], i, f) < 0)
            return NULL;
        t[i] = out[i] < 0.0 ? 0.0 : (out[i] > 1.0 ? 1.0 : out[i]);
    }
    if (expo) {
        for (int i = 0; i < 4; i++)
            m[i] = spin_min + (ek[0] + sqrt(ek[1] + ek[2] * t[i])) * ek[3];
    } else {
        double span = spin_max - spin_min;
        for (int i = 0; i < 4; i++)
            m[i] = spin_min + span * t[i];
    }
    return Py_BuildValue("((NNNN)(dddd))", PyBool_FromLong(lim[0]), PyBool_FromLong(lim[1]), PyBool_FromLong(lim[2]),
                         PyBool_FromLong(lim[3]), m[0], m[1], m[2], m[3]);
}

static PyMethodDef methods[] = {
    {"motors", (PyCFunction)(void (*)(void))motors, METH_FASTCALL,
     "motors(thr, roll, pitch, yaw, tam, headroom, out, expo_k, spin_min, spin_max) -> (limits, motors): "
     "ardupilot_mix and the thrust linearisation of sitl/arducopter/motors.py Motors.output, in C"},
    {"attitude", (PyCFunction)(void (*)(void))attitude, METH_FASTCALL,
     "attitude(sq, ae, ar, tc_p, acc_max, roll_t, pitch_t, yaw_d, yaw_rate_d, slew_yaw, quat, ang_p, dt) -> "
     "(rt_p, rt_q, rt_r): sitl/arducopter/attitude.py AttitudeControl.update, in C"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_acatt",
                                    "The ArduCopter-like attitude controller and motor output in C (see sitl/arducopter/).", -1,
                                    methods};

PyMODINIT_FUNC PyInit__acatt(void)
{
    return PyModule_Create(&module);
}
