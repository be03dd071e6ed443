#!/bin/sh
# make-fleets.sh: zenoh configs for several fleets on one stand-alone router (`vigna router`),
# each fleet in its own key space vigna/FLEET/..., with zenoh's access control deny by default
# so that one fleet's agents cannot write (nor read) the other's keys. Every process logs in
# with zenoh's user/password authentication (transport/auth/usrpwd); the access list names
# those users.
#
#   make-fleets.sh [--endpoint tcp/HOST:PORT]... OUT_DIR FLEET:ID,ID,... [FLEET:ID,...]...
#
# Writes, in OUT_DIR:
#   router.json5               router listening on the endpoints, the user dictionary, the list
#   users.txt                  user:password lines (mode 600), read by the router
#   coordinator-FLEET.json5    the fleet's coordinator, a client of the router
#   agent-FLEET-ID.json5       each agent, a client retrying forever, lease 2 s
#   observer-FLEET.json5       a read-only operator (vigna status --fleet FLEET)
# Users: coordinator-FLEET, observer-FLEET, agent-FLEET-ID. Passwords are random (openssl, or
# /dev/urandom). Paths inside the configs are absolute.
#
# The passwords authenticate; they do not encrypt. On a network you do not own, add zenoh's TLS
# as the single-fleet profile does (make-certs.sh): the rules below stay the same.
set -eu

die() {
    echo "make-fleets.sh: $*" >&2
    exit 1
}

