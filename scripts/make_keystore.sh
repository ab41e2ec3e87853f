#!/usr/bin/env bash
# Makes a DDS Security keystore for lit-serve's secure mode with openssl only (docs/serving.md, "Secure mode"):
#
#   scripts/make_keystore.sh <keystore-dir> [identity[:grant]...]     # default: lit-server lit-client lit-admin
#
# Layout as ROS 2's sros2 keystore: private/ holds the CA keys, public/ the CA certificates, and each
# enclaves/<identity>/ everything one participant needs (what --security-enclave points at):
#   identity_ca.cert.pem cert.pem key.pem permissions_ca.cert.pem governance.p7s permissions.p7s
# Each identity gets the rights of configs/security/grants/<grant>.xml (grant defaults to the identity's
# name, e.g. replica-b:lit-server) on domains 0-230 (Cyclone's limit). A second keystore has its own CAs: its identities are strangers to the first.
# Re-running adds identities and keeps the CAs; test keys only, they are not encrypted.
set -euo pipefail

[ $# -ge 1 ] || { sed -n 2,11p "$0"; exit 2; }
ks=$1
shift
ids=("$@")
[ ${#ids[@]} -gt 0 ] || ids=(lit-server lit-client lit-admin)
cfg=$(cd "$(dirname "$0")/../configs/security" && pwd)
days=3650

mkdir -p "$ks/private" "$ks/public" "$ks/enclaves"
chmod 700 "$ks/private"

# an ECDSA P-256 key (both vendors' PKI-DH accept it)
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2> /dev/null; }

# a self-signed CA: identity CA signs participant certificates, permissions CA signs the XML documents
for ca in identity permissions; do
  if [ ! -f "$ks/public/${ca}_ca.cert.pem" ]; then
    key "$ks/private/${ca}_ca.key.pem"
    openssl req -x509 -new -sha256 -days $days -key "$ks/private/${ca}_ca.key.pem" \
      -subj "/O=lit-serve/CN=lit-serve ${ca} CA" -addext basicConstraints=critical,CA:true \
      -out "$ks/public/${ca}_ca.cert.pem"
  fi
done

# S/MIME with the document in clear text, as the DDS Security spec asks of governance and permissions
sign() {
  openssl smime -sign -text -in "$1" -out "$2" \
    -signer "$ks/public/permissions_ca.cert.pem" -inkey "$ks/private/permissions_ca.key.pem"
}
cp "$cfg/governance.xml" "$ks/enclaves/governance.xml"
sign "$ks/enclaves/governance.xml" "$ks/enclaves/governance.p7s"

for spec in "${ids[@]}"; do
  id=${spec%%:*}
  grant=${spec#*:}
  [ -f "$cfg/grants/$grant.xml" ] || { echo "make_keystore: no grant $cfg/grants/$grant.xml" >&2; exit 1; }
  dir=$ks/enclaves/$id
  mkdir -p "$dir"
  subject="CN=$id,O=lit-serve"
  key "$dir/key.pem"
  openssl req -new -sha256 -key "$dir/key.pem" -subj "/O=lit-serve/CN=$id" |
    openssl x509 -req -sha256 -days $days -CA "$ks/public/identity_ca.cert.pem" \
      -CAkey "$ks/private/identity_ca.key.pem" -set_serial "0x$(openssl rand -hex 8)" -out "$dir/cert.pem" 2> /dev/null
  {
    echo '<?xml version="1.0" encoding="UTF-8"?>'
    echo '<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"'
    echo '     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">'
    echo '  <permissions>'
    echo "    <grant name=\"$id\">"
    echo "      <subject_name>$subject</subject_name>"
    echo '      <validity><not_before>2020-01-01T00:00:00</not_before><not_after>2100-01-01T00:00:00</not_after></validity>'
    echo '      <allow_rule>'
    echo '        <domains><id_range><min>0</min><max>230</max></id_range></domains>'
    grep -v '^<!--' "$cfg/grants/$grant.xml" | sed 's/^/        /'
    echo '      </allow_rule>'
    echo '      <default>DENY</default>'
    echo '    </grant>'
    echo '  </permissions>'
    echo '</dds>'
  } > "$dir/permissions.xml"
  sign "$dir/permissions.xml" "$dir/permissions.p7s"
  cp "$ks/public/identity_ca.cert.pem" "$ks/public/permissions_ca.cert.pem" "$ks/enclaves/governance.p7s" "$dir/"
  echo "make_keystore: $dir ($subject, grant $grant)"
done
