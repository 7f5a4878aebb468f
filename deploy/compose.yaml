# sphonic scaled out on one Docker host: an API node, PostgreSQL (the shared run store and
# queue), MinIO (an S3-compatible bucket for the run files), a CPU worker and a GPU worker.
# Workers upload each run to the bucket in parts while it runs; the API node serves
# downloads and finished runs' streams from it. Each sphonic container's /data is its own
# scratch volume (a worker spools the run it records there). docs/operations.md walks
# through it.
#
#   SPHONIC_TOKEN=$(openssl rand -hex 16) POSTGRES_PASSWORD=$(openssl rand -hex 16) \
#   MINIO_ROOT_PASSWORD=$(openssl rand -hex 16) \
#     docker compose -f deploy/compose.yaml up --build
#
# Without an NVIDIA GPU (and the NVIDIA Container Toolkit) leave out the gpu-worker service:
#   docker compose -f deploy/compose.yaml up --build api cpu-worker
name: sphonic

x-sphonic: &sphonic
  image: sphonic:latest
  environment: &env
    SPHONIC_DATABASE: postgres://sphonic:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@postgres:5432/sphonic
    SPHONIC_STORE: s3://sphonic/runs
    AWS_ENDPOINT_URL: http://minio:9000
    AWS_ALLOW_HTTP: "true"
    AWS_REGION: us-east-1
    AWS_ACCESS_KEY_ID: sphonic
    AWS_SECRET_ACCESS_KEY: ${MINIO_ROOT_PASSWORD:?set MINIO_ROOT_PASSWORD}
    SPHONIC_LOG: info
  depends_on:
    postgres:
      condition: service_healthy
    bucket:
      condition: service_completed_successfully
  restart: unless-stopped

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: sphonic
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
      POSTGRES_DB: sphonic
    volumes:
      - pg:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U sphonic -d sphonic"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  minio:
    image: minio/minio:latest
    command: ["server", "/data"]
    environment:
      MINIO_ROOT_USER: sphonic
      MINIO_ROOT_PASSWORD: ${MINIO_ROOT_PASSWORD:?set MINIO_ROOT_PASSWORD}
    volumes:
      - objects:/data
    healthcheck:
      test: ["CMD", "mc", "ready", "local"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  # Makes the bucket once (sphonic does not create buckets), then exits.
  bucket:
    image: minio/mc:latest
    depends_on:
      minio:
        condition: service_healthy
    environment:
      MINIO_ROOT_PASSWORD: ${MINIO_ROOT_PASSWORD:?set MINIO_ROOT_PASSWORD}
    entrypoint: ["/bin/sh", "-c", "mc alias set local http://minio:9000 sphonic \"$$MINIO_ROOT_PASSWORD\" && mc mb --ignore-existing local/sphonic"]

  api:
    <<: *sphonic
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    environment:
      <<: *env
      SPHONIC_TOKEN: ${SPHONIC_TOKEN:?set SPHONIC_TOKEN}
    # No worker of its own: the workers below take its runs. Runs estimated past an hour
    # are refused, which bounds the GPU worker's stop (stop_grace_period below).
    command: ["serve", "--bind", "0.0.0.0:8080", "--data", "/data", "--workers", "none",
              "--max-run-hours", "1"]
    volumes:
      - api-data:/data
    ports:
      - "8080:8080"
    # The image's HEALTHCHECK probes /healthz.

  cpu-worker:
    <<: *sphonic
    environment:
      <<: *env
      SPHONIC_TOKEN: ${SPHONIC_TOKEN:?set SPHONIC_TOKEN}
    # Its API on 8081 serves the API node the probe streams of the runs it holds.
    command: ["worker", "--data", "/data", "--cpu", "2", "--on-shutdown", "cancel",
              "--bind", "0.0.0.0:8081", "--advertise", "http://cpu-worker:8081"]
    volumes:
      - cpu-data:/data
    # Cancel hands running runs back to the queue within seconds.
    stop_grace_period: 30s
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8081/healthz"]
      interval: 15s
      timeout: 3s

  gpu-worker:
    <<: *sphonic
    environment:
      <<: *env
      SPHONIC_TOKEN: ${SPHONIC_TOKEN:?set SPHONIC_TOKEN}
    # Finish: a stop lets the SPH run on the GPU end first, up to the API's --max-run-hours
    # (past the grace period the run is killed and requeued once its lease runs out).
    command: ["worker", "--data", "/data", "--gpu", "--on-shutdown", "finish",
              "--bind", "0.0.0.0:8081", "--advertise", "http://gpu-worker:8081"]
    volumes:
      - gpu-data:/data
    stop_grace_period: 1h
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8081/healthz"]
      interval: 15s
      timeout: 3s
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu, compute, utility, graphics]

volumes:
  api-data:
  cpu-data:
  gpu-data:
  objects:
  pg:
