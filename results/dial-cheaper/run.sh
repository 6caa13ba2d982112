#!/usr/bin/env bash
# Two half-cost DIAL-MPC candidates against the 45-minute stage-3 budget (the rule: docs/dial-default.md, "A cheaper
# default"): A = 128 samples, B = Ndiffuse 1, both otherwise at the 256-sample default (σ 0.5), baseline hand, 10 s,
# cube, cylinder and prism, tuning seeds 40-42 (tuning-A/, tuning-B/) and the chosen one on fresh seeds 180-182
# (fresh-A/ or fresh-B/). Resumable: `evaluate --out` keeps a checkpoint beside each file while its episode runs; run
# this again and it goes on from there. Finished episodes are skipped.
#   cargo build --release && results/dial-cheaper/run.sh            # the tuning episodes, two at a time
#   JOBS="fresh-A/cube_180 fresh-A/prism_180" results/dial-cheaper/run.sh
set -u
here="$(cd "$(dirname "$0")" && pwd)"
bin="${BIN:-$here/../../target/release/dexco}"
all=""
for s in 40 41 42; do for o in cube prism cylinder; do all="$all tuning-A/${o}_$s tuning-B/${o}_$s"; done; done
run_one() {
    local dir="$here/${1%/*}" job="${1#*/}" cand
    cand="${dir##*-}"
    mkdir -p "$dir"
    [ -s "$dir/$job.json" ] && return
    local extra=(--set dial.samples=128 --set dial.iterations=2)
    [ "$cand" = B ] && extra=(--set dial.samples=256 --set dial.iterations=1)
    echo "$job start $(date -u +%FT%TZ)" >> "$dir/times.txt"
    "$bin" evaluate --controller dial --object "${job%_*}" --episodes 1 --seed "${job#*_}" \
        --set episode.steps=500 --set threads=1 --set dial.sigma=0.5 "${extra[@]}" \
        --out "$dir/$job.json" 2> "$dir/$job.log"
    echo "$job end $(date -u +%FT%TZ) rc $?" >> "$dir/times.txt"
}
jobs=(${JOBS:-$all})
# Two episodes at once, one rollout thread each (results do not depend on the thread count).
for ((i = 0; i < ${#jobs[@]}; i += 2)); do
    run_one "${jobs[i]}" &
    [ $((i + 1)) -lt ${#jobs[@]} ] && run_one "${jobs[i + 1]}" &
    wait
done
