"""The stage graph: the configured stages in dependency order, checked before anything runs.

Edges come from the artifacts each stage declares it reads: every input must be an output its
producing stage declares, that stage must be configured, and a per-video stage cannot read a
corpus-level one.
"""

from __future__ import annotations

from pipeline.artifact import check_declared
from pipeline.stage import StageSpec


class GraphError(ValueError):
    """The configured stages cannot form a valid pipeline."""


class StageGraph:
    """Configured stages ordered so that every stage comes after the stages it reads."""

    def __init__(self, specs: tuple[StageSpec, ...], where: str = "config"):
        by_name = {s.name: s for s in specs}
        for spec in specs:
            try:
                check_declared(spec.name, spec.cls.outputs)
            except ValueError as exc:
                raise GraphError(f"{where}: {exc}") from None
            for artifact in spec.cls.inputs:
                producer = by_name.get(artifact.stage)
                if producer is None:
                    raise GraphError(
                        f"{where}: stage {spec.name!r} reads {artifact}, but stage {artifact.stage!r} is not listed "
                        f"under 'stages'; add {artifact.stage!r} there"
                    )
                if artifact not in producer.cls.outputs:
                    raise GraphError(
                        f"{where}: stage {spec.name!r} reads {artifact}, which stage {artifact.stage!r} does not write "
                        f"(it writes {[str(a) for a in producer.cls.outputs]})"
                    )
                if spec.cls.scope == "video" and producer.cls.scope == "corpus":
                    raise GraphError(
                        f"{where}: per-video stage {spec.name!r} cannot read corpus-level stage {artifact.stage!r}"
                    )
        self.by_name = by_name
        self.order = self._topological(specs, where)

    @staticmethod
    def _topological(specs: tuple[StageSpec, ...], where: str) -> tuple[StageSpec, ...]:
        done: list[StageSpec] = []
        placed: set[str] = set()
        remaining = list(specs)
        while remaining:
            ready = [s for s in remaining if all(u in placed for u in s.cls.upstream())]
            if not ready:
                raise GraphError(f"{where}: stages {[s.name for s in remaining]} depend on each other in a cycle")
            for spec in ready:
                done.append(spec)
                placed.add(spec.name)
                remaining.remove(spec)
        video = [s for s in done if s.cls.scope == "video"]
        corpus = [s for s in done if s.cls.scope == "corpus"]
        return tuple(video + corpus)

    @property
    def video_stages(self) -> tuple[StageSpec, ...]:
        return tuple(s for s in self.order if s.cls.scope == "video")

    @property
    def corpus_stages(self) -> tuple[StageSpec, ...]:
        return tuple(s for s in self.order if s.cls.scope == "corpus")

    def downstream(self, names: set[str]) -> set[str]:
        """``names`` and every stage that reads from them, directly or not."""
        self._check_names(names)
        out = set(names)
        for spec in self.order:
            if any(u in out for u in spec.cls.upstream()):
                out.add(spec.name)
        return out

    def upstream(self, names: set[str]) -> set[str]:
        """``names`` and every stage they read from, directly or not."""
        self._check_names(names)
        out = set(names)
        for spec in reversed(self.order):
            if spec.name in out:
                out.update(spec.cls.upstream())
        return out

    def read_directly(self, names: list[str]) -> set[str]:
        """The stages that the stages ``names`` read themselves (what a corpus-level stage needs the keys of)."""
        return {u for name in names for u in self.by_name[name].cls.upstream()}

    def _check_names(self, names: set[str]) -> None:
        unknown = sorted(names - set(self.by_name))
        if unknown:
            raise GraphError(f"unknown stage(s) {unknown}; this config runs {[s.name for s in self.order]}")
