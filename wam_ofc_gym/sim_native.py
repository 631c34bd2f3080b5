"""ctypes plumbing of the internal model's C kernels (``wam_ofc_gym/csrc/sim.c``), for :mod:`.dynamics`.

:class:`_NativeSim` mirrors the C struct ``wam_sim`` (one mjModel/mjData pair, MuJoCo's function pointers,
the friction parameters); :data:`_KERNELS` is the loaded library when it holds the kernels of sim.c (else
``None``: :mod:`.dynamics` then runs its pure-Python path); :func:`_atan` is the arctan both paths use.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np

from . import native

# friction modes of the C kernels (enum in sim.c)
_FRICTION_NONE, _FRICTION_EXPLICIT, _FRICTION_IMPLICIT = 0, 1, 2


class _NativeSim(ctypes.Structure):
    """ctypes mirror of ``wam_sim`` in ``csrc/sim.c`` (same fields, same order): one (mjModel, mjData)
    pair, the MuJoCo function pointers and the model's friction parameters."""

    _fields_ = [
        ("m", ctypes.c_void_p),  # mjModel*
        ("d", ctypes.c_void_p),  # mjData*
        ("mj_step", ctypes.c_void_p),
        ("mjd_transitionFD", ctypes.c_void_p),
        ("mj_setState", ctypes.c_void_p),
        ("qpos", ctypes.c_void_p),  # (nq,) rad
        ("qvel", ctypes.c_void_p),  # (nv,) rad/s
        ("ctrl", ctypes.c_void_p),  # (nu,) N m
        ("qfrc_applied", ctypes.c_void_p),  # (nv,) N m
        ("dof_damping", ctypes.c_void_p),  # (nv,) N m s/rad, of the model
        ("viscous", ctypes.c_void_p),  # (nv,) B, N m s/rad
        ("c", ctypes.c_void_p),  # (nv,) b_c (2/pi), N m
        ("steepness", ctypes.c_double),  # s, s/rad
        ("nq", ctypes.c_int),
        ("nv", ctypes.c_int),
        ("nu", ctypes.c_int),
        ("substeps", ctypes.c_int),
        ("friction_mode", ctypes.c_int),
        ("reset_sig", ctypes.c_int),  # mjSTATE_TIME | mjSTATE_WARMSTART
    ]


def _load_kernels():
    """(library, mj_setState address) when the native library has the kernels of sim.c, else (None, None)."""
    lib = native.LIB
    if lib is None or native.MJ.lib is None:
        return None, None
    try:
        fns = (lib.wam_sim_struct_size, lib.wam_sim_rollout, lib.wam_sim_rollout_closed_loop,
               lib.wam_sim_linearize_range)
        set_state = ctypes.cast(native.MJ.lib.mj_setState, ctypes.c_void_p)
    except AttributeError:  # a library built without sim.c, or a libmujoco without mj_setState
        return None, None
    fns[0].restype = ctypes.c_int
    fns[0].argtypes = []
    if fns[0]() != ctypes.sizeof(_NativeSim):
        return None, None
    vp, i32 = ctypes.c_void_p, ctypes.c_int
    sim = ctypes.POINTER(_NativeSim)
    for f, args in (
        (fns[1], [sim, i32, vp, vp]),
        (fns[2], [sim, i32, vp, vp, vp, vp, vp, i32, vp, vp]),
        (fns[3], [sim, ctypes.c_double, i32, i32, i32, vp, vp, vp, vp, vp, vp, vp]),
    ):
        f.restype = i32
        f.argtypes = args
    return lib, set_state


_KERNELS, _MJ_SET_STATE = _load_kernels()


def _atan(a: np.ndarray) -> np.ndarray:
    """arctan of a (n,) array with the C library's ``atan`` (``math.atan``), the one the C kernels call, rad.

    The model's step uses this instead of ``np.arctan``, whose SIMD version (numpy on AVX-512 machines)
    differs from libm's in the last bit for about 1 input in 2500. Such a bit is harmless by itself, but
    the finite differences of :meth:`MujocoDynamics.linearize` amplify it (a substep state one ulp off
    changes A, B by ~1e-10 relative); with one atan both paths give the same numbers on every machine.
    """
    return np.fromiter(map(math.atan, a), dtype=float, count=len(a))
