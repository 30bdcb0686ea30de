#!/usr/bin/env bash
# Debian's Chromium and ChromeDriver (packages chromium, chromium-driver) for the labeling page's
# browser test: /usr/bin/chromium, /usr/bin/chromedriver. Idempotent: installs only what is
# missing. Needs root (or sudo) for apt-get.
set -euo pipefail
if [ -x /usr/bin/chromium ] && [ -x /usr/bin/chromedriver ]; then
  echo "chromium ready: $(/usr/bin/chromium --version 2>/dev/null || echo /usr/bin/chromium)"
  exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null; then
    SUDO=sudo
  else
    echo "Chromium is missing and this user cannot install packages:" >&2
    echo "  as root: apt-get install -y chromium chromium-driver" >&2
    exit 1
  fi
fi
export DEBIAN_FRONTEND=noninteractive
if ! $SUDO apt-get install -y --no-install-recommends chromium chromium-driver; then
  # A fresh machine may have no package lists yet.
  $SUDO apt-get update
  $SUDO apt-get install -y --no-install-recommends chromium chromium-driver
fi
echo "chromium ready: $(/usr/bin/chromium --version)"
