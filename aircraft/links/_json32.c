/* The float32 reply line of the ardupilot-json link, written in C: the same bytes as
 * aircraft/links/ardupilot_json.py ReplyEncoder._float32 for every state it accepts.
 *
 * reply(state, battery_v, battery_a, suffix) -> bytes, or None when any of the 18 numbers read as
 * float32 is not float32-safe (a rounding tie, a float32 subnormal, beyond float32, not finite) or
 * the timestamp or position is not finite: the Python encoder then writes that message as before.
 *
 * Why the bytes are the same: every number goes through PyOS_double_to_string with the format
 * Python's own '%.9g' / '%.17g' uses (formatfloat in Objects/unicodeobject.c: flags 0), the float32
 * rounding is the C cast that struct's '<f' (PyFloat_Pack4) does, and the safety test is
 * float32_safe's: zero, or 2^-126 <= |x| with the 29 bits below float32 precision not the tie.
 * tests/test_bridges.py compares both encoders on flown, random and edge-case states.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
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

static int num(Out *o, double x, int precision)
{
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

static PyMethodDef methods[] = {
    {"reply", (PyCFunction)(void (*)(void))reply, METH_FASTCALL,
     "reply(state, battery_v, battery_a, suffix) -> bytes | None: the float32 reply line, or None "
     "where the Python encoder must write it"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_json32",
                                    "The ardupilot-json float32 reply in C (see ardupilot_json.py).", -1, methods};

PyMODINIT_FUNC PyInit__json32(void)
{
    k_time = PyUnicode_InternFromString("time_s");
    k_gyro = PyUnicode_InternFromString("gyro");
    k_accel = PyUnicode_InternFromString("accel_body");
    k_pos = PyUnicode_InternFromString("pos_ned");
    k_quat = PyUnicode_InternFromString("quat");
    k_vel = PyUnicode_InternFromString("vel_ned");
    k_wind = PyUnicode_InternFromString("wind_ned");
    k_ground = PyUnicode_InternFromString("on_ground");
    if (!k_time || !k_gyro || !k_accel || !k_pos || !k_quat || !k_vel || !k_wind || !k_ground)
        return NULL;
    return PyModule_Create(&module);
}
