"""Dataset loaders on tiny fixtures written in each dataset's official on-disk layout."""

from __future__ import annotations

import json
import pickle
import shutil
from dataclasses import replace

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from scipy.spatial.transform import Rotation

from pipeline.corpus import load_corpus
from workers.datasets import dexycb, ho3d, oakink
from workers.datasets.common import MANO_TO_OPENPOSE
from workers.datasets.gt_corpus import GroundTruth, write_gt_corpus
from workers.formats import column_array, decode_depth, decode_labels
from workers.geometry.camera import project

from conftest import run_cli

W, H, FRAMES = 64, 48, 3
K = np.array([[60.0, 0, 31.5], [0, 62.0, 23.5], [0, 0, 1]])


def _image(i: int) -> np.ndarray:
    return np.full((H, W, 3), 40 + 50 * i, np.uint8)


def _pose(i: int) -> tuple[np.ndarray, np.ndarray]:
    return Rotation.from_euler("xyz", [10 * i, 5, -3 * i], degrees=True).as_matrix(), np.array([0.02 * i, -0.01, 0.5])


def _joints(i: int) -> np.ndarray:
    return np.random.default_rng(i).normal(scale=0.03, size=(21, 3)) + np.array([0, 0, 0.45])


def make_dexycb(root):
    (root / "calibration" / "intrinsics").mkdir(parents=True)
    (root / "calibration" / "intrinsics" / "836212060125_640x480.yml").write_text(
        yaml.safe_dump({"color": {"fx": 60.0, "fy": 62.0, "ppx": 31.5, "ppy": 23.5}})
    )
    seq = root / "20200709-subject-01" / "20200709_141754"
    cam = seq / "836212060125"
    cam.mkdir(parents=True)
    (seq / "meta.yml").write_text(
        yaml.safe_dump({"ycb_ids": [4, 14], "ycb_grasp_ind": 1, "mano_sides": ["right"], "num_frames": FRAMES})
    )
    for i in range(FRAMES):
        cv2.imwrite(str(cam / f"color_{i:06d}.jpg"), _image(i))
        cv2.imwrite(str(cam / f"aligned_depth_to_color_{i:06d}.png"), np.full((H, W), 500 + i, np.uint16))
        r, t = _pose(i)
        pose_y = np.zeros((2, 3, 4))
        if i != 1:
            pose_y[1] = np.hstack([r, t[:, None]])
        seg = np.zeros((H, W), np.uint8)
        seg[10:20, 10:20] = 14
        seg[30:40, 30:40] = 255
        seg[0:5, 0:5] = 4
        joints = _joints(i) if i != 2 else np.full((21, 3), -1.0)
        np.savez(
            cam / f"labels_{i:06d}.npz",
            seg=seg,
            pose_y=pose_y,
            joint_3d=joints[None],
            joint_2d=np.zeros((1, 21, 2)),
            pose_m=np.zeros((1, 51)),
        )


def test_dexycb(tmp_path):
    make_dexycb(tmp_path / "dexycb")
    out = tmp_path / "corpus"
    write_gt_corpus(str(out), dexycb.iter_videos(str(tmp_path / "dexycb")), "dexycb", "test fixture")
    [video] = load_corpus(str(out / "manifest.csv"))
    assert video.video_id == "20200709-subject-01_20200709_141754_836212060125"
    assert video.prompt == "pick up the mug" and video.intrinsics == (60.0, 62.0, 31.5, 23.5)
    poses = GroundTruth(str(out / "gt" / video.video_id)).poses()
    assert poses.valid.tolist() == [True, False, True], "an all-zero pose_y is 'not annotated'"
    for i in (0, 2):
        r, t = _pose(i)
        assert np.allclose(Rotation.from_quat(poses.quat_xyzw[i]).as_matrix(), r) and np.allclose(poses.t_xyz_m[i], t)
    hands = pq.read_table(out / "gt" / video.video_id / "hand_joints.parquet")
    assert hands.column("valid").to_pylist() == [True, True, False]
    joints = column_array(hands, "joints_cam_m", (21, 3))
    assert np.allclose(joints[0], _joints(0))
    assert np.allclose(column_array(hands, "joints_px", (21, 2))[0], project(_joints(0), (60.0, 62.0, 31.5, 23.5)))
    depth = pq.read_table(out / "gt" / video.video_id / "depth.parquet").to_pylist()
    assert decode_depth(depth[1]["depth_png"], depth[1]["depth_scale_m"])[0, 0] == pytest.approx(0.501)
    mask = decode_labels(pq.read_table(out / "gt" / video.video_id / "masks.parquet").to_pylist()[0]["mask_png"])
    assert mask[15, 15] == 1 and mask[35, 35] == 2 and mask[2, 2] == 0, "only the grasped object is label 1"


