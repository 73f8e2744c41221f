"""The evdev backend: every pointing device the kernel drives (/dev/input/eventN).

`decoder` turns evdev events into readings (sans-I/O), `caps` says what a device is,
`evemu` and `librecord` parse the recordings users attach to bug reports, `backend` reads a
live device through python-evdev (imported only there), `listing` finds the nodes for
`trackballd devices`. docs/devices.md (evdev) and docs/recording.md document them.
"""
