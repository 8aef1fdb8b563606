#!/usr/bin/env bash
# Two robots on one PC, in real time, on loopback: forcegate@robot1 and
# forcegate@robot2 as the systemd template runs them (`serve --config X.toml`),
# each against its own `forcegate sim` cell (mock KR C2 at the real 12 ms cycle
# + RDT emulator sharing one simulated world), side by side. Prints, per robot,
# telegrams / answered / skipped (found queued behind a newer telegram) / late
# (the gateway's count, from its recv, and the mock controller's, from its
# send), the turnaround p50 / p99 / max and the final force.
#
# "0 late each" is a timing goal, so it is measured here, not asserted in a
# test (tests/fleet.rs checks the same set-up for counts and physics only).
# The result depends on the build (FORCEGATE=target/release/forcegate for the
# shipped profile) and on what else the machine runs; report both with it.
#
#   tools/fleet.sh                  # 20 s of robot time, target/debug/forcegate
#   DURATION=60s PIN=0 tools/fleet.sh
#   FORCEGATE=target/release/forcegate tools/fleet.sh
#
# Environment: FORCEGATE (binary), DURATION (robot time per cell, default 20s),
# PIN (1: robot1's gateway — its cycle thread and the process — on CPU 0,
# robot2's on CPU 1: rsi.realtime.cpu plus taskset, as CPUAffinity= does under
# systemd; the sim cells stay unpinned; 0: off),
# BASE_PORT (default 50100: robot N uses BASE_PORT+10N .. +2 on 127.0.0.1).
# Only loopback addresses are used; every process is stopped at the end.
set -euo pipefail
cd "$(dirname "$0")/.."

BIN=${FORCEGATE:-target/debug/forcegate}
DURATION=${DURATION:-20s}
PIN=${PIN:-1}
BASE_PORT=${BASE_PORT:-50100}
SCENARIO=rsi_configs/scenarios/fig12_damping_free_space.toml
[ -x "$BIN" ] || { echo "fleet.sh: $BIN not built (cargo build)" >&2; exit 2; }
command -v python3 >/dev/null || { echo "fleet.sh: needs python3" >&2; exit 2; }

DIR=$(mktemp -d /tmp/forcegate-fleet.XXXXXX)
PIDS=()
cleanup() {
    for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
    wait 2>/dev/null || true
}
trap cleanup EXIT
XML=$(realpath rsi_configs/krc2/ethernet_udp.xml)
NCPU=$(nproc)

# robotN.toml: the shipped damping config with this robot's ports, sensor,
# metrics address, record dir and state file (docs/operations.md, "Several
# robots on one PC"); no IPOC clock check is needed: the mock runs in real time.
config() { # name rsi sensor metrics cpu
    local name=$1 rsi=$2 sensor=$3 metrics=$4 cpu=$5
    local pin=""
    [ "$PIN" = 1 ] && pin="cpu = $cpu"
    sed -e "s|^ethernet_config = .*|ethernet_config = \"$XML\"\nlisten = \"127.0.0.1:$rsi\"\nstate_file = \"$DIR/$name.state\"|" \
        -e 's|^allow = \[\]|allow = ["127.0.0.1"]|' \
        -e 's|^fifo_priority = 80|fifo_priority = 0|' \
        -e 's|^lock_memory = true|lock_memory = false\n'"$pin"'|' \
        -e "s|^# address = \"192.168.1.1:49152\"|address = \"127.0.0.1:$sensor\"|" \
        rsi_configs/gateway/damping.toml > "$DIR/$name.toml"
    printf '\n[metrics]\nlisten = "127.0.0.1:%s"\n\n[record]\ndir = "%s"\n' \
        "$metrics" "$DIR/$name/recordings" >> "$DIR/$name.toml"
    mkdir -p "$DIR/$name/recordings"
}

for n in 1 2; do
    p=$((BASE_PORT + 10 * n))
    config "robot$n" "$p" "$((p + 1))" "$((p + 2))" "$(( (n - 1) % NCPU ))"
    "$BIN" check-config "$DIR/robot$n.toml" > /dev/null
done

for n in 1 2; do
    p=$((BASE_PORT + 10 * n))
    run=()
    [ "$PIN" = 1 ] && run=(taskset -c "$(( (n - 1) % NCPU ))")
    "${run[@]}" "$BIN" serve --config "$DIR/robot$n.toml" --json \
        > "$DIR/serve$n.json" 2> "$DIR/serve$n.log" &
    PIDS+=($!)
    SERVE[$n]=$!
    # The RSI socket is bound and the cycle thread runs once serve waits for its
    # sensor (which the cell's emulator is): only then may the controller send.
    for _ in $(seq 300); do
        grep -q "for the sensor at" "$DIR/serve$n.log" 2>/dev/null && break
        kill -0 "${SERVE[$n]}" 2>/dev/null || { cat "$DIR/serve$n.log" >&2; exit 1; }
        sleep 0.1
    done
    # The cells play the controllers and sensors, other machines on a cell: not pinned.
    "$BIN" sim --scenario "$SCENARIO" --set "duration=$DURATION" \
        --gateway "127.0.0.1:$p" --sensor-listen "127.0.0.1:$((p + 1))" --json \
        > "$DIR/sim$n.json" 2> "$DIR/sim$n.log" &
    PIDS+=($!)
    SIM[$n]=$!
done
for n in 1 2; do
    wait "${SIM[$n]}" || echo "fleet.sh: sim $n exited $? (see $DIR/sim$n.log)" >&2
done
# The restart gap (1.2 s at 12 ms) after the controllers went silent, so a
# clean stop clears each state record, then SIGTERM: the JSON reports.
sleep 1.5
for n in 1 2; do kill -TERM "${SERVE[$n]}"; done
for n in 1 2; do wait "${SERVE[$n]}" || echo "fleet.sh: serve $n exited $?" >&2; done
PIDS=()

python3 - "$DIR" "$BIN" "$DURATION" "$PIN" <<'EOF'
import json, sys
d, binary, duration, pin = sys.argv[1:]
print(f"forcegate fleet: 2 gateways side by side, {duration} of robot time each, {binary}, pinning {'on' if pin == '1' else 'off'}")
print(f"{'robot':8} {'telegrams':>9} {'answered':>8} {'skipped':>7} {'late(gw)':>8} {'late(krc)':>9} {'p50 µs':>8} {'p99 µs':>8} {'max µs':>8} {'final N':>8}  stopped")
for n in (1, 2):
    s = json.load(open(f"{d}/serve{n}.json"))
    m = json.load(open(f"{d}/sim{n}.json"))
    t = s["turnaround"]
    print(f"robot{n:<3} {s['session']['telegrams']:>9} {s['session']['answered']:>8} {s['session'].get('backlog_skipped', 0):>7} {s['session']['late']:>8} "
          f"{m['mock']['late']:>9} {t['p50_us']:>8.0f} {t['p99_us']:>8.0f} {t['max_us']:>8.0f} "
          f"{m['metrics']['final_force_n']:>8.1f}  {m['stopped'] or '-'}")
print("skipped: telegrams the gateway found queued behind a newer one when it woke (answered only the newest);")
print("late(gw) is measured from the gateway's recv, late(krc) by the mock controller from its send.")
print(f"files: {d}")
EOF
