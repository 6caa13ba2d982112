#!/usr/bin/env bash
# A Slurm job array of dexco workers: each array task runs one `dexco worker`, which claims evaluations of a
# study from the PostgreSQL store one at a time (under a lease, with a heartbeat) until the study is done.
#
#   DEXCO_STORE=postgresql://dexco@db-host:5432/dexco DEXCO_STUDY=mystudy \
#     sbatch --array=0-99%50 deploy/slurm/worker-array.sbatch
#
# runs up to 50 of 100 workers at once. sbatch passes the environment on (--export=ALL is its default).
# DEXCO: the dexco binary (default: `dexco` on PATH; on a shared file system, e.g. $HOME/dexco/target/release/dexco).
# DEXCO_LEASE: lease seconds (default 60: a worker that dies mid-evaluation loses it after a minute).
#SBATCH --job-name=dexco-worker
#SBATCH --cpus-per-task=1
#SBATCH --output=dexco-worker-%A_%a.out
set -euo pipefail
: "${DEXCO_STORE:?set DEXCO_STORE=postgresql://user@host:port/db}"
args=(worker --store "$DEXCO_STORE" --threads "${SLURM_CPUS_PER_TASK:-1}")
if [ -n "${DEXCO_STUDY:-}" ]; then args+=(--study "$DEXCO_STUDY"); fi
if [ -n "${DEXCO_LEASE:-}" ]; then args+=(--lease "$DEXCO_LEASE"); fi
echo "array task ${SLURM_ARRAY_TASK_ID:-?} of job ${SLURM_ARRAY_JOB_ID:-?} on $(hostname)"
exec "${DEXCO:-dexco}" "${args[@]}"
