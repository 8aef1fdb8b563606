#!/usr/bin/env bash
# The standard tables of docs/performance.md. Timing goals live here and in
# `cargo bench`, never in the tests.
#
#   tools/bench.sh [--old DIR] [-- BENCH-OPTIONS...]
#
# The loopback table: the gateway (old poll loop and/or the current async
# server) against a bare UDP echo, interleaved in one run, at 12 ms, 4 ms and
# back to back, with and without SCHED_FIFO; CPU and wake-ups per telegram by
# thread.
#
#   --old DIR   also build and run the forcegate in the worktree DIR (e.g. the
#               pre-async loop: git worktree add --detach /tmp/old-loop e9f3e3a)
#   BENCH-OPTIONS are passed to forcegate-bench (defaults: --fifo both
#               --cycles 5000 --modes 12ms,4ms,b2b); see `--help` there.
#
#   tools/bench.sh lockstep [--base REV | --old-bin PATH] [--reps N] [--duration D] [SCENARIO]
#
# The lockstep speed: `forcegate experiment SCENARIO --set duration=D --json`
# (default rsi_configs/scenarios/fig12_damping_free_space.toml, 3600s) with
# the build of REV (default e5a3d1d, checked out with `git worktree add` into
# /tmp and built there, release, then removed with its target dir) and with
# the current tree, alternating, N times each (default 5): the median wall
# and user time of each, the ratio and the real-time factor, and whether the
# two JSON documents are byte-identical. --old-bin PATH uses a release
# forcegate kept from before instead of building REV (a copy in /tmp of the
# base's target/release/forcegate: no second 10-minute build on a shared
# machine); its row is then labelled with the file name.
#
# Builds only what is needed (release forcegate, the bench tool into the same
# target dir), prints the load average before the run, uses 127.0.0.1 only.
set -euo pipefail
cd "$(dirname "$0")/.."

if [[ "${1:-}" == "lockstep" ]]; then
    shift
    base="e5a3d1d"
    old_bin=""
    reps=5
    duration="3600s"
    scenario="rsi_configs/scenarios/fig12_damping_free_space.toml"
    while [[ $# -gt 0 ]]; do
        case "$1" in
            --base) base="$2"; shift 2 ;;
            --old-bin) old_bin="$2"; shift 2 ;;
            --reps) reps="$2"; shift 2 ;;
            --duration) duration="$2"; shift 2 ;;
            -*) echo "tools/bench.sh lockstep: unknown option $1" >&2; exit 2 ;;
            *) scenario="$1"; shift ;;
        esac
    done
    [[ "$reps" =~ ^[1-9][0-9]*$ ]] || { echo "--reps wants a positive whole number, not $reps" >&2; exit 2; }
    if [[ -n "$old_bin" ]]; then
        [[ -x "$old_bin" ]] || { echo "--old-bin $old_bin is not an executable" >&2; exit 2; }
        old_bin="$(cd "$(dirname "$old_bin")" && pwd)/$(basename "$old_bin")"
        rev="$(basename "$old_bin")"
    else
        rev="$(git rev-parse --short "$base^{commit}")"
    fi
    tmp="$(mktemp -d /tmp/forcegate-lockstep.XXXXXX)"
    cleanup() {
        git worktree remove --force "$tmp/base" 2>/dev/null || true
        rm -rf "$tmp"
        git worktree prune 2>/dev/null || true
    }
    trap cleanup EXIT
    if [[ -z "$old_bin" ]]; then
        echo "building $rev (git worktree in $tmp/base, its own target dir; removed after) and the current tree" >&2
        git worktree add --quiet --detach "$tmp/base" "$rev"
        (cd "$tmp/base" && cargo build --release --quiet --bin forcegate)
        old_bin="$tmp/base/target/release/forcegate"
    fi
    cargo build --release --quiet --bin forcegate
    new_bin="$PWD/target/release/forcegate"
    echo "load: $(cut -d' ' -f1-3 /proc/loadavg) (2 vCPUs: re-run when this is well above 1)" >&2
    echo "command: forcegate experiment $scenario --set duration=$duration --json" >&2
    # One run: "wall user" in seconds (bash's own timer, the run's output aside).
    one() {
        local TIMEFORMAT='%R %U'
        { time "$1" experiment "$scenario" --set "duration=$duration" --json >"$2" 2>>"$tmp/stderr"; } 2>&1
    }
    for i in $(seq "$reps"); do
        # Alternating, the old one first on odd repetitions.
        if (( i % 2 )); then
            one "$old_bin" "$tmp/old.json" >>"$tmp/old.times"
            one "$new_bin" "$tmp/new.json" >>"$tmp/new.times"
        else
            one "$new_bin" "$tmp/new.json" >>"$tmp/new.times"
            one "$old_bin" "$tmp/old.json" >>"$tmp/old.times"
        fi
    done
    median() { sort -g | awk '{v[NR] = $1} END {print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2}'; }
    ow="$(cut -d' ' -f1 "$tmp/old.times" | median)"; ou="$(cut -d' ' -f2 "$tmp/old.times" | median)"
    nw="$(cut -d' ' -f1 "$tmp/new.times" | median)"; nu="$(cut -d' ' -f2 "$tmp/new.times" | median)"
    secs="$(awk -v d="$duration" 'BEGIN {
        n = d + 0; u = d; sub(/^[0-9.]+/, "", u)
        f = (u == "ms") ? 0.001 : (u == "min") ? 60 : (u == "h") ? 3600 : 1
        print n * f }')"
    echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)" >&2
    printf '%-10s %-8s %10s %10s %16s   (%s runs each: wall s)\n' build rev "wall s" "user s" "real-time ×" "$reps"
    printf '%-10s %-8s %10.3f %10.3f %16.0f   %s\n' old "$rev" "$ow" "$ou" "$(awk -v s="$secs" -v w="$ow" 'BEGIN {print s / w}')" "$(cut -d' ' -f1 "$tmp/old.times" | tr '\n' ' ')"
    printf '%-10s %-8s %10.3f %10.3f %16.0f   %s\n' new "$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- src Cargo.toml Cargo.lock || echo +)" "$nw" "$nu" "$(awk -v s="$secs" -v w="$nw" 'BEGIN {print s / w}')" "$(cut -d' ' -f1 "$tmp/new.times" | tr '\n' ' ')"
    awk -v o="$ow" -v n="$nw" -v ou="$ou" -v nu="$nu" 'BEGIN {printf "old / new: %.2f× wall, %.2f× user (medians)\n", o / n, ou / nu}'
    if cmp -s "$tmp/old.json" "$tmp/new.json"; then
        echo "JSON output: byte-identical"
    else
        echo "JSON output: DIFFERS:"
        diff "$tmp/old.json" "$tmp/new.json" | head -20 || true
    fi
    exit 0
fi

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
