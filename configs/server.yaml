# lit-server configuration (docs/serving.md). Command-line flags override these keys.
server_id: ""                 # empty: host name and process id; give each replica its own
dds:
  vendor: fastdds             # fastdds or cyclone; clients may use either
  domain: 0
  # loopback-only profiles for one host; configs/qos/fastdds.xml and cyclone.xml for a real network
  fastdds_profiles: configs/qos/fastdds_loopback.xml
  cyclone_config: configs/qos/cyclone_loopback.xml
  security_enclave: ""        # empty: no DDS Security; e.g. keystore/enclaves/lit-server (configs/server_secure.yaml)
models:
  repository: models/repo     # serves every <name>.safetensors in it
  default: ""                 # empty: the first model by name
  watch: true                 # reload a checkpoint whose file changes (replace files atomically: write, then mv)
  watch_interval_ms: 1000
  storage: copy               # copy: read each checkpoint into private memory, safe against files overwritten in
                              # place; map: memory-map (page cache shared by replicas; then only ever mv files in)
  checkpoints: {}             # more models outside the repository, name: path
  precision: auto             # the engine's products for every model: fp32, bf16 operands with fp32 accumulation
                              # (oneDNN, AVX512_BF16; docs/performance.md; a CPU or build without it refuses bf16),
                              # or auto: bf16 where the CPU runs it, else fp32 (the shipped policy keeps its
                              # success in bf16: docs/results.md, "The present default in bf16")
  precisions: {}              # per model name, overriding precision, e.g. {small: bf16}
batching:                     # Triton's dynamic batcher semantics
  max_batch_size: 16
  max_queue_delay_us: 100     # a lone request waits this long for company; under load batches form anyway
  max_queue_size: 256         # BUSY beyond this many waiting for a batch (and as many waiting to be prepared)
  instances: 1                # batch worker threads, each running its batch on engine_threads
  engine_threads: 1           # OpenMP threads per batch. One: the shipped policy's batches below 16 are faster on
                              # one thread (16 within 6%), and beside robots on the same host `auto` (the cores others
                              # leave free, re-measured every second) halved its capacity (docs/performance.md,
                              # "Precision and pinning"). Raise it for bigger models or batches on a host of its own.
preparing:                    # decoding, resizing, tokenising, before a request joins the batch queue
  threads: 2                  # the clients are served round-robin, one request of a client at a time, so one
                              # client's slow-to-decode flood holds one thread and the others get the rest
  max_per_client: 32          # requests of one client waiting to be prepared; BUSY beyond
limits:                       # checked on arrival, before any decoding: INVALID_ARGUMENT naming the bound
  max_name_bytes: 128           # client_id, server_id, model and camera names, checked before anything is kept
  max_instruction_bytes: 1024
  max_image_bytes: 4194304      # per camera, encoded or raw
  max_image_side: 1024          # width and height of a raw RGB8 image
  max_images: 8
duplicates:                   # a resent (client_id, request_id) is never computed twice (docs/serving.md)
  window_ms: 10000            # answered from the first reply this long after it; 0: off (every copy computed)
  capacity: 4096              # requests remembered at most; the oldest answered are forgotten first
http:                         # /healthz, /readyz, /metrics (Prometheus), /v1/models (docs/serving.md)
  address: 127.0.0.1          # 0.0.0.0 to be scraped from other hosts
  port: 8090                  # 0: off; each server on a host needs its own
status_period_ms: 1000
websocket:                    # openpi clients: openpi_client.WebsocketClientPolicy unchanged (docs/serving.md)
  address: 127.0.0.1          # 0.0.0.0 for robots on other hosts
  port: 0                     # 0: off; openpi's servers use 8000. ws://host:port/ = default model, /<name> another
  api_key: ""                 # "Authorization: Api-Key <key>" required when set; $LIT_API_KEY overrides
  max_frame_bytes: 16777216   # a bigger frame closes its connection (1009)
  max_in_flight: 4            # per connection; past it the server stops reading that connection
  idle_timeout_s: 120
  io_threads: 1
  keys:                       # openpi observation keys -> the model's inputs (openpi's LIBERO example)
    images: {observation/image: agentview, observation/wrist_image: wrist}
    state: observation/state
    instruction: prompt
  model_keys: {}              # model name: its own keys, same layout as keys
