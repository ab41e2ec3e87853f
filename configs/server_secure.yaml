# lit-server in secure mode (DDS Security; docs/serving.md, "Secure mode"); keys left out keep their
# defaults (configs/server.yaml lists them all). Make the keystore first:
#   scripts/make_keystore.sh keystore
# Every client then needs an enclave of its own: lit-client --security-enclave keystore/enclaves/lit-client ...
dds:
  vendor: fastdds
  domain: 0
  fastdds_profiles: configs/qos/fastdds_loopback.xml
  cyclone_config: configs/qos/cyclone_loopback.xml
  security_enclave: keystore/enclaves/lit-server
models:
  repository: models/repo
  watch: true
