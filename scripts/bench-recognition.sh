#!/usr/bin/env bash
# Recognition against Open3D in one run (issue #12): the autoscan's spin-image recogniser
# (crates/autoscan/examples/recognition_bench.rs) and Open3D's FPFH + RANSAC + ICP
# (crates/autoscan/bench/open3d_fpfh.py) on the same rendered views of the catalogue's parts
# (random poses 0.6-2.5 m away, clutter, occlusion, the Bumblebee's noise), one thread each,
# scored the same way: the right size at an ADD-S under 10 % of the outside diameter.
#
#   scripts/bench-recognition.sh [TRIALS] [SEED]      (default 50 views, seed 1)
#
# Installs open3d-cpu into its own venv (.bench-venv, shared with bench-stereo.sh).
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
TRIALS=${1:-50}
SEED=${2:-1}
cd "$ROOT"
venv=$ROOT/.bench-venv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -c 'import open3d' 2>/dev/null || "$venv/bin/pip" install -q open3d-cpu
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cargo build --release -q -p hmctr-autoscan --example recognition_bench
echo "== hmctr-autoscan: spin images (one thread)"
./target/release/examples/recognition_bench --trials "$TRIALS" --seed "$SEED" --write "$work"
echo "== Open3D: FPFH + RANSAC + ICP (one thread)"
OMP_NUM_THREADS=1 "$venv/bin/python" crates/autoscan/bench/open3d_fpfh.py "$work"
