# sphonic scaled out on one Docker host: an API node, PostgreSQL (the shared run store and
# queue), a CPU worker and a GPU worker. The run files live in one volume that every
# sphonic container mounts at /data (API nodes serve downloads and finished runs' streams
# from it). docs/operations.md walks through it.
#
#   SPHONIC_TOKEN=$(openssl rand -hex 16) POSTGRES_PASSWORD=$(openssl rand -hex 16) \
#     docker compose -f deploy/compose.yaml up --build
#
# Without an NVIDIA GPU (and the NVIDIA Container Toolkit) leave out the gpu-worker service:
#   docker compose -f deploy/compose.yaml up --build api cpu-worker
name: sphonic

x-sphonic: &sphonic
  image: sphonic:latest
  environment: &env
    SPHONIC_DATABASE: postgres://sphonic:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@postgres:5432/sphonic
    SPHONIC_LOG: info
  volumes:
    - data:/data
  depends_on:
    postgres:
      condition: service_healthy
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
  data:
  pg:
