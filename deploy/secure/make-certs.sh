#!/usr/bin/env bash
# Makes the material of the `secure` deployment: a throw-away test CA, one TLS certificate per
# identity (mutual TLS), a random password per identity (Zenoh user/password authentication),
# and the Zenoh config file each one loads with --zenoh-config (the router's carries acl.json5),
# each identity's in a folder of its own, which is all its container mounts.
#
#   deploy/secure/make-certs.sh [--out DIR] [--config-dir PATH] [--workers N] [--owner compose|UID[:GID]] [--days N]
#
#   --out DIR          where to write (default deploy/secure/generated; refused if it exists
#                      and is not empty, so nothing is overwritten by accident)
#   --config-dir PATH  the path at which each service sees its own folder DIR/<name>; the
#                      generated configs name their files under it (default: that folder itself,
#                      absolute; docker compose mounts DIR/<name> at /etc/socialstar/secure, so
#                      pass that)
#   --workers N        worker identities worker-1 … worker-N, one per worker replica (default 4,
#                      at most 256); compose runs one service per identity (compose.workers.yml)
#   --owner compose    chown each service's folder to the uid its compose service runs as
#                      (router 10010, replay 10011, learner 10012, evaluator 10013, worker-k
#                      10100+k; group 10001) and make it readable by that uid alone (needs root)
#   --owner UID[:GID]  the same with one owner for every service's folder
#   --days N           certificate lifetime (default 365)
#
# Without --owner every service's key and password is readable by all (0644): a bind-mounted
# file must be readable by the container's user, whatever the host user is. The operator's
# folder (the host's `socialstar query`) always stays the caller's (under sudo, the user's who
# ran sudo), readable by the caller alone. This is test material; in production use your own PKI and a secrets store. The CA's
# private key is deleted once everything is signed, so more worker identities mean making the
# whole material again.
#
# Output (DIR), one folder per identity — router, replay, learner, evaluator, worker-1 …
# worker-N, operator — holding ca.pem, <name>.pem + <name>-key.pem (CN = the name; SANs = the
# name, localhost, 127.0.0.1) and <name>.json5 (its zenoh config; mode client but for the
# router); router/ also holds credentials.txt (the user:password dictionary) and its config
# embeds the ACL. Beside them, compose.workers.yml: one compose service per worker identity
# (worker-secure-1 …, extending the main file's worker-secure, which it names by its absolute
# path: make it again if the repository moves), to pass after deploy/docker-compose.yml:
#
#   docker compose -f deploy/docker-compose.yml -f DIR/compose.workers.yml --profile secure up -d
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
OUT=$HERE/generated
CONFIG_DIR=
OWNER=
WORKERS=4
DAYS=365
die() { echo "make-certs.sh: $*" >&2; exit 2; }
while [ $# -gt 0 ]; do
  case $1 in
    --out|--config-dir|--owner|--workers|--days) [ $# -ge 2 ] || die "$1 needs a value (see --help)" ;;
  esac
  case $1 in
    --out) OUT=$2; shift 2 ;;
    --config-dir) CONFIG_DIR=$2; shift 2 ;;
    --owner) OWNER=$2; shift 2 ;;
    --workers) WORKERS=$2; shift 2 ;;
    --days) DAYS=$2; shift 2 ;;
    -h|--help) sed -n '2,38p' "$0"; exit 0 ;;
    *) die "unknown option $1 (see --help)" ;;
  esac
done
[[ $DAYS =~ ^[1-9][0-9]*$ ]] || die "--days needs a positive number, got $DAYS"
[[ $WORKERS =~ ^[1-9][0-9]*$ ]] && [ "$WORKERS" -le 256 ] || die "--workers needs a number from 1 to 256, got $WORKERS"
case $OWNER in
  '' | compose) ;;
  *) [[ $OWNER =~ ^[0-9]+(:[0-9]+)?$ ]] || die "--owner needs \`compose\` or UID[:GID] (numbers), got $OWNER" ;;
esac
if [ -n "$OWNER" ] && [ "$(id -u)" != 0 ]; then die "--owner needs root (it chowns the output)"; fi
command -v openssl >/dev/null || { echo "make-certs.sh: the openssl command is needed" >&2; exit 1; }
if [ -e "$OUT" ] && [ -n "$(ls -A "$OUT")" ]; then
  echo "make-certs.sh: $OUT is not empty; remove it or pass --out" >&2
  exit 1
fi
case $CONFIG_DIR in
  *'"'* | *'\'* ) die "--config-dir must not contain quotes or backslashes" ;;
esac
case $OUT in
  *'"'* | *'\'* | *$'\n'* ) die "--out must not contain quotes, backslashes or newlines" ;;
