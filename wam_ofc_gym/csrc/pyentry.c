/* The CPython entry of the native library: ``import wam_ofc_gym._native`` gives ``env_step``, the single env's
 * step of envstep.c called without ctypes (whose argument conversion costs about as much as the Python step
 * it replaces). Everything else in the library is reached through ctypes (wam_ofc_gym.native).
 *
 *   env_step(address: int, k: int, energy_abs: float, energy_sq: float)
 *     -> (status, k, energy_abs, energy_sq, reward, energy, joint, vel, soft, distance, messages)
 *
 * address: the wam_env struct (ctypes.addressof). The GIL is kept during the step: MuJoCo's warning callback
 * of wam_ofc_gym.mjlog is Python, and one arm's step is too short to be worth a hand-off.
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>

int wam_env_step(const void* s, double* io);
int wam_env_io_size(void);

#define IO_N 11

static PyObject* env_step(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
    (void)self;
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "env_step(address, k, energy_abs, energy_sq) takes 4 arguments");
        return NULL;
    }
    void* s = PyLong_AsVoidPtr(args[0]);
    if (s == NULL) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "env_step: null struct address");
        return NULL;
    }
    double io[IO_N];
    long k = PyLong_AsLong(args[1]);
    if (k == -1 && PyErr_Occurred()) return NULL;
    io[0] = (double)k;
    io[1] = PyFloat_AsDouble(args[2]);
    io[2] = PyFloat_AsDouble(args[3]);
    if (PyErr_Occurred()) return NULL;
    wam_env_step(s, io);
    return Py_BuildValue("(iiddddddddi)", (int)io[3], (int)io[0], io[1], io[2], io[4], io[5], io[6], io[7], io[8],
                         io[9], (int)io[10]);
}

static PyMethodDef methods[] = {
    {"env_step", (PyCFunction)(void (*)(void))env_step, METH_FASTCALL,
     "env_step(address, k, energy_abs, energy_sq): one native env step (csrc/envstep.c)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_native", "Native kernels of wam_ofc_gym.", -1, methods};

PyMODINIT_FUNC PyInit__native(void) {
    if (wam_env_io_size() != IO_N) {
        PyErr_SetString(PyExc_ImportError, "wam_ofc_gym._native: io size mismatch");
        return NULL;
    }
    return PyModule_Create(&module);
}
