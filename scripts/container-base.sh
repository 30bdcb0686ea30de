#!/usr/bin/env bash
# The Debian base image the project's images build on where no image registry is reachable:
# `debootstrap --variant=minbase bookworm` from the machine's own apt mirror (read from its apt
# sources at run time, never written down here), imported into podman as
# localhost/agile-vla/debian:bookworm. Idempotent: an image already in podman's store is kept,
# and the rootfs tarball is cached under $AGILE_TOOLS so a wiped store re-imports in seconds.
#
# Prints the image's ID (a sha256 digest) on its last line: callers pin builds to it.
# Needs root, debootstrap and podman (scripts/container-test.sh installs them).
set -euo pipefail
TOOLS=${AGILE_TOOLS:-/var/tmp/agile-vla-tools}
IMAGE=localhost/agile-vla/debian:bookworm
TARBALL=$TOOLS/debian-bookworm-minbase.tar

if ! podman image exists "$IMAGE"; then
  if [ ! -s "$TARBALL" ]; then
    # The first deb URI of the machine's apt sources (deb822 or one-line format).
    mirror=$(
      { grep -hs '^URIs:' /etc/apt/sources.list.d/*.sources || true
        grep -hs '^deb ' /etc/apt/sources.list /etc/apt/sources.list.d/*.list || true
      } | awk '$1 == "URIs:" {print $2} $1 == "deb" {print ($2 ~ /^\[/ ? $3 : $2)}' |
        grep -v security | head -1
    )
    if [ -z "$mirror" ]; then
      echo "no Debian mirror in /etc/apt/sources.list*: cannot debootstrap a base image" >&2
      exit 1
    fi
    rootfs=$(mktemp -d "$TOOLS/rootfs.XXXXXX")
    trap 'rm -rf "$rootfs"' EXIT
    echo "debootstrap bookworm (minbase) from $mirror" >&2
    debootstrap --variant=minbase bookworm "$rootfs" "$mirror" >&2
    # Nothing of the build host's apt lists or caches belongs in an image.
    rm -rf "$rootfs"/var/lib/apt/lists/* "$rootfs"/var/cache/apt/*.bin "$rootfs"/var/cache/apt/archives/*.deb
    tar -C "$rootfs" --numeric-owner -cf "$TARBALL.partial" .
    mv "$TARBALL.partial" "$TARBALL"
  fi
  podman import --change 'CMD ["/bin/bash"]' "$TARBALL" "$IMAGE" >&2
fi
podman image inspect --format '{{.Id}}' "$IMAGE"
