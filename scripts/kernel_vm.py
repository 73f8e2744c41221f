#!/usr/bin/env python3
"""Boot the distribution's kernel in QEMU and run a command inside it: the kernel tier.

The guest sees this machine's own root filesystem, read-only over 9p with a tmpfs
overlay for writes, so the host's Python, the project's .venv and its tests run in
the guest as they are. A second 9p share (read-write) carries the command in and its
exit status out. No KVM here: TCG emulation (boot ~6 s; Python ~5-10x slower, imports
slower still: every module is files read over 9p).

    python3 scripts/kernel_vm.py [--timeout S] [--memory MB] -- COMMAND...

The command runs as root in the repository directory with /dev/uhid available after
`modprobe uhid evdev`; its output is relayed here and its exit status is ours. Exit
77 means the tier cannot run on this machine (no QEMU, no kernel image): the reason is
printed, and `make test-kernel` reports it as a skip.

Facts this relies on (measured here, docs/architecture.md "Test tiers"): 9p needs
multidevs=remap (several host filesystems under /), a large msize for speed and
cache=loose for read-only speed; panic=-1 with -no-reboot ends QEMU on a guest crash.
"""

from __future__ import annotations

import argparse
import glob
import gzip
import io
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

SKIP = 77
REPO = Path(__file__).resolve().parent.parent
CACHE = REPO / ".cache" / "kernel-tier"
# Modules the initramfs needs to mount the shared root; their dependencies come from
# modules.dep (built in, where the kernel has them so: not listed there, skipped).
BOOT_MODULES = ("virtio_pci", "9pnet_virtio", "9p", "overlay")
BUSYBOX_CANDIDATES = ("/bin/busybox", "/usr/bin/busybox")

INIT = r"""#!/bin/busybox sh
# Stage 1 (initramfs): mount the host root read-only, overlay a tmpfs, switch to it.
B=/bin/busybox
$B mkdir -p /proc /sys /dev /lower /rw /newroot
$B mount -t proc proc /proc
$B mount -t sysfs sys /sys
$B mount -t devtmpfs dev /dev
for m in $($B cat /modules.list); do
  [ -e "/mod/$m" ] && { $B insmod "/mod/$m" || echo "init: insmod $m failed"; }
done
O=trans=virtio,version=9p2000.L,msize=512000
$B mount -t 9p -o $O,cache=loose,ro hostroot /lower || { echo "init: no 9p root"; $B poweroff -f; }
$B mount -t tmpfs -o size=75% tmpfs /rw
$B mkdir -p /rw/upper /rw/work
$B mount -t overlay overlay -o lowerdir=/lower,upperdir=/rw/upper,workdir=/rw/work /newroot \
  || { echo "init: overlay failed"; $B poweroff -f; }
$B mkdir -p /newroot/run/tb
$B mount -t 9p -o $O run /newroot/run/tb || { echo "init: no run share"; $B poweroff -f; }
$B mount --move /dev /newroot/dev
$B umount /proc /sys
exec $B switch_root /newroot /bin/sh /run/tb/stage2.sh
"""

STAGE2 = r"""# Stage 2 (the host's root, overlaid): a minimal system, then the command.
export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
mount -t proc proc /proc
mount -t sysfs sys /sys
# No tmpfs on /tmp: the overlay already keeps every write in RAM, and the repository
# (a CI clone) may itself live under the host's /tmp.
mount -t tmpfs tmpfs /run/user 2>/dev/null || true
mkdir -p /dev/pts /dev/shm && mount -t devpts devpts /dev/pts && mount -t tmpfs tmpfs /dev/shm
stty -F /dev/console -onlcr 2>/dev/null || true
hostname trackballd-guest
ip link set lo up 2>/dev/null || busybox ip link set lo up 2>/dev/null || true
modprobe uhid && modprobe evdev || echo "stage2: modprobe uhid/evdev failed"
export TRACKBALLD_KERNEL_GUEST=1 HOME=/root PYTHONDONTWRITEBYTECODE=1
cd {repo}
# Boot and stage 2 apart from the command's own time (the guest's clock, seconds).
echo "kernel tier: guest ready after $(cut -d' ' -f1 /proc/uptime) s" >/dev/console
( {command} ) </dev/null >/dev/console 2>&1
echo $? > /run/tb/rc
sync
busybox poweroff -f
"""


def newc(files: list[tuple[str, int, bytes]]) -> bytes:
    """A gzip'd cpio archive in the kernel's "newc" format: (name, mode, data) entries."""
    out = io.BytesIO()

    def entry(name: str, mode: int, data: bytes, ino: int) -> None:
        nb = name.encode() + b"\0"
        hdr = "070701" + "".join(
            f"{v:08x}" for v in (ino, mode, 0, 0, 1, 0, len(data), 0, 0, 0, 0, len(nb), 0)
        )
        out.write(hdr.encode() + nb)
        out.write(b"\0" * (-(110 + len(nb)) % 4))
        out.write(data)
        out.write(b"\0" * (-len(data) % 4))

    for ino, (name, mode, data) in enumerate(files, 1):
        entry(name, mode, data, ino)
    entry("TRAILER!!!", 0, b"", 0)
    return gzip.compress(out.getvalue(), compresslevel=1)


def find_kernel() -> tuple[Path, Path]:
    """The newest /boot/vmlinuz-* whose modules are installed."""
    found = []
    for k in glob.glob("/boot/vmlinuz-*"):
        ver = k.removeprefix("/boot/vmlinuz-")
        if (Path("/lib/modules") / ver / "modules.dep").exists() and os.access(k, os.R_OK):
            found.append((tuple(int(x) for x in re.findall(r"\d+", ver)), Path(k), ver))
    if not found:
        raise LookupError(
            "no readable /boot/vmlinuz-* with /lib/modules installed "
            "(apt-get install linux-image-amd64)"
        )
    _, path, ver = max(found)
    return path, Path("/lib/modules") / ver


