"""Run a few stages on a corpus in a store of their own, always recomputing one of them: what the quality
benchmarks (``mask_quality.py``, ``camera_motion.py``) measure, with the stages before it cached."""

from __future__ import annotations

from pathlib import Path

import yaml


def run_recomputing(corpus: Path, store: Path, stages: dict, stage: str) -> float:
    """Run ``stages`` (a config's ``stages:`` mapping) on ``corpus`` in ``store``, ``stage`` recomputed; its
    seconds, summed over videos. The config is left in ``store / 'run.yaml'`` for reading the results."""
    from pipeline.config import load_config
    from pipeline.executor import InProcessExecutor

    store.mkdir(parents=True, exist_ok=True)
    config = store / "run.yaml"
    config.write_text(yaml.safe_dump({"store": str(store), "corpus": str(corpus / "manifest.csv"), "stages": stages}))
    summary = InProcessExecutor(load_config(str(config)), force={stage}, progress=False).run()
    return summary.stages[stage].seconds
