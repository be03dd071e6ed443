#!/bin/sh
# make-certs.sh: a test certificate authority, the certificates of a vigna fleet, and the zenoh
# configs of the secure profile (mutual TLS + access control), all written into OUT_DIR.
#
#   make-certs.sh [--fleet NAME] [--endpoint tls/HOST:PORT] OUT_DIR [AGENT_ID...]
#
# Writes, in OUT_DIR:
#   ca.pem, ca.key                      the test CA (kept if it exists: rerun to add agents)
#   coordinator.pem/.key                CN vigna-coordinator, SAN localhost, 127.0.0.1
#   observer.pem/.key                   CN vigna-observer (read-only operator)
#   agent-ID.pem/.key                   CN vigna-agent-ID, one per AGENT_ID
#   coordinator.json5                   router, listens on ENDPOINT over TLS only, requires a
#                                       client certificate, access control deny by default
#   agent-ID.json5, observer.json5      clients of ENDPOINT with their certificate
# Paths inside the configs are absolute: zenoh opens certificate files relative to the process's
# working directory, not to the config file.
#
# Needs only openssl (1.1.1 or 3.x). A test CA is for tests and field trials; see README.md for
# a real deployment.
set -eu

die() {
    echo "make-certs.sh: $*" >&2
    exit 1
}

fleet=demo
endpoint=tls/127.0.0.1:7447
while [ $# -gt 0 ]; do
    case "$1" in
    --fleet)
        [ $# -ge 2 ] || die "--fleet needs a name"
        fleet=$2
        shift 2
        ;;
    --endpoint)
        [ $# -ge 2 ] || die "--endpoint needs tls/HOST:PORT"
        endpoint=$2
        shift 2
        ;;
    -h | --help)
        sed -n '2,18p' "$0"
        exit 0
        ;;
    --*) die "unknown option $1 (see --help)" ;;
    *) break ;;
    esac
done
[ $# -ge 1 ] || die "usage: make-certs.sh [--fleet NAME] [--endpoint tls/HOST:PORT] OUT_DIR [AGENT_ID...]"
out=$1
shift

command -v openssl >/dev/null 2>&1 ||
    die "openssl not found on PATH: install it (Debian/Ubuntu: apt-get install openssl)"

# The ids become key expressions and certificate names: the same rule as vigna's ids.
valid_id() {
    case "$1" in
    "" | *[!a-z0-9-]*) return 1 ;;
    *) return 0 ;;
    esac
}
valid_id "$fleet" || die "fleet name '$fleet': expected lowercase letters, digits and '-'"
for id in "$@"; do
    valid_id "$id" || die "agent id '$id': expected lowercase letters, digits and '-'"
