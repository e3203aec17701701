#!/usr/bin/python3
"""Mean nearest-neighbour distance between two surfaces' points, both directions.

Each input is a PLY mesh or point cloud (only vertices are used). Points of each side farther
than --max-distance from the other side are counted as outside overlap and reported separately,
so a partial reconstruction does not dominate the mean.
"""
import argparse
import json

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree


def points(path):
    pcd = o3d.io.read_point_cloud(path)
    return np.asarray(pcd.points)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--max-distance", type=float, default=0.2)
    args = ap.parse_args()
    pa, pb = points(args.a), points(args.b)
    out = {"points_a": len(pa), "points_b": len(pb)}
    for name, src, dst in (("a_to_b", pa, pb), ("b_to_a", pb, pa)):
        d, _ = cKDTree(dst).query(src)
        inside = d <= args.max_distance
        out[name] = {"mean": float(d[inside].mean()), "median": float(np.median(d[inside])),
                     "fraction_within": float(inside.mean())}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
