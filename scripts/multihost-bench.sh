#!/usr/bin/env bash
#! Cross-host figures (docs/benchmarks.md, "Across hosts"), with each "host" a network namespace
#! of this machine joined by veth pairs (needs root; plain TCP, zenoh SHM is not compiled in):
#!  1. transitions into the learner through the bridge from 1 and 2 actor hosts (bench mode: a
#!     consume-only learner), against the same actors on the learner's host, in transitions/s and
#!     MB/s (median of the launcher's per-second samples after a warm-up), and the bridges' CPU
#!     seconds per million transitions;
#!  2. weights latency to a remote host (learner's publication to the actor host's republication,
#!     p50/p99 over the run), for the default network and a ~1 MB one, unshaped and with both veth
#!     ends shaped to 1 Gbit/s (tc tbf);
#!  3. time to solve of the default run with its two actors on another host (remote), one local and
#!     one on another host (mixed), against both local; TTS_CASES picks ("local remote mixed"),
#!     TTS_CAP caps each run (90 s);
#!  4. the same link under faults, through tests' chaos-relay in the learner namespace (this kernel
#!     has no netem): clean, lossy (100 ms of delay each way and 5% of chunks held back 200 ms, as
#!     TCP retransmissions stall a stream) and partition (the link cut for 30 s, 5 s into the
#!     run): transitions/s relayed from the actor host with 2 real actors (`launcher bench`,
#!     CHAOS_S seconds, 45) and the time to solve of the default run with both actors remote
#!     (the partition starts 3 s in); CHAOS_CASES picks ("clean lossy partition").
#! Writes one JSON object per measurement to OUT (default /tmp/multihost-bench.jsonl) and prints
#! a summary. Usage: scripts/multihost-bench.sh [OUT]; env: BIN (target/release), BENCH_S (15),
#! REPEATS (3), SEEDS (3), PARTS ("1 2 3"), ACTORS (2: actors per case in part 1; the two-host
#! case gives each host ceil(ACTORS / 2), so an odd ACTORS runs one more actor there), SYNTH (0; 1: part 1's
#! actors run with --synthetic, re-sending their first step, to load the bridges above the rate
#! the worlds reach on these cores), TLS (0; 1: part 1 over mutual TLS with certificates made here
#! by openssl, as in docs/multihost.md, instead of plain TCP), BENCH_ARGS (extra `launcher bench`
#! options for part 1, word-split, e.g. "--env configs/worlds/pointpairs_author.toml"; actor hosts
#! get the resolved config from the learner host).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT="${1:-/tmp/multihost-bench.jsonl}"
BIN="${BIN:-target/release}"; BENCH_S="${BENCH_S:-15}"; REPEATS="${REPEATS:-3}"; SEEDS="${SEEDS:-3}"
PARTS="${PARTS:-1 2 3}"; CHAOS_S="${CHAOS_S:-45}"; ACTORS="${ACTORS:-2}"; SYNTH="${SYNTH:-0}"; TTS_CAP="${TTS_CAP:-90}"
SYN=(); [[ "$SYNTH" == 1 ]] && SYN=(--synthetic)
TLS="${TLS:-0}"; read -r -a BARGS <<< "${BENCH_ARGS:-}"
L="$BIN/launcher"; [[ -x "$L" && -x "$BIN/bridge" ]] || { echo "build first: cargo build --release --workspace --bins" >&2; exit 1; }
export LD_LIBRARY_PATH="$PWD/third_party/libtorch/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
ID=$$; NL=nfb${ID}l; NA=(nfb${ID}a1 nfb${ID}a2)
WORK=$(mktemp -d /tmp/nf-mhbench.XXXX)
cleanup() {
    for n in "${NA[@]}" "$NL"; do
        ip netns pids "$n" 2>/dev/null | xargs -r kill -9 2>/dev/null || true
        ip netns del "$n" 2>/dev/null || true
    done
    [[ "${KEEP:-0}" == 1 ]] && echo "kept $WORK" >&2 || rm -rf "$WORK"
}
trap cleanup EXIT
err=$(ip netns add "$NL" 2>&1) || { echo "cannot create network namespaces: $err (run as root)" >&2; exit 77; }
for k in 1 2; do
    a=${NA[$((k-1))]}
    ip netns add "$a"
    ip link add "vl$k" netns "$NL" type veth peer name "va$k" netns "$a"
    ip -n "$NL" addr add "10.77.$k.1/24" dev "vl$k"; ip -n "$a" addr add "10.77.$k.2/24" dev "va$k"
    ip -n "$NL" link set "vl$k" up; ip -n "$a" link set "va$k" up; ip -n "$a" link set lo up
