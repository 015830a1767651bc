#!/bin/sh
# Writes round 7's two moved designs of bez1 (docs/learning_per_cpu_hour.md § Round 7)
# as robots that `finetune_gain` and `robocraft eval` take: OUT/m1/profile.toml and
# OUT/m2/profile.toml. Each of the 64 scale factors of `robocraft space --robot bez1`
# is in m1.set / m2.set (drawn once, uniform in [0.85, 1.15]); the profile is
# bez1's with the morphology's MJCF and standing head height.
#   cargo build --release && docs/learning_per_cpu_hour/round7/make_designs.sh ../designs
#   cargo run --release --example finetune_gain -- ../designs/m2/profile.toml --config F --falls 100
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../../.." && pwd)
out=${1:?usage: make_designs.sh OUT_DIR}
bin=${ROBOCRAFT:-$root/target/release/robocraft}
for k in m1 m2; do
    mkdir -p "$out/$k"
    # shellcheck disable=SC2046 # one --set NAME=VALUE pair per line of the file
    height=$("$bin" morph --robot bez1 $(cat "$here/$k.set") --out "$out/$k/bez1_m.xml" --force |
        sed -n 's/.*standing head height \([0-9.]*\) m.*/\1/p')
    sed -e "s/^name = .*/name = \"bez1_$k\"/" -e 's/^mjcf = .*/mjcf = "bez1_m.xml"/' \
        -e "s/^standing_head_height = .*/standing_head_height = $height/" \
        "$root/assets/robots/bez1/profile.toml" > "$out/$k/profile.toml"
done
echo "wrote $out/m1 and $out/m2"
