# tubehex: the HTTP meshing service in a small image.
#   docker build -t tubehex:0.1.0 .
#   docker run -p 8080:8080 -v tubehex-data:/data tubehex:0.1.0
# Build stage: the release binary. For hosts whose processors all have AVX2 (x86-64-v3),
#   docker build --build-arg RUSTFLAGS="-C target-cpu=x86-64-v3" -t tubehex:0.1.0 .
# gives the same meshes a little faster (README, "Measured: the coarse mesher"); on a
# processor without AVX2 such a binary stops with an illegal instruction.
FROM rust:1.95-bookworm AS build
ARG RUSTFLAGS=""
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src ./src
COPY benches ./benches
COPY tests ./tests
# (A build argument is in the environment of RUN, where cargo reads RUSTFLAGS.)
RUN cargo build --release --locked --bin tubehex \
    && strip target/release/tubehex

# Runtime stage: Debian slim, CA roots for HTTPS callbacks, a non-root user, the binary.
FROM debian:bookworm-slim
RUN apt-get update \
    && apt-get install -y --no-install-recommends ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --user-group --home-dir /data --no-create-home tubehex \
    && mkdir -p /data && chown 10001:10001 /data
COPY --from=build /src/target/release/tubehex /usr/local/bin/tubehex
USER 10001:10001
ENV TUBEHEX_DATA_DIR=/data \
    TUBEHEX_LOG_FORMAT=json
VOLUME ["/data"]
EXPOSE 8080
# No curl in the image: bash's /dev/tcp asks /healthz.
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
    CMD ["bash", "-c", "exec 3<>/dev/tcp/127.0.0.1/8080 && printf 'GET /healthz HTTP/1.0\\r\\n\\r\\n' >&3 && head -n 1 <&3 | grep -q ' 200 '"]
ENTRYPOINT ["tubehex"]
CMD ["serve", "--addr", "0.0.0.0:8080"]
