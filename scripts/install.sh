#!/usr/bin/env bash
# Installs HMCTR on a lab host: release binaries to /usr/local/bin, config to /etc/hmctr and the
# udev rules (both kept if already there), systemd units, the hmctr user, and the state directory.
#   sudo scripts/install.sh [--prefix DIR] [--no-build]
# Then: systemctl daemon-reload && systemctl enable --now hmctr.target
set -euo pipefail
cd "$(dirname "$0")/.."
prefix=/usr/local
build=1
while [ $# -gt 0 ]; do
  case "$1" in
    --prefix) prefix="$2"; shift 2 ;;
    --no-build) build=0; shift ;;
    *) echo "usage: $0 [--prefix DIR] [--no-build]" >&2; exit 2 ;;
  esac
done
[ "$(id -u)" = 0 ] || { echo "install.sh: run as root (it creates a user and writes /etc)" >&2; exit 1; }
[ "$build" = 1 ] && cargo build --release --workspace --bins
bins=(hmctr-servo hmctr-minimaster hmctr-executive hmctr-assist hmctr-sensor-head hmctr-autoscan hmctr-sim hmctl)
for b in "${bins[@]}"; do install -D -m 0755 "target/release/$b" "$prefix/bin/$b"; done
# No dialout: the udev rules give the lab's serial devices to the group hmctr, and the units allow
# no other device.
id hmctr >/dev/null 2>&1 || useradd --system --home-dir /var/lib/hmctr --shell /usr/sbin/nologin hmctr
# State (the executive's journal): the lab's user writes, the hmctr group reads, others nothing.
install -d -o hmctr -g hmctr -m 0750 /var/lib/hmctr
# The lab's shared memory is owner-only (iceoryx2): operators in the hmctr group run hmctl as
# the lab's user, `sudo -u hmctr hmctl …`; nobody else reaches the lab.
if [ -d /etc/sudoers.d ]; then
  printf '%%hmctr ALL=(hmctr) NOPASSWD: %s/bin/hmctl\n' "$prefix" > /etc/sudoers.d/hmctl
  chmod 0440 /etc/sudoers.d/hmctl
fi
install -d -m 0755 /etc/hmctr
for f in config/*.toml; do
  dest="/etc/hmctr/$(basename "$f")"
  [ -e "$dest" ] || install -m 0644 "$f" "$dest"
done
cp -rn config/plans config/operator config/scene config/models /etc/hmctr/ 2>/dev/null || true
# The paths the units name that must exist before they start, now and at every boot.
install -D -m 0644 config/tmpfiles.d/hmctr.conf /etc/tmpfiles.d/hmctr.conf
command -v systemd-tmpfiles >/dev/null && systemd-tmpfiles --create /etc/tmpfiles.d/hmctr.conf
# The serial devices' stable names (/dev/hmctr/arm, master, ptu, lrf), which the configs and the
# units' DeviceAllow= name. The site fills in its adapters' serial numbers: never overwritten.
rules=/etc/udev/rules.d/99-hmctr.rules
[ -e "$rules" ] || install -D -m 0644 config/udev/99-hmctr.rules "$rules"
if command -v udevadm >/dev/null && udevadm control --reload 2>/dev/null; then
  udevadm trigger --action=change --subsystem-match=tty
else
  echo "install.sh: udev is not running; $rules applies from the next boot" >&2
fi
for u in config/systemd/*; do
  sed "s|/usr/local/bin|$prefix/bin|g" "$u" > "/etc/systemd/system/$(basename "$u")"
done
install -D -m 0644 README.md "$prefix/share/doc/hmctr/README.md"
echo "installed. Add operators to the hmctr group (usermod -aG hmctr NAME); they run"
echo "  sudo -u hmctr hmctl status"
echo "Fill in the serial adapters' attributes in $rules (ls -l /dev/hmctr/ shows the names),"
echo "edit /etc/hmctr/*.toml (state_dir = /var/lib/hmctr), then:"
echo "  systemctl daemon-reload && systemctl enable --now hmctr.target"
