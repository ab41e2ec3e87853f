# Two lit-server replicas and a Fast DDS discovery server, for networks without multicast; Prometheus scrapes
# both replicas' /metrics (docker/prometheus.yml) and Grafana shows docker/grafana/lit-serve.json
# (http://localhost:3000, profile `monitoring`: docker compose -f docker/compose.yaml --profile monitoring up -d).
#   docker compose -f docker/compose.yaml up -d                 (from the repository root)
#   docker compose -f docker/compose.yaml run --rm tools lit-load --fastdds-profiles configs/qos/fastdds_discovery.xml
# Checkpoints: put <name>.safetensors in ./models/repo (mounted read-only; replace files atomically, the
# servers watch it and hot-swap). Every participant is a discovery-server client (fastdds_discovery.xml),
# so this setup is Fast DDS only: Cyclone has no discovery-server client.
services:
  discovery:
    image: lit-server
    build: {context: .., dockerfile: docker/Dockerfile.server}
    entrypoint: ["fastdds", "discovery", "-i", "0", "-l", "0.0.0.0", "-p", "11811"]
  server-a:
    image: lit-server
    depends_on: [discovery]
    command: ["--config", "configs/server.yaml", "--fastdds-profiles", "configs/qos/fastdds_discovery.xml",
              "--server-id", "replica-a", "--http-address", "0.0.0.0"]
    volumes: ["../models/repo:/etc/lit/models/repo:ro"]
    stop_grace_period: 30s
  server-b:
    image: lit-server
    depends_on: [discovery]
    command: ["--config", "configs/server.yaml", "--fastdds-profiles", "configs/qos/fastdds_discovery.xml",
              "--server-id", "replica-b", "--http-address", "0.0.0.0"]
    volumes: ["../models/repo:/etc/lit/models/repo:ro"]
    stop_grace_period: 30s
  prometheus:
    image: prom/prometheus
    profiles: [monitoring]
    depends_on: [server-a, server-b]
    volumes: ["./prometheus.yml:/etc/prometheus/prometheus.yml:ro"]
    ports: ["9090:9090"]
  grafana:
    image: grafana/grafana
    profiles: [monitoring]
    depends_on: [prometheus]
    volumes: ["./grafana/provisioning:/etc/grafana/provisioning:ro", "./grafana/lit-serve.json:/var/lib/grafana/dashboards/lit-serve.json:ro"]
    ports: ["3000:3000"]
  tools:
    image: lit-tools
    build: {context: .., dockerfile: docker/Dockerfile.tools}
    depends_on: [server-a, server-b]
    profiles: [tools]
