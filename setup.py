"""The one thing pyproject.toml cannot say without setuptools' experimental table: the
project's C extensions: the batch path's loops and `new_pose`
(src/trackballd/controller/_native.c), and the stream's per-pose steps, the client's
decode and the publisher's usual write (src/trackballd/stream/_wire.c). What they share is
src/trackballd/_cext.h.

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
            depends=["src/trackballd/_cext.h"],
            extra_compile_args=["-O2", "-ffp-contract=off", "-fno-fast-math"],
            optional=True,
        ),
        Extension(
            "trackballd.stream._wire",
            ["src/trackballd/stream/_wire.c"],
            depends=["src/trackballd/_cext.h"],
            extra_compile_args=["-O2"],
            optional=True,
        ),
    ]
)
