"""The Python module `panopticvdb` against known answers: the README example gives the CLI's map
bytes, an analytic plane meshes where it is, labelled halves become one thing and one stuff
instance, evaluation equals the CLI's, and bad input raises the CLI's messages."""
import json
import os
import pathlib
import re
import subprocess
import threading

import numpy as np
import pytest

import panopticvdb

CLI = os.environ["PVDB_CLI"]
SOURCE = pathlib.Path(os.environ["PVDB_SOURCE_DIR"])


def run_cli(*args, cwd=None):
    result = subprocess.run([CLI, *map(str, args)], cwd=cwd, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return result


def cli_error(*args):
    """The CLI's one-line message for a failing command (without 'error: ')."""
    result = subprocess.run([CLI, *map(str, args)], capture_output=True, text=True)
    assert result.returncode != 0
    line = result.stderr.strip().splitlines()[-1]
    assert line.startswith("error: "), result.stderr
    return line[len("error: "):]


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    """A small simulated room with predicted-style panoptic segmentations and its GT."""
    root = tmp_path_factory.mktemp("room")
    run_cli("simulate", "--out", root / "demo_seq", "--frames", 12, "--width", 160, "--height", 120,
            "--seg-errors", 0.5)
    return root


# A 2 m x 2 m plane facing the camera at `distance` metres: depth of each pixel (pinhole, K).
K = np.array([[100.0, 0, 79.5], [0, 100.0, 59.5], [0, 0, 1]])


def plane_depth(distance, width=160, height=120):
    return np.full((height, width), distance, dtype=np.float32)


def test_readme_example_gives_the_cli_map_bytes(room):
    readme = (SOURCE / "README.md").read_text()
    example = re.search(r"<!-- python-example -->\n```python\n(.*?)```", readme, re.S).group(1)
    cwd = os.getcwd()
    os.chdir(room)
    try:
        exec(compile(example, "README.md", "exec"), {})
    finally:
        os.chdir(cwd)
    run_cli("reconstruct", "--sequence", room / "demo_seq", "--out", room / "cli",
            "--segmentation", "panoptic", "--voxel-size", 0.05)
    assert (room / "demo_map.vdb").read_bytes() == (room / "cli" / "map.vdb").read_bytes()
    # The instance list is reconstruct's instances.json.
    mapper = panopticvdb.Mapper.load(room / "demo_map.vdb")
    cli_instances = json.loads((room / "cli" / "instances.json").read_text())["instances"]
    assert [i["id"] for i in mapper.instances()] == [i["id"] for i in cli_instances]


def test_a_plane_meshes_at_its_distance():
    mapper = panopticvdb.Mapper(voxel_size=0.02, no_color=True)
    for step in range(3):
        pose = np.eye(4)
        pose[0, 3] = 0.01 * step  # a sideways drift keeps the plane at z = 1.5
        stats = mapper.integrate(plane_depth(1.5), K, pose)
        assert stats["valid_pixels"] == 160 * 120
        assert stats["frame"] == step
    mesh = mapper.mesh()
    assert mesh.vertices.dtype == np.float32 and mesh.vertices.shape[1] == 3
    assert len(mesh.vertices) > 1000
    assert np.abs(mesh.vertices[:, 2] - 1.5).max() < 0.2 * 0.02
    assert mesh.faces.dtype == np.int32 and mesh.faces.max() < len(mesh.vertices)
    assert len(mapper.stats) == 3


def test_finish_reports_what_it_did():
    mapper = panopticvdb.Mapper(voxel_size=0.05, no_color=True)
    mapper.integrate(plane_depth(1.5), K, np.eye(4))
    assert mapper.finish() == {"fragments_absorbed": 0, "pieces_split": 0}


def test_uint16_depth_with_scale_equals_metres():
    depth_mm = np.full((120, 160), 1500, dtype=np.uint16)
    a = panopticvdb.Mapper(voxel_size=0.05)
    b = panopticvdb.Mapper(voxel_size=0.05)
    a.integrate(depth_mm, K, np.eye(4))
    b.integrate(plane_depth(1.5), panopticvdb.Intrinsics(100, 100, 79.5, 59.5), np.eye(4))
    np.testing.assert_array_equal(a.mesh().vertices, b.mesh().vertices)
    # Half-metre units: the same plane from 3000 counts.
    c = panopticvdb.Mapper(voxel_size=0.05)
    c.integrate(np.full((120, 160), 3000, dtype=np.uint16), K, np.eye(4), depth_scale=2000)
    np.testing.assert_array_equal(c.mesh().vertices, a.mesh().vertices)


def test_labelled_halves_become_a_thing_and_a_stuff_instance():
    mapper = panopticvdb.Mapper(voxel_size=0.05, no_color=True)
    rng = np.random.default_rng(0)
    for _ in range(4):
        thing, stuff = rng.choice(np.arange(1, 1000), 2, replace=False)  # fresh ids every frame
        ids = np.zeros((120, 160), dtype=np.int32)
        ids[:, :80] = thing
        ids[:, 80:] = stuff
        segments = [{"id": int(thing), "category_id": 5, "isthing": True},
                    {"id": int(stuff), "category_id": 1, "isthing": False, "score": 1.0}]
        stats = mapper.integrate(plane_depth(2.0), K, np.eye(4), segmentation=ids, segments=segments)
        assert stats["detections"] == 1 and stats["stuff_segments"] == 1
    instances = mapper.instances()
    assert sorted((i["class"], i["thing"]) for i in instances) == [(1, False), (5, True)]
    mesh = mapper.mesh(color="instance")
    by_class = {i["class"]: i["id"] for i in instances}
    left, right = mesh.vertices[:, 0] < -0.1, mesh.vertices[:, 0] > 0.1  # x < 0: left half
    assert (mesh.instance[left] == by_class[5]).mean() > 0.95
    assert (mesh.instance[right] == by_class[1]).mean() > 0.95
    assert set(np.unique(mesh.label[left | right])) == {1, 5}


def test_unknown_segment_ids_become_void_with_a_warning():
    mapper = panopticvdb.Mapper(voxel_size=0.05)
    ids = np.full((120, 160), 7, dtype=np.int64)
    stats = mapper.integrate(plane_depth(2.0), K, np.eye(4), segmentation=ids, segments=[])
    assert stats["detections"] == 0
    assert stats["warnings"] == ["segmentation: id 7 (19200 pixels) has no segment dict, made void"]


def test_save_load_round_trip_and_resume(tmp_path):
    mapper = panopticvdb.Mapper(voxel_size=0.05)
    mapper.integrate(plane_depth(2.0), K, np.eye(4))
    mapper.save(tmp_path / "map.vdb")
    loaded = panopticvdb.Mapper.load(tmp_path / "map.vdb")
    np.testing.assert_array_equal(loaded.mesh().vertices, mapper.mesh().vertices)
    assert loaded.observed_voxels == mapper.observed_voxels
    # Resuming and integrating the second frame equals integrating both in one run.
    resumed = panopticvdb.Mapper.resume(tmp_path / "map.vdb", voxel_size=0.05)
    resumed.integrate(plane_depth(1.9), K, np.eye(4))
    mapper.integrate(plane_depth(1.9), K, np.eye(4))
    resumed.save(tmp_path / "a.vdb")
    mapper.save(tmp_path / "b.vdb")
    assert (tmp_path / "a.vdb").read_bytes() == (tmp_path / "b.vdb").read_bytes()
    with pytest.raises(ValueError, match="voxel size"):
        panopticvdb.Mapper.resume(tmp_path / "map.vdb", voxel_size=0.04)
    # The saved map opens in OpenVDB's own Python module.
    openvdb = pytest.importorskip("pyopenvdb")
    names = [g.name for g in openvdb.readAllGridMetadata(str(tmp_path / "map.vdb"))]
    assert {"tsdf", "weight", "instance", "instance_weight"} <= set(names)


def test_sequence_frames_match_the_files(room):
    sequence = panopticvdb.Sequence(room / "demo_seq", segmentation="panoptic")
    assert len(sequence) == 12 and sequence.layout == "scannet"
    assert sequence.frame_numbers == list(range(12))
    k = sequence.intrinsics
    assert (k.width, k.height) == (160, 120)
    frame = sequence[-1]
    assert frame.number == 11 and frame.pose_valid
    assert frame.depth.dtype == np.float32 and frame.depth.shape == (120, 160)
    assert frame.color.dtype == np.uint8 and frame.color.shape == (120, 160, 3)
    pose = np.loadtxt(room / "demo_seq" / "pose" / "11.txt")
    np.testing.assert_array_equal(frame.pose, pose)
    assert frame.segmentation.dtype == np.int32
    assert set(np.unique(frame.segmentation)) - {0} <= {s["id"] for s in frame.segments}
    with pytest.raises(IndexError):
        sequence[12]


def test_evaluate_equals_the_cli(room, tmp_path):
    seq = room / "demo_seq"
    mapper = panopticvdb.Mapper(voxel_size=0.05)
    for frame in panopticvdb.Sequence(seq, segmentation="panoptic"):
        mapper.integrate(frame.depth, K_of(seq), frame.pose, color=frame.color,
                         segmentation=frame.segmentation, segments=frame.segments, frame=frame.number)
    mapper.save(tmp_path / "map.vdb")
    labels = seq / "labels.combined.tsv"
    run_cli("evaluate", "--gt", seq, "--scene", "sim_room_0", "--label-map", labels,
            "--prediction", tmp_path / "map.vdb", "--json", tmp_path / "pq.json")
    cli = json.loads((tmp_path / "pq.json").read_text())
    for prediction in (mapper, tmp_path / "map.vdb", str(tmp_path / "map.vdb")):
        ours = panopticvdb.evaluate(prediction, seq, "sim_room_0", labels)
        assert ours["all"] == cli["all"] and ours["classes"] == cli["classes"]
    assert cli["all"]["PQ"] > 20  # a real reconstruction, not an empty one


def K_of(seq):
    return np.loadtxt(seq / "intrinsic" / "intrinsic_depth.txt")[:3, :3]


def test_threads_integrate_concurrently_with_the_same_result():
    """Two mappers in two Python threads (the GIL released) equal one mapper run alone."""
    def build(out):
        mapper = panopticvdb.Mapper(voxel_size=0.03)
        for d in (1.2, 1.25, 1.3):
            mapper.integrate(plane_depth(d), K, np.eye(4))
        out.append(mapper.mesh().vertices)

    alone, together = [], []
    build(alone)
    threads = [threading.Thread(target=build, args=(together,)) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for vertices in together:
        np.testing.assert_array_equal(vertices, alone[0])


@pytest.mark.parametrize("threads", [1, 2])
def test_thread_count_does_not_change_the_map(threads, tmp_path):
    panopticvdb.set_threads(threads)
    try:
        mapper = panopticvdb.Mapper(voxel_size=0.03)
        for d in (1.2, 1.25):
            mapper.integrate(plane_depth(d), K, np.eye(4))
        mapper.save(tmp_path / "map.vdb")
        digest = (tmp_path / "map.vdb").read_bytes()
    finally:
        panopticvdb.set_threads(0)
    reference = panopticvdb.Mapper(voxel_size=0.03)
    for d in (1.2, 1.25):
        reference.integrate(plane_depth(d), K, np.eye(4))
    reference.save(tmp_path / "ref.vdb")
    assert digest == (tmp_path / "ref.vdb").read_bytes()


def test_bad_input_raises_the_cli_messages(room, tmp_path):
    with pytest.raises(ValueError) as e:
        panopticvdb.Mapper(voxel_size=-1)
    assert str(e.value) == cli_error("reconstruct", "--sequence", room / "demo_seq", "--out",
                                     tmp_path / "o", "--voxel-size", -1)
    with pytest.raises(TypeError, match="unexpected keyword argument 'voxelsize'"):
        panopticvdb.Mapper(voxelsize=0.05)
    with pytest.raises(ValueError) as e:
        panopticvdb.Mapper(association="nearest")
    assert str(e.value) == cli_error("reconstruct", "--sequence", room / "demo_seq", "--out",
                                     tmp_path / "o", "--association", "nearest")
    with pytest.raises(FileNotFoundError) as e:
        panopticvdb.Sequence(tmp_path / "nowhere")
    assert str(e.value) == cli_error("reconstruct", "--sequence", tmp_path / "nowhere", "--out",
                                     tmp_path / "o")
    with pytest.raises(FileNotFoundError, match="map file is missing"):
        panopticvdb.Mapper.load(tmp_path / "none.vdb")

    mapper = panopticvdb.Mapper(voxel_size=0.05)
    depth = plane_depth(1.0)
    with pytest.raises(ValueError, match="depth must be float32 .metres. or uint16"):
        mapper.integrate(depth.astype(np.float64), K, np.eye(4))
    with pytest.raises(ValueError, match="depth must be a 2-D array"):
        mapper.integrate(depth[None], K, np.eye(4))
    with pytest.raises(ValueError, match="pose must be a 4 x 4 matrix, not shape .3, 4."):
        mapper.integrate(depth, K, np.eye(4)[:3])
    bad_pose = np.eye(4)
    bad_pose[0, 3] = np.nan
    with pytest.raises(ValueError, match="pose is not finite"):
        mapper.integrate(depth, K, bad_pose)
    with pytest.raises(ValueError, match="intrinsics must be a 3 x 3 K matrix"):
        mapper.integrate(depth, np.eye(4), np.eye(4))
    with pytest.raises(ValueError, match="intrinsics are for 640 x 480 pixels"):
        mapper.integrate(depth, panopticvdb.Intrinsics(500, 500, 320, 240, 640, 480), np.eye(4))
    with pytest.raises(ValueError, match="color has shape .60, 80, 3."):
        mapper.integrate(depth, K, np.eye(4), color=np.zeros((60, 80, 3), np.uint8))
    with pytest.raises(ValueError, match="color must be uint8"):
        mapper.integrate(depth, K, np.eye(4), color=np.zeros((120, 160, 3), np.float32))
    with pytest.raises(ValueError, match="segmentation must hold integer segment ids"):
        mapper.integrate(depth, K, np.eye(4), segmentation=depth, segments=[])
    with pytest.raises(ValueError, match=r"segments\[0\] lacks 'isthing'"):
        mapper.integrate(depth, K, np.eye(4), segmentation=np.ones((120, 160), np.int32),
                         segments=[{"id": 1, "category_id": 3}])
    with pytest.raises(ValueError, match="depth is empty"):
        mapper.integrate(np.zeros((0, 0), np.float32), K, np.eye(4))
    # None of the rejected frames reached the map.
    assert mapper.observed_voxels == 0 and mapper.stats == []
    # Non-finite and negative depths are invalid pixels, not errors.
    depth[0, :] = np.nan
    depth[1, :] = -1
    assert mapper.integrate(depth, K, np.eye(4))["valid_pixels"] == 160 * 118


def wall_scan(distance=3.0):
    """Rays from the sensor over +-30 degrees onto the plane x = distance (sensor frame)."""
    angles = np.radians(np.arange(-30, 30.01, 0.5))
    az, el = np.meshgrid(angles, angles)
    y, z = distance * np.tan(az), distance * np.tan(el)
    return np.stack([np.full(y.size, distance), y.ravel(), z.ravel()], axis=1)


def test_range_scans_mesh_a_wall_and_label_its_halves():
    mapper = panopticvdb.Mapper(voxel_size=0.1, truncation=0.3)
    points = wall_scan()
    ids = np.where(points[:, 1] < 0, 4, 8)  # y < 0: a car (thing), else the building (stuff)
    segments = [{"id": 4, "category_id": 1, "isthing": True},
                {"id": 8, "category_id": 13, "isthing": False}]
    for step in range(3):
        pose = np.eye(4)
        pose[2, 3] = 0.05 * step  # the sensor rises; the wall stays at x = 3 in the world
        stats = mapper.integrate_points(points.astype(np.float32), pose, segmentation=ids,
                                        segments=segments)
        assert stats["valid_pixels"] == len(points)
    mesh = mapper.mesh(color="instance")
    inner = np.abs(mesh.vertices[:, 1:]).max(axis=1) < 1.2  # away from the scan's rim
    assert inner.sum() > 200
    assert np.abs(mesh.vertices[inner, 0] - 3.0).max() < 0.2 * 0.1
    instances = {i["class"]: i for i in mapper.instances()}
    assert instances[1]["thing"] and not instances[13]["thing"]
    left = inner & (mesh.vertices[:, 1] < -0.2)
    right = inner & (mesh.vertices[:, 1] > 0.2)
    assert (mesh.label[left] == 1).mean() > 0.95 and (mesh.label[right] == 13).mean() > 0.95
    with pytest.raises(ValueError, match="points must be an N x 3 array"):
        mapper.integrate_points(points[:, :2], np.eye(4))
    with pytest.raises(ValueError, match=r"one id per point \(%d\)" % len(points)):
        mapper.integrate_points(points, np.eye(4), segmentation=ids[:-1], segments=segments)


def test_a_scan_rig_read_in_python_gives_the_cli_map_bytes(tmp_path):
    """ScanSequence merges a rig as reconstruct --rig-sensor does: integrating its scans with
    Mapper.integrate_points writes reconstruct's map.vdb byte for byte."""
    seq = tmp_path / "street"
    run_cli("simulate", "--sensor", "lidar", "--scans", 4, "--azimuth-steps", 200,
            "--second-sensor", "0,0,0.3,90,0,0", "--out", seq)
    run_cli("reconstruct", "--sequence", seq, "--rig-sensor", seq / "sensor1", "--out",
            tmp_path / "cli", "--voxel-size", 0.1, "--truncation", 0.3, "--segmentation", "points")
    scans = panopticvdb.ScanSequence(seq, rig_sensors=[seq / "sensor1"], labels=True)
    assert len(scans) == 8 and scans.sensors == 2 and scans.layout == "kitti"
    assert [scans[i].sensor for i in range(4)] == [0, 1, 0, 1]
    mapper = panopticvdb.Mapper(voxel_size=0.1, truncation=0.3, no_color=True)
    for scan in scans:
        assert scan.pose_valid and scan.points.dtype == np.float32
        assert scan.segmentation.shape == (len(scan.points),)
        mapper.integrate_points(scan.points, scan.pose, segmentation=scan.segmentation,
                                segments=scan.segments, frame=scan.number)
    mapper.finish()
    mapper.save(tmp_path / "python.vdb")
    assert (tmp_path / "python.vdb").read_bytes() == (tmp_path / "cli" / "map.vdb").read_bytes()
    # Sensor 1's first scan: the first sensor's pose (I) times the extrinsics.
    expected = np.eye(4)
    expected[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    expected[2, 3] = 0.3
    assert np.abs(scans[1].pose - expected).max() < 1e-9
    with pytest.raises(IndexError):
        scans[8]
    with pytest.raises(ValueError, match="not a point-cloud layout"):
        panopticvdb.ScanSequence(seq, rig_sensors=[tmp_path])
