#!/usr/bin/env sh
# Make the deployment's own CA and the shore router's certificate, for
# config/zenoh/secure/shore-router.json5:
#   config/zenoh/secure/make-certs.sh [SHORE_HOST_OR_IP] [OUT_DIR]
# The router's certificate names SHORE_HOST_OR_IP (default 127.0.0.1) as DNS name and IP
# address, so clients that connect by either can check it. Keep ca-key.pem off the boats.
set -eu
host="${1:-127.0.0.1}"
out="${2:-$(dirname "$0")/certs}"
mkdir -p "$out"
cd "$out"
openssl req -x509 -newkey rsa:2048 -nodes -days 3650 -subj "/CN=robotx-fleet-ca" \
  -keyout ca-key.pem -out ca.pem 2>/dev/null
openssl req -newkey rsa:2048 -nodes -subj "/CN=shore" \
  -keyout shore-key.pem -out shore.csr 2>/dev/null
case "$host" in
  *[!0-9.]*) san="DNS:$host" ;;
  *) san="IP:$host,DNS:localhost" ;;
esac
printf 'subjectAltName=%s\nbasicConstraints=CA:FALSE\nkeyUsage=digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth\n' "$san" > shore.ext
openssl x509 -req -in shore.csr -CA ca.pem -CAkey ca-key.pem -CAcreateserial -days 825 \
  -extfile shore.ext -out shore.pem 2>/dev/null
rm -f shore.csr shore.ext ca.srl
echo "CA $out/ca.pem, router certificate $out/shore.pem for $host"
