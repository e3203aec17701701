"""scripts/second_error_model against known answers: at strength 0 every object is one segment of
its own pixels and class (the exact labels), the draws are the same on a rerun, errors appear
with strength, and bad input is a one-line error."""
import json
import os
import pathlib
import subprocess

import numpy as np
import pytest
from PIL import Image

CLI = os.environ["PVDB_CLI"]
SCRIPT = pathlib.Path(os.environ["PVDB_SOURCE_DIR"]) / "scripts" / "second_error_model"


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    root = tmp_path_factory.mktemp("second_model")
    subprocess.run([CLI, "simulate", "--out", root / "seq", "--frames", "8", "--width", "160", "--height",
                    "120", "--seg-errors", "0"], check=True, capture_output=True)
    return root / "seq"


def model(src, dst, *args):
    return subprocess.run([SCRIPT, src, dst, *map(str, args)], capture_output=True, text=True)


def segments(seq, frame):
    rgb = np.array(Image.open(seq / "panoptic" / f"{frame}.png")).astype(np.int64)
    ids = rgb[..., 0] + 256 * rgb[..., 1] + 65536 * rgb[..., 2]
    info = json.loads((seq / "panoptic" / f"{frame}.json").read_text())["segments_info"]
    return ids, {s["id"]: s for s in info}


def nyu_of(seq):
    lines = (seq / "labels.combined.tsv").read_text().splitlines()
    head = lines[0].split("\t")
    return {int(p[head.index("id")]): int(p[head.index("nyu40id")])
            for p in (line.split("\t") for line in lines[1:]) if p[head.index("nyu40id")]}


def test_strength_zero_is_the_exact_segmentation(room, tmp_path):
    r = model(room, tmp_path / "exact", "--strength", 0)
    assert r.returncode == 0, r.stderr
    nyu = nyu_of(room)
    things = {c["id"] for c in json.loads((room / "panoptic_categories.json").read_text())["categories"]
              if c["isthing"]}
    for frame in range(8):
        ids, info = segments(tmp_path / "exact", frame)
        lab = np.vectorize(lambda v: nyu.get(int(v), 0))(np.array(Image.open(room / "label-filt" / f"{frame}.png")))
        ins = np.array(Image.open(room / "instance-filt" / f"{frame}.png"))
        for seg_id, s in info.items():
            m = ids == seg_id
            assert s["area"] == m.sum() and (lab[m] == s["category_id"]).all()
            if s["isthing"]:  # one object, all of its pixels of that class
                objects = np.unique(ins[m])
                assert len(objects) == 1
                assert (m == ((ins == objects[0]) & (lab == s["category_id"]))).all()
            else:
                assert (m == (lab == s["category_id"])).all()
        assert (ids[lab == 0] == 0).all()  # outside the 20 classes: void
        assert (ids != 0).sum() >= 0.99 * (lab != 0).sum()
        assert {s["category_id"] for s in info.values() if s["isthing"]} <= things
    # The other files are links to the source's.
    assert os.path.islink(tmp_path / "exact" / "depth")


def test_errors_grow_with_strength_and_repeat_on_a_rerun(room, tmp_path):
    for name in ("a", "b"):
        assert model(room, tmp_path / name, "--strength", 1.5, "--seed", 3, "--episode", 4).returncode == 0
    c = tmp_path / "c"
    assert model(room, c, "--strength", 1.5, "--seed", 4, "--episode", 4).returncode == 0
    exact = tmp_path / "exact"
    assert model(room, exact, "--strength", 0).returncode == 0
    differs = 0
    for frame in range(8):
        for f in (f"{frame}.png", f"{frame}.json"):
            assert (tmp_path / "a" / "panoptic" / f).read_bytes() == (tmp_path / "b" / "panoptic" / f).read_bytes()
        ids_a, info_a = segments(tmp_path / "a", frame)
        ids_e, info_e = segments(exact, frame)
        differs += len(info_a) != len(info_e) or sorted(s["area"] for s in info_a.values()) != \
            sorted(s["area"] for s in info_e.values())
    assert differs >= 4  # errors in most frames at strength 1.5
    assert any((tmp_path / "a" / "panoptic" / f"{k}.json").read_bytes() !=
               (c / "panoptic" / f"{k}.json").read_bytes() for k in range(8))


def test_bad_input_is_one_line(tmp_path):
    r = model(tmp_path / "nowhere", tmp_path / "out", "--strength", 1)
    assert r.returncode != 0
    assert r.stderr.strip() == f"second_error_model: {tmp_path / 'nowhere' / 'label-filt'}: missing " \
        "(a ScanNet-layout sequence with exact labels)"