def test_dexycb_official_splits_have_the_benchmarks_sizes():
    sizes = {}
    for setup in ("s0", "s1", "s2", "s3"):
        for subset in dexycb.SUBSETS:
            subjects, cameras, keep = dexycb.split_members(setup, subset)
            sizes[setup, subset] = (len(subjects) * sum(keep(i) for i in range(100)), len(cameras))
    assert sizes["s3", "train"][0] + sizes["s3", "val"][0] == 850, "S3 train + val: 17 objects, 850 sequences"
    assert sizes["s3", "test"] == (150, 8), "S3 test: 3 unseen objects, 150 sequences, every camera"
    assert sizes["s0", "train"][0] == 800 and sizes["s1", "test"][0] == 200 and sizes["s2", "test"] == (1000, 1)
    with pytest.raises(ValueError, match="choose --split s0, s1, s2 or s3"):
        dexycb.split_members("s4", "test")


def test_dexycb_import_of_the_s3_test_split_picks_held_out_objects_by_position(tmp_path):
    root = tmp_path / "dexycb"
    make_dexycb(root)  # the calibration; its one sequence is replaced by full subjects below
    (root / "20200709-subject-01" / "20200709_141754" / "meta.yml").unlink()
    meta = {"ycb_ids": [4, 14], "ycb_grasp_ind": 1, "mano_sides": ["right"], "num_frames": FRAMES}
    for subject in dexycb.SUBJECTS:
        for position in range(100):
            sequence = root / subject / f"seq_{position:03d}"
            sequence.mkdir(parents=True, exist_ok=True)
            (sequence / "meta.yml").write_text(yaml.safe_dump(meta))
    first_test = root / dexycb.SUBJECTS[0] / "seq_035"  # object group 7: the first held out for test
    (root / "20200709-subject-01" / "20200709_141754" / "836212060125").rename(first_test / "836212060125")
    out = tmp_path / "corpus"
    result = run_cli(
        "import", "dexycb", "--src", str(root), "--out", str(out), "--split", "s3", "--subset", "test", "--limit", "1"
    )
    assert result.returncode == 0, result.stderr
    [video] = load_corpus(str(out / "manifest.csv"))
    assert video.video_id == "20200709-subject-01_seq_035_836212060125"
    (root / dexycb.SUBJECTS[4] / "seq_099" / "meta.yml").unlink()
    args = ("import", "dexycb", "--src", str(root), "--split", "s3")
    partial = run_cli(*args, "--out", str(tmp_path / "x"), "--subset", "val")
    assert partial.returncode == 2 and "20200908-subject-05 holds 99 sequences" in partial.stderr
    half = run_cli(*args, "--out", str(tmp_path / "y"))
    assert half.returncode == 2 and "go together" in half.stderr


def make_ho3d(root, version: str):
    seq = root / "train" / "ABF10"
    for sub in ("rgb", "depth", "meta"):
        (seq / sub).mkdir(parents=True)
    for i in range(FRAMES):
        fid = f"{i:04d}"
        cv2.imwrite(str(seq / "rgb" / (fid + (".jpg" if version == "v3" else ".png"))), _image(i))
        depth_units = np.full((H, W), 4000 + i, np.int64)
        bgr = np.zeros((H, W, 3), np.uint8)
        bgr[:, :, 2] = depth_units % 256
        bgr[:, :, 1] = depth_units // 256
        cv2.imwrite(str(seq / "depth" / (fid + ".png")), bgr)
        r, t = _pose(i)
        gl = np.diag([1.0, -1.0, -1.0])
        meta = {
            "objRot": Rotation.from_matrix(gl @ r).as_rotvec().reshape(3, 1) if i != 1 else None,
            "objTrans": gl @ t,
            "objName": "006_mustard_bottle",
            "camMat": K,
            "handJoints3D": (_joints(i) @ gl)[np.argsort(MANO_TO_OPENPOSE)],
        }
        with open(seq / "meta" / (fid + ".pkl"), "wb") as f:
            pickle.dump(meta, f, protocol=2)


