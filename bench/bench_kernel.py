"""Reports per second through the real hidraw path in the kernel-tier guest (TCG).

Not part of the goal figures: under TCG emulation everything is several times slower
than on hardware, so only the ratio of our backend to a bare `os.read` loop on the
same node, in the same run, means anything. Boots the guest with scripts/kernel_vm.py.
Not in the default `make bench` set; run it as `python -m bench kernel`.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

DEFAULT = False  # `python -m bench` without names leaves this one out (it boots a VM)
REPO = Path(__file__).resolve().parent.parent


def run() -> str:
    cmd = [
        sys.executable, str(REPO / "scripts" / "kernel_vm.py"), "--timeout", "300", "--",
        sys.executable, "-m", "bench.kernel_guest",
    ]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, check=False)
    if r.returncode == 77:
        return f"skipped: {r.stderr.strip()}"
    table = [line for line in r.stdout.splitlines() if line.startswith("|")]
    if r.returncode != 0 or not table:
        return f"failed (exit {r.returncode}):\n\n```\n{r.stdout[-2000:]}{r.stderr[-2000:]}\n```"
    return (
        "A forked writer floods a uhid mouse with numbered reports; readers take them from "
        "its hidraw node for 3 s each, in one guest boot (TCG, 2 vCPUs). `kept` is the share "
        "of the sent reports the reader saw (the rest hidraw's 64-slot buffer dropped).\n\n"
        + "\n".join(table)
    )
