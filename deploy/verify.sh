#!/usr/bin/env bash
# Check the systemd units of deploy/systemd/ with `systemd-analyze verify`, rendered exactly as
# deploy/install.sh installs them (/opt/hfpc replaced by the install prefix) for a prefix whose
# bin/ holds the built binaries.
#   deploy/verify.sh [BIN_DIR]     (default: target/release, else target/debug)
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
bin="${1:-}"
if [ -z "$bin" ]; then
  if [ -x "$here/target/release/hfpc-plant" ]; then bin="$here/target/release"; else bin="$here/target/debug"; fi
fi
bin="$(cd "$bin" && pwd)"
if ! command -v systemd-analyze >/dev/null; then
  echo "systemd-analyze not found: install it (Debian/Ubuntu: apt-get install -y systemd)" >&2
  exit 1
fi
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp/prefix/bin" "$tmp/units"
for b in hfpc hfpc-plant hfpc-controller hfpc-estimator; do
  [ -x "$bin/$b" ] || { echo "$bin/$b missing: cargo build --bins first" >&2; exit 1; }
  ln -s "$bin/$b" "$tmp/prefix/bin/$b"
done
for u in "$here"/deploy/systemd/*.service "$here"/deploy/systemd/*.target; do
  sed "s#/opt/hfpc#$tmp/prefix#g" "$u" > "$tmp/units/$(basename "$u")"
done
bash -n "$here/deploy/install.sh"
grep -q '^KERNEL=="cpu_dma_latency", GROUP="hfpc", MODE="0660"$' "$here/deploy/udev/60-hfpc-cpu-latency.rules"
systemd-analyze verify --man=no "$tmp"/units/*
echo "deploy/systemd: systemd-analyze verify passed ($(ls "$tmp/units" | wc -l) units)"
