# Two lit-server replicas and a Fast DDS discovery server, for networks without multicast.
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
              "--server-id", "replica-a"]
    volumes: ["../models/repo:/etc/lit/models/repo:ro"]
    stop_grace_period: 30s
  server-b:
    image: lit-server
    depends_on: [discovery]
    command: ["--config", "configs/server.yaml", "--fastdds-profiles", "configs/qos/fastdds_discovery.xml",
              "--server-id", "replica-b"]
    volumes: ["../models/repo:/etc/lit/models/repo:ro"]
    stop_grace_period: 30s
  tools:
    image: lit-tools
    build: {context: .., dockerfile: docker/Dockerfile.tools}
    depends_on: [server-a, server-b]
    profiles: [tools]
