"""Bench-only: `trackballd run` with a `monotonic_ns` stamp at each stage of the direct path.

    python -m bench.daemon_probe STAMPS.npy run --config ... --socket ...

Wraps (in this process only, nothing in the package changes) the simulator's `read`,
`ReconnectingSource._read_coalesced`, `Daemon._push_direct`, `Pipeline.newest`,
`Daemon._process`, `PoseServer.publish_now` / `publish_pose_now` and the server's `_write`
(its os.write to a client), and saves one row per batch the
device thread handled: the batch's newest reading stamp, then when each stage began
and ended (see `COLUMNS`). `bench_daemon` joins them with the client's receive times
by the pose's `t_ns`. The wrappers cost ~1 us each, so these runs give a breakdown,
not the headline figures.
"""

from __future__ import annotations

import runpy
import sys
import threading
import time

import numpy as np

COLUMNS = (
    "reading_t_ns",  # the batch's newest reading's stamp (read-stamped: when read woke)
    "read_ret",  # the device's read() returned
    "coalesced_ret",  # ReconnectingSource handed the batch on (its window, the generator)
    "push_in",  # Daemon._push_direct entered (lock taken next)
    "newest_in",  # Pipeline.newest entered (the newest pose, before feeding)
    "newest_out",
    "process_in",
    "process_out",  # feed + record + bookkeeping of every reading in the batch
    "publish_in",  # PoseServer.publish_(pose_)now entered (the last call, if two)
    "write_in",  # the server's os.write called (poses encoded and offered)
    "write_out",  # os.write returned
    "push_out",  # _push_direct returned (state, recorder flush, tick check)
    "readings",  # how many readings the batch had
    "ahead",  # 1: the newest pose went out before the batch was fed (Pipeline.newest)
    "advanced",  # 1: and the batch was fed without its superseded poses (advance=True)
)


def main(out: str, argv: list[str]) -> None:
    from trackballd.controller import pipeline
    from trackballd.daemon import service
    from trackballd.devices import base, simulated
    from trackballd.stream import server

    now = time.monotonic_ns
    rows: list[list[int]] = []
    cur: dict[str, int] = {}
    tid = [0]

    def wrap(cls: type, name: str, before: str | None, after: str | None) -> None:
        orig = getattr(cls, name)

        def w(*a: object, **k: object) -> object:
            if threading.get_ident() != tid[0]:
                return orig(*a, **k)
            if before:
                cur[before] = now()
            r = orig(*a, **k)
            if after:
                cur[after] = now()
            return r

        setattr(cls, name, w)

    orig_read = simulated.SimulatedDevice.read

    def read(self: simulated.SimulatedDevice, timeout_s: float) -> list[object]:
        r = orig_read(self, timeout_s)
        if r and threading.get_ident() == tid[0]:
            cur["read_ret"] = now()
        return r

    simulated.SimulatedDevice.read = read  # type: ignore[method-assign]
    orig_coal = base.ReconnectingSource._read_coalesced

    def coalesced(self: base.ReconnectingSource, dev: object) -> list[object]:
        tid[0] = threading.get_ident()
        r = orig_coal(self, dev)  # type: ignore[arg-type]
        cur["coalesced_ret"] = now()
        return r

    base.ReconnectingSource._read_coalesced = coalesced  # type: ignore[method-assign]
    orig_newest = pipeline.Pipeline.newest

    def newest(self: pipeline.Pipeline, batch: list[object], *, advance: bool = False) -> object:
        if threading.get_ident() != tid[0]:
            return orig_newest(self, batch, advance=advance)  # type: ignore[arg-type]
        cur.setdefault("newest_in", now())  # a second call (advance declined): both
        r = orig_newest(self, batch, advance=advance)  # type: ignore[arg-type]
        cur["newest_out"] = now()
        cur["ahead"] = int(r is not None)
        cur["advanced"] = int(advance and r is not None)
        return r

    pipeline.Pipeline.newest = newest  # type: ignore[method-assign]
    wrap(service.Daemon, "_process", "process_in", "process_out")
    wrap(server.PoseServer, "publish_now", "publish_in", None)
    wrap(server.PoseServer, "publish_pose_now", "publish_in", None)
    orig_write = server._write

    def write(fd: int, data: bytes) -> int:
        if threading.get_ident() != tid[0]:
            return orig_write(fd, data)
        cur["write_in"] = now()
        n = orig_write(fd, data)
        cur["write_out"] = now()
        return n

    server._write = write  # type: ignore[assignment]
    orig_push = service.Daemon._push_direct

    def push(self: service.Daemon, batch: list[object]) -> bool:
        if threading.get_ident() != tid[0]:
            return orig_push(self, batch)  # type: ignore[arg-type]
        cur["push_in"] = now()
        ok = orig_push(self, batch)  # type: ignore[arg-type]
        t = now()
        if ok and batch and "write_out" in cur:
            cur["push_out"] = t
            cur["reading_t_ns"] = batch[-1].t_ns  # type: ignore[attr-defined]
            cur["readings"] = len(batch)
            rows.append([cur.get(c, 0) for c in COLUMNS])
        cur.clear()
        return ok

    service.Daemon._push_direct = push  # type: ignore[method-assign]
    sys.argv = ["trackballd", *argv]
    try:
        runpy.run_module("trackballd", run_name="__main__")
    finally:
        np.save(out, np.array(rows, dtype=np.int64).reshape(-1, len(COLUMNS)))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
