# sphonic as a container image: build in a Rust image, run from a slim Debian image.
# Build from the repository root:  docker build -f deploy/Dockerfile -t sphonic .
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked

FROM debian:bookworm-slim
COPY --from=build /src/target/release/sphonic /usr/local/bin/sphonic
COPY --from=build /src/scenes /usr/share/sphonic/scenes
WORKDIR /work
ENTRYPOINT ["sphonic"]
# One run by default; the service is `docker run -p 8080:8080 -e SPHONIC_TOKEN=... sphonic
# serve --bind 0.0.0.0:8080 --data /work/data` (SIGTERM from `docker stop` exits cleanly).
EXPOSE 8080
CMD ["run", "/usr/share/sphonic/scenes/lumped-open-tube.toml", "-o", "/work/lumped-open-tube.mcap"]