done
ip -n "$NL" link set lo up
# Part 1's link options: plain TCP, or mutual TLS with a CA, a learner certificate (IP SANs of
# both links) and one actor-host certificate.
SCHEME=tcp; LINK_L=(--insecure-tcp); LINK_A=(--insecure-tcp)
if [[ "$TLS" == 1 ]]; then
    c="$WORK/certs"; mkdir -p "$c"
    ossl() { openssl "$@" > /dev/null 2>&1; }
    ossl req -x509 -new -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -keyout "$c/ca.key" \
        -out "$c/ca.crt" -days 1 -subj "/CN=bench CA" \
        -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign"
    for n in learner actor; do
        ossl req -new -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -keyout "$c/$n.key" \
            -out "$c/$n.csr" -subj "/CN=$n"
        printf 'subjectAltName=IP:10.77.1.1,IP:10.77.2.1\nextendedKeyUsage=serverAuth,clientAuth\nbasicConstraints=CA:FALSE\n' > "$c/$n.ext"
        ossl x509 -req -in "$c/$n.csr" -CA "$c/ca.crt" -CAkey "$c/ca.key" -CAcreateserial -days 1 \
            -out "$c/$n.crt" -extfile "$c/$n.ext"
    done
    SCHEME=tls
    LINK_L=(--tls-ca "$c/ca.crt" --tls-cert "$c/learner.crt" --tls-key "$c/learner.key")
    LINK_A=(--tls-ca "$c/ca.crt" --tls-cert "$c/actor.crt" --tls-key "$c/actor.key")
