#!/usr/bin/env bash
#! The hard worlds with navfleet's agents (docs/results/agents.md, written from this script's data
#! by scripts/agents-report.py): one `launcher sweep` per part, every cell a training from a
#! seed, each evaluated with `launcher eval`.
#!
#! Parts (all by default):
#!   dynamic     the dynamic room (4 movers, LiDAR A3): DQN, DQN with one earlier reading, PPO
#!               with one earlier reading; criterion 0.97 / 485 (the world file says why), 60 s
#!               cap, 5 seeds; each cell also evaluated in the unseen dynamic world.
#!   unseen      A1 and A3 trained in the dynamic room, without history, with one earlier
#!               reading and with four and the last command, to greedy success 0.99 (120 s
#!               cap), and with 8 movers for 60 s, 3 seeds, evaluated in the unseen dynamic
#!               world.
#!   specs       the LiDAR-spec study's B1, B2, C2, C3 in the fast regime (the default run),
#!               with four earlier readings every 2 steps and the last command, at the default
#!               run's updates per env step and at eight times as many; the saturation
#!               criterion within 180,000 env steps (run.max_env_steps), 3 seeds.
#!   pointpairs  the point-pairs paper's world (random_000): DQN on its observation, with the
#!               paper's reward and with a ten times larger collision penalty, 3 seeds, 120 s,
#!               evaluated over 100 targets.
#!   generated   40 generated cluttered worlds to train on, 20 held-out ones (another seed) to
#!               evaluate with `launcher eval --scenarios`, LiDAR B5, DQN on uniform targets, on
#!               short trips and guided along A* paths, 3 seeds, 180 s; each also evaluated as the
#!               local planner of the baseline's A* path (waypoints GUIDE m ahead, default 1.0; a
#!               list such as GUIDE="1.0 1.5" evaluates each look-ahead).
#!
#! Usage: scripts/agents-study.sh OUT [PART...]
#!   SEEDS=2 scripts/agents-study.sh /tmp/agents dynamic   # fewer seeds, one part
#! Needs the release build (cargo build --release --workspace --bins; LAUNCHER=PATH for another).
#! Rerunning with the same OUT skips finished cells (launcher sweep resumes).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
out="${1:?usage: scripts/agents-study.sh OUT [PART...]}"
shift
parts=("$@")
[[ ${#parts[@]} -gt 0 ]] || parts=(dynamic unseen specs pointpairs generated)
L="${LAUNCHER:-target/release/launcher}"
[[ -x "$L" ]] || { echo "build first: cargo build --release --workspace --bins" >&2; exit 1; }
mkdir -p "$out"
hist1='env.observation.history=1'
hist4='env.observation.history=4;env.observation.history_kind="frames";env.observation.history_stride=2;env.observation.last_command=true'
ppo='learner.algo="ppo";learner.ppo.reward_scale=0.01;learner.ppo.entropy_coef=0.0;learner.ppo.epochs=2;learner.ppo.n_steps=16'
# Eight times the default run's updates per env step (1 per 8 instead of 1 per 64), its learning
# rate decayed over as many more updates: within a budget of env steps (the sparse specs' 180,000)
# the fast regime's ~2,800 updates are what runs out first.
rr8='learner.dqn.replay_ratio=0.125;learner.dqn.lr_decay_updates=20000'
# AGENTS="a b" runs only those agents of each part's grid (all by default).
agents() { # NAME{SETTINGS}...: the grid value of the chosen agents
    local keep=() a
    for a in "$@"; do
        if [[ -z "${AGENTS:-}" || " $AGENTS " == *" ${a%%\{*} "* ]]; then keep+=("$a"); fi
    done
    [[ ${#keep[@]} -gt 0 ]] || return 1
    local IFS=,
    echo "agent=${keep[*]}"
}
sweep() { # PART ARGS...: one sweep into OUT/PART; 1 (some cells failed) is reported, not fatal
    local part="$1"
    shift
    local rc=0
    # No replay buffer in the checkpoints: no cell is resumed, and with it the 39 cells took
    # 16 GB.
    "$L" sweep --out "$out/$part" --actors 2 --set learner.checkpoint.include_replay=false "$@" || rc=$?
    [[ $rc -eq 0 || $rc -eq 1 ]] || { echo "agents-study: part $part failed ($rc)" >&2; exit "$rc"; }
}
for part in "${parts[@]}"; do
    case "$part" in
    dynamic)
        g="$(agents "dqn{learner.algo=\"dqn\"}" "dqn-history{$hist1}" "ppo-history{$ppo;$hist1}")" || continue
        sweep dynamic --seeds "${SEEDS:-5}" \
            --env configs/worlds/dynamic_room.toml --env configs/lidar/A3.toml \
            --set run.target_success=0.97 --set run.target_episode_len=485 --set run.max_seconds=60 \
            --grid "$g" \
            --eval-world train,unseen-dynamic
        ;;
    unseen)
        # dqn-movers8: trained among twice the movers (8) for a fixed 60 s, so every episode
        # holds more encounters to learn from; the criterion is not used (8 movers end episodes
        # early however well the robot drives).
        # dqn-history4: four earlier readings every 2 steps and the last command (the sparse
        # specs' observation), so that a mover's approach over 0.4 s shows in what A1's one
        # nearest point and A3's three did; -60s: the same for a fixed 60 s, past the criterion.
        g="$(agents "dqn-history{$hist1}" "dqn{learner.algo=\"dqn\"}" \
            "dqn-movers8{env.world.movers.bouncers.count=8;run.target_success=0.0;run.max_seconds=60.0}" \
            "dqn-history4{$hist4}" \
            "dqn-history4-60s{$hist4;run.target_success=0.0;run.max_seconds=60.0}")" || continue
        sweep unseen --seeds "${SEEDS:-3}" --env configs/worlds/dynamic_room.toml \
            --set run.target_success=0.99 --set run.target_episode_len=485 --set run.max_seconds=120 \
            --grid "env=configs/lidar/A1.toml,configs/lidar/A3.toml" --grid "$g" \
            --eval-world unseen-dynamic
        ;;
    specs)
        g="$(agents "dqn-history{$hist4}" "dqn-history-rr8{$hist4;$rr8}")" || continue
        sweep specs --seeds "${SEEDS:-3}" --set run.max_env_steps=180000 --set run.max_seconds=300 \
            --grid "env=configs/lidar/B1.toml,configs/lidar/B2.toml,configs/lidar/C2.toml,configs/lidar/C3.toml" \
            --grid "$g" --eval-world train
        ;;
    pointpairs)
        # dqn-col100: the paper's reward with -100 instead of -10 on a collision. With -0.1 per
        # metre still to go, every step, a collision at -10 is the cheapest way to end an episode
        # whose goal is far; -100 is what 100 steps 10 m from the goal cost, far more than a way
        # round an obstacle.
        g="$(agents "dqn{learner.algo=\"dqn\"}" "dqn-col100{env.reward.collision_reward=-100.0}")" || continue
        sweep pointpairs --seeds "${SEEDS:-3}" --env configs/worlds/random_000.toml \
            --set run.target_success=0.95 --set run.target_episode_len=0 --set run.max_seconds=120 \
            --grid "$g" \
            --eval-world train --eval-max-attempts 2000
        ;;
    generated)
        w="$out/generated-worlds"
        if [[ ! -f "$w/held/index.json" ]]; then
            rm -rf "$w"
            "$L" worlds generate --count 40 --seed 1 --out "$w/train" >/dev/null
            "$L" worlds generate --count 20 --seed 2 --out "$w/held" >/dev/null
        fi
        frag="$out/generated-env.toml"
        printf '[world]\nset = "%s"\n\n[robot]\nstart = { kind = "uniform", clearance = 0.3 }\n' \
            "$(realpath "$w/train")" >"$frag"
        # The policy is also evaluated as the local planner of the baseline's A* path (agent
        # policy_guided): its target is the waypoint this far along the path. GUIDE may list
        # several look-aheads: the first one's evaluation goes to eval-SET, each other one's to
        # eval-SET@M (agents-report.py reports one row per look-ahead).
        read -ra guides <<<"${GUIDE:-1.0}"
        # dqn-local: trained on short trips (targets 0.5 to 1.5 m from the robot), the local
        # planner's job when it follows waypoints about a metre ahead, for the whole 180 s: the
        # criterion is met on short trips within seconds, long before the policy can drive a
        # whole task.
        # dqn-guided: trained as that local planner (env.episode.guide_lookahead: its target is
        # the waypoint 1 m along the A* path to each uniform target), its periodic evaluation
        # guided the same way; dqn-guided-61 the same with a forward fan of 61 rays 3 degrees
        # apart (which no cylinder within 2 m slips through), since finding the way is the
        # planner's job there; dqn-360s is dqn trained twice as long. dqn-col200: a collision
        # costs 200 (the reach bonus) instead of nothing, since with targets far across a
        # cluttered world the progress term pays for rushing through gaps.
        g="$(agents "dqn{env=configs/lidar/B5.toml}" \
            "dqn-col200{env=configs/lidar/B5.toml;env.reward.collision_reward=-200.0}" \
            "dqn-local{env=configs/lidar/B5.toml;env.episode.target_min_distance=0.5;env.episode.target_max_distance=1.5;run.target_success=0.0}" \
            "dqn-guided{env=configs/lidar/B5.toml;env.episode.guide_lookahead=1.0}" \
            "dqn-guided-61{env=configs/sensors/lidar-180-61.toml;env.episode.guide_lookahead=1.0}" \
            "dqn-360s{env=configs/lidar/B5.toml;run.max_seconds=360}")" || continue
        sweep generated --seeds "${SEEDS:-3}" --env "$frag" \
            --set run.target_success=0.95 --set run.target_episode_len=0 --set run.max_seconds=180 \
            --grid "$g"
        for cell in "$out"/generated/cells/*/; do
            for s in train held; do
                for i in "${!guides[@]}"; do
                    look="${guides[$i]}"
                    dir="$cell/eval-$s"
                    [[ $i -eq 0 ]] || dir="$cell/eval-$s@$look"
                    # Done already, with this look-ahead (an older evaluation, or another GUIDE,
                    # is run again).
                    python3 -c 'import json, sys
d = json.load(open(sys.argv[1]))
sys.exit(0 if d.get("guide_lookahead_m") == float(sys.argv[2]) else 1)' \
                        "$dir/scenarios-scenarios.json" "$look" 2>/dev/null && continue
                    "$L" eval --checkpoint "$cell" --scenarios "$w/$s/scenarios.toml" --repeats 3 \
                        --guide-lookahead "$look" --out "$dir" >/dev/null ||
                        echo "agents-study: eval of $cell on $s (look-ahead $look) failed" >&2
                done
            done
        done
        ;;
    *) echo "agents-study: unknown part $part (dynamic unseen specs pointpairs generated)" >&2; exit 2 ;;
    esac
done
echo "agents-study: done; report with python3 scripts/agents-report.py $out"
