# The x86 edge image: agile-edge with the simulator (a simulated cell, `backend.kind = "sim"`,
# or the real drivers, `backend.kind = "real"`), ONNX Runtime 1.31.1 (CPU, from its PyPI wheel)
# and the base model, on Debian bookworm. The Jetson image is edge-l4t.Dockerfile.
#
# From source (a machine that reaches a registry):
#   podman build -f docker/edge.Dockerfile -t agile-vla/edge .
# From binaries already built on a bookworm host (scripts/container-test.sh stages them):
#   podman build -f docker/edge.Dockerfile --target edge-prebuilt -t agile-vla/edge STAGE
#   where STAGE holds bin/agile-edge, lib/libonnxruntime.so.1.31.1, models/anchor-base.*
# Pin both bases by digest for a deployment (`podman image inspect --format '{{.Digest}}'`):
#   --build-arg RUST_IMAGE=docker.io/library/rust:1.95-bookworm@sha256:... \
#   --build-arg RUNTIME_IMAGE=docker.io/library/debian:bookworm-slim@sha256:...
# Nothing secret is in any layer: the cell's TLS files are mounted at /etc/agile/keys, its
# configuration (with the stations' public keys it trusts) at /etc/agile. On a real cell give the container
# CAP_SYS_NICE and CAP_IPC_LOCK (SCHED_FIFO and mlockall; the agent logs when it runs without).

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
 && cargo build --locked -p agile-edge --bin agile-edge \
 && mkdir -p /stage/bin /stage/lib /stage/models \
 && cp target/debug/agile-edge /stage/bin/ \
 && cp third_party/onnxruntime/libonnxruntime.so.1.31.1 /stage/lib/ \
 && cp models/anchor-base.onnx models/anchor-base.json /stage/models/

FROM ${RUNTIME_IMAGE} AS runtime
RUN useradd --system --uid 10001 --user-group --home-dir /var/lib/agile --shell /usr/sbin/nologin agile \
 && mkdir -p /etc/agile/keys /var/lib/agile /usr/local/share/agile/models \
 && chown -R agile:agile /var/lib/agile
ENV ORT_DYLIB_PATH=/usr/local/lib/agile/libonnxruntime.so.1.31.1 \
    RUST_LOG=info,ort=warn
WORKDIR /var/lib/agile
USER agile
# Healthy while the robot's liveliness token answers on the network, as a station sees it.
# A cell started with `--set` overrides gives the same ones to its healthcheck (compose does).
HEALTHCHECK --interval=15s --timeout=10s --start-period=30s --retries=3 \
  CMD ["agile-edge", "health", "--config", "/etc/agile/edge.toml", "--timeout-s", "3"]
ENTRYPOINT ["agile-edge"]
CMD ["run", "--config", "/etc/agile/edge.toml"]

FROM runtime AS edge-prebuilt
COPY bin/agile-edge /usr/local/bin/agile-edge
COPY lib/libonnxruntime.so.1.31.1 /usr/local/lib/agile/
COPY models/ /usr/local/share/agile/models/

FROM runtime AS station
COPY --from=build /stage/bin/agile-edge /usr/local/bin/agile-edge
COPY --from=build /stage/lib/libonnxruntime.so.1.31.1 /usr/local/lib/agile/
COPY --from=build /stage/models/ /usr/local/share/agile/models/
