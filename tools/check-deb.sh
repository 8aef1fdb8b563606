#!/usr/bin/env bash
# Checks a built forcegate .deb without installing it: extracts it with dpkg-deb into a
# temporary directory (and unpacks it with dpkg into a private root), checks the layout
# (binary, units, sysusers, /etc/forcegate/cell.toml and the conffiles list, controller
# XMLs, KRL templates, gateway configs), parses every shipped TOML with a strict TOML parser
# (Python's tomllib), validates the shipped cell.toml with the extracted binary's
# `check-config` (its /usr/share/forcegate paths pointing into the extracted tree; no socket
# is opened, no traffic is sent), runs the postinst against stub commands (the user is
# created, nothing is enabled), and runs `systemd-analyze verify` on the units where it is
# available.
#
#   tools/check-deb.sh [target/debian/forcegate_*.deb]
set -euo pipefail
cd "$(dirname "$0")/.."

deb="${1:-}"
if [ -z "$deb" ]; then
  # The newest package cargo deb wrote.
  deb="$(find target/debian -maxdepth 1 -name 'forcegate_*.deb' -printf '%T@ %p\n' 2>/dev/null \
    | sort -rn | head -n 1 | cut -d' ' -f2- || true)"
fi
if [ -z "$deb" ] || [ ! -f "$deb" ]; then
  echo "check-deb: no package given and none in target/debian (run cargo deb first)" >&2
  exit 1
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
root="$work/root"
control="$work/control"
failures=0
fail() {
  echo "check-deb: FAIL: $*" >&2
  failures=$((failures + 1))
}
ok() { echo "check-deb: ok: $*"; }

echo "check-deb: $deb"
dpkg-deb --info "$deb" >/dev/null || { echo "check-deb: dpkg-deb cannot read $deb" >&2; exit 1; }
dpkg-deb -x "$deb" "$root"
dpkg-deb -e "$deb" "$control"

# --- control fields
for field in Package Version Architecture Maintainer Description Depends; do
  value="$(dpkg-deb -f "$deb" "$field")"
  [ -n "$value" ] || fail "control field $field is empty"
done
[ "$(dpkg-deb -f "$deb" Package)" = forcegate ] || fail "Package is not forcegate"

