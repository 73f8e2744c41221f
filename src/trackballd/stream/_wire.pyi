# Types of stream/_wire.c (the stream client's per-pose decode in C); see protocol.py.
from typing import Any

VERSION: int

def setup(pose: type, rigtform: type, quat: type, /) -> None: ...
def lone_pose(conn: Any, data: bytes | bytearray | memoryview, n: int, /) -> Any: ...
