#!/usr/bin/env bash
# A private CA and one certificate per process of a run, for mutual TLS:
#   make_certs.sh DIR N_AGENTS [ROUTER_HOST [HOST_NAMES]]
# writes DIR/ca.pem, DIR/router.{pem,key} (SAN: ROUTER_HOST, localhost, 127.0.0.1),
# DIR/coordinator.{pem,key} (CN=coordinator), DIR/agent-<i>.{pem,key} (CN=agent-<i>) and,
# for each name of the comma-separated HOST_NAMES (the `zenform host --name`s), DIR/host-<name>.{pem,key}
# (CN=host-<name>: the daemon and the agents it starts). N_AGENTS may be 0 for a run on daemons only.
# The common names are what the router's access control matches (runtime/transport/security.py).
set -euo pipefail
dir=$1; n=$2; host=${3:-localhost}; hosts=${4:-}
mkdir -p "$dir"; cd "$dir"
umask 077
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -keyout ca.key -out ca.pem \
  -days 30 -subj "/CN=zenform-run-ca" 2>/dev/null
san="subjectAltName=DNS:localhost,IP:127.0.0.1"
if [[ $host =~ ^[0-9.]+$ ]]; then san="$san,IP:$host"; else san="$san,DNS:$host"; fi
issue() {  # name common-name
  openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -keyout "$1.key" -out "$1.csr" \
    -subj "/CN=$2" 2>/dev/null
  printf '%s\nextendedKeyUsage=serverAuth,clientAuth\n' "$san" > "$1.ext"
  openssl x509 -req -in "$1.csr" -CA ca.pem -CAkey ca.key -CAcreateserial -out "$1.pem" -days 30 \
    -extfile "$1.ext" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
}
issue router "$host"
issue coordinator coordinator
for ((i = 0; i < n; i++)); do issue "agent-$i" "agent-$i"; done
IFS=, read -ra names <<< "$hosts"
for name in "${names[@]}"; do
  [[ $name =~ ^[A-Za-z0-9][A-Za-z0-9_.-]{0,31}$ ]] || { echo "make_certs.sh: bad host name '$name'" >&2; exit 2; }
  issue "host-$name" "host-$name"
done
echo "certificates for a router, a coordinator, $n agents and ${#names[@]} hosts in $dir"
