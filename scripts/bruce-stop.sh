#!/bin/sh
# Stop the BRUCE stack and ALWAYS end in damping.
#   1. stop the systemd service (SIGINT: the driver damps on its way out), unless --no-stop-service;
#   2. whatever happened, write torque_enable = 3 (hardware damping, latched) to every BEAR directly.
# BRUCE_BEAR_PORT overrides the port of config/hardware.toml; BRUCE_PYTHON the interpreter.
# Exit status: that of the damping write (non-zero means: the BEARs could not be reached -> use the E-STOP).
set -u
REPO="$(cd "$(dirname "$0")/.." && pwd)"
PY="${BRUCE_PYTHON:-python3}"
if [ "${1:-}" != "--no-stop-service" ]; then
    if command -v systemctl >/dev/null 2>&1 && systemctl is-active --quiet bruce.service 2>/dev/null; then
        systemctl stop bruce.service || echo "bruce-stop: could not stop bruce.service (continuing to damp)" >&2
    fi
fi
cd "$REPO" || exit 1
"$PY" -m bruce.hw.damp ${BRUCE_BEAR_PORT:+--port "$BRUCE_BEAR_PORT"}
rc=$?
if [ $rc -ne 0 ]; then
    echo "bruce-stop: DAMPING FAILED - press the hardware E-STOP" >&2
fi
exit $rc
