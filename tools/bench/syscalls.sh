#!/usr/bin/env bash
# System calls per telegram of each thread of `forcegate serve`, at the real
# 12 ms pace, over loopback: starts the gateway (rsi_configs/gateway/none.toml
# on an ephemeral 127.0.0.1 port, --no-record), drives it with
# `forcegate mock-krc --cycles N`, and counts what `strace -f` saw per thread
# while the telegrams flowed. strace slows every system call down, so use it
# for counts only; CPU and wake-ups per telegram come from forcegate-bench
# (no tracer attached).
#
#   tools/bench/syscalls.sh [BINARY] [TELEGRAMS]
#
#   BINARY      the forcegate to measure (default target/release/forcegate)
#   TELEGRAMS   telegrams to count over (default 1000, i.e. 12 s)
#
# Needs strace and ptrace rights over one's own processes.
set -euo pipefail
cd "$(dirname "$0")/../.."
bin="${1:-target/release/forcegate}"
n="${2:-1000}"
tmp="$(mktemp -d /tmp/forcegate-syscalls.XXXXXX)"
gw=""
cleanup() {
    if [[ -n "$gw" ]] && kill -0 "$gw" 2>/dev/null; then
        kill -INT "$gw" 2>/dev/null || true
        wait "$gw" 2>/dev/null || true
    fi
    rm -rf "$tmp"
}
trap cleanup EXIT
"$bin" serve --config rsi_configs/gateway/none.toml --listen 127.0.0.1:0 --no-record \
    >"$tmp/serve.out" 2>"$tmp/serve.log" &
gw=$!
addr=""
for _ in $(seq 100); do
    addr="$(grep -o 'on 127\.0\.0\.1:[0-9]*' "$tmp/serve.log" | head -1 | cut -d' ' -f2 || true)"
    [[ -n "$addr" ]] && break
    sleep 0.1
done
[[ -n "$addr" ]] || { echo "serve did not report its address:" >&2; cat "$tmp/serve.log" >&2; exit 1; }
# Threads by id, named as the kernel has them (main, forcegate-ctl, rsi-cycle).
declare -A name
for t in /proc/"$gw"/task/*; do
    name[$(basename "$t")]="$(cat "$t/comm")"
done
strace -f -qq -o "$tmp/trace" -p "$gw" &
tracer=$!
sleep 0.5
"$bin" mock-krc --rsi-config rsi_configs/krc2/ethernet_udp.xml --gateway "$addr" \
    --cycles "$n" >"$tmp/mock.out" 2>"$tmp/mock.log"
kill -INT "$tracer" 2>/dev/null || true
wait "$tracer" 2>/dev/null || true
replies="$(grep -o '"replies": [0-9]*' "$tmp/mock.out" | tail -1 | grep -o '[0-9]*$')"
echo "binary $bin; $n telegrams sent, $replies replies; load $(cut -d' ' -f1-3 /proc/loadavg)"
# One line per thread: its calls per telegram, by call. `<... resumed>` lines
# belong to a call already counted.
awk -v n="$n" -v names="$(for k in "${!name[@]}"; do printf '%s=%s ' "$k" "${name[$k]}"; done)" '
    BEGIN { split(names, kv, " "); for (i in kv) { split(kv[i], p, "="); nm[p[1]] = p[2] } }
    $2 ~ /^<\.\.\./ { next }
    { call = $2; sub(/\(.*/, "", call); c[$1, call]++; t[$1]++ }
    END {
        for (k in c) { split(k, p, SUBSEP); line[p[1]] = line[p[1]] sprintf(" %s %.2f", p[2], c[k] / n) }
        for (tid in t) { printf "%-16s %6.2f per telegram:%s\n", (tid in nm ? nm[tid] : tid), t[tid] / n, line[tid]; all += t[tid] }
        printf "%-16s %6.2f per telegram\n", "all threads", all / n
    }' "$tmp/trace" | sort