# --- layout: path and mode
expect() { # PATH MODE
  local path="$root$1"
  if [ ! -f "$path" ]; then
    fail "$1 missing"
    return
  fi
  local mode
  mode="$(stat -c '%a' "$path")"
  [ "$mode" = "$2" ] || fail "$1 has mode $mode, expected $2"
}
expect /usr/bin/forcegate 755
expect /usr/lib/systemd/system/forcegate.service 644
expect /usr/lib/systemd/system/forcegate@.service 644
expect /usr/lib/sysusers.d/forcegate.conf 644
expect /etc/forcegate/cell.toml 644
for f in rsi_configs/krc2/*.xml rsi_configs/krc4/*.xml; do
  expect "/usr/share/forcegate/${f#rsi_configs/}" 644
done
for f in rsi_configs/krl/* rsi_configs/gateway/*.toml rsi_configs/scenarios/*.toml rsi_configs/virtual/*.toml; do
  expect "/usr/share/forcegate/${f#rsi_configs/}" 644
done
expect /usr/share/doc/forcegate/README.md 644
for f in docs/*.md; do
  expect "/usr/share/doc/forcegate/$f" 644
done
cmp -s rsi_configs/deploy/cell.toml "$root/etc/forcegate/cell.toml" \
  || fail "/etc/forcegate/cell.toml differs from rsi_configs/deploy/cell.toml"
for s in postinst prerm postrm; do
  if [ -x "$control/$s" ]; then
    sh -n "$control/$s" || fail "maintainer script $s: syntax"
  else
    fail "maintainer script $s missing or not executable"
  fi
done
if [ "$failures" -eq 0 ]; then ok "layout ($(find "$root" -type f | wc -l) files)"; fi

# --- conffiles: exactly the cell config
conffiles="$(cat "$control/conffiles" 2>/dev/null || true)"
if [ "$conffiles" = "/etc/forcegate/cell.toml" ]; then
  ok "conffiles: $conffiles"
else
  fail "conffiles is '${conffiles//$'\n'/ }', expected /etc/forcegate/cell.toml"
fi

# --- the units run the packaged binary with the packaged config
grep -qx 'ExecStart=/usr/bin/forcegate serve --config /etc/forcegate/cell.toml' \
  "$root/usr/lib/systemd/system/forcegate.service" || fail "forcegate.service: ExecStart"
grep -qx 'ExecStart=/usr/bin/forcegate serve --config /etc/forcegate/%i.toml' \
  "$root/usr/lib/systemd/system/forcegate@.service" || fail "forcegate@.service: ExecStart"
for u in forcegate.service forcegate@.service; do
  for key in Type=notify WatchdogSec= Restart=on-failure User=forcegate; do
    grep -q "^$key" "$root/usr/lib/systemd/system/$u" || fail "$u: no $key"
  done
done

# --- every shipped TOML parses with a strict third-party parser
if python3 -c 'import tomllib' 2>/dev/null; then
  if find "$root" -name '*.toml' -print0 | xargs -0 python3 -c '
import sys, tomllib
bad = 0
for p in sys.argv[1:]:
    try:
        with open(p, "rb") as f:
            tomllib.load(f)
    except Exception as e:
        print(f"check-deb: FAIL: {p}: {e}", file=sys.stderr)
        bad += 1
sys.exit(1 if bad else 0)
'; then
    ok "TOML files parse (tomllib)"
  else
    fail "a shipped TOML file does not parse"
  fi
else
  echo "check-deb: skip: python3 tomllib unavailable (Python < 3.11), TOML not re-parsed"
fi

# --- the binary runs
bin="$root/usr/bin/forcegate"
"$bin" --version >/dev/null || fail "forcegate --version"

# --- every /usr/share/forcegate path that cell.toml names is in the package
cell="$root/etc/forcegate/cell.toml"
while IFS= read -r p; do
  [ -f "$root$p" ] || fail "cell.toml names $p, which the package does not ship"
done < <(grep -o '"/usr/share/forcegate/[^"]*"' "$cell" | tr -d '"')

# --- record.dir is a directory the unit creates and may write (ProtectSystem=strict makes
# everything else read-only; a mismatch would only show when the first session records).
record_dir="$(sed -n '/^\[record\]/,/^\[/s/^dir = "\(.*\)"/\1/p' "$cell")"
state_dirs="$(sed -n 's/^StateDirectory=//p' "$root/usr/lib/systemd/system/forcegate.service")"
case " $state_dirs " in
  *" ${record_dir#/var/lib/} "*) ok "record.dir $record_dir is a StateDirectory of forcegate.service" ;;
  *) fail "cell.toml record.dir = '$record_dir' is not among forcegate.service's StateDirectory=$state_dirs" ;;
esac

# --- check-config on the shipped cell.toml, as shipped (placeholder addresses), with the
# XML from the extracted tree and the recordings in a scratch directory. check-config
# opens no socket: the placeholder addresses are only parsed and validated.
xml="$(grep -o '^ethernet_config = "/usr/share/forcegate/[^"]*"' "$cell" | cut -d'"' -f2)"
[ -n "$xml" ] || fail "cell.toml: no absolute rsi.ethernet_config under /usr/share/forcegate"
mkdir -p "$work/recordings"
if out="$("$bin" check-config "$cell" --rsi-config "$root$xml" --record "$work/recordings" 2>&1)"; then
  ok "check-config cell.toml (as shipped): $(echo "$out" | head -n 1)"
else
  echo "$out" >&2
  fail "check-config on the shipped cell.toml"
fi
# ... and filled in for a loopback trial (as docs/operations.md's loopback recipe).
if out="$("$bin" check-config "$cell" --rsi-config "$root$xml" --record "$work/recordings" \
    --listen 127.0.0.1:0 --sensor 127.0.0.1:49152 --allow 127.0.0.1 2>&1)"; then
  ok "check-config cell.toml (loopback addresses): $(echo "$out" | head -n 1)"
else
  echo "$out" >&2
  fail "check-config on cell.toml with loopback addresses"
fi
# ... and the packaged gateway configs, whose relative XML paths must resolve in the tree
# (--allow-unstable: the paper's impedance parameters are unstable on the paper's cell,
# which serve refuses without it; that is the point of that example, not a packaging fault).
for g in "$root"/usr/share/forcegate/gateway/*.toml; do
  if out="$("$bin" check-config "$g" --no-record --sensor 127.0.0.1:49152 --allow 127.0.0.1 \
      --listen 127.0.0.1:0 --allow-unstable 2>&1)"; then
    ok "check-config gateway/$(basename "$g")"
  else
    echo "$out" >&2
    fail "check-config on the packaged gateway/$(basename "$g")"
  fi
done

# --- dpkg itself accepts the archive: unpacked (no maintainer script runs at --unpack; this
# package has no preinst) into a private root with its own empty dpkg database, it registers
# /etc/forcegate/cell.toml as its conffile.
droot="$work/dpkg-root"
mkdir -p "$droot/var/lib/dpkg/info" "$droot/var/lib/dpkg/updates" "$droot/var/lib/dpkg/triggers"
: >"$droot/var/lib/dpkg/status"
if [ -e "$control/preinst" ]; then
  fail "a preinst would run at unpack; extend this check before adding one"
elif dpkg --root="$droot" --force-depends --unpack "$deb" >"$work/dpkg.log" 2>&1 \
    && dpkg --root="$droot" -s forcegate | grep -q '^ /etc/forcegate/cell.toml '; then
  ok "dpkg --unpack into a private root: conffile /etc/forcegate/cell.toml registered"
else
  cat "$work/dpkg.log" >&2
  fail "dpkg --unpack into a private root"
fi

# --- postinst, run against stub commands (nothing on this machine changes): with no user
# forcegate it must create one through systemd-sysusers and the shipped sysusers file, and
# through adduser where systemd-sysusers is missing; with the user present, neither.
run_postinst() { # STUBS... ; prints the calls the script made
  local stubs="$work/stubs" calls="$work/calls"
  rm -rf "$stubs" && mkdir -p "$stubs" && : >"$calls"
  for tool in awk cat; do ln -s "$(command -v "$tool")" "$stubs/$tool"; done
  for stub in "$@"; do
    case "$stub" in
      getent-missing) printf '#!/bin/sh\nexit 2\n' >"$stubs/getent" ;;
      getent-present) printf '#!/bin/sh\necho "forcegate:x:999:999::/var/lib/forcegate:/usr/sbin/nologin"\n' >"$stubs/getent" ;;
      *) printf '#!/bin/sh\necho "%s $*" >>"%s"\n' "$stub" "$calls" >"$stubs/$stub" ;;
    esac
  done
  chmod +x "$stubs"/*
  PATH="$stubs" /bin/sh "$control/postinst" configure "" >/dev/null
  tr '\n' ';' <"$calls"
}
calls="$(run_postinst getent-missing systemd-sysusers adduser systemctl)"
case "$calls" in
  "systemd-sysusers /usr/lib/sysusers.d/forcegate.conf;"*) ;;
  *) fail "postinst without the user: expected systemd-sysusers /usr/lib/sysusers.d/forcegate.conf, got '$calls'" ;;
esac
calls="$(run_postinst getent-missing adduser systemctl)"
case "$calls" in
  "adduser --system --group --home /var/lib/forcegate --no-create-home forcegate;"*) ;;
  *) fail "postinst without systemd-sysusers: expected adduser --system …, got '$calls'" ;;
esac
calls="$(run_postinst getent-present systemd-sysusers adduser systemctl)"
case "$calls" in
  *sysusers*|*adduser*) fail "postinst with the user present still created one: '$calls'" ;;
esac
case "$calls" in
  *enable*|*start*) fail "postinst enables or starts a unit: '$calls'" ;;
esac
if grep -q '^u forcegate ' "$root/usr/lib/sysusers.d/forcegate.conf"; then
  ok "postinst creates the user forcegate (systemd-sysusers, else adduser), enables nothing"
else
  fail "sysusers.d/forcegate.conf declares no user forcegate"
fi

# --- systemd-analyze verify. It checks that ExecStart's binary exists, so the checked
# copies run the extracted binary; anything it prints (unknown keys are only warnings,
# exit 0) counts as a failure.
if command -v systemd-analyze >/dev/null 2>&1; then
  units="$work/units"
  mkdir -p "$units"
  for u in forcegate.service forcegate@.service; do
    sed "s|/usr/bin/forcegate|$bin|" "$root/usr/lib/systemd/system/$u" >"$units/$u"
  done
  cp "$units/forcegate@.service" "$units/forcegate@robot1.service"
  if out="$(cd "$units" && systemd-analyze verify --man=no ./forcegate.service \
      ./forcegate@.service ./forcegate@robot1.service 2>&1)" && [ -z "$out" ]; then
    ok "systemd-analyze verify forcegate.service forcegate@.service forcegate@robot1.service"
  else
    echo "$out" >&2
    fail "systemd-analyze verify"
  fi
else
  echo "check-deb: skip: systemd-analyze not available, units not verified"
fi

if [ "$failures" -ne 0 ]; then
  echo "check-deb: $failures check(s) failed" >&2
  exit 1
fi
echo "check-deb: all checks passed"
