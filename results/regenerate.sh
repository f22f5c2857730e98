#!/usr/bin/env bash
# Regenerate every committed result from the shipped problem files (the robust optimum of
# reijne2016-robust takes up to its 1200 s time limit on a loaded 2-core machine):
#   bash results/regenerate.sh                      (VAULTOPT=.venv/bin/vaultopt to choose the CLI)
# For each problems/<name>.toml: the optimum (results/<name>) and its coach export
# (results/<name>-export); for a problem with a hand-tuned [torques] profile also that profile
# simulated (results/<name>-handtuned), the comparison of the two (results/<name>-compare) and an
# export of both. Then the four-segment thesis athlete against the two-segment one
# (results/reijne2016-4seg-vs-2seg); then the pole-with-a-spring table of thesis 7.3
# (results/reijne2016-spring-thesis.md; PYTHON: the interpreter with vaultopt installed).
# A few minutes for the plain problems; the spring problems, whose optimiser may run to its
# 300 s time limit, take longer.
#
# Then the sweeps of docs/sweeps.md, technique kept and re-optimised:
#   results/reijne2016-sweep-stiffness   thesis fig. 6.8 redone: B = 2222, 2522, 2822 N m^2
#   results/reijne2016-sweep-speed       thesis fig. 6.9 redone: takeoff.vx = -7.7, -8.7, -9.7 m/s
#   results/reijne2016-pole-map          stiffness x length map for the reference athlete
# The 1-D sweeps take 1-2 minutes. The map's grid is set by POLE_MAP_STIFFNESS and
# POLE_MAP_LENGTH (START:STOP:N, as --vary takes it); the default is the 11 x 8 grid of
# docs/sweeps.md, the shipped one (~3 minutes on 2 cores: ~1 s per valid point, 2-30 s per
# point without a valid vault); the shipped map's grid is in results/reijne2016-pole-map/sweep.json. SWEEP_WORKERS sets the
# worker processes (default: the cores). SWEEP_RESUME=1 keeps the finished points of a sweep
# directory of the same grid (docs/sweeps.md, "Resume"; without it every sweep starts over).
# SKIP_SWEEPS=1 regenerates the single results only.
# problems/reijne2016-realistic.toml (the plant loss and the limits of docs/optimisation.md
# "A realistic problem") gives results/reijne2016-realistic*.
set -euo pipefail
cd "$(dirname "$0")/.."
VAULTOPT=${VAULTOPT:-vaultopt}
POLE_MAP_STIFFNESS=${POLE_MAP_STIFFNESS:-2200:3200:11}
POLE_MAP_LENGTH=${POLE_MAP_LENGTH:-4.3:5.0:8}
workers=()
if [[ -n "${SWEEP_WORKERS:-}" ]]; then workers=(--workers "$SWEEP_WORKERS"); fi
force=(--force)
if [[ "${SWEEP_RESUME:-}" == 1 ]]; then force=(); fi
for prob in problems/*.toml; do
    name=$(basename "$prob" .toml)
    # the robust optimum: its own steps below (after results/reijne2016 exists)
    if [[ "$name" == reijne2016-robust* ]]; then continue; fi
    # a problem without a valid vault (some spring runs) still writes its closest vault
    "$VAULTOPT" optimise "$prob" --out "results/$name" --force --quiet \
        || echo "regenerate.sh: $name: no valid vault (the closest one is written)" >&2
    if grep -q '^\[torques\]' "$prob"; then
        "$VAULTOPT" simulate "$prob" --out "results/$name-handtuned" --force
        "$VAULTOPT" compare "results/$name" "results/$name-handtuned" --labels optimal,hand-tuned \
            --out "results/$name-compare" --force
        "$VAULTOPT" export "results/$name" "results/$name-handtuned" --labels optimal,hand-tuned \
            --out "results/$name-export" --force --quiet
    else
        "$VAULTOPT" export "results/$name" --labels optimal --out "results/$name-export" \
            --force --quiet
    fi
done
"$VAULTOPT" compare results/reijne2016-4seg results/reijne2016 --labels 4-segment,2-segment \
    --out results/reijne2016-4seg-vs-2seg --force
# thesis 7.3's numbers for the pole with a spring, measured on the hand-tuned vaults
"${PYTHON:-python3}" problems/tools/spring_thesis_compare.py \
    --out results/reijne2016-spring-thesis.json > results/reijne2016-spring-thesis.md
# the robust optimum (docs/optimisation.md, "The robust optimum"), beside the plain one (compare
# and the coach report, PNG figures only), and its robustness to perturbations not in its
# scenario set (bench/robust_offset.py: torques -/+3 % and -/+8 %, the profile -/+10 ms)
# (reijne2016-robust: the defaults, no valid profile found, the closest is written;
# reijne2016-robust-half: half the perturbations, a verified robust optimum)
for name in reijne2016-robust reijne2016-robust-half; do
    "$VAULTOPT" optimise "problems/$name.toml" --out "results/$name" --force --quiet \
        || echo "regenerate.sh: $name: no robust optimum (the closest is written)" >&2
    "$VAULTOPT" compare "results/$name" results/reijne2016 --labels robust,plain \
        --out "results/$name-vs-plain" --vector none --force
    "$VAULTOPT" export "results/$name" results/reijne2016 --labels robust,plain \
        --out "results/$name-export" --vector none --no-animation --force --quiet
    "${PYTHON:-python3}" bench/robust_offset.py "results/$name" results/reijne2016 \
        --csv "results/$name-offset.csv" > /dev/null
done
if [[ "${SKIP_SWEEPS:-}" == 1 ]]; then exit 0; fi
"$VAULTOPT" sweep problems/reijne2016.toml --vary pole.stiffness=2222,2522,2822 \
    --technique both "${workers[@]}" --out results/reijne2016-sweep-stiffness "${force[@]}" --quiet
"$VAULTOPT" sweep problems/reijne2016.toml --vary takeoff.vx=-7.7,-8.7,-9.7 \
    --technique both "${workers[@]}" --out results/reijne2016-sweep-speed "${force[@]}" --quiet
"$VAULTOPT" sweep problems/reijne2016.toml --vary "pole.stiffness=$POLE_MAP_STIFFNESS" \
    --vary "pole.length=$POLE_MAP_LENGTH" --technique both "${workers[@]}" \
    --out results/reijne2016-pole-map "${force[@]}" --quiet