endpoints=""
while [ $# -gt 0 ]; do
    case "$1" in
    --endpoint)
        [ $# -ge 2 ] || die "--endpoint needs tcp/HOST:PORT"
        case "$2" in
        tcp/*:* | tls/*:*) ;;
        *) die "endpoint '$2': expected tcp/HOST:PORT" ;;
        esac
        endpoints="$endpoints${endpoints:+, }\"$2\""
        shift 2
        ;;
    -h | --help)
        sed -n '2,21p' "$0"
        exit 0
        ;;
    --*) die "unknown option $1 (see --help)" ;;
    *) break ;;
    esac
done
[ -n "$endpoints" ] || endpoints='"tcp/127.0.0.1:7447"'
[ $# -ge 2 ] || die "usage: make-fleets.sh [--endpoint tcp/HOST:PORT]... OUT_DIR FLEET:ID,ID,... [FLEET:ID,...]..."
out=$1
shift

valid_id() {
    case "$1" in
    "" | *[!a-z0-9-]*) return 1 ;;
    *) return 0 ;;
    esac
}
seen=" "
for spec in "$@"; do
    case "$spec" in
    *:*) ;;
    *) die "fleet '$spec': expected FLEET:ID,ID,..." ;;
    esac
    fleet=${spec%%:*}
    valid_id "$fleet" || die "fleet name '$fleet': expected lowercase letters, digits and '-'"
    case "$seen" in
    *" $fleet "*) die "fleet '$fleet' given twice" ;;
    esac
    seen="$seen$fleet "
    ids=${spec#*:}
    [ -n "$ids" ] || die "fleet '$fleet' has no agent ids"
    old_ifs=$IFS
    IFS=,
    for id in $ids; do
        valid_id "$id" || die "agent id '$id' of fleet '$fleet': expected lowercase letters, digits and '-'"
    done
    IFS=$old_ifs
done

mkdir -p "$out" || die "cannot create $out"
out=$(cd "$out" && pwd) || die "cannot enter $out"
umask 077

secret() {
    if command -v openssl >/dev/null 2>&1; then
        openssl rand -hex 16
    else
        od -An -N16 -tx1 /dev/urandom | tr -d ' \n'
    fi
}

all_kinds='"put", "delete", "declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"'
rules=$(mktemp)
subjects=$(mktemp)
policies=$(mktemp)
trap 'rm -f "$rules" "$subjects" "$policies"' EXIT
: >"$out/users.txt"

rule() { # ID FLOW "KINDS" "KEYS"
    printf '      { id: "%s", flows: ["%s"], permission: "allow", messages: [%s], key_exprs: [%s] },\n' \
        "$1" "$2" "$3" "$4" >>"$rules"
}
subject() { # ID USER
    printf '      { id: "%s", usernames: ["%s"] },\n' "$1" "$2" >>"$subjects"
}
policy() { # ID RULE...
    policy_id=$1
    shift
    printf '      { id: "%s", subjects: ["%s"], rules: [' "$policy_id" "$policy_id" >>"$policies"
    for r in "$@"; do printf '"%s", ' "$r" >>"$policies"; done
    printf '] },\n' >>"$policies"
}

# client FILE USER PASSWORD COMMENT RETRY: a client config of the router
client() {
    cat >"$1" <<EOF
// $4
// Written by deploy/secure/make-fleets.sh: user $2 of the router's access list.
{
  mode: "client",
  connect: {
    endpoints: [$endpoints],
$5
  },
  scouting: { multicast: { enabled: false }, gossip: { enabled: false } },
  transport: {
    link: { tx: { lease: 2000, keep_alive: 4 } },
    auth: { usrpwd: { user: "$2", password: "$3" } },
  },
}
EOF
    echo "$2:$3" >>"$out/users.txt"
}
agent_retry='    timeout_ms: { client: -1 },
    exit_on_failure: { client: false },
    retry: { period_init_ms: 250, period_max_ms: 2000, period_increase_factor: 2 },'

for spec in "$@"; do
    fleet=${spec%%:*}
    F="vigna/$fleet"
    c="coordinator-$fleet"
    # the coordinator: writes the fleet's map, mission, status, task and ack keys, serves its
    # queryables, holds its token, reads everything of its fleet and nothing of another's
    rule "$c-in-write" ingress '"put", "reply"' "\"$F/mission\", \"$F/status\", \"$F/map/**\", \"$F/agent/*/task\", \"$F/agent/*/ack\""
    rule "$c-in-serve" ingress '"declare_queryable"' "\"$F/mission\", \"$F/status\", \"$F/map/**\""
    rule "$c-in-token" ingress '"liveliness_token"' "\"$F/coordinator/alive\""
    rule "$c-in-read" ingress '"declare_subscriber", "query", "liveliness_query", "declare_liveliness_subscriber"' "\"$F/**\""
    rule "$c-out-all" egress "$all_kinds" "\"$F/**\""
    subject "$c" "$c"
    policy "$c" "$c-in-write" "$c-in-serve" "$c-in-token" "$c-in-read" "$c-out-all"
    client "$out/$c.json5" "$c" "$(secret)" "zenoh config of the coordinator of fleet $fleet (vigna coordinator --mode client)." \
        '    timeout_ms: { client: 10000 },'
    o="observer-$fleet"
    rule "$o-in" ingress '"query"' "\"$F/status\", \"$F/mission\", \"$F/map/**\""
    rule "$o-out" egress '"reply", "declare_queryable"' "\"$F/status\", \"$F/mission\", \"$F/map/**\""
    subject "$o" "$o"
    policy "$o" "$o-in" "$o-out"
    client "$out/$o.json5" "$o" "$(secret)" "zenoh config of a read-only observer of fleet $fleet (vigna status --fleet $fleet)." \
        '    timeout_ms: { client: 3000 },'
    old_ifs=$IFS
    IFS=,
    for id in ${spec#*:}; do
        IFS=$old_ifs
        A="$F/agent/$id"
        a="agent-$fleet-$id"
        # the same rules as the single-fleet profile (make-certs.sh), inside this fleet only
        rule "$a-in-put" ingress '"put"' "\"$A/status\", \"$A/events\""
        rule "$a-in-own" ingress '"reply", "declare_queryable"' "\"$A/**\""
        rule "$a-in-token" ingress '"liveliness_token"' "\"$A/alive\""
        rule "$a-in-sub" ingress '"declare_subscriber"' "\"$F/mission\", \"$A/task\", \"$A/ack\""
        rule "$a-in-query" ingress '"query"' "\"$F/mission\", \"$F/map/**\""
        rule "$a-in-live" ingress '"declare_liveliness_subscriber", "liveliness_query"' "\"$F/coordinator/alive\""
        rule "$a-out-put" egress '"put"' "\"$F/mission\", \"$A/task\", \"$A/ack\""
        rule "$a-out-reply" egress '"reply", "declare_queryable"' "\"$F/mission\", \"$F/map/**\""
        rule "$a-out-query" egress '"query"' "\"$A/**\""
        rule "$a-out-live" egress '"liveliness_token"' "\"$F/coordinator/alive\""
        rule "$a-out-decl" egress '"declare_subscriber"' "\"$A/**\", \"$F/agent/*/status\", \"$F/agent/*/events\""
        subject "$a" "$a"
        policy "$a" "$a-in-put" "$a-in-own" "$a-in-token" "$a-in-sub" "$a-in-query" "$a-in-live" \
            "$a-out-put" "$a-out-reply" "$a-out-query" "$a-out-live" "$a-out-decl"
        client "$out/$a.json5" "$a" "$(secret)" "zenoh config of vigna agent $id of fleet $fleet." "$agent_retry"
        IFS=,
    done
    IFS=$old_ifs
done

cat >"$out/router.json5" <<EOF
// A stand-alone router for several vigna fleets (vigna router --config router.json5): each
// fleet in its own key space, access control deny by default, every client logged in with the
// user and password of users.txt. Written by deploy/secure/make-fleets.sh for: $*.
{
  mode: "router",
  listen: { endpoints: [$endpoints] },
  connect: { endpoints: [] },
  scouting: { multicast: { enabled: false }, gossip: { enabled: false } },
  timestamping: { enabled: { router: false, peer: false, client: false } },
  transport: {
    link: { tx: { lease: 2000, keep_alive: 4 } },
    auth: { usrpwd: { dictionary_file: "$out/users.txt" } },
  },
  access_control: {
    enabled: true,
    default_permission: "deny",
    rules: [
$(cat "$rules")
    ],
    subjects: [
$(cat "$subjects")
    ],
    policies: [
$(cat "$policies")
    ],
  },
}
EOF
chmod 600 "$out/users.txt"
chmod 644 "$out"/*.json5
echo "make-fleets.sh: router, user list and client configs for $# fleets in $out"
