#!/usr/bin/env python3
"""OpenCV's StereoSGBM (MODE_SGBM_3WAY, blockSize 5, numDisparities 128, one thread) on the
pairs examples/disparity_bench.rs scores, with the same metrics, for a comparison.

    python3 -m venv /tmp/venv-stereo
    /tmp/venv-stereo/bin/pip install opencv-python-headless scikit-image
    cargo run --release -p hmctr-stereo-range --example disparity_bench -- --write /tmp/sr-mockup
    /tmp/venv-stereo/bin/python crates/stereo-range/bench/opencv_sgbm.py \
        --motorcycle /tmp/sr-motorcycle /tmp/sr-mockup
    cargo run --release -p hmctr-stereo-range --example disparity_bench -- \
        --read /tmp/sr-mockup --read /tmp/sr-motorcycle

A directory holds pairs NNNN-left.pgm, NNNN-right.pgm and their ground truth NNNN-truth.pfm
(Middlebury layout, +inf where there is none), with the RIGHT image as reference (our
camera frame is on the right lens). OpenCV's reference is the left image, so each pair is
mirrored for it: flipping both images left-right and swapping them turns a right-reference
problem into a left-reference one with the same disparities (d = left u - right u is kept),
and the result is flipped back.

--motorcycle DIR writes scikit-image's Middlebury 2014 Motorcycle pair into DIR first (grey,
mirrored and swapped the same way, since Middlebury's reference is the left image) and scores
it too. scikit-image ships it at 741 x 500 with disparities 7 ... 60 px, which fit the 128
searched as they are, so it is not scaled. Its ground truth covers occluded pixels too; they
are left out (as Middlebury's "nonocc" scores do, and as the mock-up truth does) by a z-buffer
test: a left pixel is occluded if another one with a disparity over 1 px larger lands on the
same right pixel.
"""

import argparse
import pathlib
import sys
import time

import cv2
import numpy as np


def read_pgm(path):
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.dtype != np.uint8 or image.ndim != 2:
        sys.exit(f"{path}: not an 8-bit grey PGM")
    return image


def read_pfm(path):
    data = path.read_bytes()
    header = data.split(maxsplit=4)
    if header[0] != b"Pf":
        sys.exit(f"{path}: not a greyscale PFM")
    width, height, scale = int(header[1]), int(header[2]), float(header[3])
    start = len(data) - width * height * 4
    dtype = "<f4" if scale < 0 else ">f4"
    values = np.frombuffer(data[start:], dtype=dtype).reshape(height, width)
    return np.flipud(values).astype(np.float32)


def write_pfm(path, values):
    height, width = values.shape
    values = np.where(np.isfinite(values), values, np.inf).astype("<f4")
    path.write_bytes(f"Pf\n{width} {height}\n-1.0\n".encode() + np.flipud(values).tobytes())


def load(directory):
    pairs = []
    number = 0
    while (directory / f"{number:04}-left.pgm").exists():
        stem = directory / f"{number:04}"
        pairs.append(
            (
                read_pgm(f"{stem}-left.pgm"),
                read_pgm(f"{stem}-right.pgm"),
                read_pfm(pathlib.Path(f"{stem}-truth.pfm")),
            )
        )
        number += 1
    if not pairs:
        sys.exit(f"no pairs in {directory}")
    return pairs


def matcher():
    block = 5
    return cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=128,
        blockSize=block,
        P1=8 * block * block,
        P2=32 * block * block,
        disp12MaxDiff=1,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        preFilterCap=63,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )


def right_reference(sgbm, left, right):
    """Disparity of every right pixel (NaN: none), by mirroring for OpenCV's left reference."""
    raw = sgbm.compute(np.ascontiguousarray(right[:, ::-1]), np.ascontiguousarray(left[:, ::-1]))
    disparity = raw[:, ::-1].astype(np.float32) / 16.0
    disparity[raw[:, ::-1] < 0] = np.nan
    return disparity