@pytest.mark.parametrize("version", ["v2", "v3"])
def test_ho3d_converts_opengl_to_opencv(tmp_path, version):
    make_ho3d(tmp_path / "ho3d", version)
    out = tmp_path / "corpus"
    write_gt_corpus(str(out), ho3d.iter_videos(str(tmp_path / "ho3d")), "ho3d", "test fixture")
    [video] = load_corpus(str(out / "manifest.csv"))
    assert video.video_id == "ho3d_train_ABF10" and video.prompt == "pick up the mustard bottle"
    poses = GroundTruth(str(out / "gt" / video.video_id)).poses()
    assert poses.valid.tolist() == [True, False, True], "objRot None is invalid"
    r, t = _pose(2)
    assert np.allclose(Rotation.from_quat(poses.quat_xyzw[2]).as_matrix(), r) and np.allclose(poses.t_xyz_m[2], t)
    # HO-3D's own projection: flip to OpenCV, then camMat. Ours must land on the same pixel.
    corner_obj = np.array([0.03, -0.02, 0.05])
    corner_gl = (np.diag([1.0, -1, -1]) @ r) @ corner_obj + np.diag([1.0, -1, -1]) @ t
    ho3d_pixel = K @ (np.diag([1.0, -1, -1]) @ corner_gl)
    ho3d_pixel = ho3d_pixel[:2] / ho3d_pixel[2]
    ours = project(Rotation.from_quat(poses.quat_xyzw[2]).as_matrix() @ corner_obj + poses.t_xyz_m[2], video.intrinsics)
    assert np.allclose(ours, ho3d_pixel)
    assert ours[1] > 0 and poses.t_xyz_m[2][2] > 0, "object in front of the camera"
    hands = pq.read_table(out / "gt" / video.video_id / "hand_joints.parquet")
    assert np.allclose(column_array(hands, "joints_cam_m", (21, 3))[0], _joints(0)), "MANO order -> OpenPose order"
    depth = pq.read_table(out / "gt" / video.video_id / "depth.parquet").to_pylist()[2]
    assert decode_depth(depth["depth_png"], depth["depth_scale_m"])[0, 0] == pytest.approx(
        4002 * ho3d.DEPTH_SCALE_M, abs=1e-4
    )


def make_oakink(root):
    anno = root / "image" / "anno"
    for sub in ("cam_intr", "hand_j", "obj_transf"):
        (anno / sub).mkdir(parents=True)
    for category, obj_id in (("mug", "A01001"), ("scissors", "S10001")):  # OakInk-Shape's folders: the categories
        (root / "shape" / "oakink_shape_v2" / category / obj_id).mkdir(parents=True)
    entries = []
    seqs = ("A01001_0001_0000/2021-09-26-19-59-58", "A01001_0004_0001_0002/2021-09-27-10-00-00")
    for seq_id in (*seqs, "S10001_0001_0000/2021-09-28-11-00-00"):
        (root / "image" / "stream_release_v2" / seq_id).mkdir(parents=True)
        for frame in (12, 10, 11):
            entries.append([seq_id, 0, frame, 1])
    (anno / "seq_all.json").write_text(json.dumps(entries))
    (anno / "seq_status.json").write_text(json.dumps({e[0]: 1 for e in entries}))
    for entry in entries:
        seq_id, _, frame, view = entry
        key = "__".join(str(x) for x in entry).replace("/", "__")
        i = frame - 10
        r, t = _pose(i)
        transform = np.eye(4)
        transform[:3, :3], transform[:3, 3] = r, t
        for sub, value in (("cam_intr", K), ("hand_j", _joints(i)), ("obj_transf", transform.astype(np.float32))):
            with open(anno / sub / f"{key}.pkl", "wb") as f:
                pickle.dump(value, f)
        cv2.imwrite(str(root / "image" / "stream_release_v2" / seq_id / f"{oakink.VIEWS[view]}_{frame}.png"), _image(i))


