"""Cache keys and the per-(stage, video) state that both the executor and ``compose status`` read.

A key is the hash of (stage name, stage version, the stage's own parameters, its identity, the
keys of the stages it reads, and the fingerprints of the manifest files it reads besides them);
a root stage's input is the source video's fingerprint. Changing a stage's parameters therefore
changes its key and every key downstream of it, and nothing upstream.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any, Literal

from pipeline import layout
from pipeline.artifact import Artifact, ArtifactDir
from pipeline.config import LoadedConfig
from pipeline.corpus import VideoItem, load_corpus
from pipeline.graph import StageGraph
from pipeline.stage import Inputs, Stage, StageSpec
from pipeline.store import Store

State = Literal["done", "failed", "pending"]
KEY_LENGTH = 20


def cache_key(spec: StageSpec, identity: dict[str, Any], inputs: dict[str, Any]) -> str:
    payload = {
        "stage": spec.name,
        "version": spec.cls.version,
        "params": spec.params.model_dump(mode="json"),
        "identity": identity,
        "inputs": inputs,
    }
    blob = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:KEY_LENGTH]


@dataclass(frozen=True)
class Slot:
    """Where one stage's output for one video (or for the corpus) lives, and under which key."""

    spec: StageSpec
    key: str
    path: str
    video_id: str | None


class Plan:
    """A loaded config bound to its store, corpus and stage graph."""

    def __init__(self, config: LoadedConfig, videos: list[VideoItem] | None = None):
        """``videos`` None: the corpus, read when ``videos`` is first asked for (a run's driver and ``compose
        status`` never ask: they stream it, ``pipeline.groups``); workers that get their videos in rows pass []."""
        self.config = config
        self.store = Store(config.run.store)
        self.graph = StageGraph(config.stages, where=config.path)
        self._videos = videos
        self.stages: dict[str, Stage] = {spec.name: spec.build() for spec in self.graph.order}
        self.identities = {name: stage.identity() for name, stage in self.stages.items()}
        self.side_inputs = {name: stage.side_inputs() for name, stage in self.stages.items()}

    @property
    def videos(self) -> list[VideoItem]:
        """The whole corpus, sorted by video id (read once)."""
        if self._videos is None:
            self._videos = load_corpus(self.config.run.corpus)
        return self._videos

    def video_slot(self, spec: StageSpec, video: VideoItem, upstream_keys: dict[str, str]) -> Slot:
        upstream = spec.cls.upstream()
        if upstream:
            inputs: dict[str, Any] = {u: upstream_keys[u] for u in upstream}
        else:
            inputs = {"source": video.fingerprint(self.config.run.fingerprint)}
        for column in self.side_inputs[spec.name]:
            inputs[column] = video.side_input(column)
        return self.slot_at(spec, video.video_id, cache_key(spec, self.identities[spec.name], inputs))

    def video_slots(self, video: VideoItem) -> dict[str, Slot]:
        """Every per-video stage's slot for ``video``, keys chained in graph order (no store access)."""
        keys: dict[str, str] = {}
        slots = {}
        for spec in self.graph.video_stages:
            slots[spec.name] = self.video_slot(spec, video, keys)
            keys[spec.name] = slots[spec.name].key
        return slots

    def slot_at(self, spec: StageSpec, video_id: str, key: str) -> Slot:
        return Slot(spec, key, layout.artifact_dir(self.store.root, spec.name, video_id, key), video_id)

    def corpus_slot(self, spec: StageSpec, inputs: dict[str, dict[str, str]]) -> Slot:
        key = cache_key(spec, self.identities[spec.name], inputs)
        return Slot(spec, key, layout.corpus_artifact_dir(self.store.root, spec.name, key), None)

    def corpus_inputs(
        self, spec: StageSpec, done_keys: dict[str, dict[str, str]], corpus_keys: dict[str, str]
    ) -> dict[str, dict[str, str]] | None:
        """The key-relevant inputs of a corpus-level stage: ``{upstream: {video_id: key}}`` of the
        finished videos, or ``{upstream: {"_corpus": key}}`` for a corpus-level upstream; None
        while a corpus-level upstream has not finished."""
        inputs: dict[str, dict[str, str]] = {}
        for upstream in spec.cls.upstream():
            if self.graph.by_name[upstream].cls.scope == "corpus":
                if upstream not in corpus_keys:
                    return None
                inputs[upstream] = {layout.CORPUS_SCOPE_DIR: corpus_keys[upstream]}
            else:
                inputs[upstream] = dict(sorted(done_keys.get(upstream, {}).items()))
        return inputs

    def finished_inputs(self, video: VideoItem, artifacts: tuple[Artifact, ...], reader: str) -> Inputs | None:
        """A reader of ``artifacts`` for ``video`` from the current config's finished slots, or None while
        any of their stages has not finished (for commands that read a run's results)."""
        slots = self.video_slots(video)
        needed = dict.fromkeys(a.stage for a in artifacts)
        if any(stage not in slots or self.completion(slots[stage]) is None for stage in needed):
            return None
        return Inputs({stage: self.artifacts(slots[stage]) for stage in needed}, artifacts, reader)

    def artifacts(self, slot: Slot) -> ArtifactDir:
        return ArtifactDir(self.store, slot.path, slot.spec.name, slot.spec.cls.outputs)

    def completion(self, slot: Slot) -> dict[str, Any] | None:
        record = self.store.read_json(layout.join(slot.path, layout.COMPLETE_RECORD))
        return record if record is not None and record.get("key") == slot.key else None

    def failure(self, slot: Slot) -> dict[str, Any] | None:
        return self.store.read_json(layout.join(slot.path, layout.FAILED_RECORD))

    def state_and_record(self, slot: Slot) -> tuple[State, dict[str, Any] | None]:
        """The slot's state and, when done, its completion record (one read of the store for both)."""
        if (record := self.completion(slot)) is not None:
            return "done", record
        if self.failure(slot) is not None:
            return "failed", None
        return "pending", None
