/* sitl/control/pid.py's PID as a C type: the same attributes, the same update, bit for bit.
 *
 * PID(kp, ki=0.0, kd=0.0, imax=0.0, *, ff=0.0, flt_t_hz=0.0, flt_e_hz=0.0, flt_d_hz=0.0) with
 * reset(integrator=0.0), set_filters(flt_t_hz, flt_e_hz, flt_d_hz) and
 * update(target, measurement, dt, limit=False) -> P + I + D + FF * target; its state (target,
 * error, deriv, integrator, p_out, d_out) and gains are float attributes, as in the Python class
 * (which keeps whatever number it was given: an int gain reads back as a float here, the same value).
 *
 * Why the values are the same: doubles with -ffp-contract=off, Python's left-to-right evaluation
 * written out, lp_alpha of sitl/control/mathutil.py with the same 2 pi. tests/test_flight_stacks.py
 * runs both on the same inputs and compares every attribute's bits.
 */
#define PY_SSIZE_T_CLEAN
#include "native.h"
#include <structmember.h>

static const double TAU = 6.283185307179586;   /* 2.0 * math.pi */

typedef struct {
    PyObject_HEAD
    double kp, ki, kd, ff, imax, flt_t, flt_e, flt_d;
    double target, error, deriv, integrator, dt, at, ae, ad, p_out, d_out;
    char reset;
} Pid;

/* lp_alpha of sitl/control/mathutil.py */
static double lp_alpha(double cutoff_hz, double dt)
{
    if (cutoff_hz <= 0.0 || dt <= 0.0)
        return 1.0;
    double rc = 1.0 / (TAU * cutoff_hz);
    return dt / (dt + rc);
}

static void do_reset(Pid *self, double integrator)
{
    self->target = 0.0;
    self->error = 0.0;
    self->deriv = 0.0;
    self->integrator = integrator;
    self->reset = 1;
    self->p_out = 0.0;
    self->d_out = 0.0;
}

static int Pid_init(Pid *self, PyObject *args, PyObject *kwds)
{
    static char *kw[] = {"kp", "ki", "kd", "imax", "ff", "flt_t_hz", "flt_e_hz", "flt_d_hz", NULL};
    double kp, ki = 0.0, kd = 0.0, imax = 0.0, ff = 0.0, ft = 0.0, fe = 0.0, fd = 0.0;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "d|ddd$dddd:PID", kw, &kp, &ki, &kd, &imax, &ff, &ft, &fe, &fd))
        return -1;
    self->kp = kp, self->ki = ki, self->kd = kd, self->ff = ff, self->imax = imax;
    self->flt_t = ft, self->flt_e = fe, self->flt_d = fd;
    self->dt = -1.0;
    self->at = self->ae = self->ad = 1.0;
    do_reset(self, 0.0);
    return 0;
}

static PyObject *Pid_reset(Pid *self, PyObject *const *args, Py_ssize_t nargs)
{
    double integ = 0.0;
    if (nargs > 1) {
        PyErr_SetString(PyExc_TypeError, "reset(integrator=0.0)");
        return NULL;
    }
    if (nargs == 1) {
        if (cps_double(args[0], &integ) < 0)
            return NULL;
    }
    do_reset(self, integ);
    Py_RETURN_NONE;
}

static PyObject *Pid_set_filters(Pid *self, PyObject *args)
{
    double t, e, d;
    if (!PyArg_ParseTuple(args, "ddd:set_filters", &t, &e, &d))
        return NULL;
    self->flt_t = t, self->flt_e = e, self->flt_d = d;
    self->dt = -1.0;
    Py_RETURN_NONE;
}

