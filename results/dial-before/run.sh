#!/usr/bin/env bash
# The DIAL-MPC check's "before" table: DIAL-MPC at the reference's settings (2048 samples, σ 1.0; dexco's defaults until 2026-12-23, now given explicitly) planning on the world model
# (dt 0.005, 100/50 solver iterations), baseline hand, 10 s, the nine episodes of `every_shape` (seeds 40-42).
# Each episode is ~168 M physics steps: ~50 min of two cores on a fast machine, 2 h on a slow one.
# Resumable: `evaluate --out` keeps O_S.checkpoint.json beside O_S.json; run this again and it goes on from there,
# bit for bit. Finished episodes are skipped. Needs `cargo build --release` first. Cube 40 ran in part 10
# (+4.65 rad, docs/rotation-log.md) on a machine whose files were lost, so it is not in the default list.
#   results/dial-before/run.sh            # all that are left, one after another, on both cores
#   JOBS="prism_41" results/dial-before/run.sh
set -u
here="$(cd "$(dirname "$0")" && pwd)"
bin="${BIN:-$here/../../target/release/dexco}"
for job in ${JOBS:-prism_40 cylinder_40 cube_41 prism_41 cylinder_41 cube_42 prism_42 cylinder_42}; do
    object=${job%_*}
    seed=${job#*_}
    [ -s "$here/$job.json" ] && continue
    echo "$job start $(date -u +%FT%TZ)" >> "$here/times.txt"
    "$bin" evaluate --controller dial --object "$object" --episodes 1 --seed "$seed" \
        --set episode.steps=500 --set threads="${THREADS:-2}" \
        --set plan.dt=0.005 --set plan.iterations=100 --set plan.ls_iterations=50 \
        --set dial.samples=2048 --set dial.sigma=1.0 \
        --out "$here/$job.json" 2> "$here/$job.log"
    rc=$?
    echo "$job end $(date -u +%FT%TZ) rc $rc" >> "$here/times.txt"
done
