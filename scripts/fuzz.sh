#!/usr/bin/env bash
# Longer runs of the property-based fuzzers than CI does: the ONNX reader and
# importer on mutated real models and hand-built graphs, hostile link, robot
# and crowd configurations, and RS-16 packet streams.
#   scripts/fuzz.sh            # 20000 cases per property
#   scripts/fuzz.sh 200000     # more
# A failure prints proptest's minimal failing input; proptest also keeps it
# under proptest-regressions/ next to the test, and it is replayed first on
# every later run: commit that file with the fix.
set -euo pipefail
cases="${1:-20000}"
cd "$(dirname "$0")/.."
export SHEEPDOG_FUZZ_CASES="$cases"
cargo test -p sheepdog-engine --test onnx_hostile mutated
cargo test -p sheepdog-robot-io --test hostile_fuzz
