#!/usr/bin/env bash
# (c) The ablations, at CPU size, on one chairs-like dataset:
#   per-joint tokens (training/diffusion.toml) vs the SceneDiffuser flat baseline
#   (training/diffusion_scenediffuser.toml); guidance on/off and filter on/off (the evaluate
#   variants); the prior with and without the contrastive term (benchmarks/prior_ablation.py).
#   bash demos/ablations.sh DATA_DIR [OUT_DIR] [STEPS]
set -euo pipefail
data=${1:?usage: ablations.sh DATA_DIR [OUT_DIR] [STEPS]}
out=${2:-runs/ablations}
steps=${3:-1500}
for recipe in diffusion diffusion_scenediffuser; do
  [ -d "$out/$recipe/checkpoint" ] && continue
  chairs-gen train diffusion --config "training/$recipe.toml" --data "$data" --out "$out/$recipe" \
    --set train.steps="$steps" train.validate=false
done
# the Python chairs-gen runs with (its environment's, activated or not)
"$(dirname "$(command -v chairs-gen)")/python" benchmarks/prior_ablation.py --data "$data" --out "$out/prior"
chairs-gen compare --run per-joint="$out/diffusion/checkpoint" scenediffuser="$out/diffusion_scenediffuser/checkpoint" \
  --data "$data" --split test --n 16 --variant plain guided filtered guided+filtered --out "$out/report"
echo "report: $out/report/report.md; prior: $out/prior/ablation.json"
