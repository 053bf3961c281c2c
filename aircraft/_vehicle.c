/* The vehicle's step in C: aircraft/vehicle.py Vehicle.step's ESC commands, JSBSim run and state read
 * with the same operations in the same order, so every VehicleState is the Python one bit for bit.
 *
 * Stepper(esc_setters, run, getters, home, deg_n, deg_e, state_cls): the four ESC property setters,
 * the executive's run, the 26 property getters in the order of Vehicle._build's paths, home as
 * (lat_deg, lon_deg, alt_m), metres per degree north / east, and the VehicleState class.
 *
 * Stepper.step(motors, t, wind_ned) -> (state, cmd) | None: None (before touching JSBSim) when motors is
 * not a tuple or list of four floats; Vehicle.step then does the step in Python, as before.
 *
 * Why the values are the same: doubles with -ffp-contract=off (no fused multiply-add), every
 * expression in Python's left-to-right order, glibc's cos and sin as math.cos / math.sin call them
 * (built with -fno-builtin-cos / -sin so that the compiler neither folds nor merges them into sincos), the
 * getters' own floats, the wind tuple itself (not a copy). tests/test_vehicle.py steps both side by
 * side and compares every field's bits.
 */
#define PY_SSIZE_T_CLEAN
#include "native.h"
#include <math.h>

#define N_GET 26

typedef struct {
    PyObject_HEAD
    PyObject *esc[4];
    PyObject *run;
    PyObject *get[N_GET];
    PyObject *state_cls;
    double h_lat, h_lon, h_alt, deg_n, deg_e;
} Stepper;

static void Stepper_dealloc(Stepper *self)
{
    for (int i = 0; i < 4; i++)
        Py_XDECREF(self->esc[i]);
    Py_XDECREF(self->run);
    for (int i = 0; i < N_GET; i++)
        Py_XDECREF(self->get[i]);
    Py_XDECREF(self->state_cls);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* The n items of a tuple into out (new references); -1 with an exception if it is not n callables. */
static int callables(PyObject *t, Py_ssize_t n, PyObject **out, const char *what)
{
    if (!PyTuple_Check(t) || PyTuple_GET_SIZE(t) != n) {
        PyErr_Format(PyExc_TypeError, "Stepper: %s must be a tuple of %zd callables", what, n);
        return -1;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *f = PyTuple_GET_ITEM(t, i);
        if (!PyCallable_Check(f)) {
            PyErr_Format(PyExc_TypeError, "Stepper: %s[%zd] is not callable", what, i);
            return -1;
        }
        Py_INCREF(f);
        out[i] = f;
    }
    return 0;
}

static int Stepper_init(Stepper *self, PyObject *args, PyObject *kwds)
{
    PyObject *esc, *run, *get, *cls;
    if (!PyArg_ParseTuple(args, "OOO(ddd)ddO:Stepper", &esc, &run, &get, &self->h_lat, &self->h_lon,
                          &self->h_alt, &self->deg_n, &self->deg_e, &cls))
        return -1;
    if (self->run != NULL) {
        PyErr_SetString(PyExc_TypeError, "Stepper: already initialised");
        return -1;
    }
    if (!PyCallable_Check(run) || !PyCallable_Check(cls)) {
        PyErr_SetString(PyExc_TypeError, "Stepper: run and state_cls must be callable");
        return -1;
    }
    if (callables(esc, 4, self->esc, "esc_setters") < 0 || callables(get, N_GET, self->get, "getters") < 0)
        return -1;
    self->run = Py_NewRef(run);
    self->state_cls = Py_NewRef(cls);
    return 0;
}

/* x > 0.0 ? x : 0.0, then x < 1.0 ? x : 1.0, as Vehicle.step writes it (NaN maps to 0). */
static double clip(double x)
{
    x = x > 0.0 ? x : 0.0;
    return x < 1.0 ? x : 1.0;
}

static PyObject *floats(const double *x, Py_ssize_t n)
{
    PyObject *t = PyTuple_New(n);
    if (t == NULL)
        return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *f = PyFloat_FromDouble(x[i]);
        if (f == NULL) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, i, f);
    }
    return t;
}

