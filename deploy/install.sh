#!/usr/bin/env bash
# Install hfpc's binaries, config and systemd units on this machine (run as root).
#   deploy/install.sh [PREFIX]     (default PREFIX=/opt/hfpc; config goes to /etc/hfpc)
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
prefix="${1:-/opt/hfpc}"
cd "$here"
cargo build --release --bins
install -d "$prefix/bin" "$prefix/docs" /etc/hfpc/robots
for b in hfpc hfpc-plant hfpc-controller hfpc-estimator; do
  install -m 0755 "target/release/$b" "$prefix/bin/$b"
done
install -m 0644 config/paper.toml /etc/hfpc/paper.toml
install -m 0644 config/robots/* /etc/hfpc/robots/
cp -r docs/. "$prefix/docs/"
for u in deploy/systemd/*.service deploy/systemd/*.target; do
  sed "s#/opt/hfpc#$prefix#g" "$u" > "/etc/systemd/system/$(basename "$u")"
done
systemctl daemon-reload
echo "installed; start with: systemctl start hfpc.target; watch with: $prefix/bin/hfpc stats"
