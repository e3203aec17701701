#!/usr/bin/python3
"""TSDF integration speed and surface agreement, PanopticVDB vs Open3D, measured in one run.

For each voxel size, runs `panopticvdb reconstruct` (TSDF only) and Open3D's VoxelBlockGrid
(scripts/open3d_baseline.py) on the same frames with the same truncation and depth range,
alternating the two `--rounds` times, and reports ms per frame of integration work (ours:
preprocess + band + integrate; Open3D: compute_unique_block_coordinates + integrate; file
reading excluded on both sides), their ratio, and the mean distance between the surfaces.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))


def run_ours(cli, seq, out, vs, trunc, frames, extra):
    cmd = [cli, "reconstruct", "--sequence", seq, "--out", out, "--voxel-size", str(vs), "--truncation",
           str(trunc), "--max-frames", str(frames), "--no-color"] + extra
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    r = json.load(open(os.path.join(out, "report.json")))
    t = r["timings_ms_per_frame"]
    return t["preprocess"] + t["band"] + t["integrate"], r


def run_open3d(seq, vs, trunc, frames, cloud):
    out = subprocess.run([sys.executable, os.path.join(HERE, "open3d_baseline.py"), "--sequence", seq, "--voxel-size",
                          str(vs), "--truncation", str(trunc), "--max-frames", str(frames), "--no-color",
                          "--out-cloud", cloud], check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])["ms_per_frame"]


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cli", default=os.path.join(HERE, "..", "build", "apps", "panopticvdb"))
    ap.add_argument("--sequence", default=os.path.join(HERE, "..", "..", "shared", "data", "7scenes-1000"))
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--voxel-sizes", default="0.02,0.05")
    ap.add_argument("--truncation-voxels", type=float, default=4)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--json")
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for vs in [float(v) for v in a.voxel_sizes.split(",")]:
            trunc = a.truncation_voxels * vs
            ours, theirs = [], []
            for _ in range(a.rounds):
                ms, report = run_ours(a.cli, a.sequence, os.path.join(tmp, "ours"), vs, trunc, a.frames, [])
                ours.append(ms)
                theirs.append(run_open3d(a.sequence, vs, trunc, a.frames, os.path.join(tmp, "o3d.ply")))
            dist = json.loads(subprocess.run([sys.executable, os.path.join(HERE, "compare_surfaces.py"),
                                              os.path.join(tmp, "ours", "mesh.ply"), os.path.join(tmp, "o3d.ply")],
                                             check=True, capture_output=True, text=True).stdout)
            row = {"voxel_size": vs, "truncation": trunc, "frames": a.frames, "ours_ms": min(ours),
                   "open3d_ms": min(theirs), "ratio": min(ours) / min(theirs),
                   "ours_to_open3d_mean_m": dist["a_to_b"]["mean"], "open3d_to_ours_mean_m": dist["b_to_a"]["mean"],
                   "observed_voxels": report["map"]["observed_voxels"],
                   "core_bytes_per_allocated_voxel": report["map"]["core_bytes_per_allocated_voxel"]}
            rows.append(row)
    print("| voxel | ours ms/frame | Open3D ms/frame | ours/Open3D | mesh->O3D mean | O3D->mesh mean |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['voxel_size']*100:g} cm | {r['ours_ms']:.2f} | {r['open3d_ms']:.2f} | {r['ratio']:.2f} | "
              f"{r['ours_to_open3d_mean_m']*1000:.1f} mm | {r['open3d_to_ours_mean_m']*1000:.1f} mm |")
    if a.json:
        with open(a.json + ".tmp", "w") as f:
            json.dump(rows, f, indent=1)
        os.replace(a.json + ".tmp", a.json)


if __name__ == "__main__":
    main()
