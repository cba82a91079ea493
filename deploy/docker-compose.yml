# The socialstar cluster in docker compose: router, replay, learner, evaluator and scalable
# workers (one image, one subcommand each), Prometheus and Grafana. Works with `docker compose`
# (v2) and Debian's `docker-compose` 1.29. From the repository root:
#
#   GRAFANA_ADMIN_PASSWORD=... docker compose -f deploy/docker-compose.yml up -d --build --scale worker=4
#   docker compose -f deploy/docker-compose.yml up -d --scale worker=8      # more workers
#   docker compose -f deploy/docker-compose.yml down                         # (-v: drop data too)
#
# Profiles: `plain` (the default, set in deploy/.env) and `secure` — mutual TLS, user/password
# authentication and the ACL of deploy/secure/. Run deploy/secure/make-certs.sh --config-dir
# /etc/socialstar/secure first: it writes one folder per identity, and each secure service
# mounts its own folder only (${SOCIALSTAR_SECURE_DIR}/<name> at /etc/socialstar/secure), so no
# container holds another's key or password. Every worker replica has an identity of its own
# (worker-1 … worker-N, `make-certs.sh --workers N`), which compose cannot hand out to the
# replicas of one scaled service, so the secure workers are N services, worker-secure-1 …,
# written by make-certs.sh to compose.workers.yml from the `worker-secure` template below; pass
# that file too (to run fewer workers, name the services to start):
#
#   docker compose -f deploy/docker-compose.yml -f deploy/secure/generated/compose.workers.yml --profile secure up -d --build
#
# The secure services answer to the same names (network aliases), so Prometheus and the
# workers' `tls/router:7447` find them.
#
# Every service is a Zenoh client of the router (`--mode client`): all traffic passes it, and
# nothing but the router listens. (In peer mode, zenoh's default, the services also link to
# each other directly, and after a worker's network partition healed the learner never linked
# to it again: the worker waited for weights for good. deploy/test-compose.sh partitions one.)
#
# Ports are published on ${SOCIALSTAR_BIND:-127.0.0.1} only: the router 7447 (Zenoh: remote
# `socialstar query`), Prometheus 9090, Grafana 3000. Inside the network every service serves
# /metrics on a fixed port: router 9100, replay 9101, learner 9102, evaluator 9103, every worker
# replica 9110 (Prometheus finds the replicas by DNS).
#
# Hardening, every container: a read-only root filesystem (state only in the volumes, /tmp a
# small tmpfs), no Linux capabilities (cap_drop ALL), no-new-privileges, a memory limit, and
# json-file logs rotated at 10 MB × 3 files, so a log flood cannot fill the disk. Each socialstar
# service runs as a uid of its own (router 10010, replay 10011, learner 10012, evaluator 10013,
# workers 10100, secure worker-k 10100+k), all in the image's group 10001: the shared
# socialstar-data volume's root is group-writable and sticky (deploy/Dockerfile), so each
# writes its own files there and none can replace another's (the evaluator, which parses
# queries from outside, cannot touch the learner's checkpoints). A volume made by an older
# release is owned by uid 10001: README.md's deploy section says how to hand it over.
#
# Memory limits (override each with the variable named), sized from what deploy/test-compose.sh
# measured (BENCHMARKS.md, "Compose: hardening, faults, recovery"; its Compose 1.29 run):
# anonymous memory / peak charge with page cache, 5 workers, the replay full (50 000
# transitions): router 5 / 26 MiB, replay 21 / 44, learner 7 / 32, evaluator 6 / 30, each
# worker 7 / 31, Prometheus 16 / 54.
# Limits are ~10× the peak: router 256m, replay 512m, learner 512m, worker 256m; the evaluator
# 1g (a query may build grids of up to its limits' 4 000 000 cells, two at once), Prometheus
# 1g (15 days of series), Grafana 512m (not measured here: its image cannot be pulled). A
# larger agent.dqn.replay_capacity needs a larger SOCIALSTAR_REPLAY_MEMORY (~0.5 kB a
# transition with paper_s1's 5 pedestrians, ~1 kB with 20).
#
# Environment (all optional but GRAFANA_ADMIN_PASSWORD): SOCIALSTAR_IMAGE, SOCIALSTAR_RUN (key
# prefix, default `default`), SOCIALSTAR_CONFIG (the run configuration inside the containers;
# default the image's /opt/socialstar/deploy.toml = configs/default.toml + deploy/cluster.toml),
# SOCIALSTAR_CONFIG_DIR (mounted at /etc/socialstar/configs, default ../configs),
# SOCIALSTAR_SECURE_DIR (default ./secure/generated), SOCIALSTAR_BIND, SOCIALSTAR_ROUTER_PORT,
# PROMETHEUS_PORT, GRAFANA_PORT (an empty port = one the OS picks), SOCIALSTAR_HEALTH_INTERVAL
# (default 5s), PROMETHEUS_IMAGE, GRAFANA_IMAGE, SOCIALSTAR_{ROUTER,REPLAY,LEARNER,EVALUATOR,
# WORKER}_MEMORY, PROMETHEUS_MEMORY, GRAFANA_MEMORY. GRAFANA_ADMIN_PASSWORD: Grafana's admin
# password; without one (or with `admin`) Grafana alone refuses to start and says so in its
# log, the rest of the stack runs.

