#!/usr/bin/env bash
# Soak test (outside CI): the cluster of deploy/launch.sh at full rate for a while, with each
# process's resident memory sampled every minute, to show it flat once the replay is full.
#
#   deploy/soak.sh [--minutes M] [--workers N]      (defaults 30 and 2)
#
# Writes runs/soak/rss.csv (minute, service, rss_kib, replay_size, learner_updates) and prints,
# per service, the resident memory at the first sample with the replay full and at the end.
# The replay logs to runs/soak/replay (its durable log, compacted as it goes). Stops the
# cluster at the end, also when interrupted.
set -euo pipefail
cd "$(dirname "$0")/.."
MINUTES=30
WORKERS=2
while [ $# -gt 0 ]; do
  case $1 in
    --minutes) MINUTES=$2; shift 2 ;;
    --workers) WORKERS=$2; shift 2 ;;
    *) echo "soak.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[[ $MINUTES =~ ^[1-9][0-9]*$ ]] || { echo "soak.sh: --minutes needs a positive number" >&2; exit 2; }
export SOCIALSTAR_RUN_DIR=runs/soak
rm -rf "$SOCIALSTAR_RUN_DIR"
mkdir -p "$SOCIALSTAR_RUN_DIR"
config=$SOCIALSTAR_RUN_DIR/soak.toml
cat configs/default.toml >"$config"
cat >>"$config" <<EOF

[cluster.replay]
log_dir = "$SOCIALSTAR_RUN_DIR/replay"

[cluster.learner]
keep_every = 0
EOF
trap 'deploy/launch.sh stop >/dev/null' EXIT
deploy/launch.sh start --workers "$WORKERS" --config "$config"

metric() { # port name: the sum of its samples, or empty
  curl -s --max-time 5 "http://127.0.0.1:$1/metrics" | awk -v n="$2" '$1 == n || index($1, n "{") == 1 { s += $2; f = 1 } END { if (f) printf "%d", s }'
}
rss() { awk '/^VmRSS:/ { print $2 }' "/proc/$1/status" 2>/dev/null || echo 0; }

csv=$SOCIALSTAR_RUN_DIR/rss.csv
echo "minute,service,rss_kib,replay_size,learner_updates" >"$csv"
capacity=$(awk '/^\[agent.dqn\]/ { s = 1 } s && /^replay_capacity/ { print $3; exit }' configs/default.toml)
for minute in $(seq 0 "$MINUTES"); do
  [ "$minute" = 0 ] || sleep 60
  size=$(metric 9101 socialstar_replay_size); updates=$(metric 9102 socialstar_learner_updates_total)
  for f in "$SOCIALSTAR_RUN_DIR"/pids/*.pid; do
    name=$(basename "$f" .pid)
    echo "$minute,$name,$(rss "$(cat "$f")"),${size:-},${updates:-}" >>"$csv"
  done
  echo "minute $minute: replay $size/$capacity, learner $updates updates"
done

echo "resident memory (KiB): first sample with the replay full -> last"
awk -F, -v cap="$capacity" 'NR > 1 && $4 >= cap { if (!($2 in first)) first[$2] = $3; last[$2] = $3 }
  END { for (s in first) printf "  %-10s %8d -> %8d (%+.1f%%)\n", s, first[s], last[s], 100 * (last[s] - first[s]) / first[s] }' "$csv" | sort
