#!/usr/bin/env bash
# Issue 18's five pass cells over loopback sockets, in real time: for each cell
# `serve --config CONFIG` (default rsi_configs/gateway/follow_surface.toml) and
# `sim --scenario rsi_configs/scenarios/pass_<cell>.toml` (mock KR C2 at 12 ms with
# the robot program's LIN + RDT emulator), one after the other; prints the pass
# metrics the simulated cell measured (RMS and max |F − F_d| from motion start to
# stop, contact losses) and the mock's late replies.
#
# The force over sockets is a real-time property: it depends on the build and on
# the machine's load (a starved cell reads far worse), so it is measured here, not
# asserted in a test. Usage:
#   tools/pass-sockets.sh [CONFIG]            FORCEGATE=target/release/forcegate by default
set -euo pipefail
cd "$(dirname "$0")/.."
FG=${FORCEGATE:-target/release/forcegate}
CONFIG=${1:-rsi_configs/gateway/follow_surface.toml}
[ -x "$FG" ] || { echo "no $FG: cargo build --release --bin forcegate (or set FORCEGATE)" >&2; exit 2; }
PORT=${PORT:-47610}
tmp=$(mktemp -d)
trap 'kill "${serve_pid:-}" 2>/dev/null || true; rm -rf "$tmp"' EXIT
printf '%-22s %8s %8s %7s %6s\n' cell "RMS N" "max N" losses late
for cell in pad_rising_5deg stiff_rising_3deg descent_5deg cylinder_crest flat_friction; do
    state="$tmp/state-$PORT"
    "$FG" serve --config "$CONFIG" --listen "127.0.0.1:$PORT" --sensor "127.0.0.1:$((PORT + 1))" \
        --allow 127.0.0.1 --no-record --set "rsi.state_file=\"$state\"" >"$tmp/serve.log" 2>&1 &
    serve_pid=$!
    # serve is ready once it waits for the sensor (the RSI socket is bound by then).
    for _ in $(seq 100); do
        grep -q "waiting up to" "$tmp/serve.log" && break
        sleep 0.1
    done
    "$FG" sim --scenario "rsi_configs/scenarios/pass_$cell.toml" --gateway "127.0.0.1:$PORT" \
        --sensor-listen "127.0.0.1:$((PORT + 1))" --set robot.max_late_consecutive=1000 \
        --set robot.max_late_percent=100 --json >"$tmp/sim.json" 2>"$tmp/sim.log" || true
    kill -INT "$serve_pid" 2>/dev/null || true
    wait "$serve_pid" 2>/dev/null || true
    python3 - "$tmp/sim.json" "$cell" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
p = d["metrics"].get("pass") or {}
print(f"{sys.argv[2]:<22} {p.get('rms_error_n', float('nan')):8.2f} {p.get('max_error_n', float('nan')):8.2f} "
      f"{p.get('contact_losses', -1):7d} {d['mock']['late']:6d}")
PY
    PORT=$((PORT + 2))
done
