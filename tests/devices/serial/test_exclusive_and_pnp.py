"""The serial port is trackballd's alone (TIOCEXCL, not only pyserial's advisory flock), and
a PnP mouse that is slow to send its Begin ID is still recognised. Real ptys, real pyserial."""

from __future__ import annotations

import errno
import fcntl
import os
import struct
import subprocess
import sys
import threading

from trackballd.devices.serial import device_from_url
from trackballd.devices.serial.detect import PNP_BEGIN_ID_WAIT_S
from trackballd.devices.serial.virtual import VirtualSerialTrackball
from trackballd.devices.urls import parse_device_url

from .test_detect import REV_100, pnp_string

TIOCGEXCL = 0x80045440  # _IOR('T', 0x40, int), Linux >= 3.8: is the tty in exclusive mode?

SECOND_OPEN = """
import errno, os, sys
if os.geteuid() == 0:  # root bypasses TIOCEXCL: try as nobody, as gpm or a user would
    os.setgid(65534)
    os.setuid(65534)
try:
    os.close(os.open(sys.argv[1], os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK))
except OSError as e:
    print(errno.errorcode[e.errno])
else:
    print("opened")
"""


def _exclusive(fd: int) -> bool:
    return bool(struct.unpack("i", fcntl.ioctl(fd, TIOCGEXCL, struct.pack("i", 0)))[0])


def _second_open(path: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", SECOND_OPEN, path], capture_output=True, text=True, timeout=30
    )
    return out.stdout.strip() or out.stderr.strip()


def test_an_open_port_refuses_a_second_reader_and_is_released_on_close() -> None:
    with VirtualSerialTrackball("microsoft", answer_id=False) as m:
        os.chmod(m.tty_path, 0o666)  # so that only TIOCEXCL can refuse the second open
        assert _second_open(m.tty_path) == "opened"
        dev = device_from_url(parse_device_url(f"serial://{m.tty_path}?protocol=microsoft"), "tb")
        dev.open()
        try:
            assert _exclusive(m._slave)  # the mode is the tty's: seen through any fd on it
            assert _second_open(m.tty_path) == errno.errorcode[errno.EBUSY]
        finally:
            dev.close()
        assert not _exclusive(m._slave)
        assert _second_open(m.tty_path) == "opened"


def test_a_pnp_mouse_slow_to_send_its_begin_id_is_not_taken_for_a_plain_one() -> None:
    pnp = pnp_string(REV_100 + "MSH0001")  # an IntelliMouse
    with VirtualSerialTrackball("microsoft", answer_id=True) as m:  # answers "M" at once
        late = PNP_BEGIN_ID_WAIT_S / 2  # far more than the old 50 ms gap, within the spec's

        def peer() -> None:
            # After the detection's flush (the second: pyserial's open flushes too) the "M"
            # is out; the PnP string follows `late` seconds later.
            if m.wait_flushes(2, 10):
                threading.Timer(late, m.write, [pnp]).start()

        t = threading.Thread(target=peer)
        t.start()
        dev = device_from_url(
            parse_device_url(f"serial://{m.tty_path}?protocol=auto&detect_ms=100"), "tb"
        )
        with dev:
            assert dev.protocol == "intellimouse"
            assert dev.identification is not None and dev.identification.pnp is not None
            assert dev.identification.pnp.id == "MSH0001"
        t.join(10)
