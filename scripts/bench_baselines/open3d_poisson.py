#!/usr/bin/python3
"""Baseline for bench/poisson_mesh: Open3D's screened Poisson (Kazhdan) + density trim.

Reads an oriented point cloud (PLY with normals), runs
open3d.geometry.TriangleMesh.create_from_point_cloud_poisson at --depth (8) and removes the vertices whose
density is below the --trim-quantile (0.01) quantile of all densities (Open3D's tutorial recipe), writes the
mesh (PLY) and prints one JSON line: the seconds of reconstruction + trim only (reading and writing excluded),
the thread count, vertices, faces. Benchmark use only: the product never imports Open3D.
"""
import argparse
import json
import sys
import time


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("points", help="oriented point cloud (PLY with nx, ny, nz)")
    ap.add_argument("-o", "--output", required=True, help="output mesh (PLY)")
    ap.add_argument("--depth", type=int, default=8)
    ap.add_argument("--trim-quantile", type=float, default=0.01)
    a = ap.parse_args()
    try:
        import numpy as np
        import open3d as o3d
    except ImportError as e:
        sys.exit("open3d_poisson.py: %s (install python3-open3d: scripts/install_deps.sh --bench)" % e)
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    pcd = o3d.io.read_point_cloud(a.points)
    if len(pcd.points) == 0 or not pcd.has_normals():
        sys.exit("open3d_poisson.py: %s: no points or no normals" % a.points)
    t0 = time.perf_counter()
    mesh, densities = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pcd, depth=a.depth)
    densities = np.asarray(densities)
    mesh.remove_vertices_by_mask(densities < np.quantile(densities, a.trim_quantile))
    seconds = time.perf_counter() - t0
    o3d.io.write_triangle_mesh(a.output, mesh, write_ascii=False)
    print(json.dumps({"seconds": seconds, "depth": a.depth, "trim_quantile": a.trim_quantile,
                      "points": len(pcd.points), "vertices": len(mesh.vertices),
                      "faces": len(mesh.triangles), "watertight": bool(mesh.is_watertight()),
                      "open3d": o3d.__version__}))


if __name__ == "__main__":
    main()
