#!/usr/bin/env bash
# DIAL-MPC's candidate default (256 samples, σ 0.5, the default planning model), baseline hand, 10 s, cube,
# cylinder and prism: the tuning seeds 40–42 (tuning/) and the fresh seeds 170–172 (fresh/). The rule and the table
# are in docs/dial-default.md. Resumable: `evaluate --out` keeps O_S.checkpoint.json beside O_S.json while an
# episode runs; run this again and it goes on from there, bit for bit. Finished episodes are skipped.
#   cargo build --release && results/dial-default/run.sh             # all that are left, two at a time
#   JOBS="fresh/cube_172" results/dial-default/run.sh
set -u
here="$(cd "$(dirname "$0")" && pwd)"
bin="${BIN:-$here/../../target/release/dexco}"
all="fresh/cylinder_170 fresh/cylinder_172 fresh/prism_172 fresh/cube_172 tuning/cube_42 tuning/prism_42 tuning/cube_40"
run_one() {
    local dir="$here/${1%/*}" job="${1#*/}"
    [ -s "$dir/$job.json" ] && return
    echo "$job start $(date -u +%FT%TZ)" >> "$dir/times.txt"
    "$bin" evaluate --controller dial --object "${job%_*}" --episodes 1 --seed "${job#*_}" \
        --set episode.steps=500 --set threads=1 --set dial.samples=256 --set dial.sigma=0.5 \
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
