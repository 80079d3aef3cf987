#!/usr/bin/env bash
# A run's own certificate authority and one certificate per name, for the TLS recipes of
# docs/security.md (OpenSSL 3 command line; ECDSA P-256, valid 30 days).
#
#   bash docs/zenoh/make_certs.sh DIR NAME[=SAN,SAN...] ...
#
# writes DIR/ca.pem (give it to every host), DIR/ca.key (keep it off the hosts), and for
# every NAME DIR/NAME.pem and DIR/NAME.key (0600), usable to listen (server) and to
# connect (client), common name NAME, subject alternative names the SANs given
# (IP:10.0.0.1, DNS:router.lab; default IP:127.0.0.1,DNS:localhost).
set -euo pipefail
dir=${1:?usage: make_certs.sh DIR NAME[=SAN,...] ...}
shift
[ $# -ge 1 ] || { echo "make_certs.sh: name at least one certificate" >&2; exit 2; }
mkdir -p "$dir"
umask 077
if [ ! -f "$dir/ca.pem" ]; then
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 30 \
    -subj "/CN=swarm-async run CA" -keyout "$dir/ca.key" -out "$dir/ca.pem" 2>/dev/null
  chmod 644 "$dir/ca.pem"
fi
for spec in "$@"; do
  name=${spec%%=*}
  sans=IP:127.0.0.1,DNS:localhost
  [ "$spec" != "$name" ] && sans=${spec#*=}
  printf 'basicConstraints=CA:FALSE\nkeyUsage=digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=%s\n' \
    "$sans" > "$dir/$name.ext"
  openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -subj "/CN=$name" \
    -keyout "$dir/$name.key" -out "$dir/$name.csr" 2>/dev/null
  openssl x509 -req -in "$dir/$name.csr" -CA "$dir/ca.pem" -CAkey "$dir/ca.key" \
    -CAcreateserial -days 30 -extfile "$dir/$name.ext" -out "$dir/$name.pem" 2>/dev/null
  chmod 644 "$dir/$name.pem"
  rm -f "$dir/$name.csr" "$dir/$name.ext"
done
