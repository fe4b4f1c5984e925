#!/usr/bin/env bash
# Writes the UAI networks of every corridor partition of the four radish-rm
# maps (learned full model, leave-one-map-out) and of a simulated 100-corridor
# office, as the map workers ground them, for `cargo bench -p inference
# --bench partitions`. Run from the project root:
#
#   bash shared/inference/benches/partition_files.sh target/release/lintel /tmp/uai
#
# (292 files, 64 MB; the data set is read from ../shared/datasets/radish-rm.)
set -euo pipefail
L=${1:?usage: partition_files.sh LINTEL_BINARY OUT_DIR}
W=${2:?usage: partition_files.sh LINTEL_BINARY OUT_DIR}
R=../shared/datasets/radish-rm
[ -d "$R" ] || { echo "missing $R (run from the project root)" >&2; exit 1; }
mkdir -p "$W"
for m in a l n u; do
  $L train --maps $(for o in a l n u; do [ $o != $m ] && echo $R/$o.map; done) --scale 10 \
     --model launch/models/full-template.cralc --out "$W/model-$m.cralc"
  $L model ground --model "$W/model-$m.cralc" --segments $R/$m.map --scale 10 --per-partition "$W/$m"
done
$L simulate --corridors 100 --layout office --seed 1 --segments-out "$W/b100.csv"
$L train --maps $R/{a,l,n,u}.map --scale 10 --model launch/models/full-template.cralc --out "$W/model-all.cralc"
$L model ground --model "$W/model-all.cralc" --segments "$W/b100.csv" --per-partition "$W/b100"
