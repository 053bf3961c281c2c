/* The float32 reply line of the ardupilot-json link, written in C: the same bytes as
 * aircraft/links/ardupilot_json.py ReplyEncoder._float32 for every state it accepts.
 *
 * reply(state, battery_v, battery_a, suffix) -> bytes, or None when any of the 18 numbers read as
 * float32 is not float32-safe (a rounding tie, a float32 subnormal, beyond float32, not finite) or
 * the timestamp or position is not finite: the Python encoder then writes that message as before.
 *
 * Why the bytes are the same: the 17-digit numbers go through PyOS_double_to_string with the format
 * Python's own '%.17g' uses (formatfloat in Objects/unicodeobject.c: flags 0); the nine-digit ones
 * (float32 values) are written by fmt9, exact integer arithmetic giving the correctly rounded
 * digits, ties to even, as dtoa does, and %g's layout (checked against PyOS_double_to_string for
 * every float32 value; outside 1e-23 .. 1e22 it hands over to PyOS_double_to_string); the float32
 * rounding is the C cast that struct's '<f' (PyFloat_Pack4) does, and the safety test is
 * float32_safe's: zero, or 2^-126 <= |x| with the 29 bits below float32 precision not the tie.
 * tests/test_bridges.py compares both encoders on flown, random and edge-case states, and fmt9
 * with '%.9g' on random and edge-case float32 values.
 */
#define PY_SSIZE_T_CLEAN
#include "native.h"
#include <math.h>
#include <stdint.h>
#include <string.h>

static PyObject *k_time, *k_gyro, *k_accel, *k_pos, *k_quat, *k_vel, *k_wind, *k_ground;

/* The n floats of the tuple attribute `name` of `state` into out: 0; 1 if it is anything else (the
 * Python encoder then takes the message); -1 with an exception set if the attribute is missing. */
static int tuple_of(PyObject *state, PyObject *name, Py_ssize_t n, double *out)
{
    PyObject *t = PyObject_GetAttr(state, name);
    if (t == NULL)
        return -1;
    if (!PyTuple_Check(t) || PyTuple_GET_SIZE(t) != n) {
        Py_DECREF(t);
        return 1;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *x = PyTuple_GET_ITEM(t, i);
        if (!PyFloat_CheckExact(x)) {         /* ints and subclasses: leave them to the Python encoder */
            Py_DECREF(t);
            return 1;
        }
        out[i] = PyFloat_AS_DOUBLE(x);
    }
    Py_DECREF(t);
    return 0;
}

/* float32_safe(x) and x's float32 value (as the double struct's '<f' round trip gives). */
static int f32_safe(double x, double *rounded)
{
    if (!isfinite(x))
        return 0;
    float y = (float)x;
    if (isinf(y))                             /* struct: OverflowError, the Python encoder falls back */
        return 0;
    if (x != 0.0) {
        uint64_t bits;
        memcpy(&bits, &x, sizeof bits);
        if (fabs(x) < 0x1p-126 || (bits & ((UINT64_C(1) << 29) - 1)) == (UINT64_C(1) << 28))
            return 0;
    }
    *rounded = (double)y;
    return 1;
}

typedef struct {
    char *buf;
    size_t len, cap;
} Out;

static int put(Out *o, const char *s, size_t n)
{
    if (o->len + n > o->cap) {
        size_t cap = (o->cap + n) * 2;
        char *b = PyMem_Realloc(o->buf, cap);
        if (b == NULL) {
            PyErr_NoMemory();
            return -1;
        }
        o->buf = b;
        o->cap = cap;
    }
    memcpy(o->buf + o->len, s, n);
    o->len += n;
    return 0;
}

#define PUT(o, lit) put((o), (lit), sizeof(lit) - 1)

typedef unsigned __int128 u128;

/* 10^0 .. 10^31 */
static u128 pow10_u128(int k)
{
    u128 p = 1;
    while (k-- > 0)
        p *= 10;
    return p;
}

static u128 POW10[32];

/* The nine significant digits of |x| rounded half to even, for x a nonzero float32 value (as a
 * double) with 1e-23 < |x| < 1e22: N (10^8 <= N < 10^9) with |x| = N x 10^(d - 8), exactly rounded.
 * 0 on success; 1 outside that range (the caller then asks PyOS_double_to_string). Exact: x is
 * m 2^e with m < 2^24, and m 10^k (k <= 31) or m 2^e (e <= 73) fits in 128 bits. */
