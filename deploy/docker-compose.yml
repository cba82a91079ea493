# The socialstar cluster in docker compose: router, replay, learner, evaluator and scalable
# workers (one image, one subcommand each), Prometheus and Grafana. Works with `docker compose`
# (v2) and Debian's `docker-compose` 1.29. From the repository root:
#
#   docker compose -f deploy/docker-compose.yml up -d --build --scale worker=4
#   docker compose -f deploy/docker-compose.yml up -d --scale worker=8      # more workers
#   docker compose -f deploy/docker-compose.yml down                         # (-v: drop data too)
#
# Profiles: `plain` (the default, set in deploy/.env) and `secure` — mutual TLS, user/password
# authentication and the ACL of deploy/secure/ (run deploy/secure/make-certs.sh --config-dir
# /etc/socialstar/secure first); the secure services answer to the same names (network
# aliases), so Prometheus and the workers' `tls/router:7447` find them:
#
#   docker compose -f deploy/docker-compose.yml --profile secure up -d --build --scale worker-secure=4
#
# Ports are published on ${SOCIALSTAR_BIND:-127.0.0.1} only: the router 7447 (Zenoh: remote
# `socialstar query`), Prometheus 9090, Grafana 3000. Inside the network every service serves
# /metrics on a fixed port: router 9100, replay 9101, learner 9102, evaluator 9103, every worker
# replica 9110 (Prometheus finds the replicas by DNS).
#
# Environment (all optional): SOCIALSTAR_IMAGE, SOCIALSTAR_RUN (key prefix, default `default`),
# SOCIALSTAR_CONFIG (the run configuration inside the containers; default the image's
# /opt/socialstar/deploy.toml = configs/default.toml + deploy/cluster.toml), SOCIALSTAR_CONFIG_DIR
# (mounted at /etc/socialstar/configs, default ../configs), SOCIALSTAR_SECURE_DIR (default
# ./secure/generated), SOCIALSTAR_BIND, SOCIALSTAR_ROUTER_PORT, PROMETHEUS_PORT, GRAFANA_PORT
# (an empty port = one the OS picks), SOCIALSTAR_HEALTH_INTERVAL (default 5s), PROMETHEUS_IMAGE,
# GRAFANA_IMAGE, GRAFANA_ADMIN_PASSWORD.

x-socialstar: &socialstar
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
    command: [router, --run, "${SOCIALSTAR_RUN:-default}", --listen, tcp/0.0.0.0:7447, --metrics, 0.0.0.0:9100]
    ports:
      - "${SOCIALSTAR_BIND:-127.0.0.1}:${SOCIALSTAR_ROUTER_PORT-7447}:7447"
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9100", "7447"]

  replay:
    <<: *socialstar
    profiles: [plain]
    command: [replay, --id, replay, --run, "${SOCIALSTAR_RUN:-default}", --connect, tcp/router:7447,
              --metrics, 0.0.0.0:9101, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}"]
    depends_on:
      router: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9101"]

  learner:
    <<: *socialstar
    profiles: [plain]
    command: [learner, --id, learner, --run, "${SOCIALSTAR_RUN:-default}", --connect, tcp/router:7447,
              --metrics, 0.0.0.0:9102, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}",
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
    command: [evaluator, --id, evaluator, --run, "${SOCIALSTAR_RUN:-default}", --connect, tcp/router:7447,
              --metrics, 0.0.0.0:9103, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}"]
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
    command: [worker, --run, "${SOCIALSTAR_RUN:-default}", --connect, tcp/router:7447,
              --metrics, 0.0.0.0:9110, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}"]
    depends_on:
      router: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9110"]

  # ------------------------------------------------------------------------------ secure
  # Everyone but the router runs in Zenoh client mode (set in its generated config): all
  # traffic then passes the router, which authenticates it and applies the ACL.
  router-secure:
    <<: *socialstar
    profiles: [secure]
    command: [router, --run, "${SOCIALSTAR_RUN:-default}", --listen, tls/0.0.0.0:7447, --metrics, 0.0.0.0:9100,
              --zenoh-config, /etc/socialstar/secure/router.json5]
    volumes: &secure-volumes
      - ${SOCIALSTAR_CONFIG_DIR:-../configs}:/etc/socialstar/configs:ro
      - ${SOCIALSTAR_SECURE_DIR:-./secure/generated}:/etc/socialstar/secure:ro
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
    command: [replay, --id, replay, --run, "${SOCIALSTAR_RUN:-default}", --connect, tls/router:7447,
              --metrics, 0.0.0.0:9101, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}",
              --zenoh-config, /etc/socialstar/secure/replay.json5]
    volumes: *secure-volumes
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
    command: [learner, --id, learner, --run, "${SOCIALSTAR_RUN:-default}", --connect, tls/router:7447,
              --metrics, 0.0.0.0:9102, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}",
              --checkpoint-dir, /data/checkpoints, --zenoh-config, /etc/socialstar/secure/learner.json5]
    volumes:
      - ${SOCIALSTAR_CONFIG_DIR:-../configs}:/etc/socialstar/configs:ro
      - ${SOCIALSTAR_SECURE_DIR:-./secure/generated}:/etc/socialstar/secure:ro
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
    command: [evaluator, --id, evaluator, --run, "${SOCIALSTAR_RUN:-default}", --connect, tls/router:7447,
              --metrics, 0.0.0.0:9103, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}",
              --zenoh-config, /etc/socialstar/secure/evaluator.json5]
    volumes:
      - ${SOCIALSTAR_CONFIG_DIR:-../configs}:/etc/socialstar/configs:ro
      - ${SOCIALSTAR_SECURE_DIR:-./secure/generated}:/etc/socialstar/secure:ro
      - socialstar-data:/data
    networks:
      default: { aliases: [evaluator] }
    depends_on:
      router-secure: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9103"]

  worker-secure:
    <<: *socialstar
    profiles: [secure]
    command: [worker, --run, "${SOCIALSTAR_RUN:-default}", --connect, tls/router:7447,
              --metrics, 0.0.0.0:9110, --config, "${SOCIALSTAR_CONFIG:-/opt/socialstar/deploy.toml}",
              --zenoh-config, /etc/socialstar/secure/worker.json5]
    volumes: *secure-volumes
    networks:
      default: { aliases: [worker] }
    depends_on:
      router-secure: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: [CMD, socialstar-healthcheck, "9110"]

  # ------------------------------------------------------------------------------ monitoring
  prometheus:
    image: ${PROMETHEUS_IMAGE:-prom/prometheus:v2.53.2}
    restart: unless-stopped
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
    image: ${GRAFANA_IMAGE:-grafana/grafana:11.2.2}
    restart: unless-stopped
    environment:
      GF_SECURITY_ADMIN_PASSWORD: ${GRAFANA_ADMIN_PASSWORD:-admin}
      GF_AUTH_ANONYMOUS_ENABLED: "true"
      GF_AUTH_ANONYMOUS_ORG_ROLE: Viewer
      GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH: /etc/grafana/dashboards/socialstar.json
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/etc/grafana/dashboards:ro
      - grafana-data:/var/lib/grafana
    ports:
      - "${SOCIALSTAR_BIND:-127.0.0.1}:${GRAFANA_PORT-3000}:3000"
    depends_on: [prometheus]

volumes:
  # Learner checkpoints (/data/checkpoints, resumed from on restart) and the evaluator's log.
  socialstar-data:
  prometheus-data:
  grafana-data:
