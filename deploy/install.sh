#!/usr/bin/env bash
# Install hfpc's binaries, config and systemd units on this machine (run as root).
#   deploy/install.sh [PREFIX]     (default PREFIX=/opt/hfpc; config goes to /etc/hfpc)
# docs/deploy.md explains the units, the real-time limits and how to run with hardware.
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
prefix="${1:-/opt/hfpc}"
cd "$here"
cargo build --release --bins
# The services run as one system user (iceoryx2's shared memory is mode 0600).
if ! id hfpc >/dev/null 2>&1; then
  useradd --system --no-create-home --shell /usr/sbin/nologin hfpc
fi
install -d "$prefix/bin" "$prefix/docs" /etc/hfpc/robots
for b in hfpc hfpc-plant hfpc-controller hfpc-estimator; do
  install -m 0755 "target/release/$b" "$prefix/bin/$b"
done
# Keep a config the operator has edited.
if [ ! -e /etc/hfpc/paper.toml ]; then
  install -m 0644 config/paper.toml /etc/hfpc/paper.toml
fi
install -m 0644 config/robots/* /etc/hfpc/robots/
# The hfpc user may hold the CPU latency request (runtime.<role>.idle_exit_latency_max_s).
install -m 0644 deploy/udev/60-hfpc-cpu-latency.rules /etc/udev/rules.d/
if command -v udevadm >/dev/null; then
  udevadm control --reload && udevadm trigger --sysname-match=cpu_dma_latency || true
fi
cp -r docs/. "$prefix/docs/"
for u in deploy/systemd/*.service deploy/systemd/*.target; do
  sed "s#/opt/hfpc#$prefix#g" "$u" > "/etc/systemd/system/$(basename "$u")"
done
systemd-analyze verify /etc/systemd/system/hfpc*.service /etc/systemd/system/hfpc.target
systemctl daemon-reload
echo "installed; start with: systemctl start hfpc.target"
echo "watch with: sudo -u hfpc $prefix/bin/hfpc stats --config /etc/hfpc/paper.toml"
echo "e-stop:     sudo -u hfpc $prefix/bin/hfpc estop --config /etc/hfpc/paper.toml"
