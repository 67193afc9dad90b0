#!/usr/bin/env python3
"""Seconds Open3D's estimate_normals(KDTreeSearchParamKNN(30)) takes on a cloud file.

Usage: open3d_normals.py CLOUD.pcd. The peer of pcd_to_ribbons' estimation and linking in
scripts/run-benchmarks.sh; set OMP_NUM_THREADS to the threads compared. Reading the file is not
timed.
"""
import sys
import time

import open3d as o3d

cloud = o3d.io.read_point_cloud(sys.argv[1])
start = time.perf_counter()
cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(30))
print(f"{time.perf_counter() - start:.3f}")
