#!/bin/sh
# One-time setup of the robot's mini PC (run as root: `sudo scripts/setup-robot-pc.sh [USER]`).
#   - udev rules: /dev/bruce-bear, /dev/bruce-sense, FTDI latency timer 1 ms (applied by udev, no password ever);
#   - CPU governor "performance" at every boot (oneshot unit);
#   - the bruce.service unit (bruce launch robot at boot; not enabled unless --enable is given);
#   - USER added to the dialout group (serial ports);
#   - with --can: bruce-can.service (SocketCAN can0 up at 1 Mbit/s) for the CAN actuator backend.
# No password is stored or piped anywhere: the script refuses to run without root instead.
set -eu
if [ "$(id -u)" -ne 0 ]; then
    echo "setup-robot-pc: run as root, e.g. sudo $0 USER [--enable] [--can]" >&2
    exit 2
fi
REPO="$(cd "$(dirname "$0")/.." && pwd)"
USER_NAME="${1:-${SUDO_USER:-}}"
ENABLE="no"
CAN="no"
for a in "$@"; do
    [ "$a" = "--enable" ] && ENABLE="yes"
    [ "$a" = "--can" ] && CAN="yes"
done
if [ -z "$USER_NAME" ] || [ "${USER_NAME#--}" != "$USER_NAME" ]; then
    echo "setup-robot-pc: give the user that runs the robot: sudo $0 USER" >&2
    exit 2
fi
BRUCE_BIN="$(su - "$USER_NAME" -c 'command -v bruce' 2>/dev/null || true)"
[ -n "$BRUCE_BIN" ] || BRUCE_BIN="$(command -v bruce || echo /usr/local/bin/bruce)"

install -m 0644 "$REPO/scripts/99-bruce.rules" /etc/udev/rules.d/99-bruce.rules
udevadm control --reload-rules
udevadm trigger --subsystem-match=tty --subsystem-match=usb-serial || true
# apply the latency timer now too, for adapters already plugged in
for f in /sys/bus/usb-serial/devices/*/latency_timer; do [ -w "$f" ] && echo 1 > "$f"; done

install -m 0644 "$REPO/scripts/bruce-cpu-performance.service" /etc/systemd/system/bruce-cpu-performance.service
sed -e "s|@USER@|$USER_NAME|g" -e "s|@BRUCE@|$BRUCE_BIN|g" -e "s|@REPO@|$REPO|g" \
    "$REPO/scripts/bruce.service.in" > /etc/systemd/system/bruce.service
chmod 0644 /etc/systemd/system/bruce.service
chmod 0755 "$REPO/scripts/bruce-stop.sh"
usermod -a -G dialout "$USER_NAME"
systemctl daemon-reload
systemctl enable --now bruce-cpu-performance.service
if [ "$CAN" = "yes" ]; then
    install -m 0644 "$REPO/scripts/bruce-can.service" /etc/systemd/system/bruce-can.service
    systemctl daemon-reload
    systemctl enable bruce-can.service
    echo "bruce-can.service enabled (can0 at 1 Mbit/s when the adapter appears)"
fi
if [ "$ENABLE" = "yes" ]; then
    systemctl enable bruce.service
    echo "bruce.service enabled: the stack starts at boot"
else
    echo "bruce.service installed (not enabled); start: systemctl start bruce; at boot: systemctl enable bruce"
fi
echo "done. Check: ls -l /dev/bruce-bear /dev/bruce-sense; cat /sys/bus/usb-serial/devices/*/latency_timer"
