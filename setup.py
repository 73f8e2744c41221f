"""The one thing pyproject.toml cannot say without setuptools' experimental table: the
batch path's two sequential loops in C (src/trackballd/controller/_native.c).

Optional: without a compiler the build goes on and controller/batch.py runs the same
loops in Python, to the bit. -ffp-contract=off: no fused multiply-add, which would round
differently from Python's floats.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "trackballd.controller._native",
            ["src/trackballd/controller/_native.c"],
            extra_compile_args=["-O2", "-ffp-contract=off", "-fno-fast-math"],
            optional=True,
        )
    ]
)
