#!/usr/bin/env bash
# Tests the docker compose deployment on this machine, where no image can be pulled (CI runs it
# after the cargo tests):
#
#   1. a base image from debootstrap (minimal Debian bookworm + Debian's prometheus), imported;
#   2. the socialstar image: deploy/Dockerfile's `prebuilt` stage around the host's release
#      binary, built with the legacy builder and no network; and a Grafana stand-in (the base
#      image with a /run.sh that idles: Grafana's image cannot be pulled, and what is tested is
#      the compose service around it);
#   3. the plain profile with 3 workers, Prometheus and Grafana on the project's own network:
#      every container hardened (read-only root, no capabilities, no-new-privileges, a memory
#      limit, rotated logs) and each socialstar service a uid of its own; every container
#      healthy, transitions flow, the weights version rises and the workers apply it,
#      Prometheus's HTTP API reports every target up (each worker replica found by DNS), a
#      checkpoint lands in the volume, the replay has the volume at /data, the evaluator cannot
#      move the learner's files, and a JSON eval query from the host (outside the stack,
#      through the router's published loopback port) answers;
#   4. scaling to 5 workers: they join (socialstar_workers_alive, targets, transitions);
#   5. the Grafana dashboard: valid JSON on the provisioned datasource, and every metric it
#      queries exported by the services (seen by Prometheus in this run); the memory each
#      service uses;
#   6. faults: the router cut off its network for 10 s, then one worker partitioned until the
#      router sees it gone — after each heal, everyone reconnects (the router counts every
#      worker, transitions reach the replay, every worker applies newer weights, the host's
#      query answers), timed; no container restarted; then each service killed with SIGKILL
#      from the host: it restarts healthy, the replay reads back every acknowledged
#      transition, the learner resumes in a new epoch the workers follow; then Grafana without a
#      password refuses to start, saying why, while the rest runs on;
#   7. the secure profile (make-certs.sh material with --owner compose: TLS + passwords + ACL,
#      one identity per worker): each container holds only its own secrets and runs as its own
#      uid, it trains with its 2 workers, the operator's query answers over TLS, a plain one is
#      refused, and after the router is cut off for 10 s every client reconnects (timed);
#   8. teardown — a trap removes every container, network, volume and image it made, also on
#      failure or Ctrl-C.
#
#   deploy/test-compose.sh            (as root: debootstrap needs it)
#
# Environment: SOCIALSTAR_BIN (default target/release/socialstar, built if missing), COMPOSE
# (the compose command; default `docker compose` if present, else `docker-compose`),
# DEBIAN_MIRROR (default http://deb.debian.org/debian), KEEP_BASE_CACHE=0 to rebuild the cached
# base rootfs (target/deploy-test/, keyed by its recipe, refreshed after 7 days).
# Traffic stays on the compose networks and loopback; published ports are 127.0.0.1, OS-chosen.
# The fault timings are printed as `recovery:` lines (BENCHMARKS.md records them).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
T0=$SECONDS
BIN=${SOCIALSTAR_BIN:-target/release/socialstar}
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
ID=$(date +%s)-$$
PROJECT=sstest-$ID
PROJECT_SECURE=sstest-secure-$ID
BASE_IMAGE=socialstar-test-base:$ID
IMAGE=socialstar-test:$ID
GRAFANA_STANDIN=socialstar-test-grafana:$ID
LABEL=socialstar.test=$ID
WORK=$(mktemp -d /tmp/socialstar-compose-test.XXXXXX)

say() { printf '[compose test %3ds] %s\n' $((SECONDS - T0)) "$*"; }
fail() { say "FAIL: $*"; exit 1; }

if [ -n "${COMPOSE:-}" ]; then
  read -r -a DC <<<"$COMPOSE"
elif docker compose version >/dev/null 2>&1; then
  DC=(docker compose)
else
  DC=(docker-compose)
fi
dc() { "${DC[@]}" -p "$PROJECT" -f deploy/docker-compose.yml "$@"; }
# The secure stack: the main file and make-certs.sh's worker services (once they exist).
dcs() {
  local files=(-f deploy/docker-compose.yml)
  [ ! -f "$WORK/secure/compose.workers.yml" ] || files+=(-f "$WORK/secure/compose.workers.yml")
  "${DC[@]}" -p "$PROJECT_SECURE" "${files[@]}" --profile secure "$@"
}

