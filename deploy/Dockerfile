# The socialstar image: one `socialstar` binary (every service is a subcommand) and configs/,
# on a slim Debian, running as an unprivileged user with its data under /data.
#
#   docker build -f deploy/Dockerfile -t socialstar .          # from source (the last stage)
#   docker build -f deploy/Dockerfile --target prebuilt -t socialstar .
#                                  # wraps the host's `cargo build --release` binary instead;
#                                  # what deploy/test-compose.sh does (no registry needed)
#
# Stage order matters: Docker's legacy builder (no BuildKit) builds every stage before the
# target, so `prebuilt` comes before the Rust stage and needs nothing but the base image.
# Build arguments: BASE_IMAGE (the runtime's Debian), RUST_IMAGE (the build stage's), and
# GIT_COMMIT (the source's commit, built into the binary, which records it in the checkpoints'
# JSON; the `prebuilt` binary carries the commit it was built from on the host).
ARG BASE_IMAGE=debian:bookworm-slim
ARG RUST_IMAGE=rust:1-bookworm

# ---- runtime base, shared by both variants: user, data folder, configs. (Few steps: the legacy
# builder commits an image per instruction.)
FROM ${BASE_IMAGE} AS base
# The binary lives in /opt/socialstar/bin, beside configs/: it finds the shipped models
# (configs/models/) above its own folder.
ENV RUST_LOG=info,zenoh=warn NO_COLOR=1 \
    PATH=/opt/socialstar/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
COPY configs/ /opt/socialstar/configs/
COPY deploy/cluster.toml /opt/socialstar/cluster.toml
# The deployment's configuration: the tuned defaults plus the services' [cluster.*] settings.
# /data (a volume the replay, learner and evaluator share, each as a uid of its own in group
# socialstar; deploy/docker-compose.yml) is group-writable and sticky, so each may create its
# files there and none may delete or rename another's.
RUN groupadd --system --gid 10001 socialstar \
 && useradd --system --uid 10001 --gid 10001 --home-dir /data --no-create-home --shell /usr/sbin/nologin socialstar \
 && mkdir -p /data && chown socialstar:socialstar /data && chmod 1775 /data \
 && cat /opt/socialstar/configs/default.toml /opt/socialstar/cluster.toml > /opt/socialstar/deploy.toml
WORKDIR /data
USER socialstar
ENTRYPOINT ["socialstar"]
CMD ["--help"]

# ---- prebuilt: the binary from the host's target/release (see .dockerignore). The glob lets
# this stage build without one, as the legacy builder does on its way to `runtime`; an image of
# it made without a host binary has no `socialstar` (deploy/test-compose.sh checks --version).
FROM base AS prebuilt
COPY deploy/socialstar-healthcheck target/release/socialstar* /opt/socialstar/bin/

# ---- build from source
FROM ${RUST_IMAGE} AS build
# The source has no .git here: the build script takes the commit from this variable.
ARG GIT_COMMIT=unknown
ENV SOCIALSTAR_GIT_COMMIT=${GIT_COMMIT}
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY proto/ proto/
COPY services/ services/
# vendor/: patched upstream crates wired in by [patch.crates-io] (vendor/README.md).
COPY vendor/ vendor/
COPY configs/ configs/
RUN cargo build --release --locked --bin socialstar \
 && install -m 0755 target/release/socialstar /usr/local/bin/socialstar

# ---- runtime (the default target)
FROM base AS runtime
COPY deploy/socialstar-healthcheck /opt/socialstar/bin/
COPY --from=build /usr/local/bin/socialstar /opt/socialstar/bin/socialstar
RUN socialstar --version
