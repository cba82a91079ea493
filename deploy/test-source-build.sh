#!/usr/bin/env bash
# Builds deploy/Dockerfile's default target — the Rust `build` stage, then the slim `runtime` —
# on this machine, where no image can be pulled, and checks the image it makes:
#
#   1. a base image from debootstrap (minimal Debian bookworm with gcc and libc6-dev, which
#      rustc needs to link), imported;
#   2. a stand-in for `rust:1-bookworm`: that base plus the host's stable toolchain and cargo's
#      registry cache (so the build needs no network);
#   3. `docker build --network none` of the default target with those two as RUST_IMAGE and
#      BASE_IMAGE, from the repository as it is checked out;
#   4. the image's `socialstar --version` and an evaluation of its shipped model;
#   5. teardown — a trap removes every image and temporary folder it made, also on failure.
#
#   deploy/test-source-build.sh        (as root: debootstrap needs it; ~15 min on 2 cores)
#
# Not run by CI (a clean release build in a container takes most of its budget); run it after
# changing the Dockerfile, the workspace layout or vendor/. Environment: DEBIAN_MIRROR (default
# http://deb.debian.org/debian), RUSTUP_TOOLCHAIN_DIR (default: rustup's stable toolchain).
set -euo pipefail
cd "$(dirname "$0")/.."
T0=$SECONDS
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
TOOLCHAIN=${RUSTUP_TOOLCHAIN_DIR:-$(rustc +stable --print sysroot)}
REGISTRY=${CARGO_HOME:-$HOME/.cargo}/registry
ID=$(date +%s)-$$
BASE_IMAGE=socialstar-srcbuild-base:$ID
RUST_IMAGE=socialstar-srcbuild-rust:$ID
IMAGE=socialstar-srcbuild:$ID
WORK=$(mktemp -d /tmp/socialstar-source-build.XXXXXX)

say() { printf '[source build %4ds] %s\n' $((SECONDS - T0)) "$*"; }
fail() { say "FAIL: $*"; exit 1; }
cleanup() {
  local status=$?
  set +e
  trap - EXIT INT TERM
  docker rmi -f "$IMAGE" "$RUST_IMAGE" "$BASE_IMAGE" >/dev/null 2>&1
  docker image prune -f --filter "label=socialstar.srcbuild=$ID" >/dev/null 2>&1
  rm -rf "$WORK"
  say "cleaned up (exit $status)"
  exit $status
}
trap cleanup EXIT INT TERM

[ "$(id -u)" = 0 ] || fail "debootstrap needs root"
[ -x "$TOOLCHAIN/bin/cargo" ] || fail "no cargo in $TOOLCHAIN (set RUSTUP_TOOLCHAIN_DIR)"
[ -d "$REGISTRY/cache" ] || fail "no cargo registry cache in $REGISTRY: run cargo fetch --locked first"
cargo fetch --locked >/dev/null || fail "cargo fetch --locked (the registry cache must hold every crate)"
command -v debootstrap >/dev/null || apt-get install -y -qq debootstrap >/dev/null

say "debootstrap bookworm (ca-certificates, gcc, libc6-dev)"
debootstrap --variant=minbase --include=ca-certificates,gcc,libc6-dev bookworm "$WORK/rootfs" "$MIRROR" \
  >"$WORK/debootstrap.log" 2>&1 || { tail -20 "$WORK/debootstrap.log"; fail "debootstrap"; }
rm -rf "$WORK"/rootfs/var/cache/apt/archives/*.deb "$WORK"/rootfs/var/lib/apt/lists/*
tar -C "$WORK/rootfs" --numeric-owner -c . | docker import --change "LABEL socialstar.srcbuild=$ID" \
  --change 'CMD ["/bin/bash"]' - "$BASE_IMAGE" >/dev/null
rm -rf "$WORK/rootfs"

say "rust image: the host's toolchain ($(basename "$TOOLCHAIN")) and registry cache"
mkdir -p "$WORK/rust/cargo"
cp -a "$TOOLCHAIN" "$WORK/rust/toolchain"
cp -a "$REGISTRY" "$WORK/rust/cargo/registry"
cat >"$WORK/rust/Dockerfile" <<EOF
FROM $BASE_IMAGE
COPY toolchain /usr/local/rust
COPY cargo /usr/local/cargo
ENV PATH=/usr/local/rust/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    CARGO_HOME=/usr/local/cargo CARGO_NET_OFFLINE=true
LABEL socialstar.srcbuild=$ID
EOF
DOCKER_BUILDKIT=0 docker build -q --network none -t "$RUST_IMAGE" "$WORK/rust" >/dev/null || fail "building the rust image"
rm -rf "$WORK/rust"

say "docker build (default target: build stage from source, then runtime), no network"
DOCKER_BUILDKIT=0 docker build --network none --force-rm -f deploy/Dockerfile \
  --label "socialstar.srcbuild=$ID" --build-arg BASE_IMAGE="$BASE_IMAGE" --build-arg RUST_IMAGE="$RUST_IMAGE" \
  --build-arg GIT_COMMIT="$(git rev-parse HEAD 2>/dev/null || echo unknown)" -t "$IMAGE" . \
  >"$WORK/build.log" 2>&1 || { tail -40 "$WORK/build.log"; fail "docker build"; }
grep -E "Finished|Compiling socialstar " "$WORK/build.log" | tail -3

version=$(docker run --rm --network none "$IMAGE" --version) || fail "socialstar --version in the image"
say "image runs: $version"
docker run --rm --network none "$IMAGE" eval --scenario paper_s4 --policy social-astar --episodes 1 --out /tmp/e \
  >"$WORK/eval.log" 2>&1 || { cat "$WORK/eval.log"; fail "the image cannot evaluate its shipped model"; }
say "it evaluates its shipped model: $(grep -o 'success [0-9.]*' "$WORK/eval.log" | head -1)"
say "done"