cleanup() {
  local status=$?
  set +e
  trap - EXIT INT TERM
  if [ $status -ne 0 ]; then
    say "failed; the services' last log lines:"
    dc logs --no-color --tail 25 2>&1 | tail -n 150
    dcs logs --no-color --tail 25 2>&1 | tail -n 80
  fi
  say "tearing down"
  dc down -v --remove-orphans --timeout 10 >/dev/null 2>&1
  dcs down -v --remove-orphans --timeout 10 >/dev/null 2>&1
  # Whatever compose missed: everything labelled with either project, and every image built on
  # this run's base (intermediate images of a failed build included).
  for p in "$PROJECT" "$PROJECT_SECURE"; do
    docker ps -aq --filter "label=com.docker.compose.project=$p" | xargs -r docker rm -f >/dev/null 2>&1
    docker network ls -q --filter "label=com.docker.compose.project=$p" | xargs -r docker network rm >/dev/null 2>&1
    docker volume ls -q --filter "label=com.docker.compose.project=$p" | xargs -r docker volume rm -f >/dev/null 2>&1
  done
  docker rmi -f "$IMAGE" "$GRAFANA_STANDIN" >/dev/null 2>&1
  docker images -aq --filter "label=$LABEL" | sort -u | xargs -r docker rmi -f >/dev/null 2>&1
  docker rmi -f "$BASE_IMAGE" >/dev/null 2>&1
  local left
  left=$( (docker ps -aq --filter "label=com.docker.compose.project=$PROJECT"
           docker ps -aq --filter "label=com.docker.compose.project=$PROJECT_SECURE"
           docker network ls -q --filter "label=com.docker.compose.project=$PROJECT"
           docker volume ls -q --filter "label=com.docker.compose.project=$PROJECT"
           docker images -aq --filter "label=$LABEL") | wc -l)
  [ "$left" -eq 0 ] || { say "cleanup left $left docker objects behind"; status=1; }
  rm -rf "$WORK"
  say "done ($((SECONDS - T0)) s), exit $status"
  exit $status
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# Polls `cmd...` every 2 s until it succeeds; fails after `secs` seconds.
wait_until() {
  local what=$1 secs=$2; shift 2
  local end=$((SECONDS + secs))
  until "$@" >/dev/null 2>&1; do
    [ $SECONDS -lt $end ] || fail "$what: not within $secs s"
    sleep 2
  done
  say "ok: $what"
}

# --- prerequisites
for tool in docker jq curl openssl; do command -v $tool >/dev/null || fail "$tool is needed"; done
"${DC[@]}" version >/dev/null || fail "no compose command (${DC[*]})"
if [ ! -x "$BIN" ]; then
  say "building $BIN"
  cargo build --release --locked --bin socialstar
fi
BIN=$(cd "$(dirname "$BIN")" && pwd)/$(basename "$BIN")
[ "$BIN" = "$ROOT/target/release/socialstar" ] || fail "the image wraps target/release/socialstar; SOCIALSTAR_BIN must be that file"

# --- 1. base image: debootstrap once, cached by its recipe
PACKAGES=ca-certificates,prometheus
RECIPE="bookworm minbase $PACKAGES $MIRROR prune-v1"
CACHE_DIR=$ROOT/target/deploy-test
CACHE=$CACHE_DIR/rootfs-$(printf '%s' "$RECIPE" | sha256sum | cut -c1-16).tar
if [ "${KEEP_BASE_CACHE:-1}" = 0 ] || [ ! -s "$CACHE" ] || [ -n "$(find "$CACHE" -mtime +7 2>/dev/null)" ]; then
  [ "$(id -u)" = 0 ] || fail "debootstrap needs root (or a cached $CACHE)"
  if ! command -v debootstrap >/dev/null; then
    say "installing debootstrap"
    apt-get install -y -qq debootstrap >/dev/null
  fi
  say "debootstrap bookworm ($PACKAGES)"
  debootstrap --variant=minbase --include="$PACKAGES" bookworm "$WORK/rootfs" "$MIRROR" >"$WORK/debootstrap.log" 2>&1 \
    || { tail -20 "$WORK/debootstrap.log"; fail "debootstrap"; }
  # Not needed in a container: package caches and lists, docs, and the Prometheus web UI's
  # JavaScript (the test only uses its HTTP API).
  rm -rf "$WORK"/rootfs/var/cache/apt/archives/*.deb "$WORK"/rootfs/var/lib/apt/lists/* \
    "$WORK"/rootfs/usr/share/{doc,man,info,locale,javascript}
  mkdir -p "$CACHE_DIR"
  tar -C "$WORK/rootfs" --numeric-owner -cf "$CACHE.part" .
  mv "$CACHE.part" "$CACHE"
  rm -rf "$WORK/rootfs"
fi
docker import --change "LABEL $LABEL" --change 'CMD ["/bin/bash"]' "$CACHE" "$BASE_IMAGE" >/dev/null
say "base image $BASE_IMAGE from $(basename "$CACHE")"

# --- 2. the socialstar image (legacy builder, no network, the host's binary)
DOCKER_BUILDKIT=0 docker build -q --network none --force-rm -f deploy/Dockerfile --target prebuilt \
  --build-arg BASE_IMAGE="$BASE_IMAGE" --build-arg GIT_COMMIT="$(git rev-parse HEAD 2>/dev/null || echo unknown)" \
  -t "$IMAGE" . >/dev/null
docker run --rm --network none "$IMAGE" --version >/dev/null || fail "the image has no working socialstar"
# The shipped model is found beside the binary (social-astar without --checkpoint).
docker run --rm --network none "$IMAGE" eval --scenario paper_s1 --policy social-astar --episodes 1 --out /tmp/e \
  >"$WORK/eval.log" 2>&1 || { cat "$WORK/eval.log"; fail "the image's socialstar cannot evaluate its shipped model"; }
say "image $IMAGE built; it evaluates its shipped model: $(grep -o 'success [0-9.]*' "$WORK/eval.log")"
# The Grafana stand-in: the image's entrypoint is /run.sh, which the compose service runs once
# its password check has passed.
mkdir -p "$WORK/grafana"
printf '#!/bin/sh\necho "grafana stand-in: up with an admin password of ${#GF_SECURITY_ADMIN_PASSWORD} characters"\nexec sleep infinity\n' \
  >"$WORK/grafana/run.sh"
chmod 0755 "$WORK/grafana/run.sh"
printf 'FROM %s\nLABEL %s\nCOPY run.sh /run.sh\nENTRYPOINT ["/run.sh"]\n' "$BASE_IMAGE" "$LABEL" >"$WORK/grafana/Dockerfile"
DOCKER_BUILDKIT=0 docker build -q --network none --force-rm -t "$GRAFANA_STANDIN" "$WORK/grafana" >/dev/null

# The run configuration: the image's own recipe (configs/default.toml + deploy/cluster.toml, so
# the deployment's settings have one owner), with the keys below replaced or added so that it
# learns and evaluates within seconds.
# Merges `[table]` / `key = value` TOML: $1's lines, each key that $2 also sets taken from $2,
# $2's other keys added at the end of their table (or in a table of their own at the end).
toml_merge() {
  awk 'FNR == NR { if ($0 ~ /^\[/) t = $0; else if ($1 != "" && $1 !~ /^#/) { o[t, $1] = $0; keys[t] = keys[t] " " $1; if (!(t in seen)) { seen[t]; order[++n] = t } } next }
    function flush(   ks, i, m) { m = split(keys[t], ks, " "); for (i = 1; i <= m; i++) if (!((t, ks[i]) in used)) print o[t, ks[i]]; done[t] }
    /^\[/ { if (started) flush(); t = $0; started = 1; print; next }
    $1 != "" && $1 !~ /^#/ && (t, $1) in o { print o[t, $1]; used[t, $1]; next }
    { print }
    END { if (started) flush(); for (i = 1; i <= n; i++) if (!(order[i] in done)) { t = order[i]; print ""; print t; flush() } }' "$2" "$1"
}
mkdir -p "$WORK/configs"
cat >"$WORK/test-overrides.toml" <<'EOF'
[cluster.replay]
min_size = 64
[cluster.learner]
publish_every = 5
checkpoint_every = 100
poll_ms = 20
[cluster.worker]
publish_batch = 16
[cluster.evaluator]
periodic_every_s = 5.0
periodic_scenario = "paper_s1"
periodic_episodes = 1
EOF
{ cat configs/default.toml; toml_merge deploy/cluster.toml "$WORK/test-overrides.toml"; } >"$WORK/configs/test.toml"
chmod -R a+rX "$WORK"
export SOCIALSTAR_IMAGE=$IMAGE PROMETHEUS_IMAGE=$BASE_IMAGE GRAFANA_IMAGE=$GRAFANA_STANDIN
GRAFANA_ADMIN_PASSWORD=$(openssl rand -hex 12)
export GRAFANA_ADMIN_PASSWORD
export SOCIALSTAR_CONFIG_DIR=$WORK/configs SOCIALSTAR_CONFIG=/etc/socialstar/configs/test.toml
export SOCIALSTAR_BIND=127.0.0.1 SOCIALSTAR_ROUTER_PORT= PROMETHEUS_PORT= GRAFANA_PORT= SOCIALSTAR_HEALTH_INTERVAL=1s

# The profiles select the services: plain by default (deploy/.env), secure replaces it.
# (`config --services` honours profiles in compose v2; 1.29 lists every service.)
dc config -q || fail "deploy/docker-compose.yml does not validate"
plain=$(dc config --services | sort | tr '\n' ' ')
secure=$("${DC[@]}" -p "$PROJECT" -f deploy/docker-compose.yml --profile secure config --services | sort | tr '\n' ' ')
if [ "$plain" != "$secure" ]; then
  [ "$plain" = "evaluator grafana learner prometheus replay router worker " ] || fail "default profile services: $plain"
  # (worker-secure is the template of make-certs.sh's worker services, in a profile of its own)
  [ "$secure" = "evaluator-secure grafana learner-secure prometheus replay-secure router-secure " ] \
    || fail "secure profile services: $secure"
  say "compose file valid; profiles: plain = $plain; secure = $secure"
else
  for s in router replay learner evaluator worker; do
    grep -qw -- "$s" <<<"$plain" && grep -qw -- "$s-secure" <<<"$plain" || fail "no $s / $s-secure service"
  done
  say "compose file valid (this compose lists every profile's services: $plain)"
fi

# --- 3. up: 3 workers, Prometheus, Grafana (its stand-in; its files are checked below) — at
# first without Grafana's password: Grafana must refuse, the rest start.
(unset GRAFANA_ADMIN_PASSWORD; dc up -d --no-build --scale worker=3 router replay learner evaluator worker prometheus grafana) \
  >"$WORK/up.log" 2>&1 || { cat "$WORK/up.log"; fail "compose up"; }
say "stack up"
port_of() { "$@" | tail -n1 | sed 's/.*://'; }
PROM=http://127.0.0.1:$(port_of dc port prometheus 9090)
ROUTER_PORT=$(port_of dc port router 7447)

# Prometheus instant query → the first result's value (empty if none).
pq() { curl -fsS --max-time 5 "$PROM/api/v1/query" --data-urlencode "query=$1" | jq -r '.data.result[0].value[1] // empty'; }
# True if the PromQL `expr` returns a result (e.g. `x > 0`).
holds() { [ -n "$(pq "$1")" ]; }
healthy() { # every container of the project (given) is healthy
  local ids; ids=$(docker ps -q --filter "label=com.docker.compose.project=$1" --filter "label=com.docker.compose.service=$2")
  [ -n "$ids" ] || return 1
  for c in $ids; do [ "$(docker inspect -f '{{.State.Health.Status}}' "$c")" = healthy ] || return 1; done
}
for s in router replay learner evaluator worker; do wait_until "$s healthy" 60 healthy "$PROJECT" $s; done

# Grafana without a password (unset, or Grafana's old default `admin`) refuses, saying why, and
# only it: the rest started (above). With one, it starts.
grafana_log() { docker logs "$(docker ps -aq --filter "label=com.docker.compose.project=$PROJECT" --filter label=com.docker.compose.service=grafana)" 2>&1; }
grafana_refused() {
  local g; g=$(docker ps -aq --filter "label=com.docker.compose.project=$PROJECT" --filter label=com.docker.compose.service=grafana)
  [ "$(docker inspect -f '{{.State.ExitCode}}' "$g")" = 1 ] || return 1
  grafana_log | grep -q "refusing to start without an admin password: set GRAFANA_ADMIN_PASSWORD" || return 1
  ! grafana_log | grep -q "grafana stand-in: up"
}
wait_until "grafana without GRAFANA_ADMIN_PASSWORD refuses to start and says why; the rest started" 30 grafana_refused
out=$(dc run --rm --no-deps -T -e GF_SECURITY_ADMIN_PASSWORD=admin grafana 2>&1) && fail "grafana started with the password admin: $out"
grep -q "refusing to start without an admin password" <<<"$out" || fail "grafana with the password admin: $out"
say "ok: grafana with the password 'admin' refuses too: $(grep -m1 refusing <<<"$out")"
dc up -d --no-build --no-deps grafana >"$WORK/grafana.log" 2>&1 || { cat "$WORK/grafana.log"; fail "compose up grafana"; }
wait_until "grafana with a password starts" 30 eval 'grafana_log | grep -q "grafana stand-in: up with an admin password of 24 characters"'

# The running containers of project $1 (if $2 is given, of the services it matches: a name or
# a glob such as "worker-secure-*").
containers() {
  local c svc
  # shellcheck disable=SC2053 # $2 is a pattern
  docker ps --filter "label=com.docker.compose.project=$1" --format '{{.ID}} {{.Label "com.docker.compose.service"}}' \
    | while read -r c svc; do if [ -z "${2:-}" ] || [[ $svc == $2 ]]; then echo "$c"; fi; done
}
service_of() { docker inspect -f '{{index .Config.Labels "com.docker.compose.service"}}' "$1"; }
# The sum of the samples of metric $3 on container $1's /metrics (port $2), read from inside the
# container (no curl there: bash's /dev/tcp), so it works while the container is cut off.
metric() {
  docker exec "$1" bash -c 'exec 3<>/dev/tcp/127.0.0.1/'"$2"'; printf "GET /metrics HTTP/1.0\r\nHost: m\r\n\r\n" >&3; cat <&3' 2>/dev/null \
    | tr -d '\r' | awk -v n="$3" '$1 == n || index($1, n "{") == 1 {s += $2; f = 1} END {if (f) printf "%.0f\n", s; else exit 1}'
}

# Every container hardened as the compose file says, and each socialstar service a uid of its
# own (replicas of one service share it), none root; all read from one `docker inspect`. Then
# one container shows that the flags hold: its root is read-only and it runs as its uid.
hardened() { # project
  local c svc user users=" " list
  list=$(docker inspect $(containers "$1") | jq -c '.[] | {svc: .Config.Labels["com.docker.compose.service"], user: .Config.User,
    ok: (.HostConfig.ReadonlyRootfs == true and (.HostConfig.CapDrop | index("ALL")) != null
         and (.HostConfig.SecurityOpt // [] | index("no-new-privileges:true")) != null and .HostConfig.Memory > 0
         and .HostConfig.LogConfig.Type == "json-file" and (.HostConfig.LogConfig.Config["max-size"] | length) > 0
         and (.HostConfig.LogConfig.Config["max-file"] | length) > 0),
    flags: {ReadonlyRootfs: .HostConfig.ReadonlyRootfs, CapDrop: .HostConfig.CapDrop, SecurityOpt: .HostConfig.SecurityOpt,
            Memory: .HostConfig.Memory, LogConfig: .HostConfig.LogConfig}}')
  [ "$(wc -l <<<"$list")" -ge 5 ] || fail "$1: too few containers to check: $list"
  while read -r c; do
    svc=$(jq -r .svc <<<"$c"); user=$(jq -r .user <<<"$c")
    [ "$(jq .ok <<<"$c")" = true ] || fail "$svc is not hardened: $(jq -c .flags <<<"$c")"
    case $svc in prometheus | grafana) continue ;; esac
    [[ $user =~ ^[1-9][0-9]*:10001$ ]] || fail "$svc runs as '$user', not a uid of its own in group 10001"
    case $users in *" $user=$svc "*) continue ;; *" $user="*) fail "$svc shares uid $user with another service" ;; esac
    users+="$user=$svc "
  done <<<"$list"
  c=$(containers "$1" "replay*")
  [ "$(docker exec "$c" sh -c 'id -u; (true > /probe) 2>/dev/null && echo writable')" = "$(docker inspect -f '{{.Config.User}}' "$c" | cut -d: -f1)" ] \
    || fail "$1: the replay's root filesystem is writable or it does not run as its uid"
  say "ok: every container of $1 read-only, without capabilities, no-new-privileges, memory-limited, logs rotated; uids:$users"
}
hardened "$PROJECT"

wait_until "transitions flow: the replay inserts, all 3 workers publish" 90 \
  holds 'sum(socialstar_replay_inserted_total) > 0 and on() count(socialstar_worker_transitions_published_total > 0) == 3'
wait_until "the learner publishes weights (version >= 2)" 120 holds 'socialstar_learner_weights_version >= 2'
v1=$(pq 'socialstar_learner_weights_version')
wait_until "the weights version rises past $v1 and every worker applied weights" 90 \
  holds "socialstar_learner_weights_version > $v1 and on() min(socialstar_worker_weights_version) >= 1"

# Memory of container $1 in bytes: now (anonymous memory: what the process holds) or, with
# `peak`, the most it has been charged (page cache included). Read from its cgroup on the host
# (v1 or v2), else from inside the container.
mem_of() {
  local pid dir
  pid=$(docker inspect -f '{{.State.Pid}}' "$1")
  dir=$(awk -F: '$2 == "memory" {print "/sys/fs/cgroup/memory" $3; exit} $1 == "0" && $2 == "" {print "/sys/fs/cgroup" $3; exit}' "/proc/$pid/cgroup")
  if [ -n "$dir" ] && [ -r "$dir/memory.stat" ]; then
    if [ "${2:-}" = peak ]; then cat "$dir/memory.peak" 2>/dev/null || cat "$dir/memory.max_usage_in_bytes"
    else awk '$1 == "anon" || $1 == "total_rss" {print $2; exit}' "$dir/memory.stat"; fi
  elif [ "${2:-}" = peak ]; then
    docker exec "$1" sh -c 'cat /sys/fs/cgroup/memory.peak 2>/dev/null || cat /sys/fs/cgroup/memory/memory.max_usage_in_bytes'
  else
    docker exec "$1" sh -c 'cat /sys/fs/cgroup/memory.stat 2>/dev/null || cat /sys/fs/cgroup/memory/memory.stat' \
      | awk '$1 == "anon" || $1 == "total_rss" {print $2; exit}'
  fi
}

# Every target up, the worker targets being exactly the worker containers' addresses.
targets_ok() {
  local want=$1 t
  t=$(curl -fsS --max-time 5 "$PROM/api/v1/targets")
  [ "$(jq '[.data.activeTargets[] | select(.health != "up")] | length' <<<"$t")" = 0 ] || return 1
  for job in router replay learner evaluator; do
    [ "$(jq --arg j $job '[.data.activeTargets[] | select(.labels.job == $j)] | length' <<<"$t")" = 1 ] || return 1
  done
  local found expected
  found=$(jq -r '.data.activeTargets[] | select(.labels.job == "worker") | .labels.instance' <<<"$t" | sort | tr '\n' ' ')
  expected=$(for c in $(docker ps -q --filter "label=com.docker.compose.project=$PROJECT" --filter label=com.docker.compose.service=worker); do
      docker inspect -f '{{range .NetworkSettings.Networks}}{{.IPAddress}}{{end}}:9110' "$c"; done | sort | tr '\n' ' ')
  [ "$(wc -w <<<"$expected")" = "$want" ] && [ "$found" = "$expected" ]
}
wait_until "Prometheus: every target up, the 3 worker replicas found by DNS" 60 targets_ok 3
wait_until "the router counts 3 workers alive" 30 holds 'socialstar_workers_alive == 3'
wait_until "a checkpoint in the socialstar-data volume" 90 docker exec "$(containers "$PROJECT" learner)" test -s /data/checkpoints/latest.safetensors
# The replay keeps its durable state in the same volume, and each service's files there are its
# own: the evaluator (which parses queries from outside) can neither move the learner's
# checkpoints away nor write into them.
REPLAY=$(containers "$PROJECT" replay)
[ "$(docker inspect -f '{{range .Mounts}}{{if eq .Destination "/data"}}{{.Type}} {{.Name}}{{end}}{{end}}' "$REPLAY")" = "volume ${PROJECT}_socialstar-data" ] \
  || fail "the replay has no socialstar-data volume at /data"
docker exec "$REPLAY" sh -c 'echo probe > /data/.replay-probe && rm /data/.replay-probe' || fail "the replay cannot write /data"
docker exec "$REPLAY" sh -c 'ls /data/replay' | grep -q '^segment-' || fail "the replay logs nothing to /data/replay"
[ "$(docker exec "$(containers "$PROJECT" evaluator)" sh -c 'mv /data/checkpoints /data/moved 2>/dev/null && echo moved
   (true >> /data/checkpoints/latest.safetensors) 2>/dev/null && echo wrote; echo checked')" = checked ] \
  || fail "the evaluator moved or wrote the learner's checkpoints"
say "ok: the replay logs to its volume (/data/replay); the evaluator cannot move or write the learner's checkpoints"

# A JSON eval query from outside the stack: the host's binary through the published port (the
# evaluator runs social-astar with the newest weights the learner broadcast).
query_ok() {
  "$BIN" query --connect "tcp/127.0.0.1:$ROUTER_PORT" --mode client --timeout 20 \
    eval --scenario paper_s1 --policy social-astar --episodes 1 >"$WORK/reply.json" 2>"$WORK/query.err" \
    && jq -e '.policy == "social-astar" and .success_rate >= 0 and .success_rate <= 1 and (.per_episode | length) == 1' "$WORK/reply.json"
}
wait_until "an eval query from the host answers (router at 127.0.0.1:$ROUTER_PORT)" 90 query_ok
say "  reply: $(jq -c '{scenario, policy, episodes, success_rate}' "$WORK/reply.json")"

# --- 4. scale to 5
dc up -d --no-build --no-recreate --scale worker=5 worker >"$WORK/scale.log" 2>&1 || { cat "$WORK/scale.log"; fail "scale"; }
wait_until "5 workers healthy" 60 healthy "$PROJECT" worker
wait_until "the router counts 5 workers alive" 60 holds 'socialstar_workers_alive == 5'
wait_until "Prometheus finds and scrapes all 5 worker replicas" 60 targets_ok 5
wait_until "all 5 workers publish transitions" 90 holds 'count(socialstar_worker_transitions_published_total > 0) == 5'
wait_until "the evaluator's periodic evaluation is exported" 60 holds 'count(socialstar_evaluator_success_rate) >= 1'

# --- 5. the dashboard
DASH=deploy/grafana/dashboards/socialstar.json
DS_UID=$(sed -n 's/^ *uid: *//p' deploy/grafana/provisioning/datasources/prometheus.yml)
jq -e --arg uid "$DS_UID" '
  (.panels | length) > 0
  and ([.panels[].id] | length) == ([.panels[].id] | unique | length)
  and all(.panels[]; .datasource.uid == $uid and (.targets | length) > 0 and all(.targets[]; .datasource.uid == $uid and (.expr | length) > 0))
' "$DASH" >/dev/null || fail "$DASH: not a dashboard whose every panel queries datasource $DS_UID"
live=" $(curl -fsS --max-time 5 "$PROM/api/v1/label/__name__/values" | jq -r '.data | join(" ")') "
defined=" $(grep -rhoE '"socialstar_[a-z0-9_]+"' services --include='*.rs' | tr -d '"' | sort -u | tr '\n' ' ') "
# Counted only when something is rejected, which a healthy run never does.
UNOBSERVED_OK=socialstar_rejected_messages_total
names=$(jq -r '.panels[].targets[].expr' "$DASH" | grep -oE 'socialstar_[a-z0-9_]+' | sort -u)
for n in $names; do
  base=${n%_bucket}; base=${base%_sum}; base=${base%_count}
  [[ $defined == *" $base "* || $defined == *" $n "* ]] || fail "$DASH queries $n, which no service defines"
  [[ $live == *" $n "* || $n == "$UNOBSERVED_OK" ]] || fail "$DASH queries $n, which Prometheus never saw from the services"
done
while read -r e; do
  curl -fsS --max-time 5 "$PROM/api/v1/query" --data-urlencode "query=$e" | grep -q '"status":"success"' \
    || fail "Prometheus refuses the dashboard's query: $e"
done < <(jq -r '.panels[].targets[].expr' "$DASH")
say "ok: dashboard — $(jq '.panels | length' "$DASH") panels on datasource $DS_UID; its $(wc -w <<<"$names") metric names are exported and its queries parse"

# What each service uses (the compose file's memory limits are sized from these figures); the
# replay is full by now (default.toml's capacity, filled within seconds).
for c in $(containers "$PROJECT"); do
  [ "$(service_of "$c")" != grafana ] || continue   # (the stand-in)
  say "memory: $(service_of "$c") $(( $(mem_of "$c") >> 20 )) MiB now, peak $(( $(mem_of "$c" peak) >> 20 )) MiB (page cache included), limit $(( $(docker inspect -f '{{.HostConfig.Memory}}' "$c") >> 20 )) MiB"
done
say "memory: the replay holds $(metric "$REPLAY" 9101 socialstar_replay_size) transitions (capacity $(sed -n 's/^replay_capacity *= *\([0-9_]*\).*/\1/p' configs/default.toml))"

# --- 6. faults on the plain stack, each timed from its heal
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN {printf "%.1f", b - a}'; }
RECOVERY=()
# Polls `cmd...` every 0.5 s until it succeeds, for at most `secs`; reports the time since `t`.
recovers() {
  local what=$1 t=$2 secs=$3; shift 3
  local end=$((SECONDS + secs)) dt
  until "$@" >/dev/null 2>&1; do
    [ $SECONDS -lt $end ] || fail "$what: not within $secs s"
    sleep 0.5
  done
  dt=$(since "$t")
  say "ok: $what — $dt s"
  RECOVERY+=("$what: $dt s")
}
alive_is() { [ "$(metric "$1" 9100 socialstar_workers_alive)" = "$2" ]; }          # router, count
above() { local v; v=$(metric "$1" "$2" "$3") && [ "$v" -gt "$4" ]; }             # container, port, metric, value
apply_above() { local v=$1 c; shift; for c in "$@"; do above "$c" 9110 socialstar_worker_weights_version "$v" || return 1; done; }
network_of() { docker inspect -f '{{range $k, $v := .NetworkSettings.Networks}}{{$k}} {{end}}' "$1" | awk '{print $1}'; }

# Cuts the router of project $1 (service $2; replay, learner services $3 $4; workers the
# services matching $5) off its network for 10 s, reconnects it under its names, and times the
# recovery: the router counting every worker, transitions reaching the replay, every worker
# applying weights the learner published after the heal, and the host's query ($6) answering.
router_cut() {
  local p=$1 rsvc=$2 R rep lrn net v ins t aliases=(--alias router)
  local -a ws
  R=$(containers "$p" "$rsvc"); rep=$(containers "$p" "$3"); lrn=$(containers "$p" "$4")
  mapfile -t ws < <(containers "$p" "$5")
  [ "$rsvc" = router ] || aliases+=(--alias "$rsvc")
  net=$(network_of "$R")
  docker network disconnect "$net" "$R"
  say "fault: $p's router cut off $net for 10 s"
  sleep 10
  v=$(metric "$lrn" 9102 socialstar_learner_weights_version); ins=$(metric "$rep" 9101 socialstar_replay_inserted_total)
  docker network connect "${aliases[@]}" "$net" "$R"
  t=$(now)
  # Reconnected, the router's OS-chosen published port is a new one (a fixed port stays).
  ROUTER_PORT=$(docker port "$R" 7447/tcp | head -n1 | sed 's/.*://')
  recovers "$p, router cut 10 s: the router counts all ${#ws[@]} workers again" "$t" 60 alive_is "$R" "${#ws[@]}"
  recovers "$p, router cut 10 s: transitions reach the replay" "$t" 60 above "$rep" 9101 socialstar_replay_inserted_total "$ins"
  recovers "$p, router cut 10 s: every worker applies weights published after the heal (> v$v)" "$t" 90 apply_above "$v" "${ws[@]}"
  recovers "$p, router cut 10 s: the host's eval query through the router answers" "$t" 90 "$6"
}
router_cut "$PROJECT" router replay learner worker query_ok

# One worker partitioned: off the network until the router sees its token gone (zenoh's lease),
# then back under its name.
ROUTER=$(containers "$PROJECT" router); LEARNER=$(containers "$PROJECT" learner)
mapfile -t WORKERS < <(containers "$PROJECT" worker)
W=${WORKERS[0]}; NET=$(network_of "$W")
docker network disconnect "$NET" "$W"
t=$(now)
say "fault: worker $(docker inspect -f '{{.Name}}' "$W") cut off $NET"
recovers "plain, worker partitioned: the router sees it gone (since the cut)" "$t" 60 alive_is "$ROUTER" $((${#WORKERS[@]} - 1))
v=$(metric "$LEARNER" 9102 socialstar_learner_weights_version)
docker network connect --alias worker "$NET" "$W"
t=$(now)
recovers "plain, worker partitioned: the router counts all ${#WORKERS[@]} workers again" "$t" 60 alive_is "$ROUTER" "${#WORKERS[@]}"
recovers "plain, worker partitioned: it applies weights published after the heal (> v$v)" "$t" 90 apply_above "$v" "$W"
recovers "plain, worker partitioned: transitions reach the replay" "$t" 60 \
  above "$REPLAY" 9101 socialstar_replay_inserted_total "$(metric "$REPLAY" 9101 socialstar_replay_inserted_total)"
wait_until "Prometheus scrapes all 5 workers again (the healed one by DNS)" 60 targets_ok 5

restarts_of() { docker ps -aq --filter "label=com.docker.compose.project=$1" | xargs docker inspect -f '{{.RestartCount}}' | awk '{s += $1} END {print s + 0}'; }
[ "$(restarts_of "$PROJECT")" = 0 ] || fail "containers restarted $(restarts_of "$PROJECT") times"
say "ok: no container restarted"

# SIGKILL each service in turn, from the host, as the OOM killer would (`docker kill` counts as
# a manual stop, after which `restart: unless-stopped` does nothing): compose restarts it, it
# comes back healthy, and the rest trains on. The replay reads back every transition it had
# acknowledged (its position before the kill), the learner resumes in a new epoch that
# every worker follows, and the host's query answers again.
restarted_healthy() { [ "$(docker inspect -f '{{.RestartCount}} {{.State.Health.Status}}' "$1")" = "$2 healthy" ]; }
kill9() { # container
  local n; n=$(docker inspect -f '{{.RestartCount}}' "$1")
  kill -9 "$(docker inspect -f '{{.State.Pid}}' "$1")"
  t=$(now)
  recovers "plain, kill -9 $(service_of "$1"): restarted and healthy" "$t" 90 restarted_healthy "$1" $((n + 1))
}
REPLAY=$(containers "$PROJECT" replay)
# Acknowledged: the run's insert position (`socialstar_replay_position`, restored from the log)
# and the ring's size, read just before the kill. The restarted replay must be at least there.
acked=$(metric "$REPLAY" 9101 socialstar_replay_position); held=$(metric "$REPLAY" 9101 socialstar_replay_size)
kill9 "$REPLAY"
counted_back() { local p n; p=$(metric "$REPLAY" 9101 socialstar_replay_position) && n=$(metric "$REPLAY" 9101 socialstar_replay_size) && [ "$p" -ge "$acked" ] && [ "$n" -ge "$held" ]; }
wait_until "kill -9 replay: back at position >= $acked holding >= $held" 30 counted_back
say "ok: kill -9 replay: it had acknowledged $acked transitions and held $held; restarted, it read $(metric "$REPLAY" 9101 socialstar_replay_restored) back from /data/replay: position $(metric "$REPLAY" 9101 socialstar_replay_position), holding $(metric "$REPLAY" 9101 socialstar_replay_size) — 0 lost"
recovers "plain, kill -9 replay: transitions reach it again" "$t" 60 above "$REPLAY" 9101 socialstar_replay_inserted_total "$(metric "$REPLAY" 9101 socialstar_replay_inserted_total)"
epoch=$(metric "$LEARNER" 9102 socialstar_learner_epoch); v=$(metric "$LEARNER" 9102 socialstar_learner_weights_version)
kill9 "$LEARNER"
resumed=$(metric "$LEARNER" 9102 socialstar_learner_weights_version)
[ "$(metric "$LEARNER" 9102 socialstar_learner_epoch)" -gt "$epoch" ] || fail "kill -9 learner: no new epoch"
[ "$resumed" -gt 0 ] || fail "kill -9 learner: it started over at version 0 (was v$v)"
say "ok: kill -9 learner at v$v: resumed at v$resumed in a new epoch"
follow() { local c; for c in "${WORKERS[@]}"; do above "$c" 9110 socialstar_worker_weights_epoch "$epoch" || return 1; done; }
recovers "plain, kill -9 learner: every worker follows the new epoch" "$t" 90 follow
kill9 "$(containers "$PROJECT" evaluator)"
recovers "plain, kill -9 evaluator: the host's eval query answers" "$t" 90 query_ok
kill9 "$W"
recovers "plain, kill -9 worker: it publishes again" "$t" 60 above "$W" 9110 socialstar_worker_transitions_published_total 0
[ "$(restarts_of "$PROJECT")" = 4 ] || fail "$(restarts_of "$PROJECT") restarts, not the 4 kills"
say "ok: only the 4 killed containers restarted"

dc down -v --remove-orphans --timeout 10 >/dev/null 2>&1
say "plain stack down"

# --- 7. the secure profile: one folder of secrets per identity, owned by its service's uid
OWNER=()
if [ "$(id -u)" = 0 ]; then OWNER=(--owner compose); else say "not root: the secrets stay readable by all (no --owner)"; fi
"$ROOT/deploy/secure/make-certs.sh" --out "$WORK/secure" --config-dir /etc/socialstar/secure --workers 2 "${OWNER[@]}" >/dev/null
export SOCIALSTAR_SECURE_DIR=$WORK/secure
SECURE_SERVICES=(router-secure replay-secure learner-secure evaluator-secure worker-secure-1 worker-secure-2)
dcs up -d --no-build "${SECURE_SERVICES[@]}" prometheus >"$WORK/up-secure.log" 2>&1 \
  || { cat "$WORK/up-secure.log"; fail "compose up (secure)"; }
PROM=http://127.0.0.1:$(port_of dcs port prometheus 9090)
ROUTER_PORT=$(port_of dcs port router-secure 7447)
for s in "${SECURE_SERVICES[@]}"; do
  wait_until "$s healthy" 60 healthy "$PROJECT_SECURE" $s
done
hardened "$PROJECT_SECURE"
# Each container sees its own identity's files and nothing else.
for c in $(containers "$PROJECT_SECURE" "*-secure*"); do
  svc=$(service_of "$c")
  case $svc in worker-secure-*) name=worker-${svc#worker-secure-} ;; *) name=${svc%-secure} ;; esac
  want=$( (printf '%s\n' ca.pem "$name.pem" "$name-key.pem" "$name.json5"; [ "$name" != router ] || echo credentials.txt) | sort | tr '\n' ' ')
  got=$(docker exec "$c" ls -A /etc/socialstar/secure | sort | tr '\n' ' ')
  [ "$got" = "$want" ] || fail "$svc sees /etc/socialstar/secure = $got; want only its own: $want"
  src=$(docker inspect -f '{{range .Mounts}}{{if eq .Destination "/etc/socialstar/secure"}}{{.Source}}{{end}}{{end}}' "$c")
  [ "$src" = "$WORK/secure/$name" ] || fail "$svc mounts $src, not its own folder $WORK/secure/$name"
  if [ ${#OWNER[@]} -gt 0 ]; then
    [ "$(stat -c %u "$src")" = "$(docker inspect -f '{{.Config.User}}' "$c" | cut -d: -f1)" ] \
      || fail "$svc: its folder is not owned by its uid"
  fi
done
say "ok: secure: each container holds only its own key, certificate and config (the router its password dictionary)${OWNER:+, owned by its own uid}"
wait_until "secure: the router counts both workers" 60 holds 'socialstar_workers_alive == 2'
wait_until "secure: both workers publish, weights version >= 2 applied by both" 120 \
  holds 'socialstar_learner_weights_version >= 2 and on() min(socialstar_worker_weights_version) >= 1 and on() count(socialstar_worker_transitions_published_total > 0) == 2'
# The generated configs name the files as the containers see them; the host's copy of the
# operator's names them here.
sed "s#/etc/socialstar/secure#$WORK/secure/operator#g" "$WORK/secure/operator/operator.json5" >"$WORK/operator-host.json5"
secure_query() {
  "$BIN" query --connect "tls/127.0.0.1:$ROUTER_PORT" --zenoh-config "$WORK/operator-host.json5" --timeout 20 \
    eval --scenario paper_s1 --policy astar-follow --episodes 1 >"$WORK/reply.json" 2>"$WORK/query.err" \
    && jq -e '.success_rate >= 0' "$WORK/reply.json"
}
wait_until "secure: the operator's eval query from the host answers over TLS" 90 secure_query
plain_refused() { ! "$BIN" query --connect "tcp/127.0.0.1:$ROUTER_PORT" --mode client --timeout 3 eval --scenario paper_s1 --policy orca; }
plain_refused || fail "secure: a plain TCP query to the TLS router answered"
say "ok: secure: a plain TCP client is refused"
# Every client goes through the router here, so nothing flows while it is cut off.
router_cut "$PROJECT_SECURE" router-secure replay-secure learner-secure "worker-secure-*" secure_query
[ "$(restarts_of "$PROJECT_SECURE")" = 0 ] || fail "secure: containers restarted $(restarts_of "$PROJECT_SECURE") times"
for r in "${RECOVERY[@]}"; do say "recovery: $r"; done
say "all checks passed"