def test_oakink_orders_frames_and_skips_handover_and_articulated_objects(tmp_path):
    make_oakink(tmp_path / "oakink")
    out = tmp_path / "corpus"
    write_gt_corpus(str(out), oakink.iter_videos(str(tmp_path / "oakink")), "oakink", "test fixture")
    [video] = load_corpus(str(out / "manifest.csv"))
    assert video.video_id == "oakink_A01001_0001_0000_2021-09-26-19-59-58_south_east"
    assert video.prompt == "use the object"
    poses = GroundTruth(str(out / "gt" / video.video_id)).poses()
    for i in range(FRAMES):
        r, t = _pose(i)
        assert np.allclose(Rotation.from_quat(poses.quat_xyzw[i]).as_matrix(), r, atol=1e-6), "frames sorted by index"
        assert np.allclose(poses.t_xyz_m[i], t, atol=1e-6)
    with_handover = list(oakink.iter_videos(str(tmp_path / "oakink"), include_handover=True))
    assert [v.video_id.split("_")[2] for v in with_handover] == ["0001", "0004"], "the scissors stay out"
    with_articulated = list(oakink.iter_videos(str(tmp_path / "oakink"), include_articulated=True))
    assert [v.video_id.split("_")[1] for v in with_articulated] == ["A01001", "S10001"]


def test_oakink_without_object_categories_says_where_they_come_from(tmp_path):
    root = tmp_path / "oakink"
    make_oakink(root)
    shutil.rmtree(root / "shape" / "oakink_shape_v2" / "scissors")
    with pytest.raises(ValueError, match="object S10001 has no category folder"):
        list(oakink.iter_videos(str(root)))
    shutil.rmtree(root / "shape")
    args = ("import", "oakink", "--src", str(root), "--out", str(tmp_path / "corpus"))
    missing = run_cli(*args)
    assert missing.returncode == 2 and "oakink_shape_v2" in missing.stderr and "--include-articulated" in missing.stderr
    assert run_cli(*args, "--include-articulated", "--overwrite").returncode == 0
    assert len(load_corpus(str(tmp_path / "corpus" / "manifest.csv"))) == 2
    elsewhere = run_cli("import", "ho3d", "--src", str(root), "--out", str(tmp_path / "h"), "--include-articulated")
    assert elsewhere.returncode == 2 and "--include-articulated is for HOI4D and OakInk only" in elsewhere.stderr


def test_oakink_official_split_files_select_their_entries_and_the_joint_order_is_an_option(tmp_path):
    root = tmp_path / "oakink"
    make_oakink(root)
    everything = json.loads((root / "image" / "anno" / "seq_all.json").read_text())
    test_entries = [e for e in everything if e[0].startswith("A01001_0001")][:2]  # two of its three frames
    (root / "image" / "anno" / "split" / "split0").mkdir(parents=True)
    (root / "image" / "anno" / "split" / "split0" / "seq_test.json").write_text(json.dumps(test_entries))
    out = tmp_path / "corpus"
    args = ("import", "oakink", "--src", str(root), "--out", str(out), "--split", "split0", "--subset", "test")
    assert run_cli(*args, "--joint-order", "mano").returncode == 0
    [video] = load_corpus(str(out / "manifest.csv"))
    assert GroundTruth(str(out / "gt" / video.video_id)).poses().valid.tolist() == [True, True]
    joints = column_array(pq.read_table(out / "gt" / video.video_id / "hand_joints.parquet"), "joints_cam_m", (21, 3))
    assert np.allclose(joints[0], _joints(0)[MANO_TO_OPENPOSE]), "--joint-order mano reorders MANO to OpenPose"
    missing = run_cli(*args[:-1], "train", "--overwrite")
    assert missing.returncode == 2 and "split_train_val/split0/example_split_train.json" in missing.stderr
    wrong = run_cli(*args[:-1], "testing", "--overwrite")
    assert wrong.returncode == 2 and "choose --split split0, split1, split2" in wrong.stderr
    order = run_cli(*args, "--joint-order", "smplx", "--overwrite")
    assert order.returncode == 2 and "--joint-order 'smplx': choose openpose or mano" in order.stderr
    other = ("import", "ho3d", "--src", str(root), "--out", str(tmp_path / "h"))
    assert "--joint-order is for OakInk only" in run_cli(*other, "--joint-order", "mano").stderr
    assert "HO-3D has only --split train or evaluation" in run_cli(*other, "--subset", "test").stderr


def test_loaders_say_what_is_missing(tmp_path):
    with pytest.raises(FileNotFoundError, match="DexYCB root"):
        next(dexycb.iter_videos(str(tmp_path)))
    with pytest.raises(FileNotFoundError, match="HO-3D root"):
        next(ho3d.iter_videos(str(tmp_path)))
    with pytest.raises(FileNotFoundError, match="OakInk root"):
        next(oakink.iter_videos(str(tmp_path)))


