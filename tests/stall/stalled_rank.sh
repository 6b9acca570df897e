#!/usr/bin/env bash
# A rank that stops (SIGSTOP) or dies (SIGKILL) in the middle of a long run must end the job, not
# hang it: `numacomp render` composites a small image over and over with a short timeout, one rank
# gets the signal after a few seconds, and the job must be over within a bound, exit non-zero and,
# for a stopped rank, say on stderr which rank gave up waiting for what.
#
#   stalled_rank.sh MPIEXEC NUMACOMP RANKS TRANSPORT STOP|KILL WORKDIR
#
# TRANSPORT mpi or shm, or cuda (with --device gpu, on a GPU machine: scripts/gpu-check).
set -u
mpiexec=$1 numacomp=$2 ranks=$3 transport=$4 sig=$5 work=$6
timeout_s=3   # the job's --timeout
bound_s=40    # how long after the signal the job may still run
mkdir -p "$work"
log="$work/log.txt"
device=()
[ "$transport" = cuda ] && device=(--device gpu)  # CUDA IPC between ranks sharing a GPU
"$mpiexec" -n "$ranks" --oversubscribe --bind-to none "$numacomp" render --width 256 --height 256 \
  --frames 100000000 --no-check --transport "$transport" "${device[@]}" --timeout "$timeout_s" \
  --out "$work" >"$log" 2>&1 &
job=$!
cleanup() {
  for p in $(pgrep -P "$job" 2>/dev/null); do kill -CONT "$p" 2>/dev/null; kill -KILL "$p" 2>/dev/null; done
  kill -KILL "$job" 2>/dev/null
}
trap cleanup EXIT
sleep 4
if ! kill -0 "$job" 2>/dev/null; then
  echo "FAIL: the job ended before the signal:"; cat "$log"; exit 1
fi
victim=$(pgrep -P "$job" | tail -1)
if [ -z "$victim" ]; then echo "FAIL: no rank process found under mpiexec"; exit 1; fi
kill -"$sig" "$victim"
echo "sent SIG$sig to rank process $victim of $ranks ($transport)"
t=0
while kill -0 "$job" 2>/dev/null && [ "$t" -lt $((bound_s * 10)) ]; do
  sleep 0.1
  t=$((t + 1))
done
if kill -0 "$job" 2>/dev/null; then
  echo "FAIL: the job still runs ${bound_s} s after SIG$sig of one rank"; tail -20 "$log"; exit 1
fi
wait "$job"
rc=$?
echo "job ended after $((t / 10)).$((t % 10)) s with exit status $rc"
if [ "$rc" -eq 0 ]; then echo "FAIL: exit status 0"; tail -20 "$log"; exit 1; fi
if [ "$sig" = STOP ] && ! grep -q "numacomp: rank [0-9]*: no progress for" "$log"; then
  echo "FAIL: no rank said what it waited for:"; tail -20 "$log"; exit 1
fi
if grep -qi "core dumped" "$log"; then echo "FAIL: a core was dumped"; exit 1; fi
grep "numacomp: rank" "$log" | head -4
echo PASS
