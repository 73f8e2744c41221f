#!/usr/bin/env bash
# Installs the system packages trackballd's tests and demo use, only when they
# are missing, and only when we may (root with apt-get). Anything it cannot
# install is reported; the tests that need it skip with that reason.
set -u
pkgs=(xvfb xauth libegl1 libgl1-mesa-dri libglx-mesa0 libspnav0 libspnav-dev gcc python3-venv
  # python-evdev's C extension builds against the kernel's input headers
  linux-libc-dev
  # the kernel tier (make test-kernel): a real kernel under QEMU, booted from a busybox initramfs
  qemu-system-x86 linux-image-amd64 busybox-static
  # the web page's browser tests (tests/viewer/test_web_page_browser.py), driven by
  # Playwright with this system browser (Playwright never downloads one here)
  chromium)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
((${#missing[@]} == 0)) && exit 0
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
  echo "bootstrap-system: missing ${missing[*]} (not root or no apt-get); GL/X/spnav/kernel/browser tests will skip" >&2
  exit 0
fi
echo "bootstrap-system: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq >/dev/null 2>&1 || true
apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null 2>&1 \
  || echo "bootstrap-system: apt-get install ${missing[*]} failed; dependent tests will skip" >&2
exit 0
