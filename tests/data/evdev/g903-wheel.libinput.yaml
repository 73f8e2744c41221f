version: 1
ndevices: 1
libinput:
  version: "1.22.0"
system:
  kernel: "6.1.4"
devices:
- node: /dev/input/event5
  evdev:
    # Name: Logitech G903 LS
    # ID: bus 0x3 vendor 0x46d product 0xc091 version 0x111
    name: "Logitech G903 LS"
    id: [3, 1133, 49297, 273]
    codes:
      0: [0, 1, 2, 3, 4] # EV_SYN
      1: [272, 273, 274, 275, 276] # EV_KEY
      2: [0, 1, 6, 8, 11, 12] # EV_REL
      4: [4] # EV_MSC
    properties: []
  udev:
    properties:
    - ID_INPUT=1
    - ID_INPUT_MOUSE=1
  events:
  # Current time is 20:37:11
  - evdev:
    - [  3,  63476,   2,   8,      -1] # EV_REL / REL_WHEEL                -1
    - [  3,  63476,   2,  11,    -120] # EV_REL / REL_WHEEL_HI_RES       -120
    - [  3,  63476,   0,   0,       0] # ------------ SYN_REPORT (0) ---------- +3063ms
  - evdev:
    - [  3, 139476,   2,   8,      -1] # EV_REL / REL_WHEEL                -1
    - [  3, 139476,   2,  11,    -120] # EV_REL / REL_WHEEL_HI_RES       -120
    - [  3, 139476,   0,   0,       0] # ------------ SYN_REPORT (0) ---------- +76ms
  - evdev:
    - [  3, 197482,   2,   8,      -1] # EV_REL / REL_WHEEL                -1
    - [  3, 197482,   2,  11,    -120] # EV_REL / REL_WHEEL_HI_RES       -120
    - [  3, 197482,   0,   0,       0] # ------------ SYN_REPORT (0) ---------- +58ms
  - evdev:
    - [  3, 227485,   2,   8,      -1] # EV_REL / REL_WHEEL                -1
    - [  3, 227485,   2,  11,    -120] # EV_REL / REL_WHEEL_HI_RES       -120
    - [  3, 227485,   0,   0,       0] # ------------ SYN_REPORT (0) ---------- +30ms
  - evdev:
    - [  3, 240484,   2,   8,      -1] # EV_REL / REL_WHEEL                -1
    - [  3, 240484,   2,  11,    -120] # EV_REL / REL_WHEEL_HI_RES       -120
    - [  3, 240484,   0,   0,       0] # ------------ SYN_REPORT (0) ---------- +13ms
  - evdev:
    - [  3, 250470,   2,   8,      -1] # EV_REL / REL_WHEEL                -1
    - [  3, 250470,   2,  11,    -120] # EV_REL / REL_WHEEL_HI_RES       -120
    - [  3, 250470,   0,   0,       0] # ------------ SYN_REPORT (0) ---------- +10ms
  - evdev:
    - [  3, 256486,   2,   8,      -1] # EV_REL / REL_WHEEL                -1
    - [  3, 256486,   2,  11,    -120] # EV_REL / REL_WHEEL_HI_RES       -120
    - [  3, 256486,   0,   0,       0] # ------------ SYN_REPORT (0) ---------- +6ms
  - evdev:
    - [  3, 264472,   2,   8,      -1] # EV_REL / REL_WHEEL                -1
    - [  3, 264472,   2,  11,    -120] # EV_REL / REL_WHEEL_HI_RES       -120
    - [  3, 264472,   0,   0,       0] # ------------ SYN_REPORT (0) ---------- +8ms
  # Current time is 20:37:15