def test_an_imported_rgbd_dataset_runs_with_provided_and_rgbd_backends(tmp_path):
    from conftest import run_cli, write_config

    make_dexycb(tmp_path / "dexycb")
    imported = run_cli(
        "import", "dexycb", "--src", str(tmp_path / "dexycb"), "--out", str(tmp_path / "corpus"), check=True
    )
    assert "manifest.csv" in imported.stdout
    stages = {
        "decode": {},
        "mask": {"backend": {"name": "provided"}},
        "pointmap": {"backend": {"name": "rgbd"}},
        "hands": {"backend": {"name": "provided"}},
    }
    config = write_config(tmp_path / "run.yaml", tmp_path / "corpus" / "manifest.csv", stages)
    result = run_cli("run", str(config), "--no-progress", check=True)
    assert "pointmap           1       0       0" in result.stdout
    points = pq.read_table(next((tmp_path / "store" / "pointmap").rglob("points.parquet")))
    centroid = column_array(points, "centroid_xyz_m", (3,))
    assert centroid[0, 2] == pytest.approx(0.500, abs=1e-3), "the object pixels' captured depth, in metres"


def test_an_annotation_pickle_that_would_run_code_is_refused(tmp_path):
    """Dataset pickles are read with an unpickler that allows only arrays, numbers and plain containers."""
    from workers.datasets.common import load_dataset_pickle

    class Payload:
        def __reduce__(self):
            return (print, ("this ran",))

    (tmp_path / "evil.pkl").write_bytes(pickle.dumps(Payload()))
    with pytest.raises(ValueError, match=r"refusing to load builtins\.print"):
        load_dataset_pickle(str(tmp_path / "evil.pkl"))
    (tmp_path / "plain.pkl").write_bytes(pickle.dumps({"objRot": np.eye(3), "camMat": [1.0, 2.0]}, protocol=2))
    assert np.array_equal(load_dataset_pickle(str(tmp_path / "plain.pkl"))["objRot"], np.eye(3))


MANO_PARENTS = [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14]
TIP_JOINTS = (15, 3, 6, 12, 9)  # the last joint of the thumb, index, middle, ring, little finger (MANO order)


def write_mano(folder, seed: int = 0):
    """A randomly initialised model in MANO's file format (the real one is licensed): shapes and keys as
    MANO_RIGHT.pkl, a sparse joint regressor, each vertex skinned to one joint, the tips to their finger's last."""
    import scipy.sparse

    from workers.datasets.mano import FINGERTIP_VERTICES

    rng = np.random.default_rng(seed)
    weights = np.zeros((778, 16))
    weights[np.arange(778), np.arange(778) % 16] = 1.0
    for vertex, joint in zip(FINGERTIP_VERTICES, TIP_JOINTS):
        weights[vertex] = 0.0
        weights[vertex, joint] = 1.0
    regressor = rng.uniform(0, 1, (16, 778)) * (rng.uniform(0, 1, (16, 778)) < 0.05)
    model = {
        "v_template": rng.normal(scale=0.04, size=(778, 3)),
        "shapedirs": rng.normal(scale=0.002, size=(778, 3, 10)),
        "posedirs": rng.normal(scale=0.001, size=(778, 3, 135)),
        "J_regressor": scipy.sparse.csc_matrix(regressor / regressor.sum(axis=1, keepdims=True)),
        "weights": weights,
        "kintree_table": np.array([[4294967295] + MANO_PARENTS[1:], list(range(16))]),
        "f": rng.integers(0, 778, (1538, 3)),
    }
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "MANO_RIGHT.pkl", "wb") as f:
        pickle.dump(model, f, protocol=2)
    return model


