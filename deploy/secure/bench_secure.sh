#!/usr/bin/env bash
# The secured path's cost: the paper scenario on two `zenform host` daemons on loopback, over a
# plain router and over the mutual-TLS + access-control router of deploy/secure, alternated
# (plain, secured, plain, secured, ...), one line of ticks/s per run:
#   deploy/secure/bench_secure.sh [ROUNDS [DURATION [SYNC]]]      (defaults: 2, 5.0, the CLI's)
# Every process it starts is stopped at the end (a trap), each run is bounded (timeout 300).
set -euo pipefail
rounds=${1:-2}; duration=${2:-5.0}; sync=${3:-}
here=$(cd "$(dirname "$0")" && pwd)
work=$(mktemp -d /tmp/zenform-bench-secure.XXXXXX)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  sleep 1
  for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT
free_port() { python -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
wait_for() {  # file needle seconds
  for ((k = 0; k < $3 * 10; k++)); do grep -q "$2" "$1" 2>/dev/null && return 0; sleep 0.1; done
  echo "bench_secure: '$2' not in $1 after $3 s" >&2; cat "$1" >&2; return 1
}
python -c "from zenform.runtime.wire.secret import *; write_secret_file('$work/secret', new_secret())"
sync_args=(); [[ -n $sync ]] && sync_args=(--sync "$sync")

# the two routers and their daemons, started once and kept for every round
p_plain=$(free_port); p_tls=$(free_port)
bash "$here/make_certs.sh" "$work/certs" 0 localhost a,b >/dev/null
python "$here/make_router_config.py" "$work/certs" 0 --hosts a,b --listen "tls/127.0.0.1:$p_tls" \
  --connect "tls/localhost:$p_tls" >/dev/null
zenform router --listen "tcp/127.0.0.1:$p_plain" 2>"$work/router-plain.log" & pids+=($!)
zenform router --listen "tls/127.0.0.1:$p_tls" --zenoh-config "$work/certs/router.json5" \
  2>"$work/router-tls.log" & pids+=($!)
wait_for "$work/router-plain.log" listening 60
wait_for "$work/router-tls.log" listening 60
for h in a b; do
  zenform host --connect "tcp/127.0.0.1:$p_plain" --name "p$h" --secret-file "$work/secret" \
    2>"$work/host-p$h.log" & pids+=($!)
  zenform host --connect "tls/localhost:$p_tls" --name "$h" --secret-file "$work/secret" \
    --zenoh-config "$work/certs/host-$h.json5" 2>"$work/host-$h.log" & pids+=($!)
done
for h in pa pb a b; do wait_for "$work/host-$h.log" "waiting for runs" 60; done

run() {  # label, then the zenform run arguments
  local label=$1; shift
  local line
  line=$(timeout 300 zenform run "$here/../../scenarios/paper.toml" --set "time.duration=$duration" \
         --no-figures --out "$work/run" --overwrite --secret-file "$work/secret" "${sync_args[@]}" "$@" 2>&1 \
         | grep "ticks/s" | tail -1)
  echo "$label: $line" | sed -E 's/.* ([0-9]+ ticks\/s, [0-9.]+ s wall).*/\1/;s/^/'"$label"': /'
}
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg)"
for ((r = 0; r < rounds; r++)); do
  run plain --connect "tcp/127.0.0.1:$p_plain" --hosts pa,pb
  run secured --connect "tls/localhost:$p_tls" --hosts a,b --zenoh-config "$work/certs/coordinator.json5"
done
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg)"