fi
shape() { # SHAPE=on|off: both ends of both links at 1 Gbit/s, or unshaped
    for k in 1 2; do
        for side in "$NL vl$k" "${NA[$((k-1))]} va$k"; do
            set -- $side
            ip netns exec "$1" tc qdisc del dev "$2" root 2>/dev/null || true
            if [[ "$SHAPE" == on ]]; then
                ip netns exec "$1" tc qdisc add dev "$2" root tbf rate 1gbit burst 128kb latency 20ms
            fi
        done
    done
}
record() { echo "$1" >> "$OUT"; echo "$1"; }
cpu_s() { # CPU seconds of the process named bridge in namespace $1
    local pid; pid=$(for p in $(ip netns pids "$1"); do [[ "$(cat /proc/$p/comm 2>/dev/null)" == bridge ]] && echo "$p"; done | head -1)
    [[ -n "$pid" ]] || { echo 0; return; }
    awk -v t="$(getconf CLK_TCK)" '{print ($14 + $15) / t}' "/proc/$pid/stat"
}
# Median of recv_per_s in throughput.jsonl after WARM seconds; bytes per transition from config.
median_recv() {
    python3 - "$1" <<'PY'
import json, sys
xs = sorted(d["recv_per_s"] for d in map(json.loads, open(sys.argv[1])) if d["time_s"] > 5 and d["recv_per_s"] > 0)
print(xs[len(xs) // 2] if xs else 0)
PY
}
obs_dim() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['obs_dim'])" "$1" 2>/dev/null || echo 0; }

if [[ " $PARTS " == *" 1 "* ]]; then
for rep in $(seq 1 "$REPEATS"); do
    # Local: the same actors on the learner's host.
    d="$WORK/local$rep"; "$L" bench --actors "$ACTORS" "${SYN[@]}" "${BARGS[@]}" --seconds "$BENCH_S" --run-dir "$d" > /dev/null 2>&1
    r=$(median_recv "$d/throughput.jsonl")
    record "{\"part\":\"transitions\",\"case\":\"local, $ACTORS actors\",\"synthetic\":$SYNTH,\"rep\":$rep,\"transitions_per_s\":$r}"
    for hosts in 1 2; do
        d="$WORK/l$hosts-$rep"
        ip netns exec "$NL" "$L" bench --actors 0 "${SYN[@]}" "${BARGS[@]}" --seconds "$BENCH_S" --run-dir "$d" \
            --listen "$SCHEME/0.0.0.0:7447" "${LINK_L[@]}" > "$WORK/l.out" 2>&1 &
        lpid=$!
        per=$(( (ACTORS + hosts - 1) / hosts ))
        for k in $(seq 1 "$hosts"); do
            ip netns exec "${NA[$((k-1))]}" "$L" join "$SCHEME/10.77.$k.1:7447" "${LINK_A[@]}" "${SYN[@]}" \
                --actors "$per" --name "b$k" --run-dir "$WORK/a$k-$hosts-$rep" > /dev/null 2>&1 &
        done
        sleep $(( BENCH_S - 2 ))
        cpu_l=$(cpu_s "$NL"); cpu_a=0
        for k in $(seq 1 "$hosts"); do cpu_a=$(python3 -c "print($cpu_a + $(cpu_s "${NA[$((k-1))]}"))"); done
        relayed=$(python3 -c "import json; print(sum(h['transitions'] for h in json.load(open('$d/bridge.json'))['hosts'].values()))")
        # Link closures seen by the learner host's bridge (a host gone and back): 0 on a sound link.
        gone=$(python3 -c "import json; print(sum(h['gone'] for h in json.load(open('$d/bridge.json'))['hosts'].values()))")
        bpt=$(python3 -c "import json; h=json.load(open('$d/bridge.json'))['hosts'].values(); t=sum(x['transitions'] for x in h); print(sum(x['bytes_in'] for x in h) / max(t, 1))")
        wait "$lpid" || true
        wait || true
        r=$(median_recv "$d/throughput.jsonl")
        record "{\"part\":\"transitions\",\"case\":\"$hosts actor host(s), $per actor(s) each\",\"synthetic\":$SYNTH,\"link\":\"$SCHEME\",\"rep\":$rep,\"transitions_per_s\":$r,\"wire_bytes_per_transition\":$bpt,\"relayed_at_cpu_sample\":$relayed,\"bridge_cpu_s_learner_host\":$cpu_l,\"bridge_cpu_s_actor_hosts\":$cpu_a,\"hosts_gone\":$gone}"
    done
done
fi

if [[ " $PARTS " == *" 2 "* ]]; then
for SHAPE in off on; do
    shape
    for net in default 1mb; do
        set_net=(); [[ $net == 1mb ]] && set_net=(--set 'learner.network.hidden=[512, 512]')
        d="$WORK/w-$net-$SHAPE"
        ip netns exec "$NL" "$L" train --actors 0 --run-dir "$d" --listen tcp/0.0.0.0:7447 --insecure-tcp \
            --set run.max_seconds=25 --set run.target_success=0 "${set_net[@]}" > /dev/null 2>&1 &
        lpid=$!
        ip netns exec "${NA[0]}" "$L" join tcp/10.77.1.1:7447 --insecure-tcp --actors 2 --name w \
            --run-dir "$WORK/wa-$net-$SHAPE" > /dev/null 2>&1 &
        wait "$lpid" || true; wait || true
        lat=$(python3 -c "import json; print(json.dumps(json.load(open('$WORK/wa-$net-$SHAPE/bridge.json')).get('weights_latency')))")
        np=$(python3 -c "import json; print(json.load(open('$WORK/wa-$net-$SHAPE/bridge.json')).get('n_params', 0))")
        record "{\"part\":\"weights\",\"network\":\"$net\",\"shaped_1gbit\":\"$SHAPE\",\"n_params\":$np,\"latency\":$lat}"
    done
done
SHAPE=off; shape
fi

# The stop line's time ("after T s" of summary.json's reason) and the stop reason of one run.
tts() { python3 -c "
import json, re, sys
s = json.load(open(sys.argv[1]))
m = re.search(r'after ([0-9.]+) s', s['reason'])
print(json.dumps({'elapsed_s': s['elapsed_s'], 'stop_line_s': float(m.group(1)) if m and s['reason'].startswith('target reached') else None, 'reason': s['reason']}))
" "$1/summary.json" 2>/dev/null || echo null; }
if [[ " $PARTS " == *" 3 "* ]]; then
for seed in $(seq 1 "$SEEDS"); do
    for case in ${TTS_CASES:-local remote mixed}; do
        d="$WORK/t$case$seed"
        case $case in
        local) "$L" --actors 2 --run-dir "$d" --set run.seed="$seed" --set run.max_seconds="$TTS_CAP" > /dev/null 2>&1 || true ;;
        remote | mixed)
            # remote: both actors on another host; mixed: one on the learner's host, one joined.
            here=0; there=2; [[ $case == mixed ]] && { here=1; there=1; }
            ip netns exec "$NL" "$L" --actors "$here" --run-dir "$d" --listen tcp/0.0.0.0:7447 --insecure-tcp \
                --set run.seed="$seed" --set run.max_seconds="$TTS_CAP" > /dev/null 2>&1 &
            lpid=$!
            ip netns exec "${NA[0]}" "$L" join tcp/10.77.1.1:7447 --insecure-tcp --actors "$there" --name t \
                --run-dir "$WORK/ta$case$seed" > /dev/null 2>&1 &
            wait "$lpid" || true; wait || true ;;
        esac
        record "{\"part\":\"time_to_solve\",\"case\":\"$case\",\"seed\":$seed,\"summary\":$(tts "$d")}"
    done