def test_mano_joints_follow_the_kinematic_chain(tmp_path):
    from workers.datasets.mano import FINGERTIP_VERTICES, load_mano, mano_joints

    raw = write_mano(tmp_path)
    model = load_mano(str(tmp_path))
    betas, trans = np.linspace(-1, 1, 10), np.array([0.1, -0.05, 0.6])
    shaped = raw["v_template"] + raw["shapedirs"] @ betas
    rest = raw["J_regressor"].toarray() @ shaped
    flat = mano_joints(model, np.zeros(48), betas, trans)
    assert np.allclose(flat[:16], rest + trans) and np.allclose(flat[16:], shaped[list(FINGERTIP_VERTICES)] + trans)

    turn = Rotation.from_euler("xyz", [20, -35, 50], degrees=True)
    pose = np.zeros(48)
    pose[:3] = turn.as_rotvec()
    turned = mano_joints(model, pose, betas, trans)
    unposed = np.concatenate([rest, mano_joints(model, pose * 0, betas, np.zeros(3))[16:]])
    assert np.allclose(turned, (unposed - rest[0]) @ turn.as_matrix().T + rest[0] + trans, atol=1e-9), (
        "the wrist turns all"
    )

    bend = np.zeros(48)
    bend[3 * 3 : 3 * 3 + 3] = [0.0, 0.0, 0.6]  # the index finger's last joint
    rigid = replace(model, posedirs=np.zeros_like(model.posedirs))  # no pose blend shapes: skinning alone
    bent = mano_joints(rigid, bend, betas, np.zeros(3))
    straight = mano_joints(rigid, np.zeros(48), betas, np.zeros(3))
    assert list(np.flatnonzero(np.abs(bent - straight).max(axis=1) > 1e-9)) == [17], "only the index tip moves"
    about = Rotation.from_rotvec([0.0, 0.0, 0.6]).as_matrix()
    assert np.allclose(bent[17], about @ (straight[17] - rest[3]) + rest[3]), "about the joint it hangs from"
    blended = mano_joints(model, bend, betas, np.zeros(3))
    assert not np.allclose(blended[16:], bent[16:]), "pose blend shapes move the tips' vertices"

    (tmp_path / "chumpy").mkdir()
    (tmp_path / "chumpy" / "MANO_RIGHT.pkl").write_bytes(
        b"\x80\x02cchumpy.ch\nCh\nq\x00)\x81q\x01."
    )  # what the original release's pickles name
    with pytest.raises(ValueError, match=r"clean_ch\.py"):
        load_mano(str(tmp_path / "chumpy"))


HOI4D_K = np.array([[60.0, 0, 31.5], [0, 62.0, 23.5], [0, 0, 1]])


def hoi4d_mask(i):
    """An RGB 2D mask: the mug (label 1, dark red) moving right, the right hand (label 2, dark green), a
    second mug (label 3, olive: not the held object)."""
    mask = np.zeros((H, W, 3), np.uint8)
    mask[10:20, 10 + i : 30 + i] = (128, 0, 0)
    mask[25:35, 20:40] = (0, 128, 0)
    mask[40:46, 50:60] = (128, 128, 0)
    return mask


def make_hoi4d(root, mano_dir):
    """Two sequences of camera ZY20210800001 (a mug, C2, and a laptop, C3: articulated), their camera
    parameters, right-hand MANO poses and the mug's colour-coded 2D masks (but for frame 2), in HOI4D's layout."""
    write_mano(mano_dir)
    (root / "camera_params" / "ZY20210800001").mkdir(parents=True)
    np.save(root / "camera_params" / "ZY20210800001" / "intrin.npy", HOI4D_K)
    for category in (2, 3):
        path = f"ZY20210800001/H1/C{category}/N01/S100/s01/T1"
        for sub in ("align_rgb", "align_depth", "objpose"):
            (root / path / sub).mkdir(parents=True)
        (root / "handpose" / path).mkdir(parents=True)
        for i in range(FRAMES):
            cv2.imwrite(str(root / path / "align_rgb" / f"{i:05d}.jpg"), _image(i))
            cv2.imwrite(str(root / path / "align_depth" / f"{i:05d}.png"), np.full((H, W), 600 + i, np.uint16))
            euler = {"x": 0.1 * i, "y": -0.2, "z": 0.05 * i}
            entry = {"label": "mug", "center": {"x": 0.01 * i, "y": 0.02, "z": 0.4}, "rotation": euler}
            entry["dimensions"] = {"length": 0.1, "width": 0.08, "height": 0.12}
            if i != 1:
                (root / path / "objpose" / f"{i}.json").write_text(json.dumps({"dataList": [entry]}))
            if category == 2 and i != 2:
                (root / path / "2Dseg" / "mask").mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(root / path / "2Dseg" / "mask" / f"{i:05d}.png"), hoi4d_mask(i)[..., ::-1])  # as BGR
            if i != 2:
                hand = {"poseCoeff": np.full(48, 0.05 * i), "beta": np.zeros(10), "trans": np.array([0.0, 0.0, 0.45])}
                hand["kps2D"] = np.zeros((21, 2))
                with open(root / "handpose" / path / f"{i}.pickle", "wb") as f:
                    pickle.dump(hand, f, protocol=2)


