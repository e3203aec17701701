#!/usr/bin/python3
"""PQ and per-stage time of the panoptic pipeline across voxel sizes and association settings.

Runs `panopticvdb reconstruct` on a ScanNet-layout sequence for every (voxel size, setting) pair
and `panopticvdb evaluate` on its map against ScanNet ground truth, then prints one markdown
table: PQ/SQ/RQ (all, things, stuff) and ms per frame for integration (band + integrate),
association and voting. Settings: oracle (scannet-gt labels), hungarian and greedy on the
predicted COCO panoptic segmentation, with the threshold rules given.
"""
import argparse
import json
import os
import subprocess

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..", "..", "shared", "data")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cli", default=os.path.join(HERE, "..", "build", "apps", "panopticvdb"))
    ap.add_argument("--sequence", default=os.path.join(DATA, "scannet-sim-scene0000_00"))
    ap.add_argument("--gt", default=os.path.join(DATA, "scannet-scene0000_00-gt"))
    ap.add_argument("--scene", default="scene0000_00")
    ap.add_argument("--label-map", default=None, help="default: GT/scannet-labels.v1.combined.tsv")
    ap.add_argument("--voxel-sizes", default="0.024,0.05,0.10")
    ap.add_argument("--scales", default="1,1,1", help="input scale per voxel size")
    ap.add_argument("--settings", default="oracle,hungarian:paper,hungarian:released,greedy")
    ap.add_argument("--out", default="/tmp/pvdb_panoptic_table")
    ap.add_argument("--protocol", default="default")
    ap.add_argument("--extra", default="", help="extra reconstruct options")
    ap.add_argument("--json")
    a = ap.parse_args()
    label_map = a.label_map or os.path.join(a.gt, "scannet-labels.v1.combined.tsv")
    rows = []
    for vs, scale in zip([float(v) for v in a.voxel_sizes.split(",")], [float(s) for s in a.scales.split(",")]):
        for setting in a.settings.split(","):
            out = os.path.join(a.out, f"{setting.replace(':', '_')}_{vs}")
            cmd = [a.cli, "reconstruct", "--sequence", a.sequence, "--out", out, "--voxel-size", str(vs),
                   "--scale", str(scale)] + a.extra.split()
            if setting == "oracle":
                cmd += ["--segmentation", "scannet-gt", "--label-map", label_map]
            else:
                method, _, rule = setting.partition(":")
                cmd += ["--segmentation", "panoptic", "--association", method]
                if rule:
                    cmd += ["--threshold", rule]
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            ev = os.path.join(out, "pq.json")
            subprocess.run([a.cli, "evaluate", "--gt", a.gt, "--scene", a.scene, "--label-map", label_map,
                            "--prediction", os.path.join(out, "map.vdb"), "--protocol", a.protocol, "--json", ev],
                           check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            pq = json.load(open(ev))
            t = json.load(open(os.path.join(out, "report.json")))["timings_ms_per_frame"]
            rows.append({"voxel_size": vs, "scale": scale, "setting": setting, "pq": pq,
                         "integration_ms": t["preprocess"] + t["band"] + t["integrate"],
                         "associate_ms": t["associate"], "vote_ms": t["vote"], "read_ms": t["read"]})
    f = lambda v: "-" if v is None else f"{v:.1f}"
    print("| voxel | scale | setting | PQ | SQ | RQ | PQ th | PQ st | integr. ms | assoc. ms | vote ms | (a+v)/i |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        p = r["pq"]
        ratio = (r["associate_ms"] + r["vote_ms"]) / r["integration_ms"]
        print(f"| {r['voxel_size']*100:g} cm | {r['scale']:g} | {r['setting']} | {f(p['all']['PQ'])} | {f(p['all']['SQ'])} | "
              f"{f(p['all']['RQ'])} | {f(p['things']['PQ'])} | {f(p['stuff']['PQ'])} | {r['integration_ms']:.2f} | "
              f"{r['associate_ms']:.3f} | {r['vote_ms']:.3f} | {ratio:.2f} |")
    if a.json:
        with open(a.json + ".tmp", "w") as fh:
            json.dump(rows, fh, indent=1)
        os.replace(a.json + ".tmp", a.json)


if __name__ == "__main__":
    main()
