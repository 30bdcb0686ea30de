# The Jetson edge image (Orin, JetPack 6 / L4T r36): agile-edge for a real cell (UR RTDE,
# Robotiq 2F-85, the camera over Zenoh; no simulator linked), ONNX Runtime's GPU build with the
# CUDA and TensorRT execution providers, on NVIDIA's L4T JetPack base (CUDA, cuDNN, TensorRT).
# Build it on the Jetson itself (arm64) or under arm64 emulation:
#   podman build -f docker/edge-l4t.Dockerfile -t agile-vla/edge-l4t .
# ONNX Runtime comes from the GPU wheel built for this JetPack (Jetson AI Lab's index by
# default); ORT_DYLIB_PATH points at it, and its provider libraries sit beside it. Set
# `[perception] execution_provider = "tensorrt"` (docker/config/edge-l4t.toml): TensorRT, else
# CUDA, else the CPU, the one that runs named in the log, in `metrics` and by
# `agile-edge perceive --execution-provider tensorrt`.
# Pin the base by digest for a deployment: --build-arg L4T_IMAGE=nvcr.io/nvidia/l4t-jetpack:r36.4.0@sha256:...
#
# Not built by CI: no arm64 machine, NVIDIA registry or Jetson wheel index is reachable there.

ARG L4T_IMAGE=nvcr.io/nvidia/l4t-jetpack:r36.4.0

FROM ${L4T_IMAGE} AS build
ARG RUST_VERSION=1.95.0
ARG ORT_GPU_VERSION=1.23.0
ARG ORT_GPU_INDEX=https://pypi.jetson-ai-lab.dev/jp6/cu126
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates curl build-essential python3-pip \
 && rm -rf /var/lib/apt/lists/*
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
RUN curl --proto '=https' --tlsv1.2 -sSf https://sh.rustup.rs \
  | sh -s -- -y --profile minimal --default-toolchain "${RUST_VERSION}"
ENV PATH=/root/.cargo/bin:${PATH} \
    CARGO_TARGET_DIR=/src/target
WORKDIR /src
COPY . .
# The real-cell build: no simulator, no trainer (what .ci/run's edge-lean step checks).
RUN cargo build --locked -p agile-edge --no-default-features --bin agile-edge \
 && mkdir -p /stage/bin /stage/lib /stage/models /tmp/ort \
 && cp target/debug/agile-edge /stage/bin/ \
 && cp models/anchor-base.onnx models/anchor-base.json /stage/models/ \
 && python3 -m pip download --no-deps --only-binary=:all: --index-url "${ORT_GPU_INDEX}" \
      "onnxruntime-gpu==${ORT_GPU_VERSION}" -d /tmp/ort \
 && python3 -c "import glob, zipfile; z = zipfile.ZipFile(glob.glob('/tmp/ort/*.whl')[0]); \
[open('/stage/lib/' + n.rsplit('/', 1)[1], 'wb').write(z.read(n)) for n in z.namelist() \
 if n.startswith('onnxruntime/capi/libonnxruntime')]" \
 && ln -s "libonnxruntime.so.${ORT_GPU_VERSION}" /stage/lib/libonnxruntime.so.gpu

FROM ${L4T_IMAGE} AS edge-l4t
RUN useradd --system --uid 10001 --user-group --home-dir /var/lib/agile --shell /usr/sbin/nologin agile \
 && mkdir -p /etc/agile/keys /var/lib/agile /var/cache/agile/trt /usr/local/share/agile/models \
 && chown -R agile:agile /var/lib/agile /var/cache/agile
COPY --from=build /stage/bin/agile-edge /usr/local/bin/agile-edge
COPY --from=build /stage/lib/ /usr/local/lib/agile/
COPY --from=build /stage/models/ /usr/local/share/agile/models/
ENV ORT_DYLIB_PATH=/usr/local/lib/agile/libonnxruntime.so.gpu \
    LD_LIBRARY_PATH=/usr/local/lib/agile \
    RUST_LOG=info,ort=warn
WORKDIR /var/lib/agile
VOLUME ["/var/cache/agile/trt"]
USER agile
HEALTHCHECK --interval=15s --timeout=10s --start-period=60s --retries=3 \
  CMD ["agile-edge", "health", "--config", "/etc/agile/edge.toml", "--timeout-s", "3"]
ENTRYPOINT ["agile-edge"]
CMD ["run", "--config", "/etc/agile/edge.toml"]