esac
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
COMPOSE_FILE=$(cd "$HERE/.." && pwd)/docker-compose.yml

WORKER_NAMES=()
for k in $(seq 1 "$WORKERS"); do WORKER_NAMES+=("worker-$k"); done
SERVICES=(router replay learner evaluator "${WORKER_NAMES[@]}" operator)
# The uid each one runs as under docker compose (deploy/docker-compose.yml's `user:` lines and
# the worker services below); the group is the image's socialstar group.
GROUP=10001
uid_of() {
  case $1 in
    router) echo 10010 ;; replay) echo 10011 ;; learner) echo 10012 ;; evaluator) echo 10013 ;;
    worker-*) echo $((10100 + ${1#worker-})) ;;
  esac
}
# Where service `name` sees its own folder.
dir_of() { if [ -n "$CONFIG_DIR" ]; then echo "$CONFIG_DIR"; else echo "$OUT/$1"; fi; }

umask 077
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# --- the CA: a P-256 key, self-signed, allowed to sign certificates and nothing else
openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$tmp/ca-key.pem" 2>/dev/null
openssl req -x509 -new -key "$tmp/ca-key.pem" -sha256 -days "$DAYS" -subj "/CN=socialstar test CA" \
  -addext "basicConstraints=critical,CA:TRUE,pathlen:0" \
  -addext "keyUsage=critical,keyCertSign,cRLSign" \
  -addext "subjectKeyIdentifier=hash" \
  -out "$tmp/ca.pem"

# --- one certificate per identity. The router's is the TLS server; the others present theirs
# as clients (mutual TLS), and the router's ACL matches their common name.
for name in "${SERVICES[@]}"; do
  mkdir "$OUT/$name"
  cp "$tmp/ca.pem" "$OUT/$name/ca.pem"
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$OUT/$name/$name-key.pem" 2>/dev/null
  openssl req -new -key "$OUT/$name/$name-key.pem" -subj "/CN=$name" -out "$tmp/$name.csr"
  cat >"$tmp/$name.ext" <<EOF
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=DNS:$name,DNS:localhost,IP:127.0.0.1
authorityKeyIdentifier=keyid
subjectKeyIdentifier=hash
EOF
  openssl x509 -req -in "$tmp/$name.csr" -CA "$tmp/ca.pem" -CAkey "$tmp/ca-key.pem" -CAcreateserial \
    -CAserial "$tmp/ca.srl" -sha256 -days "$DAYS" -extfile "$tmp/$name.ext" -out "$OUT/$name/$name.pem" 2>/dev/null
  openssl verify -CAfile "$tmp/ca.pem" "$OUT/$name/$name.pem" >/dev/null
done

# --- passwords (hex: no `:` and nothing JSON5 would need escaped) and the router's dictionary
: >"$OUT/router/credentials.txt"
declare -A PASSWORD
for name in "${SERVICES[@]}"; do
  [ "$name" = router ] && continue
  PASSWORD[$name]=$(openssl rand -hex 24)
  echo "$name:${PASSWORD[$name]}" >>"$OUT/router/credentials.txt"
done

# --- the ACL: acl.json5 with each block between the lines `// @for-each-worker {` and
# `// @for-each-worker }` written once per worker identity, `@worker@` replaced by its name.
acl() {
  local line block=() inside=0 blocks=0 w l trimmed
  while IFS= read -r line || [ -n "$line" ]; do
    trimmed=$(printf '%s' "$line" | tr -d ' \t')
    case $trimmed in
      '//@for-each-worker{')
        [ $inside = 0 ] || { echo "make-certs.sh: acl.json5: a @for-each-worker block inside another" >&2; return 1; }
        inside=1; block=() ;;
      '//@for-each-worker}')
        [ $inside = 1 ] || { echo "make-certs.sh: acl.json5: @for-each-worker } without its {" >&2; return 1; }
        inside=0; blocks=$((blocks + 1))
        for w in "${WORKER_NAMES[@]}"; do
          for l in "${block[@]}"; do printf '%s\n' "${l//@worker@/$w}"; done
        done ;;
      *)
        if [ $inside = 1 ]; then block+=("$line"); else printf '%s\n' "$line"; fi ;;
    esac
  done <"$HERE/acl.json5"
  [ $inside = 0 ] || { echo "make-certs.sh: acl.json5: a @for-each-worker block is not closed" >&2; return 1; }
  # rules, subjects, policies
  [ $blocks = 3 ] || { echo "make-certs.sh: acl.json5: expected 3 @for-each-worker blocks, found $blocks" >&2; return 1; }
}
acl >"$tmp/acl.json5" || exit 1
if grep -v '^[[:space:]]*//' "$tmp/acl.json5" | grep -q '@worker@'; then
  echo "make-certs.sh: acl.json5 names @worker@ outside a @for-each-worker block" >&2
  exit 1
