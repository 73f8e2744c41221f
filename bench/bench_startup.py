"""Start-up: wall time of whole `trackballd` processes, beside bare interpreters, in one run.

Every round runs each command once, in turn, so a busy machine slows all of them alike;
the table gives the median and the 90th percentile over the rounds, and how many modules
the process imported (`python -X importtime`, one extra run each). The floors:
`python -c pass` (the interpreter) and `python -c "import numpy"` (what any replay must
import). The log replayed: 1 s of the simulated device at 1 kHz, recorded on a virtual
clock (1000 readings), as `trackballd record` writes it.

Two ways to start: with cached bytecode (`PYTHONPYCACHEPREFIX` to a directory warmed by
the first round, as an installed package has its .pyc files), and with the environment
as it is: with `PYTHONDONTWRITEBYTECODE=1` (this VM sets it, and `make test` inherits it)
an editable checkout has no .pyc of its own, so every module imported is compiled from
source in every process, and each module not imported is time saved twice.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.common import table

ROUNDS = 21


def _trackballd() -> list[str]:
    """The console script next to this interpreter (what a user runs), else `-m`."""
    script = Path(sys.executable).with_name("trackballd")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "trackballd"]


def _tiny_log(path: Path) -> Path:
    from trackballd.controller import PipelineConfig
    from trackballd.devices.sim.device import VirtualClock, build_from_url
    from trackballd.devices.urls import parse_device_url
    from trackballd.record.capture import Capture

    url = "sim://demo?rate=1000"
    clock = VirtualClock(10**12)
    cap = Capture(
        url,
        path,
        device_id="sim://demo",
        pipeline_config=lambda _info: PipelineConfig(),
        clock=clock,
        device_factory=lambda: build_from_url(parse_device_url(url), "sim://demo", clock=clock),
        autoflush=False,
    )
    cap.run(1.0)
    return path


def _modules(cmd: list[str], env: dict[str, str], cwd: Path) -> int:
    """Modules the process imports: the lines `-X importtime` prints, one per module."""
    # `python ARGS` or the console script (a Python file): `python -X importtime ...`
    argv = [sys.executable, "-X", "importtime", *(cmd[1:] if cmd[0] == sys.executable else cmd)]
    p = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=cwd, check=True)
    return sum(1 for line in p.stderr.splitlines() if line.startswith("import time:")) - 1


def run() -> str:
    tmp = Path(tempfile.mkdtemp(prefix="bench_startup_"))
    log = _tiny_log(tmp / "tiny.jsonl")
    env = dict(os.environ, HOME=str(tmp), XDG_CONFIG_HOME=str(tmp / "xdg"))
    cached = dict(env, PYTHONPYCACHEPREFIX=str(tmp / "pycache"))
    cached.pop("PYTHONDONTWRITEBYTECODE", None)
    as_is = "PYTHONDONTWRITEBYTECODE=1" if env.get("PYTHONDONTWRITEBYTECODE") else "bytecode"
    modes = {"cached": cached, "as is": env}
    tb = _trackballd()
    py = sys.executable
    cases = {
        "`python -c pass` (the interpreter)": [py, "-c", "pass"],
        '`python -c "import numpy"` (the floor of any replay)': [py, "-c", "import numpy"],
        "`trackballd --help`": [*tb, "--help"],
        "`trackballd replay --help`": [*tb, "replay", "--help"],
        "`trackballd run --help`": [*tb, "run", "--help"],
        "`trackballd replay LOG --out x.npz` (1000 readings)": [
            *tb, "replay", str(log), "--out", str(tmp / "x.npz"),
        ],
    }  # fmt: skip
    times: dict[tuple[str, str], list[float]] = {(n, m): [] for n in cases for m in modes}
    for i in range(ROUNDS + 1):
        for name, cmd in cases.items():
            for mode, mode_env in modes.items():
                t0 = time.perf_counter()
                subprocess.run(cmd, env=mode_env, cwd=tmp, check=True, capture_output=True)
                if i:  # round 0 fills the bytecode cache
                    times[name, mode].append(time.perf_counter() - t0)

    def median(name: str, mode: str) -> float:
        return statistics.median(times[name, mode])

    numpy_floor = median('`python -c "import numpy"` (the floor of any replay)', "cached")
    rows = []
    for name, cmd in cases.items():
        ts = sorted(times[name, "cached"])
        p90 = ts[min(len(ts) - 1, round(0.9 * (len(ts) - 1)))]
        rows.append(
            [
                name,
                f"{median(name, 'cached') * 1e3:.0f} ms",
                f"{p90 * 1e3:.0f} ms",
                f"{(median(name, 'cached') - numpy_floor) * 1e3:+.0f} ms",
                f"{median(name, 'as is') * 1e3:.0f} ms",
                _modules(cmd, cached, tmp),
            ]
        )
    header = ["process", "median", "p90", "over `import numpy`", f"median, {as_is}",
              "modules imported"]  # fmt: skip
    return (
        f"{ROUNDS} rounds, each command once per round in turn; trackballd is "
        f"`{' '.join(tb)}`. Median and p90 with cached bytecode; then the median as this "
        f"environment starts it ({as_is}).\n\n"
        + table(header, rows)
        + "\n\nThe goal (#18): `--help` and a command's `--help` within 0.1 s; replay pays "
        "numpy and the replay code, not the config schema (pydantic), asyncio, HID or the "
        "viewer (tests/cli/test_startup.py asserts the modules)."
    )


if __name__ == "__main__":
    print(run())
