#!/usr/bin/env bash
# Is a pool of one-CPU workers worth it on this machine? One 3-seed TD3 program (tuned, stage B,
# 600 episodes) alone with every CPU, then two such programs at once, each pinned to one CPU
# with its threads capped (as `morlnav experiment --backend local` runs its workers).
# Prints both wall-clocks; the pool's throughput gain is 2 x alone / pinned.
set -euo pipefail
OUT=${OUT:-/tmp/pool_scaling}
EPISODES=${EPISODES:-600}
mkdir -p "$OUT"
run() { morlnav train --algo td3 --stage B --episodes "$EPISODES" --seeds 0,1,2 --out "$OUT/$1" --force --no-progress > /dev/null; }
t0=$(date +%s.%N); run alone; t1=$(date +%s.%N)
alone=$(echo "$t1 - $t0" | bc)
t0=$(date +%s.%N)
OMP_NUM_THREADS=1 XLA_FLAGS=--xla_cpu_multi_thread_eigen=false taskset -c 0 bash -c "$(declare -f run); EPISODES=$EPISODES OUT=$OUT run p0" &
OMP_NUM_THREADS=1 XLA_FLAGS=--xla_cpu_multi_thread_eigen=false taskset -c 1 bash -c "$(declare -f run); EPISODES=$EPISODES OUT=$OUT run p1" &
wait
t1=$(date +%s.%N)
pinned=$(echo "$t1 - $t0" | bc)
echo "one program, all CPUs: ${alone} s; two pinned one-CPU programs at once: ${pinned} s"
echo "throughput of the pool / one program: $(echo "scale=2; 2 * $alone / $pinned" | bc)"
