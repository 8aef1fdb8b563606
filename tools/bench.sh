#!/usr/bin/env bash
# The standard loopback table of docs/performance.md: the gateway (old poll
# loop and/or the current async server) against a bare UDP echo, interleaved
# in one run, at 12 ms, 4 ms and back to back, with and without SCHED_FIFO.
# Timing goals live here and in `cargo bench`, never in the tests.
#
#   tools/bench.sh [--old DIR] [-- BENCH-OPTIONS...]
#
#   --old DIR   also build and run the forcegate in the worktree DIR (e.g. the
#               pre-async loop: git worktree add --detach /tmp/old-loop e9f3e3a)
#   BENCH-OPTIONS are passed to forcegate-bench (defaults: --fifo both
#               --cycles 5000 --modes 12ms,4ms,b2b); see `--help` there.
#
# Builds only what is needed (release forcegate, the bench tool into the same
# target dir), prints the load average before the run, uses 127.0.0.1 only.
set -euo pipefail
cd "$(dirname "$0")/.."
old=""
while [[ $# -gt 0 ]]; do
    case "$1" in
        --old) old="$2"; shift 2 ;;
        --) shift; break ;;
        *) break ;;
    esac
done
cargo build --release --quiet --bin forcegate
cargo build --release --quiet --manifest-path tools/bench/Cargo.toml --target-dir target
gateways=(--gateway "new=$PWD/target/release/forcegate")
if [[ -n "$old" ]]; then
    (cd "$old" && cargo build --release --quiet --bin forcegate)
    gateways=(--gateway "old=$old/target/release/forcegate" "${gateways[@]}")
fi
echo "load: $(cut -d' ' -f1-3 /proc/loadavg) (2 vCPUs: re-run when this is well above 1)" >&2
if [[ $# -eq 0 ]]; then
    set -- --fifo both --cycles 5000
fi
# Back to back outruns a real controller's IPOC clock: the current build
# would take it for a forged burst (the pre-async loop has no such key).
if [[ -z "$old" ]]; then
    set -- --gateway-set rsi.clock_check=false "$@"
fi
exec target/release/forcegate-bench "${gateways[@]}" "$@"