done
case "$endpoint" in
tls/*:*) ;;
*) die "endpoint '$endpoint': expected tls/HOST:PORT" ;;
esac

mkdir -p "$out" || die "cannot create $out"
out=$(cd "$out" && pwd) || die "cannot enter $out"
umask 077
tmp=$(mktemp -d) || die "cannot make a temporary directory"
trap 'rm -rf "$tmp"' EXIT

ossl() {
    openssl "$@" >"$tmp/openssl.log" 2>&1 || {
        cat "$tmp/openssl.log" >&2
        die "openssl $1 failed (above)"
    }
}

newkey() { # FILE: an EC P-256 key in PKCS#8 PEM
    ossl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1"
}

if [ ! -s "$out/ca.pem" ] || [ ! -s "$out/ca.key" ]; then
    newkey "$out/ca.key"
    cat >"$tmp/ca.cnf" <<EOF
[req]
distinguished_name = dn
prompt = no
[dn]
CN = vigna test CA
[v3]
basicConstraints = critical, CA:TRUE, pathlen:0
keyUsage = critical, keyCertSign, cRLSign
subjectKeyIdentifier = hash
EOF
    ossl req -x509 -new -key "$out/ca.key" -config "$tmp/ca.cnf" -extensions v3 \
        -days 3650 -sha256 -out "$out/ca.pem"
fi

# leaf NAME CN EKU [SAN]: NAME.key and NAME.pem signed by the CA
leaf() {
    name=$1 cn=$2 eku=$3 san=${4:-}
    newkey "$out/$name.key"
    {
        printf '[req]\ndistinguished_name = dn\nprompt = no\n[dn]\nCN = %s\n' "$cn"
        printf '[v3]\nbasicConstraints = critical, CA:FALSE\n'
        printf 'keyUsage = critical, digitalSignature\nextendedKeyUsage = %s\n' "$eku"
        printf 'subjectKeyIdentifier = hash\nauthorityKeyIdentifier = keyid\n'
        [ -z "$san" ] || printf 'subjectAltName = %s\n' "$san"
    } >"$tmp/$name.cnf"
    ossl req -new -key "$out/$name.key" -config "$tmp/$name.cnf" -out "$tmp/$name.csr"
    ossl x509 -req -in "$tmp/$name.csr" -CA "$out/ca.pem" -CAkey "$out/ca.key" \
        -set_serial "0x$(openssl rand -hex 16)" -days 825 -sha256 \
        -extfile "$tmp/$name.cnf" -extensions v3 -out "$out/$name.pem"
}

# The coordinator is a TLS server to agents and may be a TLS client of a stand-alone router.
leaf coordinator vigna-coordinator "serverAuth, clientAuth" "DNS:localhost, IP:127.0.0.1"
leaf observer vigna-observer clientAuth
for id in "$@"; do
    leaf "agent-$id" "vigna-agent-$id" clientAuth
done
chmod 644 "$out"/*.pem

# ---- zenoh configs --------------------------------------------------------------------------
F="vigna/$fleet"
all_kinds='"put", "delete", "declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"'

# tls_block KEY_NAME MTLS: the transport/link/tls section of a config
tls_block() {
    cat <<EOF
  transport: {
    link: {
      tx: { lease: 2000, keep_alive: 4 },
      tls: {
        root_ca_certificate: "$out/ca.pem",
        listen_private_key: "$out/$1.key",
        listen_certificate: "$out/$1.pem",
        connect_private_key: "$out/$1.key",
        connect_certificate: "$out/$1.pem",
        enable_mtls: true,
        verify_name_on_connect: true,
        close_link_on_expiration: true,
      },
    },
  },
EOF
}

# rule ID FLOW PERMISSION "KINDS" "KEYS"
rule() {
    printf '      { id: "%s", flows: ["%s"], permission: "allow", messages: [%s], key_exprs: [%s] },\n' \
        "$1" "$2" "$3" "$4"
}

{
    cat <<EOF
// zenoh config of the vigna coordinator, secure profile: a router reachable over mutual TLS only,
// with access control deny by default. Written by deploy/secure/make-certs.sh for fleet
// "$fleet" and agents: $*.
// The coordinator's own session is inside this router and is not filtered; the
// "coordinator" rules below apply to a coordinator that connects as a client of a
// stand-alone router carrying this same access list.
{
  mode: "router",
  listen: { endpoints: ["$endpoint"] },
  connect: { endpoints: [] },
  scouting: { multicast: { enabled: false }, gossip: { enabled: false } },
  timestamping: { enabled: { router: false, peer: false, client: false } },
EOF
    tls_block coordinator
    cat <<EOF
  access_control: {
    enabled: true,
    default_permission: "deny",
    rules: [
EOF
    # coordinator (as a client of a stand-alone router): writes map, mission, status, task and
    # ack keys, declares its queryables and its token, reads everything of the fleet
    rule coord-in-write ingress '"put", "reply"' "\"$F/mission\", \"$F/status\", \"$F/map/**\", \"$F/agent/*/task\", \"$F/agent/*/ack\""
    rule coord-in-serve ingress '"declare_queryable"' "\"$F/mission\", \"$F/status\", \"$F/map/**\""
    rule coord-in-token ingress '"liveliness_token"' "\"$F/coordinator/alive\""
    rule coord-in-read ingress '"declare_subscriber", "query", "liveliness_query", "declare_liveliness_subscriber"' "\"$F/**\""
    rule coord-out-all egress "$all_kinds" "\"$F/**\""
    # observer: get status, mission and map; nothing else
    rule observer-in ingress '"query"' "\"$F/status\", \"$F/mission\", \"$F/map/**\""
    rule observer-out egress '"reply", "declare_queryable"' "\"$F/status\", \"$F/mission\", \"$F/map/**\""
    for id in "$@"; do
        A="$F/agent/$id"
        # what the agent may send: its status and events (exact keys: a wildcard put such as
        # agent/ID/** would otherwise reach the task and ack subscribers), answers under its
        # own keys, its own token; plus its reads
        rule "agent-$id-in-put" ingress '"put"' "\"$A/status\", \"$A/events\""
        rule "agent-$id-in-own" ingress '"reply", "declare_queryable"' "\"$A/**\""
        rule "agent-$id-in-token" ingress '"liveliness_token"' "\"$A/alive\""
        rule "agent-$id-in-sub" ingress '"declare_subscriber"' "\"$F/mission\", \"$A/task\", \"$A/ack\""
        rule "agent-$id-in-query" ingress '"query"' "\"$F/mission\", \"$F/map/**\""
        rule "agent-$id-in-live" ingress '"declare_liveliness_subscriber", "liveliness_query"' "\"$F/coordinator/alive\""
        # what it may receive: its task and ack, the mission, map and mission replies, queries
        # on its own keys, the coordinator's token, and the declarations its publishers and
        # queries need to find their matches
        rule "agent-$id-out-put" egress '"put"' "\"$F/mission\", \"$A/task\", \"$A/ack\""
        rule "agent-$id-out-reply" egress '"reply", "declare_queryable"' "\"$F/mission\", \"$F/map/**\""
        rule "agent-$id-out-query" egress '"query"' "\"$A/**\""
        rule "agent-$id-out-live" egress '"liveliness_token"' "\"$F/coordinator/alive\""
        rule "agent-$id-out-decl" egress '"declare_subscriber"' "\"$A/**\", \"$F/agent/*/status\", \"$F/agent/*/events\""
    done
    cat <<EOF
    ],
    subjects: [
      { id: "coordinator", cert_common_names: ["vigna-coordinator"], link_protocols: ["tls"] },
      { id: "observer", cert_common_names: ["vigna-observer"], link_protocols: ["tls"] },
EOF
    for id in "$@"; do
        printf '      { id: "agent-%s", cert_common_names: ["vigna-agent-%s"], link_protocols: ["tls"] },\n' "$id" "$id"
    done
    cat <<EOF
    ],
    policies: [
      { id: "coordinator", subjects: ["coordinator"], rules: ["coord-in-write", "coord-in-serve", "coord-in-token", "coord-in-read", "coord-out-all"] },
      { id: "observer", subjects: ["observer"], rules: ["observer-in", "observer-out"] },
EOF
    for id in "$@"; do
        printf '      { id: "agent-%s", subjects: ["agent-%s"], rules: [' "$id" "$id"
        for r in in-put in-own in-token in-sub in-query in-live out-put out-reply out-query out-live out-decl; do
            printf '"agent-%s-%s", ' "$id" "$r"
        done
        printf '] },\n'
    done
    cat <<EOF
    ],
  },
}
EOF
} >"$out/coordinator.json5"

# client NAME COMMENT RETRY: a client config with NAME's certificate
client() {
    cat <<EOF
// $2
// Written by deploy/secure/make-certs.sh; mutual TLS with the certificate $1.pem.
{
  mode: "client",
  connect: {
    endpoints: ["$endpoint"],
$3
  },
  scouting: { multicast: { enabled: false }, gossip: { enabled: false } },
EOF
    tls_block "$1"
    echo "}"
}

agent_retry='    timeout_ms: { client: -1 },
    exit_on_failure: { client: false },
    retry: { period_init_ms: 250, period_max_ms: 2000, period_increase_factor: 2 },'
for id in "$@"; do
    client "agent-$id" "zenoh config of vigna agent $id (fleet $fleet), secure profile." "$agent_retry" \
        >"$out/agent-$id.json5"
done
client observer "zenoh config of a read-only observer (vigna status), secure profile." \
    '    timeout_ms: { client: 3000 },' >"$out/observer.json5"
chmod 644 "$out"/*.json5

echo "make-certs.sh: CA, certificates and zenoh configs for fleet $fleet (${*:-no agents}) in $out"
