#!/usr/bin/env bash
# Installs the system packages deeplight needs on a fresh Debian 12 (bookworm)
# machine: lavapipe from Mesa 25 (bookworm-backports), the Vulkan loader,
# validation layers, glslang, the X11 libraries winit loads at run time, and
# Xvfb with a window manager (openbox) for the viewer's minimise test.
# Idempotent; run as root.
set -euo pipefail

if [ "$(id -u)" -ne 0 ]; then
  echo "install-system-deps.sh: must run as root (apt-get install)" >&2
  exit 1
fi

# Mesa 22.3 in stock bookworm has no ray query and no descriptor indexing in
# lavapipe; bookworm-backports carries Mesa 25. Use the machine's own mirror.
mirror=""
if [ -f /etc/apt/sources.list.d/debian.sources ]; then
  mirror=$(awk '/^URIs:/ {print $2; exit}' /etc/apt/sources.list.d/debian.sources)
fi
if [ -z "$mirror" ] && [ -f /etc/apt/sources.list ]; then
  mirror=$(awk '/^deb / && $3 ~ /^bookworm$/ {print $2; exit}' /etc/apt/sources.list)
fi
mirror=${mirror:-http://deb.debian.org/debian}
backports=/etc/apt/sources.list.d/deeplight-bookworm-backports.list
if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
  echo "deb $mirror bookworm-backports main" > "$backports"
fi

export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends -t bookworm-backports mesa-vulkan-drivers
apt-get install -y -qq --no-install-recommends \
  libvulkan1 vulkan-tools vulkan-validationlayers glslang-tools spirv-tools \
  xvfb xauth x11-utils openbox libx11-6 libxcursor1 libxrandr2 libxi6 libx11-xcb1 libxkbcommon0 libxkbcommon-x11-0