static int digits9(double x, uint32_t *n_out, int *d_out)
{
    int ex;
    double fr = frexp(fabs(x), &ex);            /* |x| = fr 2^ex, 0.5 <= fr < 1 */
    uint64_t m = (uint64_t)ldexp(fr, 24);      /* exact: x is a float32 value, 24 bits */
    int e = ex - 24;
    if (ldexp((double)m, e) != fabs(x))
        return 1;                               /* not a float32 value: not ours */
    int d = (int)floor(log10(fabs(x)));         /* may be off by one: corrected below */
    for (int tries = 0; tries < 3; tries++) {
        int k = 8 - d;
        u128 q, rem, half;
        if (k >= 0) {
            if (k > 31)
                return 1;
            u128 a = (u128)m * POW10[k];
            if (e >= 0) {
                if (e > 20)
                    return 1;
                q = a << e;
                rem = 0;
                half = 1;
            } else {
                int sh = -e;
                if (sh >= 127)
                    return 1;
                q = a >> sh;
                rem = a - (q << sh);
                half = (u128)1 << (sh - 1);
            }
        } else {
            if (-k > 31 || e < 0 || e > 73)
                return 1;
            u128 a = (u128)m << e, den = POW10[-k];
            q = a / den;
            rem = a - q * den;
            half = den / 2;                     /* den is even (-k >= 1): the exact half */
        }
        if (q >= 1000000000u) {                 /* |x| >= 10^(d+1): d was one too small */
            d++;
            continue;
        }
        if (q < 100000000u) {                   /* |x| < 10^d: one too big */
            d--;
            continue;
        }
        if (rem > half || (rem == half && rem != 0 && (q & 1)))
            q++;
        if (q == 1000000000u) {                 /* rounded up to the next power of ten */
            q = 100000000u;
            d++;
        }
        *n_out = (uint32_t)q;
        *d_out = d;
        return 0;
    }
    return 1;
}

/* '%.9g' % x, Python's text (PyOS_double_to_string(x, 'g', 9, 0)), for a zero or float32 x within
 * digits9's range, into buf (at least 24 bytes): its length; 0 where PyOS_double_to_string must write it. */
static int fmt9(double x, char *buf)
{
    char *p = buf;
    if (x == 0.0) {
        if (signbit(x))
            *p++ = '-';
        *p++ = '0';
        return (int)(p - buf);
    }
    uint32_t n;
    int d;
    if (!isfinite(x) || digits9(x, &n, &d))
        return 0;
    char dig[9];
    for (int i = 8; i >= 0; i--) {
        dig[i] = (char)('0' + n % 10);
        n /= 10;
    }
    int nd = 9;
    while (nd > 1 && dig[nd - 1] == '0')        /* %g drops trailing zeros */
        nd--;
    if (x < 0.0)
        *p++ = '-';
    if (d >= -4 && d < 9) {                     /* fixed notation */
        if (d < 0) {
            *p++ = '0';
            *p++ = '.';
            for (int i = 0; i < -d - 1; i++)
                *p++ = '0';
            memcpy(p, dig, (size_t)nd);
            p += nd;
        } else {
            int whole = d + 1;
            memcpy(p, dig, (size_t)(whole < nd ? whole : nd));
            p += whole < nd ? whole : nd;
            for (int i = nd; i < whole; i++)
                *p++ = '0';
            if (nd > whole) {
                *p++ = '.';
                memcpy(p, dig + whole, (size_t)(nd - whole));
                p += nd - whole;
            }
        }
    } else {                                    /* d.ddddddddde+XX, at least two exponent digits */
        *p++ = dig[0];
        if (nd > 1) {
            *p++ = '.';
            memcpy(p, dig + 1, (size_t)(nd - 1));
            p += nd - 1;
        }
        *p++ = 'e';
        int a = d;
        *p++ = a < 0 ? '-' : '+';
        if (a < 0)
            a = -a;
        if (a >= 100)
            *p++ = (char)('0' + a / 100);
        *p++ = (char)('0' + a / 10 % 10);
        *p++ = (char)('0' + a % 10);
    }
    return (int)(p - buf);
}

