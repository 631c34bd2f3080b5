/* The CPython entry of the native library: ``import wam_ofc_gym._native`` gives ``env_step``, the single env's
 * step of envstep.c called without ctypes (whose argument conversion costs about as much as the Python step
 * it replaces). Everything else in the library is reached through ctypes (wam_ofc_gym.native).
 *
 *   env_step(address: int, action, k: int, energy_abs: float, energy_sq: float)
 *     -> (status, k, energy_abs, energy_sq, reward, energy, joint, vel, soft, distance, messages)
 *
 * address: the wam_env struct (ctypes.addressof). action: None (the struct's act buffer holds the action) or
 * an object exporting a C-contiguous 1-D buffer of nu doubles (a float64 numpy array), copied into the act
 * buffer; anything else returns status -3 at once, with nothing changed (the caller then checks and converts
 * the action in Python). The GIL is kept during the step: MuJoCo's warning callback
 * of wam_ofc_gym.mjlog is Python, and one arm's step is too short to be worth a hand-off.
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

int wam_env_step(const void* s, double* io);
int wam_env_set_action(const void* s, const double* a, long n);
int wam_env_io_size(void);

#define IO_N 11

static PyObject* env_step(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
    (void)self;
    if (nargs != 5) {
        PyErr_SetString(PyExc_TypeError, "env_step(address, action, k, energy_abs, energy_sq) takes 5 arguments");
        return NULL;
    }
    void* s = PyLong_AsVoidPtr(args[0]);
    if (s == NULL) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "env_step: null struct address");
        return NULL;
    }
    double io[IO_N];
    long k = PyLong_AsLong(args[2]);
    if (k == -1 && PyErr_Occurred()) return NULL;
    io[0] = (double)k;
    io[1] = PyFloat_AsDouble(args[3]);
    io[2] = PyFloat_AsDouble(args[4]);
    if (PyErr_Occurred()) return NULL;
    if (args[1] != Py_None) {
        Py_buffer view;
        int ok = 0;
        if (PyObject_GetBuffer(args[1], &view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) == 0) {
            ok = view.ndim == 1 && view.format != NULL && strcmp(view.format, "d") == 0 &&
                 view.itemsize == (Py_ssize_t)sizeof(double) &&
                 wam_env_set_action(s, (const double*)view.buf, (long)view.shape[0]) == 0;
            PyBuffer_Release(&view);
        } else {
            PyErr_Clear();
        }
        if (!ok) return Py_BuildValue("(iiddddddddi)", -3, (int)k, io[1], io[2], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0);
    }
    wam_env_step(s, io);
    return Py_BuildValue("(iiddddddddi)", (int)io[3], (int)io[0], io[1], io[2], io[4], io[5], io[6], io[7], io[8],
                         io[9], (int)io[10]);
}

static PyMethodDef methods[] = {
    {"env_step", (PyCFunction)(void (*)(void))env_step, METH_FASTCALL,
     "env_step(address, action, k, energy_abs, energy_sq): one native env step (csrc/envstep.c)."},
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
