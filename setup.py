"""Build the optional C helper of the blackboard (bruce/shm/_seqlock.c: seqlock with real memory barriers + futex).

Everything else is in pyproject.toml. ``optional=True``: without a C compiler the install still succeeds and
bruce.shm falls back to its pure-Python seqlock (x86-64 only; see bruce/shm/backend.py).
"""

from setuptools import Extension, setup

setup(ext_modules=[Extension("bruce.shm._seqlock", ["bruce/shm/_seqlock.c"], optional=True,
                             extra_compile_args=["-O2", "-std=gnu11"])])
