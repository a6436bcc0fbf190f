#!/usr/bin/env bash
# The station and the controller as two processes over UDP multicast, inside a network
# namespace of their own (loopback only, multicast routed on lo): nothing leaves the machine.
# Needs root or user namespaces (unshare -n) and iproute2 (ip).
#
#   scripts/lcm_pair.sh OUTPUT_DIR [extra flags for both programs, e.g. --scenario_text ...]
#
# Writes OUTPUT_DIR/station (station.json, log.npz) and OUTPUT_DIR/control (a run folder).
set -euo pipefail
if [ $# -lt 1 ]; then
  echo "usage: scripts/lcm_pair.sh OUTPUT_DIR [flags for dualarm station and control]" >&2
  exit 2
fi
out=$1; shift
here=$(cd "$(dirname "$0")/.." && pwd)
bin=${DUALARM:-$here/.venv/bin/dualarm}
scenario=(--scenario_file "$here/diagrams/circle_transport.yaml" --scenario_name msmic_tanh)
exec unshare -n bash -c '
  set -e
  ip link set lo up
  ip route add 224.0.0.0/4 dev lo
  bin=$1; out=$2; shift 2
  "$bin" station "$@" --output "$out/station" &
  station=$!
  "$bin" control "$@" --output "$out/control" --no-figures || code=$?
  wait $station || code=${code:-$?}
  exit ${code:-0}
' lcm_pair "$bin" "$out" "${scenario[@]}" "$@"
