#!/usr/bin/env python3
"""The recognition bench's peer (issue #12): Open3D's FPFH features + RANSAC on feature
matches + point-to-plane ICP, on the views examples/recognition_bench.rs wrote with --write,
scored as that bench scores its own matcher.

    scripts/bench-recognition.sh [TRIALS]        (installs open3d into .bench-venv)

For each view the part's kind is known and every size of it is registered against the whole
view's surface; the size with the best ICP fitness (the fraction of the model's points with a
scene point within the correspondence distance; ties: the lower inlier RMSE) is the answer.
Success: the right size, at an ADD-S under 10 % of the outside diameter: the mean, over the
model's vertices placed by the estimate, of the distance to the closest vertex placed by the
truth (as hmctr_spin_images::add_s). One thread (OMP_NUM_THREADS=1, set by the script).

The parameters follow Open3D's global registration tutorial at the bench's 4 mm voxels:
normals from the meshes, FPFH radius 5 voxels (max 100 neighbours), mutual filter, 1.5-voxel
correspondence distance, edge-length 0.9 and distance checkers, 100 000 iterations at
confidence 0.999.
"""

import argparse
import pathlib
import time

import numpy as np
import open3d as o3d

VOXEL = 0.004
BOUND = 0.1


def cloud(path):
    mesh = o3d.io.read_triangle_mesh(str(path))
    pcd = o3d.geometry.PointCloud(mesh.vertices)
    if mesh.has_vertex_normals():
        pcd.normals = mesh.vertex_normals
    else:
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * VOXEL, max_nn=30))
    finite = np.isfinite(np.asarray(pcd.points)).all(axis=1)
    return pcd.select_by_index(np.flatnonzero(finite))


def fpfh(pcd):
    return o3d.pipelines.registration.compute_fpfh_feature(
        pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * VOXEL, max_nn=100)
    )


def register(model, model_f, scene, scene_f):
    reg = o3d.pipelines.registration
    dist = 1.5 * VOXEL
    coarse = reg.registration_ransac_based_on_feature_matching(
        model,
        scene,
        model_f,
        scene_f,
        True,
        dist,
        reg.TransformationEstimationPointToPoint(False),
        3,
        [
            reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
            reg.CorrespondenceCheckerBasedOnDistance(dist),
        ],
        reg.RANSACConvergenceCriteria(100000, 0.999),
    )
    fine = reg.registration_icp(
        model, scene, dist, coarse.transformation, reg.TransformationEstimationPointToPlane()
    )
    return fine


def pose(p, q):
    """4x4 from a position and a w x y z quaternion."""
    w, x, y, z = q
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = p
    return t


def add_s(points, truth, estimate):
    placed_truth = points @ truth[:3, :3].T + truth[:3, 3]
    placed_est = points @ estimate[:3, :3].T + estimate[:3, 3]
    tree = o3d.geometry.KDTreeFlann(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(placed_truth)))
    total = 0.0
    for p in placed_est:
        _, _, d2 = tree.search_knn_vector_3d(p, 1)
        total += np.sqrt(d2[0])
    return total / len(points)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", type=pathlib.Path)
    a = ap.parse_args()
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    sizes = sorted({p.stem.split("-", 1)[1] for p in (a.dir / "models").glob("*.ply")}, key=float)
    models = {}
    for p in (a.dir / "models").glob("*.ply"):
        kind, size = p.stem.split("-", 1)
        pcd = cloud(p)
        models[(kind, size)] = (pcd, fpfh(pcd), np.asarray(pcd.points))
    tally = {}
    print("trial kind     size  found                     ADD-S mm  bound mm  ms    ok")
    for line in (a.dir / "truth.txt").read_text().splitlines():
        f = line.split()
        n, kind, size, od = f[0], f[1], f[2], float(f[3])
        truth = pose([float(v) for v in f[4:7]], [float(v) for v in f[7:11]])
        scene = cloud(a.dir / "views" / f"{n}.ply")
        t0 = time.perf_counter()
        scene_f = fpfh(scene)
        best = None
        for s in sizes:
            if (kind, s) not in models:
                continue
            model, model_f, _ = models[(kind, s)]
            r = register(model, model_f, scene, scene_f)
            key = (r.fitness, -r.inlier_rmse)
            if best is None or key > best[0]:
                best = (key, s, r)
        ms = (time.perf_counter() - t0) * 1e3
        (fitness, _), got, r = best
        err = add_s(models[(kind, size)][2], truth, r.transformation)
        ok = got == size and err < BOUND * od
        t = tally.setdefault(kind, [0, 0, []])
        t[0] += ok
        t[1] += 1
        t[2].append(ms)
        print(
            f"{n:>5} {kind:<8} {size:>4}  {got + ' in, fitness ' + format(fitness, '.2f'):<24}  "
            f"{err * 1e3:>8.1f}  {BOUND * od * 1e3:>8.1f}  {ms:>5.0f} {'yes' if ok else 'no'}"
        )
    print("\nkind      trials  success  median ms  p90 ms")
    all_ok, all_n, all_ms = 0, 0, []
    for kind, (ok, n, ms) in tally.items():
        ms.sort()
        print(
            f"{kind:<8}  {n:>6}  {100 * ok / n:>6.0f} %  {np.percentile(ms, 50):>9.0f}  "
            f"{np.percentile(ms, 90):>6.0f}"
        )
        all_ok, all_n, all_ms = all_ok + ok, all_n + n, all_ms + ms
    print(
        f"{'all':<8}  {all_n:>6}  {100 * all_ok / max(all_n, 1):>6.0f} %  "
        f"{np.percentile(all_ms, 50):>9.0f}  {np.percentile(all_ms, 90):>6.0f}"
    )


if __name__ == "__main__":
    main()