def module_order(moddir: Path, wanted: tuple[str, ...]) -> list[str]:
    """`wanted` modules and their dependencies, dependencies first (modules.dep paths)."""
    deps: dict[str, list[str]] = {}
    by_name: dict[str, str] = {}
    for line in (moddir / "modules.dep").read_text().splitlines():
        mod, _, rest = line.partition(":")
        deps[mod] = rest.split()
        by_name[Path(mod).name.split(".ko")[0].replace("-", "_")] = mod
    order: list[str] = []

    def visit(mod: str) -> None:
        if mod in order:
            return
        for d in deps.get(mod, []):
            visit(d)
        order.append(mod)

    for name in wanted:
        mod = by_name.get(name.replace("-", "_"))
        if mod is not None:
            visit(mod)
    unpacked = [m for m in order if not m.endswith(".ko")]
    if unpacked:
        raise LookupError(f"compressed modules are not supported by this initramfs: {unpacked}")
    return order


def build_initramfs(moddir: Path) -> Path:
    busybox = next((b for b in BUSYBOX_CANDIDATES if os.path.exists(b)), None)
    if busybox is None:
        raise LookupError("no static busybox (apt-get install busybox-static)")
    key = f"{moddir.name}-{zlib.crc32(INIT.encode() + busybox.encode()):08x}"
    target = CACHE / f"initramfs-{key}.cpio.gz"
    if target.exists():
        return target
    files: list[tuple[str, int, bytes]] = [
        ("bin", 0o40755, b""),
        ("mod", 0o40755, b""),
        ("bin/busybox", 0o100755, Path(busybox).read_bytes()),
        ("init", 0o100755, INIT.encode()),
    ]
    listed = []
    for rel in module_order(moddir, BOOT_MODULES):
        name = Path(rel).name
        files.append((f"mod/{name}", 0o100644, (moddir / rel).read_bytes()))
        listed.append(name)
    files.append(("modules.list", 0o100644, "\n".join(listed).encode()))
    CACHE.mkdir(parents=True, exist_ok=True)
    for old in CACHE.glob("initramfs-*.cpio.gz"):
        old.unlink()
    tmp = target.with_suffix(".tmp")
    tmp.write_bytes(newc(files))
    tmp.replace(target)
    return target


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds before QEMU is killed")
    ap.add_argument("--memory", type=int, default=2048, help="guest memory, MiB")
    ap.add_argument("--cpus", type=int, default=2)
    ap.add_argument("command", nargs=argparse.REMAINDER, help="the command to run in the guest")
    a = ap.parse_args(argv)
    cmd = a.command[1:] if a.command[:1] == ["--"] else a.command
    if not cmd:
        ap.error("give a command after --")
    qemu = shutil.which("qemu-system-x86_64")
    try:
        if qemu is None:
            raise LookupError(
                "qemu-system-x86_64 is not installed (apt-get install qemu-system-x86)"
            )
        kernel, moddir = find_kernel()
        initrd = build_initramfs(moddir)
    except LookupError as e:
        print(f"kernel tier: cannot run here: {e}", file=sys.stderr)
        return SKIP
    run = Path(tempfile.mkdtemp(prefix="tb-kernel-"))
    try:
        (run / "stage2.sh").write_text(
            STAGE2.replace("{repo}", shlex.quote(str(REPO))).replace("{command}", shlex.join(cmd))
        )
        fs = "security_model=none,multidevs=remap"
        args = [
            qemu, "-nodefaults", "-display", "none", "-no-reboot",
            "-machine", "q35", "-accel", "tcg,thread=multi", "-cpu", "max",
            "-smp", str(a.cpus), "-m", str(a.memory),
            "-kernel", str(kernel), "-initrd", str(initrd),
            "-append", "console=ttyS0 quiet loglevel=3 panic=-1 rdinit=/init",
            "-serial", "stdio",
            "-fsdev", f"local,id=hostroot,path=/,readonly=on,{fs}",
            "-device", "virtio-9p-pci,fsdev=hostroot,mount_tag=hostroot",
            "-fsdev", f"local,id=run,path={run},{fs}",
            "-device", "virtio-9p-pci,fsdev=run,mount_tag=run",
        ]  # fmt: skip
        t0 = time.monotonic()
        print(f"kernel tier: booting {kernel.name} under TCG: {shlex.join(cmd)}", flush=True)
        proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE)
        assert proc.stdout is not None
        try:
            deadline = t0 + a.timeout
            for line in iter(proc.stdout.readline, b""):
                sys.stdout.buffer.write(line.replace(b"\r\n", b"\n"))
                sys.stdout.flush()
                if time.monotonic() > deadline:
                    raise TimeoutError
            proc.wait(timeout=max(1.0, deadline - time.monotonic()))
        except (TimeoutError, subprocess.TimeoutExpired):
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            print(f"kernel tier: timed out after {a.timeout:.0f} s", file=sys.stderr)
            return 124
        except KeyboardInterrupt:
            proc.kill()
            proc.wait()
            return 130
        rc_file = run / "rc"
        took = time.monotonic() - t0
        if not rc_file.exists():
            print(f"kernel tier: the guest ended without a status ({took:.0f} s)", file=sys.stderr)
            return 1
        rc = int(rc_file.read_text().strip() or 1)
        print(f"kernel tier: guest exit status {rc} after {took:.0f} s", flush=True)
        return rc
    finally:
        shutil.rmtree(run, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
