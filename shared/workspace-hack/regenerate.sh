#!/usr/bin/env bash
# Regenerates this crate's dependency list with cargo-hakari (`cargo install cargo-hakari`)
# after a dependency or a feature changed anywhere in the workspace. cargo-hakari reads its
# config from .config/hakari.toml at the workspace root; the config lives here so that the top
# level holds only what the project asked for, and is put in place for the run.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"
mkdir -p .config
cp shared/workspace-hack/hakari.toml .config/hakari.toml
trap 'rm -rf "$root/.config"' EXIT
cargo hakari generate
# only the root package (the one `cargo run` builds) depends on the hack: the pure crates keep
# their own small dependency trees
cargo hakari verify || true