def test_hoi4d_converts_rigid_sequences_with_mano_hands(tmp_path):
    from workers.datasets import hoi4d
    from workers.datasets.mano import load_mano, mano_joints

    root = tmp_path / "hoi4d"
    make_hoi4d(root, tmp_path / "mano")
    out = tmp_path / "corpus"
    args = ("import", "hoi4d", "--src", str(root), "--out", str(out), "--mano", str(tmp_path / "mano"))
    run_cli(*args, "--handpose", str(root / "handpose"), check=True)
    [video] = load_corpus(str(out / "manifest.csv"))
    assert video.video_id == "hoi4d_ZY20210800001_H1_C2_N01_S100_s01_T1", "the laptop (articulated) is left out"
    assert video.prompt == "pick up the mug"
    poses = GroundTruth(video.gt_uri, video.video_id).poses()
    assert list(poses.valid) == [True, False, True]
    r = Rotation.from_euler("XYZ", [0.2, -0.2, 0.1]).as_matrix()
    assert np.allclose(Rotation.from_quat(poses.quat_xyzw[2]).as_matrix(), r, atol=1e-6)
    assert np.allclose(poses.t_xyz_m[2], [0.02, 0.02, 0.4])
    hands = pq.read_table(next(out.rglob("hand_joints.parquet")))
    joints = column_array(hands, "joints_cam_m", (21, 3))
    expected = mano_joints(load_mano(str(tmp_path / "mano")), np.full(48, 0.05), np.zeros(10), [0.0, 0.0, 0.45])
    assert np.allclose(joints[1], expected[MANO_TO_OPENPOSE], atol=1e-6)
    assert list(hands.column("valid").to_pylist()) == [True, True, False]
    depth = pq.read_table(next(out.rglob("depth.parquet")))
    first = decode_depth(depth.column("depth_png")[0].as_py(), depth.column("depth_scale_m")[0].as_py())
    assert first[0, 0] == pytest.approx(0.600, abs=1e-3)
    labels = [decode_labels(png) for png in GroundTruth(video.gt_uri, video.video_id).labels_at(np.arange(3))]
    for i in (0, 1):
        expected = np.zeros((H, W), np.uint8)
        expected[10:20, 10 + i : 30 + i] = 1
        expected[25:35, 20:40] = 2
        assert np.array_equal(labels[i], expected), "the held mug is 1, the right hand 2, the second mug background"
    assert not labels[2].any(), "a frame without its mask file gets an empty mask"

    listed = tmp_path / "list.txt"
    listed.write_text("ZY20210800001/H1/C3/N01/S100/s01/T1\n")
    both = list(hoi4d.iter_videos(str(root), sequences=str(listed), include_articulated=True))
    assert [v.video_id for v in both] == ["hoi4d_ZY20210800001_H1_C3_N01_S100_s01_T1"]
    assert both[0].joints_cam_m is None, "without --handpose no hands"
    listed.write_text("ZY20210800001/H1/C5/N01/S100/s01/T1\n")
    with pytest.raises(FileNotFoundError, match="1 of the 1 sequences listed"):
        next(hoi4d.iter_videos(str(root), sequences=str(listed)))
    no_mano = run_cli("import", "hoi4d", "--src", str(root), "--out", str(tmp_path / "x"), "--handpose", str(root))
    assert no_mano.returncode == 2 and "pass --mano" in no_mano.stderr
    with pytest.raises(FileNotFoundError, match="HOI4D release root"):
        next(hoi4d.iter_videos(str(tmp_path)))


