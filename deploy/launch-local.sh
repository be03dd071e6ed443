#!/usr/bin/env bash
# Starts a coordinator and the default fleet on this machine, each in the background with its log
# under ./vigna-out/logs, and stops them all on Ctrl-C. `vigna demo` does the same and also runs
# the mission to its end; this script leaves the processes running for you to poke at
# (`vigna status --watch`, kill -STOP an agent, ...).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
bin=${VIGNA_BIN:-$here/target/release}
endpoint=${VIGNA_ENDPOINT:-tcp/127.0.0.1:7447}
out=${VIGNA_OUT:-vigna-out}
mkdir -p "$out/logs"
if [[ ! -x $bin/vigna ]]; then
  echo "launch-local: build first: cargo build --release" >&2
  exit 1
fi
pids=()
cleanup() { kill "${pids[@]}" 2>/dev/null || true; wait 2>/dev/null || true; }
trap cleanup EXIT INT TERM
"$bin/vigna" coordinator --listen "$endpoint" --ledger "$out/ledger.redb" >"$out/logs/coordinator.log" 2>&1 &
pids+=($!)
sleep 1
slot=0
for spec in uav-1:fixed-wing ugv-1:ugv4ws ugv-2:ugv4ws quad-1:quadrotor quad-2:quadrotor; do
  id=${spec%%:*}; kind=${spec##*:}
  "$bin/vigna" agent --kind "$kind" --id "$id" --connect "$endpoint" --cache-dir "$out/cache" --slot $slot \
    --plot-dir "$out/plots" >"$out/logs/$id.log" 2>&1 &
  pids+=($!)
  slot=$((slot + 1))
done
echo "coordinator and 5 agents running on $endpoint; dashboard on http://127.0.0.1:8080/; logs in $out/logs, plots in $out/plots. Ctrl-C stops them."
"$bin/vigna" status --connect "$endpoint" --watch