static PyObject *Pid_update(Pid *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs < 3 || nargs > 4) {
        PyErr_SetString(PyExc_TypeError, "update(target, measurement, dt, limit=False)");
        return NULL;
    }
    double target, measurement, dt;
    if (cps_double(args[0], &target) < 0 || cps_double(args[1], &measurement) < 0 || cps_double(args[2], &dt) < 0)
        return NULL;
    int limit = 0;
    if (nargs == 4 && (limit = PyObject_IsTrue(args[3])) < 0)
        return NULL;
    if (dt != self->dt) {
        self->dt = dt;
        self->at = lp_alpha(self->flt_t, dt);
        self->ae = lp_alpha(self->flt_e, dt);
        self->ad = lp_alpha(self->flt_d, dt);
    }
    double tgt, err, deriv;
    if (self->reset) {
        self->reset = 0;
        tgt = target;
        err = target - measurement;
        deriv = 0.0;
        self->deriv = 0.0;
    } else {
        tgt = self->target;
        tgt += (target - tgt) * self->at;
        double err_prev = self->error;
        err = err_prev + ((tgt - measurement) - err_prev) * self->ae;
        deriv = self->deriv;
        if (dt > 0.0) {
            deriv += ((err - err_prev) / dt - deriv) * self->ad;
            self->deriv = deriv;
        }
    }
    self->target = tgt;
    self->error = err;
    double ki = self->ki, integ = self->integrator;
    if (ki != 0.0 && dt > 0.0) {
        if (!limit || (integ > 0.0 && err < 0.0) || (integ < 0.0 && err > 0.0)) {
            integ += err * ki * dt;
            double imax = self->imax;
            if (imax > 0.0)
                integ = integ > imax ? imax : (integ < -imax ? -imax : integ);
            self->integrator = integ;
        }
    } else if (ki == 0.0) {
        integ = 0.0;
        self->integrator = 0.0;
    }
    double p = err * self->kp, d = deriv * self->kd;
    self->p_out = p;
    self->d_out = d;
    return PyFloat_FromDouble(p + integ + d + tgt * self->ff);
}

static PyMethodDef Pid_methods[] = {
    {"reset", (PyCFunction)(void (*)(void))Pid_reset, METH_FASTCALL, "reset(integrator=0.0)"},
    {"set_filters", (PyCFunction)Pid_set_filters, METH_VARARGS, "set_filters(flt_t_hz, flt_e_hz, flt_d_hz)"},
    {"update", (PyCFunction)(void (*)(void))Pid_update, METH_FASTCALL,
     "update(target, measurement, dt, limit=False) -> P + I + D + FF * target"},
    {NULL, NULL, 0, NULL},
};

#define D(name, field) {name, T_DOUBLE, offsetof(Pid, field), 0, NULL}
static PyMemberDef Pid_members[] = {
    D("kp", kp), D("ki", ki), D("kd", kd), D("ff", ff), D("imax", imax), D("flt_t", flt_t), D("flt_e", flt_e),
    D("flt_d", flt_d), D("target", target), D("error", error), D("deriv", deriv), D("integrator", integrator),
    D("_dt", dt), D("_at", at), D("_ae", ae), D("_ad", ad), D("p_out", p_out), D("d_out", d_out),
    {"_reset", T_BOOL, offsetof(Pid, reset), 0, NULL},
    {NULL, 0, 0, 0, NULL},
};

static PyTypeObject PidType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "sitl.control._pid.PID",
    .tp_basicsize = sizeof(Pid),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "PID(kp, ki=0.0, kd=0.0, imax=0.0, *, ff=0.0, flt_t_hz=0.0, flt_e_hz=0.0, flt_d_hz=0.0): "
              "sitl/control/pid.py's PID in C",
    .tp_methods = Pid_methods,
    .tp_members = Pid_members,
    .tp_init = (initproc)Pid_init,
    .tp_new = PyType_GenericNew,
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_pid", "The PID building block in C (see pid.py).",
                                    -1, NULL};

PyMODINIT_FUNC PyInit__pid(void)
{
    return cps_module_with_type(&module, "PID", &PidType);
}
