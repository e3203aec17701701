#!/usr/bin/python3
"""Open3D VoxelBlockGrid (CPU) TSDF integration of the same frames PanopticVDB integrates.

Reads a 7-Scenes or ScanNet-export sequence, integrates depth (+colour) with the given voxel size,
truncation and depth range, reports mean ms per frame (integration only, frames preloaded), and
writes the surface as a point cloud (extract_point_cloud; Debian's 0.16 extract_triangle_mesh can
abort on 2 cm maps). Uses Debian's python3-open3d.

--end-to-end instead times Open3D's own loop as a user runs it: per frame the pose file,
o3d.t.io.read_image of depth (and colour), block coordinates and integration, nothing preloaded;
it reports that loop's ms per frame and frames/s (the Python and Open3D start-up before the loop is
left out, and is in `startup_s`).
"""
import argparse
import glob
import json
import os
import sys
import time

T_START = time.perf_counter()

import numpy as np  # noqa: E402
import open3d as o3d  # noqa: E402
import open3d.core as o3c  # noqa: E402


def frames(seq):
    if os.path.isdir(os.path.join(seq, "depth")):
        nums = sorted(int(os.path.basename(p)[:-4]) for p in glob.glob(os.path.join(seq, "depth", "*.png")))
        k = np.loadtxt(os.path.join(seq, "intrinsic", "intrinsic_depth.txt"))[:3, :3]
        return k, [(os.path.join(seq, "depth", f"{n}.png"), os.path.join(seq, "color", f"{n}.jpg"),
                    os.path.join(seq, "pose", f"{n}.txt")) for n in nums]
    nums = sorted(int(os.path.basename(p)[6:12]) for p in glob.glob(os.path.join(seq, "frame-*.depth.png")))
    k = np.loadtxt(os.path.join(seq, "camera-intrinsics.txt"))
    return k, [(os.path.join(seq, f"frame-{n:06d}.depth.png"), os.path.join(seq, f"frame-{n:06d}.color.jpg"),
                os.path.join(seq, f"frame-{n:06d}.pose.txt")) for n in nums]


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sequence", required=True)
    ap.add_argument("--voxel-size", type=float, default=0.05)
    ap.add_argument("--truncation", type=float, default=0.0, help="metres (default 4 voxels)")
    ap.add_argument("--depth-min", type=float, default=0.1)
    ap.add_argument("--depth-max", type=float, default=5.0)
    ap.add_argument("--max-frames", type=int, default=0)
    ap.add_argument("--no-color", action="store_true")
    ap.add_argument("--out-cloud", help="write the surface point cloud (.ply)")
    ap.add_argument("--json", help="write timings as JSON")
    ap.add_argument("--end-to-end", action="store_true",
                    help="time reading + decoding + integration per frame, nothing preloaded")
    a = ap.parse_args()
    trunc = a.truncation if a.truncation > 0 else 4 * a.voxel_size
    K, items = frames(a.sequence)
    if a.max_frames > 0:
        items = items[: a.max_frames]
    intr = o3c.Tensor(K, o3c.float64)
    device = o3c.Device("CPU:0")
    names, dtypes, channels = ("tsdf", "weight"), (o3c.float32, o3c.float32), ((1), (1))
    if not a.no_color:
        names, dtypes, channels = names + ("color",), dtypes + (o3c.float32,), channels + ((3),)
    vbg = o3d.t.geometry.VoxelBlockGrid(names, dtypes, channels, voxel_size=a.voxel_size,
                                        block_resolution=8, block_count=200000, device=device)
    if a.end_to_end:
        result = end_to_end(a, vbg, intr, items, trunc)
        finish(a, vbg, result)
        return 0
    loaded = []
    for d, c, p in items:
        pose = np.loadtxt(p)
        if not np.all(np.isfinite(pose)):
            continue
        depth = o3d.t.io.read_image(d)
        color = None if a.no_color else o3d.t.io.read_image(c)
        loaded.append((depth, color, np.linalg.inv(pose)))
    times = []
    for depth, color, extrinsic in loaded:
        ext = o3c.Tensor(extrinsic, o3c.float64)
        t0 = time.perf_counter()
        blocks = vbg.compute_unique_block_coordinates(depth, intr, ext, 1000.0, a.depth_max, trunc / a.voxel_size)
        if color is None:
            vbg.integrate(blocks, depth, intr, ext, 1000.0, a.depth_max, trunc / a.voxel_size)
        else:
            vbg.integrate(blocks, depth, color, intr, intr, ext, 1000.0, a.depth_max, trunc / a.voxel_size)
        times.append(time.perf_counter() - t0)
    result = {"frames": len(times), "ms_per_frame": 1000 * float(np.mean(times)),
              "ms_per_frame_median": 1000 * float(np.median(times)), "voxel_size": a.voxel_size,
              "truncation": trunc}
    finish(a, vbg, result)
    return 0


def end_to_end(a, vbg, intr, items, trunc):
    """Open3D's loop as a user writes it: read, decode, integrate, frame after frame."""
    startup = time.perf_counter() - T_START
    t0 = time.perf_counter()
    frames = 0
    for d, c, p in items:
        pose = np.loadtxt(p)
        if not np.all(np.isfinite(pose)):
            continue
        depth = o3d.t.io.read_image(d)
        ext = o3c.Tensor(np.linalg.inv(pose), o3c.float64)
        blocks = vbg.compute_unique_block_coordinates(depth, intr, ext, 1000.0, a.depth_max, trunc / a.voxel_size)
        if a.no_color:
            vbg.integrate(blocks, depth, intr, ext, 1000.0, a.depth_max, trunc / a.voxel_size)
        else:
            color = o3d.t.io.read_image(c)
            vbg.integrate(blocks, depth, color, intr, intr, ext, 1000.0, a.depth_max, trunc / a.voxel_size)
        frames += 1
    loop = time.perf_counter() - t0
    return {"frames": frames, "end_to_end": True, "ms_per_frame": 1000 * loop / max(frames, 1),
            "frames_per_second": frames / loop if loop > 0 else 0.0, "loop_s": loop, "startup_s": startup,
            "voxel_size": a.voxel_size, "truncation": trunc}


def finish(a, vbg, result):
    if a.out_cloud:
        pcd = vbg.extract_point_cloud()
        o3d.t.io.write_point_cloud(a.out_cloud, pcd)
        result["points"] = int(pcd.point.positions.shape[0])
    print(json.dumps(result))
    if a.json:
        with open(a.json + ".tmp", "w") as f:
            json.dump(result, f, indent=1)
        os.replace(a.json + ".tmp", a.json)


if __name__ == "__main__":
    sys.exit(main())