def test_hoi4d_and_mano_say_what_is_missing(tmp_path):
    from workers.datasets import hoi4d
    from workers.datasets.mano import load_mano

    root = tmp_path / "hoi4d"
    make_hoi4d(root, tmp_path / "mano")
    mug = root / "ZY20210800001/H1/C2/N01/S100/s01/T1"
    with pytest.raises(FileNotFoundError, match=r"MANO_RIGHT\.pkl"):
        load_mano(str(tmp_path))
    with open(tmp_path / "mano" / "MANO_RIGHT.pkl", "wb") as f:
        pickle.dump(
            {"v_template": np.zeros((10, 3)), "J_regressor": np.zeros((16, 10)), "kintree_table": np.zeros((2, 16))}, f
        )
    with pytest.raises(ValueError, match="not a MANO model"):
        load_mano(str(tmp_path / "mano"))
    cv2.imwrite(str(mug / "2Dseg" / "mask" / "00001.png"), np.zeros((10, 12, 3), np.uint8))
    frames = iter(next(hoi4d.iter_videos(str(root))).frames)
    next(frames)
    with pytest.raises(ValueError, match=r"00001\.png' is \(12, 10\) but its frame is \(64, 48\)"):
        next(frames)
    (root / "camera_params" / "ZY20210800001" / "intrin.npy").unlink()
    with pytest.raises(FileNotFoundError, match="pass --cameras"):
        next(hoi4d.iter_videos(str(root)))
    shutil.rmtree(mug / "align_rgb")
    (mug / "align_rgb").mkdir()
    with pytest.raises(FileNotFoundError, match=r"decode image\.mp4"):
        next(hoi4d.iter_videos(str(root), cameras=str(tmp_path)))
    out = ("--out", str(tmp_path / "x"))
    split = run_cli("import", "hoi4d", "--src", str(root), *out, "--split", "s3")
    assert split.returncode == 2 and "--sequences" in split.stderr
    foreign = run_cli("import", "ho3d", "--src", str(root), *out, "--handpose", str(root))
    assert foreign.returncode == 2 and "are for HOI4D only" in foreign.stderr


def test_long_sequences_keep_every_kth_frame_at_the_rate_it_leaves(tmp_path):
    """The paper subsamples sequences of over 300 frames uniformly: each importer keeps every k-th frame (the
    fewest k that leave at most ``max_frames``), its ground truth with it, and divides the frame rate by k."""
    from workers.datasets import hoi4d
    from workers.datasets.common import PAPER_MAX_FRAMES, frame_stride

    assert [frame_stride(n, PAPER_MAX_FRAMES) for n in (72, 300, 301, 600, 601, 2000)] == [1, 1, 2, 2, 3, 7]
    assert frame_stride(2000, 0) == frame_stride(2000, None) == 1
    make_dexycb(tmp_path / "dexycb")
    make_ho3d(tmp_path / "ho3d", "v3")
    make_oakink(tmp_path / "oakink")
    make_hoi4d(tmp_path / "hoi4d", tmp_path / "mano")
    loaders = {
        "dexycb": lambda **o: dexycb.iter_videos(str(tmp_path / "dexycb"), **o),
        "ho3d": lambda **o: ho3d.iter_videos(str(tmp_path / "ho3d"), **o),
        "oakink": lambda **o: oakink.iter_videos(str(tmp_path / "oakink"), **o),
        "hoi4d": lambda **o: hoi4d.iter_videos(
            str(tmp_path / "hoi4d"), handpose=str(tmp_path / "hoi4d" / "handpose"), mano=str(tmp_path / "mano"), **o
        ),
    }
    for name, videos in loaders.items():
        [whole] = list(videos(max_frames=FRAMES))
        [kept] = list(videos(max_frames=FRAMES - 1))
        assert len(kept.quat_xyzw) == 2 and kept.fps == whole.fps / 2, name
        assert np.array_equal(kept.quat_xyzw, whole.quat_xyzw[::2]) and np.array_equal(kept.t_xyz_m, whole.t_xyz_m[::2])
        assert np.array_equal(kept.pose_valid, whole.pose_valid[::2]), name
        assert np.array_equal(kept.joints_cam_m, whole.joints_cam_m[::2]), name
        images = [rgb for rgb, _, _ in kept.frames]
        assert [int(image[0, 0, 0]) for image in images] == [int(_image(i)[0, 0, 0]) for i in (0, 2)], name

    out = tmp_path / "corpus"
    imported = run_cli(
        "import", "ho3d", "--src", str(tmp_path / "ho3d"), "--out", str(out), "--max-frames", "2", check=True
    )
    assert imported.stderr.startswith("[1] ho3d_train_ABF10 ("), "a line per video imported"
    [video] = load_corpus(str(out / "manifest.csv"))
    assert video.fps == ho3d.FPS / 2 and len(GroundTruth(str(out / "gt" / video.video_id)).poses().valid) == 2
