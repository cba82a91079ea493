# Prometheus for the docker compose deployment (deploy/docker-compose.yml): every service's
# /metrics (names in docs/prometheus.md). The singletons are fixed targets; the workers scale, so each
# replica is found by DNS service discovery on the compose network (Docker's DNS answers the
# service name `worker` with one A record per replica, all serving /metrics on port 9110).
global:
  scrape_interval: 5s
  scrape_timeout: 4s
  evaluation_interval: 15s

scrape_configs:
  - job_name: router
    static_configs:
      - targets: ["router:9100"]
  - job_name: replay
    static_configs:
      - targets: ["replay:9101"]
  - job_name: learner
    static_configs:
      - targets: ["learner:9102"]
  - job_name: evaluator
    static_configs:
      - targets: ["evaluator:9103"]
  - job_name: worker
    dns_sd_configs:
      - names: ["worker"]
        type: A
        port: 9110
        refresh_interval: 5s
