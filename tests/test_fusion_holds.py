"""The shipped ComPose checkpoint keeps beating the constant alpha on clips it never saw.

A small fixed corpus (seed 21) is scored against the constant alpha chosen on a separate small selection
corpus (seed 7), as the evaluation protocol does (docs/method.md). If a change to the network, its
evidence features, the training recipe or the checkpoint makes the learned fusion lose to that constant
on ARE or RRE, this fails.
"""

from __future__ import annotations

import json

import pytest

from conftest import PERCEPTION_STAGES, run_cli, write_config

pytestmark = [pytest.mark.slow]


def corpus_run(tmp_path, name: str, seed: int):
    from workers.synth import SynthSpec, write_corpus

    corpus = tmp_path / name
    write_corpus(str(corpus), SynthSpec(videos=6, seed=seed, frames=32, width=160, height=120), workers=2)
    config = write_config(
        tmp_path / f"{name}.yaml",
        corpus / "manifest.csv",
        {**PERCEPTION_STAGES, "compose": {}},
        tmp_path / f"{name}_store",
    )
    run_cli("run", str(config), "--no-progress", check=True)
    return config, corpus


def test_the_learned_fusion_beats_the_constant_alpha_chosen_elsewhere(tmp_path):
    selection, selection_gt = corpus_run(tmp_path, "selection", 7)
    test, test_gt = corpus_run(tmp_path, "test", 21)
    out = tmp_path / "eval.json"
    run_cli(
        "eval",
        *("--pred", str(test), "--gt", str(test_gt)),
        *("--select-pred", str(selection), "--select-gt", str(selection_gt)),
        *("--out", str(out)),
        check=True,
    )
    rows = json.loads(out.read_text())["datasets"]["synthetic"]
    learned, constant = rows["learned_alpha"], rows["constant_alpha"]
    assert learned["are_deg"] < constant["are_deg"], (learned, constant)
    assert learned["rre_deg"] < constant["rre_deg"], (learned, constant)
