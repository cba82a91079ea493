#!/usr/bin/env bash
# Runs the socialstar cluster as separate processes on loopback.
#
#   deploy/launch.sh start [--workers N] [--config FILE]   start router, replay, learner, evaluator
#                                                          and N workers (default 2); run again to
#                                                          add N more workers to a running cluster
#   deploy/launch.sh status                                processes, endpoints and metrics ports
#   deploy/launch.sh stop                                  stop everything (SIGTERM, then SIGKILL)
#
# Environment: SOCIALSTAR_RUN_DIR (default runs/cluster) holds logs/, pids/ and checkpoints/;
# SOCIALSTAR_PORT (default 7447) is the router's port; SOCIALSTAR_BIN the binary (default:
# target/release/socialstar, built if missing). Metrics: router 9100, replay 9101, learner
# 9102, evaluator 9103, workers 9110 and up — all on 127.0.0.1.
set -euo pipefail
cd "$(dirname "$0")/.."
RUN_DIR=${SOCIALSTAR_RUN_DIR:-runs/cluster}
PORT=${SOCIALSTAR_PORT:-7447}
BIN=${SOCIALSTAR_BIN:-target/release/socialstar}
ROUTER=tcp/127.0.0.1:$PORT
mkdir -p "$RUN_DIR/logs" "$RUN_DIR/pids"

alive() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

spawn() { # name, then the socialstar arguments
  local name=$1; shift
  if alive "$RUN_DIR/pids/$name.pid"; then echo "$name already running"; return; fi
  nohup "$BIN" "$@" >"$RUN_DIR/logs/$name.log" 2>&1 &
  echo $! >"$RUN_DIR/pids/$name.pid"
  echo "started $name (pid $!)"
}

start() {
  local workers=2 config=()
  while [ $# -gt 0 ]; do
    case $1 in
      --workers) workers=$2; shift 2 ;;
      --config) config=(--config "$2"); shift 2 ;;
      *) echo "unknown option $1" >&2; exit 2 ;;
    esac
  done
  [[ $workers =~ ^[0-9]+$ ]] || { echo "--workers needs a number" >&2; exit 2; }
  [ -x "$BIN" ] || cargo build --release
  spawn router router --listen "$ROUTER" --metrics 127.0.0.1:9100
  sleep 1
  # Clients of the router: a peer would also listen, on every interface.
  local common=(--connect "$ROUTER" --mode client "${config[@]}")
  spawn replay replay "${common[@]}" --id replay --metrics 127.0.0.1:9101
  spawn learner learner "${common[@]}" --id learner --metrics 127.0.0.1:9102 --checkpoint-dir "$RUN_DIR/checkpoints"
  spawn evaluator evaluator "${common[@]}" --id evaluator --metrics 127.0.0.1:9103
  # New workers take the next free numbers, so a second `start` adds to the cluster.
  local k=0 added=0
  while [ $added -lt "$workers" ]; do
    if ! alive "$RUN_DIR/pids/worker-$k.pid"; then
      spawn "worker-$k" worker "${common[@]}" --id "worker-$k" --metrics "127.0.0.1:$((9110 + k))"
      added=$((added + 1))
    fi
    k=$((k + 1))
  done
}

status() {
  for f in "$RUN_DIR"/pids/*.pid; do
    [ -e "$f" ] || { echo "nothing started"; return; }
    local name; name=$(basename "$f" .pid)
    if alive "$f"; then echo "$name: running (pid $(cat "$f"))"; else echo "$name: stopped"; fi
  done
  echo "router: $ROUTER; logs in $RUN_DIR/logs"
}

stop() {
  for f in "$RUN_DIR"/pids/*.pid; do
    [ -e "$f" ] || continue
    alive "$f" && kill -TERM "$(cat "$f")" 2>/dev/null || true
  done
  for _ in $(seq 50); do
    local any=0
    for f in "$RUN_DIR"/pids/*.pid; do [ -e "$f" ] && alive "$f" && any=1; done
    [ $any = 0 ] && break
    sleep 0.2
  done
  for f in "$RUN_DIR"/pids/*.pid; do
    [ -e "$f" ] || continue
    alive "$f" && kill -KILL "$(cat "$f")" 2>/dev/null || true
    rm -f "$f"
  done
  echo "stopped"
}

case ${1:-} in
  start) shift; start "$@" ;;
  status) status ;;
  stop) stop ;;
  *) sed -n '2,14p' "$0"; exit 2 ;;
esac
