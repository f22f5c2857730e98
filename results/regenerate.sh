#!/usr/bin/env bash
# Regenerate every committed result from the shipped problem files (a minute or two, and up to
# 15 minutes for the robust optimum of reijne2016-robust on a loaded 2-core machine):
#   bash results/regenerate.sh
# For each problems/<name>.toml: the hand-tuned profile simulated (results/<name>-handtuned),
# the optimum (results/<name>), their comparison (results/<name>-compare) and the coach export
# of the optimum (results/<name>-export).
set -euo pipefail
cd "$(dirname "$0")/.."
VAULTOPT=${VAULTOPT:-vaultopt}
for prob in problems/*.toml; do
    name=$(basename "$prob" .toml)
    "$VAULTOPT" simulate "$prob" --out "results/$name-handtuned" --force
    "$VAULTOPT" optimise "$prob" --out "results/$name" --force --quiet
    "$VAULTOPT" compare "results/$name" "results/$name-handtuned" --labels optimal,hand-tuned \
        --out "results/$name-compare" --force
    "$VAULTOPT" export "results/$name" "results/$name-handtuned" --labels optimal,hand-tuned \
        --out "results/$name-export" --force --quiet
done
# the robust optimum beside the plain one (docs/optimisation.md, "The robust optimum")
"$VAULTOPT" compare results/reijne2016-robust results/reijne2016 --labels robust,plain \
    --out results/reijne2016-robust-vs-plain --force
