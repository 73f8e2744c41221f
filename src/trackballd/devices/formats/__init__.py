"""Recording formats, read and written without device I/O, and `replay://`, which plays any of them.

- `logfile`: trackballd's own JSON Lines log (readings, poses, header with the scene).
- `hidrecorder`: hid-tools' `hid-recorder` text (descriptor + raw reports).
- `serialrec`: raw serial bytes with timestamps (`trackballd record serial://...`).
- `evemu`, `librecord`: `evemu-record` and `libinput record` files; `evdevrec` turns either
  into readings through the evdev decoder.
- `replay`: sniffs a file's format and serves it as a device.
"""

# Here, not in replay.py, so `trackballd replay --help` reads it without importing the
# parsers (and numpy with them); replay.py and its `max_pause_ms` URL option use it.
DEFAULT_MAX_PAUSE_MS = 1000.0
