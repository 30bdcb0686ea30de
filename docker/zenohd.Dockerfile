# zenohd 1.10.1, the Zenoh router, built from its crates.io release: for sites that cannot pull
# the Eclipse image (docker.io/eclipse/zenoh:1.10.1, compose's default). Same release as the
# zenoh crate the edge and station link, same command line: `-c /etc/zenoh/router.json5`.
#
# From source:
#   podman build -f docker/zenohd.Dockerfile -t agile-vla/zenohd:1.10.1 docker
# From a zenohd binary already built on a bookworm host (scripts/container-test.sh):
#   podman build -f docker/zenohd.Dockerfile --target zenohd-prebuilt -t agile-vla/zenohd:1.10.1 STAGE
#   where STAGE holds bin/zenohd
# The router's TLS files are mounted at /etc/zenoh/certs, its configuration at /etc/zenoh.

ARG RUST_IMAGE=docker.io/library/rust:1.95-bookworm
ARG RUNTIME_IMAGE=docker.io/library/debian:bookworm-slim

FROM ${RUST_IMAGE} AS build
RUN cargo install --locked zenohd --version 1.10.1 --root /stage

FROM ${RUNTIME_IMAGE} AS runtime
RUN useradd --system --uid 10001 --user-group --home-dir /var/lib/zenoh --shell /usr/sbin/nologin zenoh \
 && mkdir -p /etc/zenoh/certs /var/lib/zenoh \
 && chown zenoh:zenoh /var/lib/zenoh
WORKDIR /var/lib/zenoh
USER zenoh
EXPOSE 7447
# Healthy while the router accepts connections on its port (TLS or not, the TCP handshake).
HEALTHCHECK --interval=10s --timeout=5s --start-period=5s --retries=3 \
  CMD ["bash", "-c", "exec 3<>/dev/tcp/127.0.0.1/7447"]
ENTRYPOINT ["zenohd"]
CMD ["-c", "/etc/zenoh/router.json5"]

FROM runtime AS zenohd-prebuilt
COPY bin/zenohd /usr/local/bin/zenohd

FROM runtime AS zenohd
COPY --from=build /stage/bin/zenohd /usr/local/bin/zenohd
