#!/usr/bin/python3
"""Baseline for bench_global_registration: Open3D's FPFH + RANSAC + point-to-plane ICP
(FIELD_NOTES.md recipe at voxel v: normals 2v, FPFH 5v, distance 1.5v, ransac_n 3,
edge-length checker 0.9 and distance checker, 100000 iterations / 0.999 confidence,
then ICP at 0.4v) on the real bunny scan pairs, timed per pair on this machine.
Prints one JSON object: per pair seconds, rotation and translation error against bun.conf.

Usage: open3d_ransac_baseline.py BUNNY_DIR VOXEL [REPEATS]
Needs Debian's python3-open3d (scripts/bench.sh installs it: scripts/bench_baselines/packages.txt)."""
import json, sys, time
import numpy as np
import open3d as o3d

bunny, voxel = sys.argv[1], float(sys.argv[2])
repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 1

def conf():
    out = {}
    for line in open(f"{bunny}/bun.conf"):
        f = line.split()
        if len(f) == 9 and f[0] == "bmesh":
            tx, ty, tz, qx, qy, qz, qw = map(float, f[2:])
            r = o3d.geometry.get_rotation_matrix_from_quaternion([qw, qx, qy, qz]).T
            m = np.eye(4); m[:3, :3] = r; m[:3, 3] = [tx, ty, tz]
            out[f[1]] = m
    return out

def prep(pcd):
    down = pcd.voxel_down_sample(voxel)
    down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
    down.orient_normals_towards_camera_location([0, 0, 1])
    fpfh = o3d.pipelines.registration.compute_fpfh_feature(
        down, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
    return down, fpfh

def align(src, dst):
    s, sf = prep(src); d, df = prep(dst)
    dist = 1.5 * voxel
    reg = o3d.pipelines.registration
    r = reg.registration_ransac_based_on_feature_matching(
        s, d, sf, df, True, dist, reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(dist)],
        reg.RANSACConvergenceCriteria(100000, 0.999))
    icp = reg.registration_icp(src, dst, 0.4 * voxel, r.transformation, reg.TransformationEstimationPointToPlane())
    return icp.transformation

c = conf()
scans = {}
for f in ["bun000.ply", "bun045.ply", "bun090.ply"]:
    p = o3d.io.read_point_cloud(f"{bunny}/{f}")
    p.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
    p.orient_normals_towards_camera_location([0, 0, 1])
    scans[f] = p
pairs = [("bun045.ply", "bun000.ply"), ("bun000.ply", "bun045.ply"), ("bun090.ply", "bun045.ply"),
         ("bun045.ply", "bun090.ply"), ("bun000.ply", "bun090.ply"), ("bun090.ply", "bun000.ply")]
o3d.utility.random.seed(1) if hasattr(o3d.utility, "random") else None
out = []
for a, b in pairs:
    truth = np.linalg.inv(c[b]) @ c[a]
    centre = np.asarray(scans[a].points).mean(0)
    for _ in range(repeats):
        t0 = time.perf_counter()
        est = align(scans[a], scans[b])
        sec = time.perf_counter() - t0
        rel = est[:3, :3].T @ truth[:3, :3]
        rot = float(np.degrees(np.arccos(np.clip((np.trace(rel) - 1) / 2, -1, 1))))
        tr = float(np.linalg.norm((est[:3, :3] @ centre + est[:3, 3]) - (truth[:3, :3] @ centre + truth[:3, 3])))
        out.append({"pair": f"{a} -> {b}", "seconds": sec, "rot_deg": rot, "trans_m": tr})
print(json.dumps({"voxel": voxel, "pairs": out}))
