"""The tree's import graph, every import statement counted (module level, inside functions, under
TYPE_CHECKING): no circles, and imports only go down the floors commands -> stages -> workers -> pipeline.

Also: a new mask backend is one new module and one registry line (here: one ``register`` call from a
plugin module named in the config), and stages import no model library at import time.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from conftest import run_cli, write_config

REPO = Path(__file__).resolve().parents[1]
FLOORS = {"pipeline": 0, "workers": 1, "stages": 2, "commands": 3}


def modules() -> dict[str, Path]:
    found = {}
    for package in FLOORS:
        for path in sorted((REPO / package).rglob("*.py")):
            parts = list(path.relative_to(REPO).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join(parts)] = path
    return found


def import_graph() -> dict[str, set[str]]:
    """module -> the project modules it imports anywhere in its text."""
    known = modules()
    graph: dict[str, set[str]] = {name: set() for name in known}
    for name, path in known.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(
                        package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else [])
                    )
                targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base for alias in node.names]
            for target in targets:
                while target and target not in known:
                    target = target.rpartition(".")[0]
                if target and target != name:
                    graph[name].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    sys.setrecursionlimit(10000)
    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_no_import_circles():
    assert cycles(import_graph()) == []


def test_imports_only_go_down_the_floors():
    upward = [
        f"{m} -> {t}"
        for m, targets in import_graph().items()
        for t in targets
        if FLOORS[t.split(".")[0]] > FLOORS[m.split(".")[0]]
    ]
    assert upward == [], "imports climbing a floor:\n" + "\n".join(sorted(upward))


def test_the_engine_and_the_stage_modules_import_no_model_library():
    """``compose --help``, status and cached runs stay light: importing every stage loads no torch or transformers."""
    code = (
        "import sys, pipeline.cli, pipeline.registry as r\n"
        "[r.get(n) for n in r.available()]\n"
        "heavy = ('torch', 'transformers', 'mediapipe', 'open3d', 'robosuite', 'mujoco')\n"
        "heavy = sorted(m for m in heavy if m in sys.modules)\n"
        "print(','.join(heavy))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO)
    assert result.stdout.strip() == "", f"imported at stage import time: {result.stdout}"


TOY_BACKEND = '''"""A toy mask backend: the whole frame where a hand is seen (the new file of the test)."""
from typing import Literal
import numpy as np
from workers.backends import BackendParams
from workers.backends.mask import MASK_BACKENDS
from workers.tracks import MaskTrack


class Params(BackendParams):
    name: Literal["toy"] = "toy"
    fill: float = 1.0


class Backend:
    def __init__(self, params):
        self.params = params

    def segment(self, video, frames, hands):
        shape = (frames.height, frames.width)
        masks = [np.ones(shape, bool) if hands.detected[k] else None for k in range(len(frames))]
        return MaskTrack(masks, np.where(hands.detected, self.params.fill, 0.0))


MASK_BACKENDS.register("toy", __name__)  # the registry line
'''


def test_a_new_mask_backend_is_one_file_and_one_registry_line(synth_corpus, tmp_path):
    import numpy as np
    import pyarrow.parquet as pq

    (tmp_path / "toy_mask.py").write_text(TOY_BACKEND)
    stages = {
        "decode": {},
        "hands": {"backend": {"name": "synthetic", "drop_probability": 0.0}},
        "mask": {"min_area_px": 0, "backend": {"name": "toy", "fill": 0.5}},
    }
    config = write_config(tmp_path / "run.yaml", synth_corpus / "manifest.csv", stages, plugins=["toy_mask"])
    run_cli("run", str(config), "--no-progress", env={"PYTHONPATH": f"{tmp_path}:{Path(__file__).parent}"}, check=True)
    table = pq.read_table(next((tmp_path / "store" / "mask").rglob("masks.parquet")))
    assert np.allclose(table.column("score").to_numpy(), 0.5) and (table.column("area_px").to_numpy() == 128 * 96).all()

    bad = write_config(
        tmp_path / "bad.yaml",
        synth_corpus / "manifest.csv",
        {**stages, "mask": {"backend": {"name": "tyo"}}},
        plugins=["toy_mask"],
    )
    result = run_cli("run", str(bad), env={"PYTHONPATH": f"{tmp_path}:{Path(__file__).parent}"})
    assert result.returncode == 2 and "unknown mask backend 'tyo'; did you mean 'toy'?" in result.stderr
