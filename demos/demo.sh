#!/usr/bin/env bash
# End-to-end demo: sample the shipped models on procedural chairs (demo.rrd), then generate a
# small procedural library of articulated sittable objects, print what they are, and write rerun
# recordings of them (one static, one sweeping the office chair's recline over a timeline).
set -euo pipefail
out=${1:-demo_out}
rm -rf "$out"
mkdir -p "$out"
# the shipped models on five procedural chairs (builds the open body first if needed)
chairs-gen demo --rrd "$out/demo.rrd"
echo
chairs-gen objects generate --out "$out/objects" --n 10 --seed 0
for dir in "$out"/objects/*/; do
  chairs-gen objects info "$dir" | head -1
done
office=$(ls -d "$out"/objects/office_chair_* | head -1)
recliner=$(ls -d "$out"/objects/recliner_* | head -1)
echo
chairs-gen objects info "$office" --state back_recline=0.3 seat_lift=0.03
chairs-gen objects view "$office" --rrd "$out/office_chair_recline.rrd" --sweep back_recline
chairs-gen objects view "$recliner" --rrd "$out/recliner_footrest.rrd" --sweep footrest_swing
chairs-gen objects view "$(ls -d "$out"/objects/sofa_* | head -1)" --rrd "$out/sofa.rrd"
echo
# the open SMPL-X-structured body (built once from anny: ~2 minutes the very first time)
chairs-gen body build
chairs-gen body info | head -1
echo
echo "open the recordings with: rerun $out/office_chair_recline.rrd   (or any .rrd in $out)"
