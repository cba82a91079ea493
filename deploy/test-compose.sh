#!/usr/bin/env bash
# Tests the docker compose deployment on this machine, where no image can be pulled (CI runs it
# after the cargo tests):
#
#   1. a base image from debootstrap (minimal Debian bookworm + Debian's prometheus), imported;
#   2. the socialstar image: deploy/Dockerfile's `prebuilt` stage around the host's release
#      binary, built with the legacy builder and no network;
#   3. the plain profile with 3 workers and Prometheus on the project's own network: every
#      container healthy, transitions flow, the weights version rises and the workers apply it,
#      Prometheus's HTTP API reports every target up (each worker replica found by DNS), a
#      checkpoint lands in the volume, and a JSON eval query from the host (outside the stack,
#      through the router's published loopback port) answers;
#   4. scaling to 5 workers: they join (socialstar_workers_alive, targets, transitions);
#   5. the Grafana dashboard: valid JSON on the provisioned datasource, and every metric it
#      queries exported by the services (seen by Prometheus in this run);
#   6. the secure profile (make-certs.sh material, TLS + passwords + ACL): it trains and counts
#      its worker;
#   7. teardown — a trap removes every container, network, volume and image it made, also on
#      failure or Ctrl-C.
#
#   deploy/test-compose.sh            (as root: debootstrap needs it)
#
# Environment: SOCIALSTAR_BIN (default target/release/socialstar, built if missing), COMPOSE
# (the compose command; default `docker compose` if present, else `docker-compose`),
# DEBIAN_MIRROR (default http://deb.debian.org/debian), KEEP_BASE_CACHE=0 to rebuild the cached
# base rootfs (target/deploy-test/, keyed by its recipe, refreshed after 7 days).
# Traffic stays on the compose networks and loopback; published ports are 127.0.0.1, OS-chosen.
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
dcs() { "${DC[@]}" -p "$PROJECT_SECURE" -f deploy/docker-compose.yml --profile secure "$@"; }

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
  docker rmi -f "$IMAGE" >/dev/null 2>&1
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

# The run configuration: the image's recipe (default.toml + [cluster.*] tables), tuned to learn
# and evaluate within seconds.
mkdir -p "$WORK/configs"
cat configs/default.toml - >"$WORK/configs/test.toml" <<'EOF'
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
log_path = "/data/eval_log.csv"
EOF
chmod -R a+rX "$WORK"
export SOCIALSTAR_IMAGE=$IMAGE PROMETHEUS_IMAGE=$BASE_IMAGE
export SOCIALSTAR_CONFIG_DIR=$WORK/configs SOCIALSTAR_CONFIG=/etc/socialstar/configs/test.toml
export SOCIALSTAR_BIND=127.0.0.1 SOCIALSTAR_ROUTER_PORT= PROMETHEUS_PORT= GRAFANA_PORT= SOCIALSTAR_HEALTH_INTERVAL=1s

# The profiles select the services: plain by default (deploy/.env), secure replaces it.
# (`config --services` honours profiles in compose v2; 1.29 lists every service.)
dc config -q || fail "deploy/docker-compose.yml does not validate"
plain=$(dc config --services | sort | tr '\n' ' ')
secure=$("${DC[@]}" -p "$PROJECT" -f deploy/docker-compose.yml --profile secure config --services | sort | tr '\n' ' ')
if [ "$plain" != "$secure" ]; then
  [ "$plain" = "evaluator grafana learner prometheus replay router worker " ] || fail "default profile services: $plain"
  [ "$secure" = "evaluator-secure grafana learner-secure prometheus replay-secure router-secure worker-secure " ] \
    || fail "secure profile services: $secure"
  say "compose file valid; profiles: plain = $plain; secure = $secure"
else
  for s in router replay learner evaluator worker; do
    grep -qw -- "$s" <<<"$plain" && grep -qw -- "$s-secure" <<<"$plain" || fail "no $s / $s-secure service"
  done
  say "compose file valid (this compose lists every profile's services: $plain)"
fi

# --- 3. up: 3 workers, Prometheus (Grafana's image cannot be pulled here; its files are checked below)
dc up -d --no-build --scale worker=3 router replay learner evaluator worker prometheus >"$WORK/up.log" 2>&1 \
  || { cat "$WORK/up.log"; fail "compose up"; }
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
wait_until "transitions flow: the replay inserts, all 3 workers publish" 90 \
  holds 'sum(socialstar_replay_inserted_total) > 0 and on() count(socialstar_worker_transitions_published_total > 0) == 3'
wait_until "the learner publishes weights (version >= 2)" 120 holds 'socialstar_learner_weights_version >= 2'
v1=$(pq 'socialstar_learner_weights_version')
wait_until "the weights version rises past $v1 and every worker applied weights" 90 \
  holds "socialstar_learner_weights_version > $v1 and on() min(socialstar_worker_weights_version) >= 1"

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
wait_until "a checkpoint in the socialstar-data volume" 90 dc exec -T learner test -s /data/checkpoints/latest.safetensors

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

restarts=$(docker ps -aq --filter "label=com.docker.compose.project=$PROJECT" | xargs docker inspect -f '{{.RestartCount}}' | awk '{s += $1} END {print s + 0}')
[ "$restarts" = 0 ] || fail "containers restarted $restarts times"
dc down -v --remove-orphans --timeout 10 >/dev/null 2>&1
say "plain stack down"

# --- 6. the secure profile
"$ROOT/deploy/secure/make-certs.sh" --out "$WORK/secure" --config-dir /etc/socialstar/secure >/dev/null
export SOCIALSTAR_SECURE_DIR=$WORK/secure
dcs up -d --no-build --scale worker-secure=1 router-secure replay-secure learner-secure evaluator-secure worker-secure prometheus \
  >"$WORK/up-secure.log" 2>&1 || { cat "$WORK/up-secure.log"; fail "compose up (secure)"; }
PROM=http://127.0.0.1:$(port_of dcs port prometheus 9090)
ROUTER_PORT=$(port_of dcs port router-secure 7447)
for s in router-secure replay-secure learner-secure evaluator-secure worker-secure; do
  wait_until "$s healthy" 60 healthy "$PROJECT_SECURE" $s
done
wait_until "secure: the router counts the worker" 60 holds 'socialstar_workers_alive == 1'
wait_until "secure: weights version >= 2, applied by the worker" 120 \
  holds 'socialstar_learner_weights_version >= 2 and on() min(socialstar_worker_weights_version) >= 1'
# The generated configs name the files as the containers see them; the host's copy of the
# operator's names them here.
sed "s#/etc/socialstar/secure#$WORK/secure#g" "$WORK/secure/operator.json5" >"$WORK/operator-host.json5"
secure_query() {
  "$BIN" query --connect "tls/127.0.0.1:$ROUTER_PORT" --zenoh-config "$WORK/operator-host.json5" --timeout 20 \
    eval --scenario paper_s1 --policy astar-follow --episodes 1 >"$WORK/reply.json" 2>"$WORK/query.err" \
    && jq -e '.success_rate >= 0' "$WORK/reply.json"
}
wait_until "secure: the operator's eval query from the host answers over TLS" 90 secure_query
plain_refused() { ! "$BIN" query --connect "tcp/127.0.0.1:$ROUTER_PORT" --mode client --timeout 3 eval --scenario paper_s1 --policy orca; }
plain_refused || fail "secure: a plain TCP query to the TLS router answered"
say "ok: secure: a plain TCP client is refused"
say "all checks passed"
