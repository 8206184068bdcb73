#!/usr/bin/env bash
# (b) The CHAIRS paper's experiment on the synthetic recipes: the same model trained on
# chairs-like data (articulated objects, many of them) and on couch-like data (4 rigid objects,
# the same number of interactions), compared on the chairs-like test split (report.md has a
# table over all test objects and one over the articulated ones; per-object rows in results.json)
# and on 16 held-out articulated objects (the articulated-test recipe: the test split holds few).
#   bash demos/paper_experiment.sh [OUT_DIR] [OBJECTS] [PER_OBJECT] [STEPS]
# CPU size by default (30 objects x 100 interactions, 1500 steps); the full recipe is
# OBJECTS=60 PER_OBJECT=200 (and more steps).
set -euo pipefail
out=${1:-runs/paper}
objects=${2:-30}
per_object=${3:-100}
steps=${4:-1500}
chairs-gen data synth --recipe chairs-like --out "$out/chairs-like" --objects "$objects" --per-object "$per_object"
chairs-gen data synth --recipe couch-like --out "$out/couch-like" --per-object $(( objects * per_object / 4 ))
chairs-gen data synth --recipe articulated-test --out "$out/articulated-test"
for data in chairs-like couch-like; do
  [ -d "$out/train_$data/checkpoint" ] && continue
  chairs-gen train diffusion --config training/diffusion.toml --data "$out/$data" --out "$out/train_$data" \
    --set train.steps="$steps" train.validate=false
done
chairs-gen compare --run chairs-like="$out/train_chairs-like/checkpoint" couch-like="$out/train_couch-like/checkpoint" \
  --data "$out/chairs-like" --split test --n 16 --out "$out/report"
chairs-gen compare --run chairs-like="$out/train_chairs-like/checkpoint" couch-like="$out/train_couch-like/checkpoint" \
  --data "$out/articulated-test" --split test --n 16 --out "$out/report_articulated"
echo "reports: $out/report/report.md $out/report_articulated/report.md"
