# sphonic as a container image: built in a Rust image, run from a slim Debian image that can
# use an NVIDIA GPU through Vulkan (the NVIDIA Container Toolkit mounts the driver).
#
#   docker build -f deploy/Dockerfile -t sphonic .
#   docker run --rm -p 8080:8080 -e SPHONIC_TOKEN=... -v sphonic-data:/data sphonic
#   docker run --rm --gpus all -p 8080:8080 -e SPHONIC_TOKEN=... -v sphonic-data:/data sphonic
#
# The default command is the service on 0.0.0.0:8080 with its data in the /data volume.
# Other commands run the same way: `docker run --rm sphonic run lumped-open-tube -o /data/x.mcap`,
# `... sphonic worker --database postgres://... --gpu` (docs/operations.md).
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin sphonic

FROM debian:bookworm-slim
# libvulkan1: the Vulkan loader, which finds the GPU driver through its ICD file.
# ca-certificates: object stores and databases behind TLS. curl: the healthcheck.
RUN apt-get update \
    && apt-get install -y --no-install-recommends libvulkan1 ca-certificates curl \
    && rm -rf /var/lib/apt/lists/*
# With `graphics` among its capabilities the NVIDIA Container Toolkit mounts the driver's
# Vulkan library (libGLX_nvidia.so.0), and newer toolkits its ICD file
# (/etc/vulkan/icd.d/nvidia_icd.json). This ICD file points the loader at that library
# where a toolkit mounts the library only. Without a GPU the library is absent, the loader
# skips the file and SPH runs on sph-cpu; the log says so at start-up.
COPY deploy/nvidia_icd.json /usr/share/vulkan/icd.d/nvidia_icd.json
ENV NVIDIA_VISIBLE_DEVICES=all \
    NVIDIA_DRIVER_CAPABILITIES=compute,utility,graphics \
    SPHONIC_LOG=info
COPY --from=build /src/target/release/sphonic /usr/local/bin/sphonic
COPY --from=build /src/scenes /usr/share/sphonic/scenes
# A user of its own, not root; the data volume belongs to it.
RUN useradd --system --uid 10001 --home-dir /data --shell /usr/sbin/nologin sphonic \
    && mkdir -p /data && chown sphonic /data
USER sphonic
WORKDIR /data
VOLUME ["/data"]
EXPOSE 8080
# /healthz answers without the token; `stopping` (503-free) while draining is still healthy.
HEALTHCHECK --interval=15s --timeout=3s --start-period=10s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/healthz >/dev/null || exit 1
# SIGTERM (docker stop) stops intake and ends as --on-shutdown says; give `docker stop` a
# --time long enough for runs to finish when it is `finish`.
STOPSIGNAL SIGTERM
ENTRYPOINT ["sphonic"]
CMD ["serve", "--bind", "0.0.0.0:8080", "--data", "/data"]
