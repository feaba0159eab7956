#!/usr/bin/env bash
# Mutation testing (cosmic-ray), bounded: per target a seeded sample of N mutants (default 30)
# of the plausible-slip operators, one process, the target's own tests, numba's JIT off (a
# cached compiled kernel would hide a mutant). Usage: mutation/run.sh [TARGET ...] (default:
# adjustment kernels coplanarity lxs); N=... SEED=... to change the sample. Sessions and
# reports in mutation/out/. The files are mutated in place and restored: commit first.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-.venv/bin}
N=${N:-30}
TARGETS=${*:-adjustment kernels coplanarity lxs}
SEED=${SEED:-0}
export NUMBA_DISABLE_JIT=1 PATH="$(cd "$BIN" && pwd):$PATH"
mkdir -p mutation/out
# kernels: the Gaussian-filter part only (the particle kernels' tests take minutes without JIT)
declare -A LINES=([kernels]="src/tmmkit/filters/kernels.py:1-467")
for target in $TARGETS; do
  s=mutation/out/$target.sqlite
  rm -f "$s"
  cosmic-ray baseline "mutation/$target.toml"  # the tests must pass unmutated
  cosmic-ray init "mutation/$target.toml" "$s"
  cr-filter-operators "$s" "mutation/$target.toml"
  python mutation/sample.py "$s" "$N" --seed "$SEED" ${LINES[$target]:+--lines ${LINES[$target]}}
  cosmic-ray exec "mutation/$target.toml" "$s"
  cr-report "$s" --show-output > "mutation/out/$target.txt" || true
  tail -3 "mutation/out/$target.txt"
done