static int num(Out *o, double x, int precision)
{
    if (precision == 9) {
        char b[32];
        int n = fmt9(x, b);
        if (n > 0)
            return put(o, b, (size_t)n);
    }
    char *s = PyOS_double_to_string(x, 'g', precision, 0, NULL);
    if (s == NULL)
        return -1;
    int r = put(o, s, strlen(s));
    PyMem_Free(s);
    return r;
}

static int nums(Out *o, const double *x, int n, int precision)
{
    for (int i = 0; i < n; i++) {
        if ((i && PUT(o, ",") < 0) || num(o, x[i], precision) < 0)
            return -1;
    }
    return 0;
}

static PyObject *reply(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "reply(state, battery_v, battery_a, suffix)");
        return NULL;
    }
    PyObject *state = args[0];
    double g[3], a[3], p[3], q[4], v[3], w[3], f[18], r[18];
    int rc;
    if ((rc = tuple_of(state, k_gyro, 3, g)) || (rc = tuple_of(state, k_accel, 3, a))
        || (rc = tuple_of(state, k_pos, 3, p)) || (rc = tuple_of(state, k_quat, 4, q))
        || (rc = tuple_of(state, k_vel, 3, v)) || (rc = tuple_of(state, k_wind, 3, w))) {
        if (rc < 0)
            return NULL;
        Py_RETURN_NONE;
    }
    if (!PyFloat_CheckExact(args[1]) || !PyFloat_CheckExact(args[2]) || !PyBytes_Check(args[3]))
        Py_RETURN_NONE;
    PyObject *tobj = PyObject_GetAttr(state, k_time);
    if (tobj == NULL)
        return NULL;
    if (!PyFloat_CheckExact(tobj)) {
        Py_DECREF(tobj);
        Py_RETURN_NONE;
    }
    double t = PyFloat_AS_DOUBLE(tobj);
    Py_DECREF(tobj);
    PyObject *gobj = PyObject_GetAttr(state, k_ground);
    if (gobj == NULL)
        return NULL;
    int ground = PyObject_IsTrue(gobj);
    Py_DECREF(gobj);
    if (ground < 0)
        return NULL;

    memcpy(f, g, sizeof g);
    memcpy(f + 3, a, sizeof a);
    memcpy(f + 6, q, sizeof q);
    memcpy(f + 10, v, sizeof v);
    memcpy(f + 13, w, sizeof w);
    f[16] = PyFloat_AS_DOUBLE(args[1]);
    f[17] = PyFloat_AS_DOUBLE(args[2]);
    for (int i = 0; i < 18; i++) {
        if (!f32_safe(f[i], &r[i]))
            Py_RETURN_NONE;
    }
    if (!isfinite(t) || !isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2]))
        Py_RETURN_NONE;

    char stack[640];
    Out o = {stack, 0, sizeof stack};
    int bad = PUT(&o, "\n{\"timestamp\":") < 0 || num(&o, t, 17) < 0
        || PUT(&o, ",\"imu\":{\"gyro\":[") < 0 || nums(&o, r, 3, 9) < 0
        || PUT(&o, "],\"accel_body\":[") < 0 || nums(&o, r + 3, 3, 9) < 0
        || PUT(&o, "]},\"position\":[") < 0 || nums(&o, p, 3, 17) < 0
        || PUT(&o, "],\"quaternion\":[") < 0 || nums(&o, r + 6, 4, 9) < 0
        || PUT(&o, "],\"velocity\":[") < 0 || nums(&o, r + 10, 3, 9) < 0
        || PUT(&o, "],\"velocity_wind\":[") < 0 || nums(&o, r + 13, 3, 9) < 0
        || PUT(&o, "],\"battery\":{\"voltage\":") < 0 || num(&o, r[16], 9) < 0
        || PUT(&o, ",\"current\":") < 0 || num(&o, r[17], 9) < 0
        || PUT(&o, "},\"on_ground\":") < 0 || (ground ? PUT(&o, "1") : PUT(&o, "0")) < 0
        || put(&o, PyBytes_AS_STRING(args[3]), (size_t)PyBytes_GET_SIZE(args[3])) < 0
        || PUT(&o, "}\n") < 0;
    PyObject *out = bad ? NULL : PyBytes_FromStringAndSize(o.buf, (Py_ssize_t)o.len);
    if (o.buf != stack)
        PyMem_Free(o.buf);
    return out;
}

