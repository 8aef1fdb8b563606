#!/usr/bin/env bash
# Turnaround benchmark: the gateway (zero-correction law) against the mock KR C2
# at a real cycle over loopback, then the gateway's histogram and the robot's
# late count. Timing goals live here, not in the tests.
#
#   tools/bench-turnaround.sh [CYCLE=12ms] [CYCLES=2500] [CONFIG=rsi_configs/gateway/none.toml]
#
# Prints the mock's JSON (late replies) and the gateway's report (turnaround
# p50/p99/max in µs). Uses 127.0.0.1 only.
set -euo pipefail
cd "$(dirname "$0")/.."
cycle=${1:-12ms}
cycles=${2:-2500}
config=${3:-rsi_configs/gateway/none.toml}
port=$(python3 -c 'import socket; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
cargo build --release --quiet
bin=target/release/forcegate
"$bin" serve --config "$config" --listen "127.0.0.1:$port" --no-record > /tmp/forcegate-bench-gw.json 2> /tmp/forcegate-bench-gw.err &
gw=$!
trap 'kill $gw 2>/dev/null || true' EXIT
sleep 0.3
"$bin" mock-krc --rsi-config rsi_configs/krc2/ethernet_udp.xml --gateway "127.0.0.1:$port" --cycle "$cycle" --cycles "$cycles"
kill -INT $gw
wait $gw || true
grep -E 'warning' /tmp/forcegate-bench-gw.err || true
python3 - <<'PY'
import json
r = json.load(open("/tmp/forcegate-bench-gw.json"))
t = r["turnaround"]
print(f"gateway: answered {r['session']['answered']}, late {r['session']['late']}, "
      f"turnaround p50 {t['p50_us']:.1f} µs, p99 {t['p99_us']:.1f} µs, max {t['max_us']:.1f} µs")
PY
