"""The one thing pyproject.toml cannot say without setuptools' experimental table: the
project's C extensions, the batch path's loops (src/trackballd/controller/_native.c) and
the stream client's per-pose decode (src/trackballd/stream/_wire.c).

Optional: without a compiler the build goes on and the Python beside each runs the same
code, to the bit (src/trackballd/native.py). -ffp-contract=off: no fused multiply-add,
which would round differently from Python's floats.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "trackballd.controller._native",
            ["src/trackballd/controller/_native.c"],
            extra_compile_args=["-O2", "-ffp-contract=off", "-fno-fast-math"],
            optional=True,
        ),
        Extension(
            "trackballd.stream._wire",
            ["src/trackballd/stream/_wire.c"],
            extra_compile_args=["-O2"],
            optional=True,
        ),
    ]
)
