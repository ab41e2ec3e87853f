# Prometheus for docker/compose.yaml: both lit-server replicas' /metrics every 5 s.
global:
  scrape_interval: 5s
scrape_configs:
  - job_name: lit-server
    static_configs:
      - targets: ['server-a:8090', 'server-b:8090']
