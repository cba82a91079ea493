#!/usr/bin/env bash
# Writes the seed corpora (fuzz/corpus/<target>/seed-*) from the shipped files and from frames
# encoded by the codec itself (examples/seeds.rs), so no binary seed is committed. Idempotent:
# it rewrites the seeds and leaves what the fuzzer added beside them.
set -euo pipefail
cd "$(dirname "$0")"
cargo run --quiet --example seeds -- "${1:-$PWD/corpus}"
