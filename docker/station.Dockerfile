# The workstation image: agile-station (recorder, model registry, deployment, certificates),
# ONNX Runtime 1.31.1 (CPU, from its PyPI wheel) and the base model, on Debian bookworm.
#
# From source (a machine that reaches a registry):
#   podman build -f docker/station.Dockerfile -t agile-vla/station .
# From binaries already built on a bookworm host (scripts/container-test.sh stages them):
#   podman build -f docker/station.Dockerfile --target station-prebuilt -t agile-vla/station STAGE
#   where STAGE holds bin/agile-station, lib/libonnxruntime.so.1.31.1, models/anchor-base.*
# Pin both bases by digest for a deployment (`podman image inspect --format '{{.Digest}}'`):
#   --build-arg RUST_IMAGE=docker.io/library/rust:1.95-bookworm@sha256:... \
#   --build-arg RUNTIME_IMAGE=docker.io/library/debian:bookworm-slim@sha256:...
# Nothing secret is in any layer: the station's signing key and TLS files are mounted at
# /etc/agile/keys, its configuration at /etc/agile, its data volume at /var/lib/agile.

ARG RUST_IMAGE=docker.io/library/rust:1.95-bookworm
ARG RUNTIME_IMAGE=docker.io/library/debian:bookworm-slim

FROM ${RUST_IMAGE} AS build
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3-pip \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
ENV CARGO_TARGET_DIR=/src/target
# The project's one profile (dev, dependencies optimised): the image runs what CI tests.
RUN ./scripts/fetch-onnxruntime.sh \
 && cargo build --locked --bin agile-station \
 && mkdir -p /stage/bin /stage/lib /stage/models \
 && cp target/debug/agile-station /stage/bin/ \
 && cp third_party/onnxruntime/libonnxruntime.so.1.31.1 /stage/lib/ \
 && cp models/anchor-base.onnx models/anchor-base.json /stage/models/

FROM ${RUNTIME_IMAGE} AS runtime
RUN useradd --system --uid 10001 --user-group --home-dir /var/lib/agile --shell /usr/sbin/nologin agile \
 && mkdir -p /etc/agile/keys /var/lib/agile/recordings /var/lib/agile/registry /usr/local/share/agile/models \
 && chown -R agile:agile /var/lib/agile
ENV ORT_DYLIB_PATH=/usr/local/lib/agile/libonnxruntime.so.1.31.1 \
    RUST_LOG=info,ort=warn
WORKDIR /var/lib/agile
VOLUME ["/var/lib/agile"]
USER agile
# Healthy while the station reaches the network its config names (the router, in a fleet).
HEALTHCHECK --interval=15s --timeout=10s --start-period=20s --retries=3 \
  CMD ["agile-station", "status", "--config", "/etc/agile/station.toml", "--listen-s", "0.5"]
ENTRYPOINT ["agile-station"]
CMD ["serve", "--config", "/etc/agile/station.toml"]

FROM runtime AS station-prebuilt
COPY bin/agile-station /usr/local/bin/agile-station
COPY lib/libonnxruntime.so.1.31.1 /usr/local/lib/agile/
COPY models/ /usr/local/share/agile/models/

FROM runtime AS station
COPY --from=build /stage/bin/agile-station /usr/local/bin/agile-station
COPY --from=build /stage/lib/libonnxruntime.so.1.31.1 /usr/local/lib/agile/
COPY --from=build /stage/models/ /usr/local/share/agile/models/
