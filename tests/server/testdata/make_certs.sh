#!/bin/sh
# Regenerates the TLS test fixtures of tests/server/auth_test.cc with the
# openssl CLI. Test-only keys: never use them anywhere else.
#
#   ca.pem / ca.key              the test CA (signs the server and client)
#   server.pem / server.key      server certificate, SAN localhost, 127.0.0.1
#   client.pem / client.key      client certificate for mTLS (CN transeg-test-client)
#   other_ca.pem / other_ca.key  an unrelated CA: clients trusting it must fail
#   other_client.pem / .key      a client certificate signed by other_ca
#   tokens.json                  the sample tokens file (SHA-256 of the tokens
#                                below; auth_test.cc uses the same tokens)
#
# Validity is 100 years so that the committed files do not expire under CI.
set -eu
cd "$(dirname "$0")"
days=36500

make_ca() {  # name, subject
  openssl req -x509 -newkey rsa:2048 -nodes -sha256 -days "$days" \
    -subj "$2" -keyout "$1.key" -out "$1.pem" \
    -addext "basicConstraints=critical,CA:TRUE" \
    -addext "keyUsage=critical,keyCertSign,cRLSign" 2>/dev/null
}

make_leaf() {  # name, subject, ca, extensions
  openssl req -newkey rsa:2048 -nodes -sha256 -subj "$2" \
    -keyout "$1.key" -out "$1.csr" 2>/dev/null
  printf '%s\n' "$4" > "$1.ext"
  openssl x509 -req -sha256 -days "$days" -in "$1.csr" -CA "$3.pem" \
    -CAkey "$3.key" -CAcreateserial -out "$1.pem" -extfile "$1.ext" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
}

make_ca ca "/CN=transeg test CA"
make_ca other_ca "/CN=unrelated test CA"
make_leaf server "/CN=localhost" ca \
  "subjectAltName=DNS:localhost,IP:127.0.0.1
extendedKeyUsage=serverAuth"
make_leaf client "/CN=transeg-test-client" ca "extendedKeyUsage=clientAuth"
make_leaf other_client "/CN=transeg-other-client" other_ca \
  "extendedKeyUsage=clientAuth"
rm -f ca.srl other_ca.srl

sha() { printf '%s' "$1" | openssl dgst -sha256 -r | cut -d' ' -f1; }
cat > tokens.json <<JSON
{
  "tokens": [
    {"name": "robot-7", "sha256": "$(sha robot-token-7)", "roles": ["robot"]},
    {"name": "annotator-ann", "sha256": "$(sha annotator-token-ann)", "roles": ["annotator"]},
    {"name": "ci-nightly", "sha256": "$(sha ci-token-nightly)", "roles": ["ci"]},
    {"name": "admin-ops", "sha256": "$(sha admin-token-ops)", "roles": ["admin"]},
    {"name": "robot-annotator", "sha256": "$(sha robot-annotator-token)", "roles": ["robot", "annotator"]}
  ]
}
JSON
