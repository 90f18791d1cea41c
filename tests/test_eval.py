"""``compose eval``: variants rebuilt from per-pair cues, the table, the JSON, and run lookup."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from workers.datasets.gt_corpus import GTVideo, write_gt_corpus
from workers.formats import PAIRS_SCHEMA, QUAT, VEC3, fixed_list, trajectory_table
from workers.geometry.hand import NUM_JOINTS
from workers.geometry.rotations import matrix_to_quat

from conftest import run_cli, write_config, write_manifest
from helpers.media import write_clip

FRAMES = 20


def gt_motion(seed: int):
    rng = np.random.default_rng(seed)
    rotvecs = np.cumsum(rng.normal(scale=0.06, size=(FRAMES, 3)), axis=0)
    rotations = Rotation.from_rotvec(rotvecs).as_matrix()
    translations = np.cumsum(rng.normal(scale=0.01, size=(FRAMES, 3)), axis=0) + [0, 0, 0.5]
    return rotations, translations


def write_gt(folder, video_ids):
    def videos():
        for seed, video_id in enumerate(video_ids):
            r, t = gt_motion(seed)
            yield GTVideo(
                video_id=video_id,
                frames=((np.zeros((16, 16, 3), np.uint8), None, None) for _ in range(FRAMES)),
                fps=10.0,
                intrinsics=(20.0, 20.0, 7.5, 7.5),
                prompt="pick up the box",
                quat_xyzw=matrix_to_quat(r),
                t_xyz_m=t,
                pose_valid=np.ones(FRAMES, bool),
            )

    write_gt_corpus(str(folder), videos(), "toyset", "test")


def write_prediction(folder, video_id, seed, hand_missing=(), rolled=()):
    """Object cue exact, hand cue off by a constant 3 degrees a step, full output = object cue. Pairs in
    ``hand_missing`` have no hand cue (identity rotation, ``hand_valid`` False, as compose writes them); on
    pairs in ``rolled`` neither cue saw the turn (the identity) and the rolling cue has it."""
    r, t = gt_motion(seed)
    relative = r[1:] @ np.swapaxes(r[:-1], -1, -2)
    bias = Rotation.from_euler("z", 3, degrees=True).as_matrix()
    q_obj = matrix_to_quat(relative)
    q_hand = matrix_to_quat(bias @ relative)
    rolling = np.zeros(FRAMES - 1, bool)
    rolling[list(rolled)] = True
    turns = Rotation.from_matrix(relative).as_rotvec()
    roll_axis = np.where(rolling[:, None], turns / np.linalg.norm(turns, axis=1, keepdims=True), 0.0)
    q_roll = np.where(rolling[:, None], q_obj, [0.0, 0.0, 0.0, 1.0])
    q_obj = np.where(rolling[:, None], [0.0, 0.0, 0.0, 1.0], q_obj)
    q_hand = np.where(rolling[:, None], [0.0, 0.0, 0.0, 1.0], q_hand)
    hand_valid = np.ones(FRAMES - 1, bool)
    hand_valid[list(hand_missing)] = False
    q_hand[~hand_valid] = [0.0, 0.0, 0.0, 1.0]
    start = Rotation.from_euler("x", 50, degrees=True).as_matrix() @ r[0]
    chained = [start]
    for step in relative:
        chained.append(step @ chained[-1])
    trajectory = trajectory_table(
        np.arange(FRAMES),
        np.arange(FRAMES),
        np.arange(FRAMES) / 10.0,
        matrix_to_quat(np.stack(chained)),
        2.0 * t,
        np.ones(FRAMES, bool),
    )
    pairs = pa.Table.from_arrays(
        [
            pa.array(np.arange(FRAMES - 1, dtype=np.int32)),
            pa.array(np.arange(1, FRAMES, dtype=np.int32)),
            fixed_list(q_obj, QUAT),
            fixed_list(q_obj, QUAT),
            fixed_list(q_hand, QUAT),
            pa.array(np.full(FRAMES - 1, 0.2)),
            fixed_list(q_obj, QUAT),
            pa.array(np.ones(FRAMES - 1, bool)),
            pa.array(np.ones(FRAMES - 1, bool)),
            pa.array(hand_valid),
            fixed_list(np.full((FRAMES - 1, NUM_JOINTS), 1 / NUM_JOINTS), PAIRS_SCHEMA.field("joint_weights").type),
            pa.array(rolling),
            fixed_list(roll_axis, VEC3),
            fixed_list(q_roll, QUAT),
        ],
        schema=PAIRS_SCHEMA,
    )
    (folder / video_id).mkdir(parents=True)
    pq.write_table(trajectory, folder / video_id / "trajectory.parquet")
    pq.write_table(pairs, folder / video_id / "pairs.parquet")


def test_eval_builds_all_variants_and_writes_table_and_json(tmp_path):
    write_gt(tmp_path / "gt", ["a", "b"])
    for seed, video_id in enumerate(["a", "b"]):
        write_prediction(tmp_path / "pred", video_id, seed)
    out = tmp_path / "eval.json"
    result = run_cli(
        "eval", "--pred", str(tmp_path / "pred"), "--gt", str(tmp_path / "gt"), "--out", str(out), check=True
    )
    assert "== toyset ==" in result.stdout and "object only (alpha=0)" in result.stdout
    report = json.loads(out.read_text())
    rows = report["datasets"]["toyset"]
    assert set(rows) == {"object_only", "hand_only", "fixed_alpha_0.5", "learned_alpha", "full"}
    assert rows["object_only"]["videos"] == 2
    assert rows["object_only"]["are_deg"] == pytest.approx(0.0, abs=1e-6), "exact cue, start offset aligned away"
    assert rows["object_only"]["ate"] == pytest.approx(0.0, abs=1e-9), "translation scale absorbed by Umeyama"
    assert rows["full"]["rre_deg"] == pytest.approx(0.0, abs=1e-6)
    assert 2.5 < rows["hand_only"]["rre_deg"] < 6.0, "3 degrees of camera-frame bias per step, seen through the drift"
    assert 0.5 < rows["fixed_alpha_0.5"]["rre_deg"] < rows["hand_only"]["rre_deg"]
    assert rows["hand_only"]["are_deg"] > rows["fixed_alpha_0.5"]["are_deg"] > 1.0
    assert rows["learned_alpha"]["rre_deg"] == pytest.approx(0.0, abs=1e-6), "q_fused is the exact object cue here"
    assert "full vs best other" in result.stdout
    assert "learned alpha vs best fixed (object only (alpha=0)): RRE" in result.stdout
    assert len(report["videos"]) == 10


def test_every_rebuilt_variant_takes_the_rolling_turn_where_the_object_rolls(tmp_path):
    write_gt(tmp_path / "gt", ["a"])
    write_prediction(tmp_path / "pred", "a", 0, rolled=range(6, 13))
    out = tmp_path / "eval.json"
    run_cli("eval", "--pred", str(tmp_path / "pred"), "--gt", str(tmp_path / "gt"), "--out", str(out), check=True)
    rows = json.loads(out.read_text())["datasets"]["toyset"]
    assert rows["object_only"]["are_deg"] == pytest.approx(0.0, abs=1e-6), "the rolled turns are the rolling cue's"
    assert rows["fixed_alpha_0.5"]["are_deg"] < rows["hand_only"]["are_deg"]
    pairs = pq.read_table(tmp_path / "pred" / "a" / "pairs.parquet")
    pq.write_table(
        pairs.drop_columns(["rolling", "roll_axis", "q_roll_xyzw"]), tmp_path / "pred" / "a" / "pairs.parquet"
    )
    run_cli(
        "eval",
        "--pred",
        str(tmp_path / "pred"),
        "--gt",
        str(tmp_path / "gt"),
        "--out",
        str(out),
        "--overwrite",
        check=True,
    )
    before = json.loads(out.read_text())["datasets"]["toyset"]
    assert before["object_only"]["are_deg"] > 5.0, "a run from before the rolling cue: the cue's own turns"


def test_eval_of_a_run_config_reads_the_store(tmp_path):
    folder = tmp_path / "corpus"
    folder.mkdir()
    write_clip(folder / "a.mp4", frames=FRAMES, width=16, height=16, fps=10)
    manifest = write_manifest(folder / "manifest.csv", [{"uri": "a.mp4", "video_id": "a"}])
    write_gt(tmp_path / "gt", ["a"])
    config = write_config(
        tmp_path / "run.yaml",
        manifest,
        {"decode": {}, "gt_replay": {"gt_corpus": str(tmp_path / "gt")}},
        plugins=["helpers.plugin_stages"],
    )
    run_cli("run", str(config), "--no-progress", check=True)
    result = run_cli("eval", "--pred", str(config), "--gt", str(tmp_path / "gt"), check=True)
    assert "full pipeline" in result.stdout and "object only" not in result.stdout
    line = next(row for row in result.stdout.splitlines() if row.startswith("full pipeline"))
    assert [float(v) for v in line.split()[2:6]] == pytest.approx([0, 0, 0, 0], abs=1e-6)


def test_eval_errors_are_clear(tmp_path):
    result = run_cli("eval", "--pred", str(tmp_path / "nothing"), "--gt", str(tmp_path))
    assert result.returncode == 2 and "neither a run config" in result.stderr


def test_a_missing_hand_cue_leaves_the_object_cue_whole_in_every_baseline(tmp_path):
    """Where the hand was not seen, fixed alpha = 0.5 uses the object cue alone (it used to halve it)."""
    write_gt(tmp_path / "gt", ["a"])
    write_prediction(tmp_path / "pred", "a", 0, hand_missing=range(0, FRAMES - 1, 2))
    out = tmp_path / "eval.json"
    run_cli("eval", "--pred", str(tmp_path / "pred"), "--gt", str(tmp_path / "gt"), "--out", str(out), check=True)
    rows = json.loads(out.read_text())["datasets"]["toyset"]
    half = rows["fixed_alpha_0.5"]["rre_deg"]
    assert 0.5 < half < 1.6, "half the pairs carry half the 3-degree hand bias; the others the exact object cue"
    assert rows["hand_only"]["rre_deg"] > 2.0 * half, "hand only holds the rotation where the hand is missing"


def test_the_constant_alpha_is_chosen_on_the_selection_corpus_and_compared_per_clip(tmp_path):
    write_gt(tmp_path / "select_gt", ["s1", "s2"])
    write_gt(tmp_path / "gt", ["a", "b", "c"])
    for seed, video_id in enumerate(["s1", "s2"]):
        write_prediction(tmp_path / "select", video_id, seed)
    for seed, video_id in enumerate(["a", "b", "c"]):
        write_prediction(tmp_path / "pred", video_id, seed)
    out = tmp_path / "eval.json"
    result = run_cli(
        "eval",
        "--pred",
        str(tmp_path / "pred"),
        "--gt",
        str(tmp_path / "gt"),
        "--select-pred",
        str(tmp_path / "select"),
        "--select-gt",
        str(tmp_path / "select_gt"),
        "--out",
        str(out),
        check=True,
    )
    report = json.loads(out.read_text())
    assert report["constant_alpha"] == 0.0, "the object cue is exact on the selection corpus"
    assert "constant alpha 0.0, chosen on" in result.stdout
    rows = report["datasets"]["toyset"]
    assert rows["constant_alpha"]["are_deg"] == pytest.approx(rows["object_only"]["are_deg"], abs=1e-9)
    against_hand = next(
        c for c in report["comparisons"]["toyset"] if (c["other"], c["metric"]) == ("hand_only", "are_deg")
    )
    low, high = against_hand["ci95"]
    assert against_hand["clips"] == 3 and against_hand["subject_better"] == 3
    assert low <= against_hand["mean_diff"] <= high < 0, "the learned (exact) cue beats the biased hand on every clip"
    assert report["families"]["toyset"]["box"]["learned_alpha"]["videos"] == 3, "family: the prompt's object phrase"
    assert "ARE per object family" in result.stdout and "better on 3 of 3" in result.stdout
    missing = run_cli(
        "eval", "--pred", str(tmp_path / "pred"), "--gt", str(tmp_path / "gt"), "--select-pred", str(tmp_path)
    )
    assert missing.returncode == 2 and "--select-pred and --select-gt go together" in missing.stderr


def test_several_selection_corpora_choose_one_constant_alpha_together(tmp_path):
    """The classic and the diverse selection corpora decide together; each run goes with its own truth."""
    for name, ids in (("sel_a", ["s1", "s2"]), ("sel_b", ["s3"]), ("test", ["a", "b"])):
        write_gt(tmp_path / f"{name}_gt", ids)
        for seed, video_id in enumerate(ids):
            write_prediction(tmp_path / name, video_id, seed)
    selection = ["--select-pred", str(tmp_path / "sel_a"), "--select-gt", str(tmp_path / "sel_a_gt")]
    selection += ["--select-pred", str(tmp_path / "sel_b"), "--select-gt", str(tmp_path / "sel_b_gt")]
    base = ["eval", "--pred", str(tmp_path / "test"), "--gt", str(tmp_path / "test_gt")]
    result = run_cli(*base, *selection, check=True)
    assert f"constant alpha 0.0, chosen on {tmp_path / 'sel_a_gt'}, {tmp_path / 'sel_b_gt'}" in result.stdout
    unpaired = run_cli(*base, *selection[:6])
    assert unpaired.returncode == 2 and "each selection run with its ground truth" in unpaired.stderr


def test_paired_bootstrap_interval_is_seeded_and_covers_the_mean():
    from workers.evaluation.report import paired_interval

    diffs = np.random.default_rng(1).normal(-1.0, 0.5, 40)
    low, high = paired_interval(diffs)
    assert paired_interval(diffs) == (low, high)
    assert low < diffs.mean() < high < 0 and high - low < 0.5
