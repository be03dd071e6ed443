#!/usr/bin/env bash
# The README's test command: installs what the tests need when it is missing (headless Chromium
# for the dashboard's browser test, openssl for the secure profile's test certificates, pymavlink
# to re-read our mission files with an independent reader), then runs every test as CI does.
# Extra arguments go to `cargo test` (e.g. `tests/run.sh --test faults_e2e`).
set -euo pipefail
cd "$(dirname "$0")/.."

as_root() {
  if [[ $(id -u) -eq 0 ]]; then "$@"
  elif command -v sudo >/dev/null 2>&1; then sudo "$@"
  else echo "tests/run.sh: $* needs root (no sudo here): install it by hand" >&2; return 1
  fi
}

missing=()
command -v chromium >/dev/null 2>&1 || missing+=(chromium)
command -v openssl >/dev/null 2>&1 || missing+=(openssl)
if ((${#missing[@]})); then
  echo "tests/run.sh: installing ${missing[*]} (Debian packages)"
  as_root apt-get update -qq
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
fi
if ! python3 -c 'import pymavlink' >/dev/null 2>&1; then
  echo "tests/run.sh: installing pymavlink (PyPI)"
  python3 -m pip install --quiet --disable-pip-version-check pymavlink
fi
exec cargo test --workspace --release "$@"