def score(name, pairs):
    sgbm = matcher()
    runs = -(-10 // len(pairs))
    times, cpu_times = [], []
    truth_n = bad_half = bad_one = holes = 0
    for left, right, truth in pairs:
        for _ in range(runs):
            start, cpu = time.perf_counter(), time.thread_time()
            disparity = right_reference(sgbm, left, right)
            times.append((time.perf_counter() - start) * 1e3)
            cpu_times.append((time.thread_time() - cpu) * 1e3)
        known = np.isfinite(truth)
        found = known & np.isfinite(disparity)
        error = np.abs(disparity[found] - truth[found])
        truth_n += int(known.sum())
        bad_half += int((error > 0.5).sum())
        bad_one += int((error > 1.0).sum())
        holes += int((known & ~np.isfinite(disparity)).sum())
    times.sort()
    cpu_times.sort()
    percent = lambda n: 100.0 * n / max(truth_n, 1)
    height, width = pairs[0][0].shape
    print(f"{name}: {len(pairs)} pairs {width}x{height}, OpenCV {cv2.__version__} SGBM_3WAY, 1 thread")
    median = lambda v: v[len(v) // 2]
    p90 = lambda v: v[min(len(v) * 9 // 10, len(v) - 1)]
    print(
        f"  {median(times):.1f} ms median, {p90(times):.1f} ms p90 per frame ({len(times)} runs); "
        f"CPU {median(cpu_times):.1f} ms median, {p90(cpu_times):.1f} ms p90"
    )
    print(
        f"  bad-0.5 {percent(bad_half):.2f} %  bad-1 {percent(bad_one):.2f} %  "
        f"holes {percent(holes):.2f} %  bad-0.5 + holes {percent(bad_half + holes):.2f} %"
    )


def non_occluded(disparity):
    """Middlebury left-reference truth with the pixels the right camera cannot see set to inf."""
    height, width = disparity.shape
    out = disparity.copy()
    for row, d in zip(out, disparity):
        known = np.isfinite(d)
        columns = np.nonzero(known)[0]
        target = np.rint(columns - d[known]).astype(int)
        nearest = np.full(width, -np.inf)
        inside = (target >= 0) & (target < width)
        np.maximum.at(nearest, target[inside], d[known][inside])
        hidden = np.ones(len(columns), dtype=bool)
        hidden[inside] = d[known][inside] < nearest[target[inside]] - 1.0
        row[columns[hidden]] = np.inf
    return out


def write_motorcycle(directory):
    from skimage import data

    left, right, disparity = data.stereo_motorcycle()
    grey = lambda image: cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    truth = non_occluded(disparity.astype(np.float32))
    directory.mkdir(parents=True, exist_ok=True)
    # Mirrored and swapped: the Middlebury left image becomes our right (reference) image.
    cv2.imwrite(str(directory / "0000-left.pgm"), np.ascontiguousarray(grey(right)[:, ::-1]))
    cv2.imwrite(str(directory / "0000-right.pgm"), np.ascontiguousarray(grey(left)[:, ::-1]))
    write_pfm(directory / "0000-truth.pfm", truth[:, ::-1])
    known = np.isfinite(disparity)
    print(
        f"wrote the Motorcycle pair ({left.shape[1]}x{left.shape[0]}, disparities "
        f"{disparity[known].min():.1f} ... {disparity[known].max():.1f}; "
        f"{100 * np.isfinite(truth).mean():.1f} % of pixels non-occluded with truth) to {directory}"
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dirs", nargs="*", type=pathlib.Path, help="directories of pairs to score")
    parser.add_argument("--motorcycle", type=pathlib.Path, help="write the Motorcycle pair here and score it")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    dirs = list(args.dirs)
    if args.motorcycle:
        write_motorcycle(args.motorcycle)
        dirs.append(args.motorcycle)
    for directory in dirs:
        score(str(directory), load(directory))


if __name__ == "__main__":
    main()
