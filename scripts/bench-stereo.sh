#!/usr/bin/env bash
# Dense stereo against OpenCV in one run (issue #12): our semi-global matcher
# (hmctr-stereo-range) and OpenCV's StereoSGBM (MODE_SGBM_3WAY, block 5, 128 disparities, one
# thread) on the same pairs — rendered mock-up pairs with exact ground truth and scikit-image's
# Middlebury 2014 Motorcycle pair — with the same scoring (bad-0.5 %, bad-1 %, holes %).
#
#   scripts/bench-stereo.sh [FRAMES]      (default 10 mock-up pairs)
#
# Installs opencv-python-headless and scikit-image into its own venv (.bench-venv, shared with
# bench-recognition.sh) if it lacks them.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
FRAMES=${1:-10}
cd "$ROOT"
venv=$ROOT/.bench-venv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -c 'import cv2, skimage' 2>/dev/null ||
  "$venv/bin/pip" install -q opencv-python-headless scikit-image
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cargo build --release -q -p hmctr-stereo-range --example disparity_bench
bench=./target/release/examples/disparity_bench
$bench --frames "$FRAMES" --threads 1 --write "$work/mockup" >/dev/null
echo "== OpenCV StereoSGBM (SGBM_3WAY, one thread)"
"$venv/bin/python" crates/stereo-range/bench/opencv_sgbm.py --motorcycle "$work/motorcycle" "$work/mockup"
echo "== hmctr-stereo-range (one thread)"
$bench --threads 1 --read "$work/mockup" --read "$work/motorcycle"
