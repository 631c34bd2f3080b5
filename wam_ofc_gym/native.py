"""Loader of the optional native kernels (``wam_ofc_gym._native``, C sources in ``wam_ofc_gym/csrc``).

The library is a shared object loaded with :mod:`ctypes` (calls release the GIL); it is also an importable
CPython module (``csrc/pyentry.c``) whose one function, ``env_step``, calls the env-step kernel of
``csrc/envstep.c`` without ctypes' per-call argument conversion (:mod:`wam_ofc_gym.envs.native_step`). Its kernels reach
MuJoCo only through the function pointers of :data:`MJ` (resolved from the ``libmujoco`` that the
``mujoco`` bindings ship and have already loaded) and the opaque ``MjModel._address`` / ``MjData._address``
pointers, so no MuJoCo header is compiled in.

* :data:`LIB` is the loaded library, or ``None`` when it was not built (no compiler at install time) or
  when the environment variable ``WAM_OFC_NATIVE=0`` disables it; every caller then takes its pure-Python
  path, which computes the same numbers.
* :data:`MJ` holds ``ctypes`` function pointers of ``libmujoco`` (``mj_step``, ``mjd_transitionFD``).
"""

from __future__ import annotations

import ctypes
import glob
import importlib.util
import os

import mujoco

__all__ = ["LIB", "MJ", "available", "ptr"]


def _load_lib():
    if os.environ.get("WAM_OFC_NATIVE", "1").strip() in ("0", "false", "no", "off"):
        return None
    try:
        spec = importlib.util.find_spec("wam_ofc_gym._native")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.origin or not os.path.exists(spec.origin):
        return None
    try:
        return ctypes.CDLL(spec.origin)
    except OSError:
        return None


def _load_mujoco():
    libs = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))
    libs += sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco*.dylib")))
    libs += sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "mujoco*.dll")))
    for path in libs:
        try:
            return ctypes.CDLL(path)
        except OSError:
            continue
    return None


class _MujocoFunctions:
    """Addresses (``ctypes.c_void_p``) of the MuJoCo C functions the kernels call."""

    def __init__(self, lib):
        self.lib = lib
        self.mj_step = ctypes.cast(lib.mj_step, ctypes.c_void_p) if lib is not None else None
        self.mjd_transitionFD = ctypes.cast(lib.mjd_transitionFD, ctypes.c_void_p) if lib is not None else None


LIB = _load_lib()
_MJLIB = _load_mujoco() if LIB is not None else None
MJ = _MujocoFunctions(_MJLIB)
if _MJLIB is None:
    LIB = None


def available() -> bool:
    """True when the native kernels are loaded (and libmujoco was found)."""
    return LIB is not None


def ptr(a) -> ctypes.c_void_p:
    """``ctypes`` pointer to the data of a C-contiguous numpy array (or a MuJoCo object's address)."""
    if hasattr(a, "_address"):
        return ctypes.c_void_p(a._address)
    if not a.flags["C_CONTIGUOUS"]:
        raise ValueError("native kernels need C-contiguous arrays")
    return ctypes.c_void_p(a.ctypes.data)