done
fi
if [[ " $PARTS " == *" 4 "* ]]; then
RELAY="$BIN/chaos-relay"
[[ -x "$RELAY" ]] || { echo "build first: cargo build --release --workspace --bins" >&2; exit 1; }
# The relay listens where the actor host connects (10.77.1.1:7550) and forwards to the learner
# host's bridge; it exits on its own after 5 minutes in any case.
relay_start() {
    rm -f "$WORK/cut"
    ip netns exec "$NL" "$RELAY" --listen 10.77.1.1:7550 --to 127.0.0.1:7447 --max-seconds 300 \
        --cut-file "$WORK/cut" "$@" > "$WORK/relay.log" 2>&1 &
    RPID=$!
    sleep 0.3
}
relay_stop() { kill "$RPID" 2>/dev/null || true; wait "$RPID" 2>/dev/null || true; rm -f "$WORK/cut"; }
cut_later() { (sleep "$1"; touch "$WORK/cut"; sleep "$2"; rm -f "$WORK/cut") & CPID=$!; }
bridge_field() { python3 -c "import json,sys; print(sum(h[sys.argv[2]] for h in json.load(open(sys.argv[1]))['hosts'].values()))" "$1" "$2" 2>/dev/null || echo 0; }
for cond in ${CHAOS_CASES:-clean lossy partition}; do
    fault=(); [[ $cond == lossy ]] && fault=(--delay-ms 100 --loss 0.05 --seed 7)
    for seed in $(seq 1 "$SEEDS"); do
        # Throughput: a consume-only learner host, 2 real actors on the actor host.
        relay_start "${fault[@]}"
        d="$WORK/c-$cond-$seed"
        ip netns exec "$NL" "$L" bench --actors 0 --seconds "$CHAOS_S" --run-dir "$d" \
            --listen tcp/0.0.0.0:7447 --insecure-tcp > /dev/null 2>&1 &
        lpid=$!
        ip netns exec "${NA[0]}" "$L" join tcp/10.77.1.1:7550 --insecure-tcp --actors 2 --name c \
            --run-dir "$WORK/ca-$cond-$seed" > /dev/null 2>&1 &
        jpid=$!
        CPID=""; [[ $cond == partition ]] && cut_later 5 30
        wait "$lpid" || true; wait "$jpid" || true; [[ -n "$CPID" ]] && { wait "$CPID" || true; }
        relay_stop
        relayed=$(bridge_field "$d/bridge.json" transitions)
        gone=$(bridge_field "$d/bridge.json" gone); joined=$(bridge_field "$d/bridge.json" joined)
        r=$(median_recv "$d/throughput.jsonl")
        record "{\"part\":\"chaos_transitions\",\"condition\":\"$cond\",\"seed\":$seed,\"seconds\":$CHAOS_S,\"relayed\":$relayed,\"relayed_per_s\":$(python3 -c "print(round($relayed / $CHAOS_S))"),\"median_recv_per_s_when_receiving\":$r,\"hosts_gone\":$gone,\"joined\":$joined}"
        # Time to solve, both actors remote.
        relay_start "${fault[@]}"
        d="$WORK/ct-$cond-$seed"
        ip netns exec "$NL" "$L" --actors 0 --run-dir "$d" --listen tcp/0.0.0.0:7447 --insecure-tcp \
            --set run.seed="$seed" --set run.max_seconds="$TTS_CAP" > /dev/null 2>&1 &
        lpid=$!
        ip netns exec "${NA[0]}" "$L" join tcp/10.77.1.1:7550 --insecure-tcp --actors 2 --name t \
            --run-dir "$WORK/cta-$cond-$seed" > /dev/null 2>&1 &
        jpid=$!
        CPID=""; [[ $cond == partition ]] && cut_later 3 30
        wait "$lpid" || true; wait "$jpid" || true; [[ -n "$CPID" ]] && { wait "$CPID" || true; }
        relay_stop
        record "{\"part\":\"chaos_time_to_solve\",\"condition\":\"$cond\",\"seed\":$seed,\"summary\":$(tts "$d")}"
    done
done
fi
echo "results: $OUT"
