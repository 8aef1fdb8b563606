#!/usr/bin/env bash
# tools/check-recording.py on bad files beside a good one (GOOD.mcap): every
# bad file is one line naming it, the good one is still checked ("ok"), exit 1.
# CI runs this after checking the served recording.
set -euo pipefail
good="$1"
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
size=$(stat -c %s "$good")
: >"$dir/zero.mcap"
head -c $((size / 2)) "$good" >"$dir/half.mcap"
head -c $((size - 1)) "$good" >"$dir/last-byte.mcap"
printf 'hello\n' >"$dir/text.mcap"
head -c 5000 /dev/urandom >"$dir/garbage.mcap"
bad=(zero half last-byte text garbage)
set +e
python3 "$(dirname "$0")/check-recording.py" "$dir/zero.mcap" "$dir/half.mcap" "$good" \
  "$dir/last-byte.mcap" "$dir/text.mcap" "$dir/garbage.mcap" >"$dir/out" 2>"$dir/err"
rc=$?
set -e
fail() { echo "check-recording-bad: $*" >&2; cat "$dir/out" "$dir/err" >&2; exit 1; }
[ "$rc" = 1 ] || fail "exit $rc, expected 1"
grep -q "Traceback" "$dir/err" && fail "a traceback"
[ "$(wc -l <"$dir/err")" = "${#bad[@]}" ] || fail "not one line per bad file"
for b in "${bad[@]}"; do
  grep -q "^$dir/$b.mcap: " "$dir/err" || fail "$b.mcap not named"
done
grep -q "^$good: ok" "$dir/out" || fail "the good file was not checked"
echo "check-recording-bad: ok (${#bad[@]} bad files, one line each; the good one checked)"