static PyObject *Stepper_step(Stepper *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 3 || !PyFloat_CheckExact(args[1])) {
        PyErr_SetString(PyExc_TypeError, "Stepper.step(motors, t: float, wind_ned)");
        return NULL;
    }
    PyObject *motors = args[0], *wind = args[2];
    double t = PyFloat_AS_DOUBLE(args[1]);
    if (!(PyTuple_CheckExact(motors) || PyList_CheckExact(motors)) || PySequence_Fast_GET_SIZE(motors) != 4)
        Py_RETURN_NONE;
    PyObject **m = PySequence_Fast_ITEMS(motors);
    double cmd[4];
    for (int i = 0; i < 4; i++) {
        if (!PyFloat_CheckExact(m[i]))
            Py_RETURN_NONE;
        cmd[i] = clip(PyFloat_AS_DOUBLE(m[i]));
    }
    PyObject *cmd_t = floats(cmd, 4);
    if (cmd_t == NULL)
        return NULL;
    for (int i = 0; i < 4; i++) {
        PyObject *r = PyObject_CallOneArg(self->esc[i], PyTuple_GET_ITEM(cmd_t, i));
        if (r == NULL)
            goto fail;
        Py_DECREF(r);
    }
    PyObject *r = PyObject_CallNoArgs(self->run);
    if (r == NULL)
        goto fail;
    Py_DECREF(r);

    double v[N_GET];
    for (int i = 0; i < N_GET; i++) {
        PyObject *x = PyObject_CallNoArgs(self->get[i]);
        if (x == NULL)
            goto fail;
        int bad = cps_double(x, &v[i]);
        Py_DECREF(x);
        if (bad < 0)
            goto fail;
    }
    /* the order of Vehicle._build's paths */
    double lat = v[0], lon = v[1], alt = v[2], phi = v[6], theta = v[7], psi = v[8];
    double cr = cos(0.5 * phi), sr = sin(0.5 * phi);
    double cp = cos(0.5 * theta), sp = sin(0.5 * theta);
    double cy = cos(0.5 * psi), sy = sin(0.5 * psi);
    double qw = cr * cp * cy + sr * sp * sy;
    double quat[4];
    if (qw < 0.0) {
        quat[0] = -qw;
        quat[1] = -(sr * cp * cy - cr * sp * sy);
        quat[2] = -(cr * sp * cy + sr * cp * sy);
        quat[3] = -(cr * cp * sy - sr * sp * cy);
    } else {
        quat[0] = qw;
        quat[1] = sr * cp * cy - cr * sp * sy;
        quat[2] = cr * sp * cy + sr * cp * sy;
        quat[3] = cr * cp * sy - sr * sp * cy;
    }
    const double pi = 3.141592653589793, two_pi = 6.283185307179586;   /* math.pi, 2 * math.pi */
    double yaw = psi > pi ? psi - two_pi : (psi <= -pi ? psi + two_pi : psi);
    const double ft = 0.3048;
    double gx = v[23], gy = v[24], gz = v[25];
    double pos[3] = {(lat - self->h_lat) * self->deg_n, (lon - self->h_lon) * self->deg_e, self->h_alt - alt};
    double vel[3] = {v[3] * ft, v[4] * ft, v[5] * ft};
    double euler[3] = {phi, theta, yaw};
    double acc[3] = {v[12] * ft, v[13] * ft, v[14] * ft};
    int ground = (gx * gx + gy * gy + gz * gz) > 1e-8;

    PyObject *a[14] = {NULL};
    a[0] = PyFloat_FromDouble(t);
    a[1] = PyFloat_FromDouble(lat);
    a[2] = PyFloat_FromDouble(lon);
    a[3] = PyFloat_FromDouble(alt);
    a[4] = floats(pos, 3);
    a[5] = floats(vel, 3);
    a[6] = floats(quat, 4);
    a[7] = floats(euler, 3);
    a[8] = floats(v + 9, 3);
    a[9] = floats(acc, 3);
    a[10] = floats(v + 15, 4);
    a[11] = floats(v + 19, 4);
    a[12] = ground ? Py_True : Py_False;
    Py_INCREF(a[12]);
    a[13] = wind;
    Py_INCREF(wind);
    PyObject *out = NULL;
    int ok = 1;
    for (int i = 0; i < 14; i++)
        ok = ok && a[i] != NULL;
    if (ok) {
        PyObject *state = PyObject_Vectorcall(self->state_cls, a, 14, NULL);
        if (state != NULL) {
            out = PyTuple_Pack(2, state, cmd_t);
            Py_DECREF(state);
        }
    }
    for (int i = 0; i < 14; i++)
        Py_XDECREF(a[i]);
    Py_DECREF(cmd_t);
    return out;
fail:
    Py_DECREF(cmd_t);
    return NULL;
}

static PyMethodDef Stepper_methods[] = {
    {"step", (PyCFunction)(void (*)(void))Stepper_step, METH_FASTCALL,
     "step(motors, t, wind_ned) -> (state, cmd) | None: one JSBSim step as Vehicle.step does it, or "
     "None (nothing done) where Vehicle.step must do it in Python"},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject StepperType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "aircraft._vehicle.Stepper",
    .tp_basicsize = sizeof(Stepper),
    .tp_dealloc = (destructor)Stepper_dealloc,
    .tp_methods = Stepper_methods,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Stepper(esc_setters, run, getters, home, deg_n, deg_e, state_cls): Vehicle.step in C",
    .tp_init = (initproc)Stepper_init,
    .tp_new = PyType_GenericNew,
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_vehicle",
                                    "The vehicle's step in C (see aircraft/vehicle.py).", -1, NULL};

PyMODINIT_FUNC PyInit__vehicle(void)
{
    return cps_module_with_type(&module, "Stepper", &StepperType);
}
