#!/bin/sh
# Writes round 7's two moved designs of bez1 (docs/learning_per_cpu_hour.md § Round 7)
# as robots that `finetune_gain` and `robocraft eval` take: OUT/m1/profile.toml and
# OUT/m2/profile.toml. Each of the 64 scale factors of `robocraft space --robot bez1`
# is in m1.set / m2.set (drawn once, uniform in [0.85, 1.15]); `robocraft morph`
# writes the morphology and `robocraft import` makes it a robot with bez1's names.
#   cargo build --release && docs/learning_per_cpu_hour/round7/make_designs.sh ../designs
#   cargo run --release --example finetune_gain -- ../designs/m2/profile.toml --config F --falls 100
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../../.." && pwd)
out=${1:?usage: make_designs.sh OUT_DIR}
bin=${ROBOCRAFT:-$root/target/release/robocraft}
mkdir -p "$out"
for k in m1 m2; do
    # shellcheck disable=SC2046 # one --set NAME=VALUE pair per line of the file
    "$bin" morph --robot bez1 $(cat "$here/$k.set") --out "$out/$k.morph.xml" --force >/dev/null
    "$bin" import "$out/$k.morph.xml" --name "bez1_$k" --out "$out/$k" --force \
        --profile "$root/assets/robots/bez1/profile.toml" \
        --source "bez1 with the scale factors of docs/learning_per_cpu_hour/round7/$k.set" >/dev/null
    rm "$out/$k.morph.xml"
done
echo "wrote $out/m1 and $out/m2"