fi

# --- zenoh configs. Everyone but the router runs in client mode: all traffic then goes through
# the router, which is where authentication and the ACL are enforced (a peer would also open
# direct links to other peers, around the ACL).
# enable_mtls on both sides: the router asks for a client certificate, and a client only sends
# its own when it is set.
tls_common() { echo "root_ca_certificate: \"$(dir_of "$1")/ca.pem\", verify_name_on_connect: true, enable_mtls: true"; }
d=$(dir_of router)
{
  echo "// Generated by deploy/secure/make-certs.sh: the secured router."
  echo "{"
  echo "  mode: \"router\","
  echo "  transport: {"
  echo "    link: { tls: { $(tls_common router),"
  echo "      listen_certificate: \"$d/router.pem\", listen_private_key: \"$d/router-key.pem\" } },"
  echo "    auth: { usrpwd: { dictionary_file: \"$d/credentials.txt\" } },"
  echo "  },"
  echo "  access_control: $(cat "$tmp/acl.json5"),"
  echo "}"
} >"$OUT/router/router.json5"
for name in "${SERVICES[@]}"; do
  [ "$name" = router ] && continue
  d=$(dir_of "$name")
  cat >"$OUT/$name/$name.json5" <<EOF
// Generated by deploy/secure/make-certs.sh: the zenoh config of \`$name\`.
{
  mode: "client",
  transport: {
    link: { tls: { $(tls_common "$name"),
      connect_certificate: "$d/$name.pem", connect_private_key: "$d/$name-key.pem" } },
    auth: { usrpwd: { user: "$name", password: "${PASSWORD[$name]}" } },
  },
}
EOF
done

# --- compose: one service per worker identity, the main file's `worker-secure` with its id, its
# config, its own folder and its own uid.
{
  echo "# Generated by deploy/secure/make-certs.sh: one compose service per worker identity, each"
  echo "# mounting only its own folder of SOCIALSTAR_SECURE_DIR (default ./secure/generated, as in"
  echo "# the main file). Pass it after the main file:"
  echo "#   docker compose -f deploy/docker-compose.yml -f $OUT/compose.workers.yml --profile secure up -d"
  echo "services:"
  for w in "${WORKER_NAMES[@]}"; do
    cat <<EOF
  worker-secure-${w#worker-}:
    extends: { file: "$COMPOSE_FILE", service: worker-secure }
    profiles: [secure]
    user: "$(uid_of "$w"):$GROUP"
    entrypoint: [socialstar, worker, --id, $w, --zenoh-config, /etc/socialstar/secure/$w.json5]
    volumes:
      - \${SOCIALSTAR_SECURE_DIR:-./secure/generated}/$w:/etc/socialstar/secure:ro
    depends_on:
      router-secure: { condition: service_healthy }
EOF
  done
} >"$OUT/compose.workers.yml"

# --- ownership and modes
for name in "${SERVICES[@]}"; do
  if [ "$name" = operator ]; then
    # run through sudo: the folder is the user's who ran sudo
    if [ "$(id -u)" = 0 ] && [[ ${SUDO_UID:-} =~ ^[0-9]+$ ]]; then chown -R "$SUDO_UID:${SUDO_GID:-$SUDO_UID}" "$OUT/$name"; fi
    chmod 0700 "$OUT/$name"
    chmod 0600 "$OUT/$name"/*
    chmod 0644 "$OUT/$name/ca.pem" "$OUT/$name/$name.pem"
  elif [ -n "$OWNER" ]; then
    if [ "$OWNER" = compose ]; then owner=$(uid_of "$name"):$GROUP; else owner=$OWNER; fi
    chown -R "$owner" "$OUT/$name"
    chmod 0500 "$OUT/$name"
    chmod 0400 "$OUT/$name"/*
    chmod 0444 "$OUT/$name/ca.pem" "$OUT/$name/$name.pem"
  else
    chmod 0755 "$OUT/$name"
    chmod 0644 "$OUT/$name"/*
  fi
done
chmod 0755 "$OUT"
chmod 0644 "$OUT/compose.workers.yml"
echo "make-certs.sh: wrote ${#SERVICES[@]} identities (router, replay, learner, evaluator, worker-1…worker-$WORKERS, operator) to $OUT, one folder each (configs name $(dir_of '<name>')), and compose.workers.yml"
