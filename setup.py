"""Build of the optional native kernels (``wam_ofc_gym._native``).

The C sources in ``wam_ofc_gym/csrc`` are compiled into one shared library that :mod:`wam_ofc_gym.native`
loads with ``ctypes`` (and that ``csrc/pyentry.c`` also makes an importable module, for the env step). They call MuJoCo only through function pointers and opaque ``mjModel`` /
``mjData`` addresses handed over from the ``mujoco`` bindings at run time, so they need no MuJoCo headers
and cannot disagree with the installed MuJoCo's struct layout. The extension is optional: without a C
compiler the install still succeeds and every kernel falls back to its pure-Python path.
"""

from glob import glob

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "wam_ofc_gym._native",
            sources=sorted(glob("wam_ofc_gym/csrc/*.c")),
            extra_compile_args=["-O3", "-std=c99", "-fno-math-errno"],
            optional=True,
        )
    ]
)
