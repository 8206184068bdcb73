#!/usr/bin/env bash
# Copy trained checkpoints into the package as the shipped defaults (weights + JSON only).
#   bash training/ship.sh DIFFUSION_CHECKPOINT PRIOR_CHECKPOINT
set -euo pipefail
cd "$(dirname "$0")/.."
for pair in "diffusion:$1" "prior:$2"; do
  kind=${pair%%:*}; src=${pair#*:}
  dst=chairs_gen/assets/models/$kind
  rm -rf "$dst.tmp" && mkdir -p "$dst.tmp"
  install -m 0644 "$src/config.json" "$src/model.safetensors" "$dst.tmp/"  # readable by every user of an install
  rm -rf "$dst" && mv "$dst.tmp" "$dst"
  echo "$dst: $(du -sh "$dst" | cut -f1)"
done