/* servo(channels, pwm_min, span, data) -> (frame_rate, frame_count, motors) | None: decode_servo and
 * motors_from_pwm of ardupilot_json.py / links/__init__.py in one pass, the same numbers: a servo
 * packet (magic 18458 with 16 channels in 40 bytes, or 29569 with 32 in 72), little-endian; motor i
 * from pwm[channels[i]]: 0.0 for pwm 0 (unused), else (pwm - pwm_min) / span clipped to 0..1. */
static PyObject *servo(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 4 || !PyTuple_Check(args[0]) || PyTuple_GET_SIZE(args[0]) != 4 || !PyFloat_Check(args[2])
        || !PyBytes_Check(args[3])) {
        PyErr_SetString(PyExc_TypeError, "servo(channels: 4-tuple, pwm_min: int, span: float, data: bytes)");
        return NULL;
    }
    const unsigned char *b = (const unsigned char *)PyBytes_AS_STRING(args[3]);
    Py_ssize_t len = PyBytes_GET_SIZE(args[3]);
    unsigned magic = len >= 2 ? (unsigned)b[0] | (unsigned)b[1] << 8 : 0;
    int channels;
    if (len == 40 && magic == 18458)
        channels = 16;
    else if (len == 72 && magic == 29569)
        channels = 32;
    else
        Py_RETURN_NONE;
    long pwm_min = PyLong_AsLong(args[1]);
    if (pwm_min == -1 && PyErr_Occurred())
        return NULL;
    double span = PyFloat_AS_DOUBLE(args[2]);
    double m[4];
    for (int i = 0; i < 4; i++) {
        long ch = PyLong_AsLong(PyTuple_GET_ITEM(args[0], i));
        if (ch == -1 && PyErr_Occurred())
            return NULL;
        long p = (ch >= 0 && ch < channels) ? (long)b[8 + 2 * ch] | (long)b[9 + 2 * ch] << 8 : 0;
        if (p <= 0) {
            m[i] = 0.0;
            continue;
        }
        double x = (double)(p - pwm_min) / span;
        m[i] = x > 0.0 ? (x < 1.0 ? x : 1.0) : 0.0;
    }
    unsigned rate = (unsigned)b[2] | (unsigned)b[3] << 8;
    unsigned long count = (unsigned long)b[4] | (unsigned long)b[5] << 8 | (unsigned long)b[6] << 16
        | (unsigned long)b[7] << 24;
    return Py_BuildValue("(Ik(dddd))", rate, count, m[0], m[1], m[2], m[3]);
}

/* format9(x) -> bytes | None: fmt9's text, for the tests to hold against '%.9g' % x. */
static PyObject *format9(PyObject *self, PyObject *x)
{
    double v;
    if (cps_double(x, &v) < 0)
        return NULL;
    char b[32];
    int n = fmt9(v, b);
    if (n == 0)
        Py_RETURN_NONE;
    return PyBytes_FromStringAndSize(b, n);
}

static PyMethodDef methods[] = {
    {"servo", (PyCFunction)(void (*)(void))servo, METH_FASTCALL,
     "servo(channels, pwm_min, span, data) -> (frame_rate, frame_count, motors) | None: a servo packet's "
     "header and motor commands (decode_servo and motors_from_pwm in one pass)"},
    {"format9", format9, METH_O,
     "format9(x) -> bytes | None: '%.9g' % x for a zero or float32 x in (1e-23, 1e22), written without "
     "PyOS_double_to_string; None outside (the reply then asks PyOS_double_to_string)"},
    {"reply", (PyCFunction)(void (*)(void))reply, METH_FASTCALL,
     "reply(state, battery_v, battery_a, suffix) -> bytes | None: the float32 reply line, or None "
     "where the Python encoder must write it"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_json32",
                                    "The ardupilot-json float32 reply in C (see ardupilot_json.py).", -1, methods};

PyMODINIT_FUNC PyInit__json32(void)
{
    for (int k = 0; k < 32; k++)
        POW10[k] = pow10_u128(k);
    const CpsName names[] = {
        {&k_time, "time_s"}, {&k_gyro, "gyro"}, {&k_accel, "accel_body"}, {&k_pos, "pos_ned"},
        {&k_quat, "quat"}, {&k_vel, "vel_ned"}, {&k_wind, "wind_ned"}, {&k_ground, "on_ground"},
    };
    if (cps_intern(names, sizeof names / sizeof names[0]) < 0)
        return NULL;
    return PyModule_Create(&module);
}