x-logging: &logging
  driver: json-file
  options:
    max-size: "10m"
    max-file: "3"

x-hardened: &hardened
  read_only: true
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]
  logging: *logging
  tmpfs:
    - /tmp:size=16m,mode=1777

x-socialstar: &socialstar
  <<: *hardened
  image: ${SOCIALSTAR_IMAGE:-socialstar:latest}
  build:
    context: ..
    dockerfile: deploy/Dockerfile
    args:
      GIT_COMMIT: ${SOCIALSTAR_GIT_COMMIT:-unknown}
  restart: unless-stopped
  environment:
    RUST_LOG: ${RUST_LOG:-info,zenoh=warn}
  volumes:
    - ${SOCIALSTAR_CONFIG_DIR:-../configs}:/etc/socialstar/configs:ro

x-health: &health
  interval: ${SOCIALSTAR_HEALTH_INTERVAL:-5s}
  timeout: 5s
  retries: 5
  start_period: 10s

services:
  # ------------------------------------------------------------------------------ plain
  router:
    <<: *socialstar
    profiles: [plain]
    user: "10010:10001"
    mem_limit: ${SOCIALSTAR_ROUTER_MEMORY:-256m}
    command: [router, --run, "${SOCIALSTAR_RUN:-default}", --listen, tcp/0.0.0.0:7447, --metrics, 0.0.0.0:9100]
    ports:
      - "${SOCIALSTAR_BIND:-127.0.0.1}:${SOCIALSTAR_ROUTER_PORT-7447}:7447"
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9100", "7447"]

  replay:
    <<: *socialstar
    profiles: [plain]
    user: "10011:10001"
    mem_limit: ${SOCIALSTAR_REPLAY_MEMORY:-512m}
    command: [replay, --id, replay, --run, "${SOCIALSTAR_RUN:-default}", --connect, tcp/router:7447,
              --mode, client, --metrics, 0.0.0.0:9101, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}"]
    # Its durable state ([cluster.replay] in deploy/cluster.toml) lives in /data.
    volumes:
      - ${SOCIALSTAR_CONFIG_DIR:-../configs}:/etc/socialstar/configs:ro
      - socialstar-data:/data
    depends_on:
      router: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9101"]

  learner:
    <<: *socialstar
    profiles: [plain]
    user: "10012:10001"
    mem_limit: ${SOCIALSTAR_LEARNER_MEMORY:-512m}
    command: [learner, --id, learner, --run, "${SOCIALSTAR_RUN:-default}", --connect, tcp/router:7447,
              --mode, client, --metrics, 0.0.0.0:9102, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}",
              --checkpoint-dir, /data/checkpoints]
    volumes:
      - ${SOCIALSTAR_CONFIG_DIR:-../configs}:/etc/socialstar/configs:ro
      - socialstar-data:/data
    # The learner checkpoints on shutdown: give it time.
    stop_grace_period: 30s
    depends_on:
      router: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9102"]

  evaluator:
    <<: *socialstar
    profiles: [plain]
    user: "10013:10001"
    mem_limit: ${SOCIALSTAR_EVALUATOR_MEMORY:-1g}
    command: [evaluator, --id, evaluator, --run, "${SOCIALSTAR_RUN:-default}", --connect, tcp/router:7447,
              --mode, client, --metrics, 0.0.0.0:9103, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}"]
    volumes:
      - ${SOCIALSTAR_CONFIG_DIR:-../configs}:/etc/socialstar/configs:ro
      - socialstar-data:/data
    depends_on:
      router: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9103"]

  # Scale with --scale worker=N. No --id: each replica takes its Zenoh session id.
  worker:
    <<: *socialstar
    profiles: [plain]
    user: "10100:10001"
    mem_limit: ${SOCIALSTAR_WORKER_MEMORY:-256m}
    command: [worker, --run, "${SOCIALSTAR_RUN:-default}", --connect, tcp/router:7447, --mode, client,
              --metrics, 0.0.0.0:9110, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}"]
    depends_on:
      router: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9110"]

  # ------------------------------------------------------------------------------ secure
  # Everyone but the router runs in Zenoh client mode (set in its generated config): all
  # traffic then passes the router, which authenticates it and applies the ACL. Each mounts
  # only its own folder of make-certs.sh's output.
  router-secure:
    <<: *socialstar
    profiles: [secure]
    user: "10010:10001"
    mem_limit: ${SOCIALSTAR_ROUTER_MEMORY:-256m}
    command: [router, --run, "${SOCIALSTAR_RUN:-default}", --listen, tls/0.0.0.0:7447, --metrics, 0.0.0.0:9100,
              --zenoh-config, /etc/socialstar/secure/router.json5]
    volumes:
      - ${SOCIALSTAR_CONFIG_DIR:-../configs}:/etc/socialstar/configs:ro
      - ${SOCIALSTAR_SECURE_DIR:-./secure/generated}/router:/etc/socialstar/secure:ro
    networks:
      default: { aliases: [router] }
    ports:
      - "${SOCIALSTAR_BIND:-127.0.0.1}:${SOCIALSTAR_ROUTER_PORT-7447}:7447"
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9100", "7447"]

  replay-secure:
    <<: *socialstar
    profiles: [secure]
    user: "10011:10001"
    mem_limit: ${SOCIALSTAR_REPLAY_MEMORY:-512m}
    command: [replay, --id, replay, --run, "${SOCIALSTAR_RUN:-default}", --connect, tls/router:7447,
              --metrics, 0.0.0.0:9101, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}",
              --zenoh-config, /etc/socialstar/secure/replay.json5]
    volumes:
      - ${SOCIALSTAR_CONFIG_DIR:-../configs}:/etc/socialstar/configs:ro
      - ${SOCIALSTAR_SECURE_DIR:-./secure/generated}/replay:/etc/socialstar/secure:ro
      - socialstar-data:/data
    networks:
      default: { aliases: [replay] }
    depends_on:
      router-secure: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9101"]

  learner-secure:
    <<: *socialstar
    profiles: [secure]
    user: "10012:10001"
    mem_limit: ${SOCIALSTAR_LEARNER_MEMORY:-512m}
    command: [learner, --id, learner, --run, "${SOCIALSTAR_RUN:-default}", --connect, tls/router:7447,
              --metrics, 0.0.0.0:9102, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}",
              --checkpoint-dir, /data/checkpoints, --zenoh-config, /etc/socialstar/secure/learner.json5]
    volumes:
      - ${SOCIALSTAR_CONFIG_DIR:-../configs}:/etc/socialstar/configs:ro
      - ${SOCIALSTAR_SECURE_DIR:-./secure/generated}/learner:/etc/socialstar/secure:ro
      - socialstar-data:/data
    stop_grace_period: 30s
    networks:
      default: { aliases: [learner] }
    depends_on:
      router-secure: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9102"]

  evaluator-secure:
    <<: *socialstar
    profiles: [secure]
    user: "10013:10001"
    mem_limit: ${SOCIALSTAR_EVALUATOR_MEMORY:-1g}
    command: [evaluator, --id, evaluator, --run, "${SOCIALSTAR_RUN:-default}", --connect, tls/router:7447,
              --metrics, 0.0.0.0:9103, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}",
              --zenoh-config, /etc/socialstar/secure/evaluator.json5]
    volumes:
      - ${SOCIALSTAR_CONFIG_DIR:-../configs}:/etc/socialstar/configs:ro
      - ${SOCIALSTAR_SECURE_DIR:-./secure/generated}/evaluator:/etc/socialstar/secure:ro
      - socialstar-data:/data
    networks:
      default: { aliases: [evaluator] }
    depends_on:
      router-secure: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9103"]

  # The template of the secure workers, never started itself (nobody enables its profile):
  # make-certs.sh's compose.workers.yml extends it into worker-secure-1 … worker-secure-N, each
  # with its identity's --id and config, its own folder mounted at /etc/socialstar/secure and
  # its own uid. (No depends_on here: Compose 1.29 cannot extend a service that has one; each
  # generated service waits for router-secure itself.)
  worker-secure:
    <<: *socialstar
    profiles: [secure-worker-template]
    user: "10100:10001"
    mem_limit: ${SOCIALSTAR_WORKER_MEMORY:-256m}
    entrypoint: [socialstar, worker]
    command: [--run, "${SOCIALSTAR_RUN:-default}", --connect, tls/router:7447,
              --metrics, 0.0.0.0:9110, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}"]
    networks:
      default: { aliases: [worker] }
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9110"]

  # ------------------------------------------------------------------------------ monitoring
  prometheus:
    <<: *hardened
    image: ${PROMETHEUS_IMAGE:-prom/prometheus:v2.53.2}
    restart: unless-stopped
    mem_limit: ${PROMETHEUS_MEMORY:-1g}
    # `prometheus` on the PATH: /bin/prometheus in prom/prometheus, /usr/bin in Debian's package.
    entrypoint: [prometheus]
    command: [--config.file=/etc/prometheus/prometheus.yml, --storage.tsdb.path=/prometheus,
              --storage.tsdb.retention.time=15d, --web.listen-address=:9090]
    volumes:
      - ./prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - prometheus-data:/prometheus
    ports:
      - "${SOCIALSTAR_BIND:-127.0.0.1}:${PROMETHEUS_PORT-9090}:9090"

  grafana:
    <<: *hardened
    image: ${GRAFANA_IMAGE:-grafana/grafana:11.2.2}
    restart: unless-stopped
    mem_limit: ${GRAFANA_MEMORY:-512m}
    # No admin password, no Grafana: this check runs before the image's own /run.sh. (Grafana
    # takes the password when it first creates its database in grafana-data; to change it
    # later use `grafana cli admin reset-admin-password`.)
    entrypoint:
      - /bin/sh
      - -c
      - |
        case "$$GF_SECURITY_ADMIN_PASSWORD" in
          "" | admin)
            echo "grafana: refusing to start without an admin password: set GRAFANA_ADMIN_PASSWORD (not empty, not 'admin') where you run docker compose" >&2
            exit 1 ;;
        esac
        exec /run.sh "$$@"
      - grafana
    environment:
      GF_SECURITY_ADMIN_PASSWORD: ${GRAFANA_ADMIN_PASSWORD:-}
      GF_AUTH_ANONYMOUS_ENABLED: "true"
      GF_AUTH_ANONYMOUS_ORG_ROLE: Viewer
      GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH: /etc/grafana/dashboards/socialstar.json
      # Logs to stdout only (rotated by docker), none to files on the read-only filesystem.
      GF_LOG_MODE: console
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/etc/grafana/dashboards:ro
      - grafana-data:/var/lib/grafana
    ports:
      - "${SOCIALSTAR_BIND:-127.0.0.1}:${GRAFANA_PORT-3000}:3000"
    depends_on: [prometheus]

volumes:
  # Learner checkpoints (/data/checkpoints, resumed from on restart), the replay's durable state
  # and the evaluator's log.
  socialstar-data:
  prometheus-data:
  grafana-data:
