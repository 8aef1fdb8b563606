#!/usr/bin/env bash
# Late replies with the live view under hostile clients — a measurement, not a
# test (a late reply on a loaded machine is timing, see tests/live_view.rs):
# `serve --live` with the damping law against `sim` (mock KR C2 at 12 ms + RDT
# emulator, fig12 scenario) while one Foxglove client reads everything, one
# subscribes and never reads (4 KiB receive buffer) and one connects, reads and
# resets its connection over and over; then the same run without --live. Prints
# both session reports' late / answered / telegrams / max turnaround and the
# live view's counters. Loopback only.
#
#   tools/live-view-late.sh [SECONDS]      (default 20: the scenario's duration)
#
# Uses target/release/forcegate if it exists, else target/debug/forcegate (say
# which in a report: a debug build's turnaround is not a release build's).
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-20}"
bin=target/release/forcegate
[[ -x "$bin" ]] || bin=target/debug/forcegate
[[ -x "$bin" ]] || { echo "build first: cargo build" >&2; exit 2; }
tmp="$(mktemp -d)"
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$tmp"' EXIT
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
echo "binary: $bin; load: $(cut -d' ' -f1-3 /proc/loadavg)" >&2

run() {  # run NAME [serve flags...]
    local name="$1"; shift
    local rsi sensor
    rsi="$(free_port)"; sensor="$(free_port)"
    "$bin" serve --config rsi_configs/gateway/damping.toml --listen "127.0.0.1:$rsi" \
        --sensor "127.0.0.1:$sensor" --allow 127.0.0.1 --no-record --json \
        --set rsi.realtime.fifo_priority=0 --set rsi.realtime.lock_memory=false "$@" \
        >"$tmp/$name.json" 2>"$tmp/$name.log" &
    local serve=$!
    # The RSI socket is bound once serve waits for the sensor (which sim emulates).
    for _ in $(seq 300); do
        grep -q 'waiting up to' "$tmp/$name.log" && break
        sleep 0.1
    done
    grep -q 'waiting up to' "$tmp/$name.log" || { cat "$tmp/$name.log" >&2; exit 1; }
    local live=""
    if [[ " $* " == *" --live "* ]]; then
        for _ in $(seq 100); do
            live="$(grep -o 'live view on ws://[^ ]*' "$tmp/$name.log" | head -1 | sed 's|.*ws://||')" || true
            [[ -n "$live" ]] && break
            sleep 0.1
        done
        [[ -n "$live" ]] || { cat "$tmp/$name.log" >&2; exit 1; }
        python3 tools/live/foxglove_client.py read "$live" "$((secs + 5))" >"$tmp/$name.reader" &
        python3 tools/live/foxglove_client.py stall "$live" "$((secs + 5))" &
        python3 tools/live/foxglove_client.py churn "$live" "$secs" >"$tmp/$name.churn" &
    fi
    "$bin" sim --scenario rsi_configs/scenarios/fig12_damping_free_space.toml \
        --set "duration=\"${secs}s\"" --gateway "127.0.0.1:$rsi" \
        --sensor-listen "127.0.0.1:$sensor" --json >"$tmp/$name.sim" 2>>"$tmp/$name.log" \
        || { echo "sim failed:" >&2; tail -5 "$tmp/$name.log" >&2; }
    kill -TERM "$serve"; wait "$serve" || true
    python3 - "$tmp/$name.json" "$name" <<'PY'
import json, sys
r = json.load(open(sys.argv[1])); s = r["session"]
print(f'{sys.argv[2]:>8}: late {s["late"]}, answered {s["answered"]}, telegrams {s["telegrams"]}, '
      f'backlog skipped {s["backlog_skipped"]}, max turnaround {s["max_turnaround_ns"]/1e3:.0f} µs, '
      f'live {json.dumps(r.get("live"))}')
PY
    if [[ -f "$tmp/$name.reader" ]]; then
        wait
        echo "          reader: $(cat "$tmp/$name.reader"); churn: $(cat "$tmp/$name.churn")"
    fi
}

run live --live 127.0.0.1:0
run baseline
