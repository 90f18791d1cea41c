"""The corpus in groups of bounded size, each with its stages' index entries: how a run's driver and
``compose status`` walk a corpus of any size without holding it.

A corpus of up to ``GROUP_VIDEOS`` videos (after ``--shard``) is one group, sorted by video id, with each
stage's whole index listing: small corpora cost nothing extra. A larger one is read twice as a stream
(``pipeline.corpus.iter_corpus``). The first pass checks every row and that the ids are unique from a
64-bit hash of each (8 bytes a video); the second spills the rows into hash buckets of about
``GROUP_VIDEOS / 2`` videos each, files in a temporary folder, and each stage's index listing is streamed
into the same buckets (a marker goes where its video id goes). The buckets are then read back one at a
time. So what the driver holds grows with a bucket, not with the corpus; the temporary folder holds about
300 bytes a video and a marker's name for each slot, and is deleted when the walk ends.
"""

from __future__ import annotations

import os
import pickle
import tempfile
from array import array
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.corpus import CorpusError, VideoItem, duplicate_error, id_hash, in_shard, iter_corpus
from pipeline.index import Entry, StateIndex, keep

GROUP_VIDEOS = 2048
"""Corpora up to this size are walked as one group; larger ones in buckets of about half of it."""
SPILL_BUFFER_RECORDS = 8192
"""Spilled records (a video, a marker) buffered before they are appended to their bucket files."""

Listing = dict[tuple[str, str], Entry]


@dataclass
class Group:
    """Some videos of the corpus (sorted by id) and, per stage, the index entries of their slots (None for
    a stage whose index is not built: read the slots' records)."""

    videos: list[VideoItem]
    listings: dict[str, Listing | None]

    def entry(self, stage: str, video_id: str, key: str) -> Entry | None:
        listing = self.listings[stage]
        return None if listing is None else listing.get((video_id, key))

    def done(self, stage: str, video_id: str, key: str) -> Entry | None:
        """The slot's entry when the (built) index marks it done, else None."""
        entry = self.entry(stage, video_id, key)
        return entry if entry is not None and entry.state == "done" else None


class CorpusGroups:
    """The corpus ``spec`` (its ``shard`` ``(I, N)`` only, when given) as groups, with the index entries of
    ``stages``. Constructing it reads the corpus once (checking it); iterating walks the groups."""

    def __init__(
        self,
        spec: str,
        index: StateIndex,
        stages: list[str],
        shard: tuple[int, int] | None = None,
        group_videos: int | None = None,
    ):
        """``group_videos``: ``GROUP_VIDEOS`` when None."""
        group_videos = GROUP_VIDEOS if group_videos is None else group_videos
        self.spec = spec
        self.index = index
        self.stages = stages
        self.shard = shard
        self.group_videos = group_videos
        self._small: list[VideoItem] | None = []
        hashes = array("Q")
        seen_any = False
        for video in iter_corpus(spec):
            seen_any = True
            hashed = id_hash(video.video_id)
            if shard is not None and not in_shard(video.video_id, shard, hashed):
                continue
            hashes.append(hashed)
            if self._small is not None:
                self._small.append(video)
                if len(self._small) > group_videos:
                    self._small = None  # too many to hold: walk it in buckets
        if not seen_any:
            raise CorpusError(f"corpus {spec!r} holds no videos")
        self.count = len(hashes)
        """How many videos the walk yields."""
        self._check_unique(np.frombuffer(hashes, dtype=np.uint64) if hashes else np.zeros(0, np.uint64))

    def _check_unique(self, hashes: np.ndarray) -> None:
        ordered = np.sort(hashes)
        repeated = set(ordered[1:][ordered[1:] == ordered[:-1]].tolist())
        if not repeated:
            return
        uris: dict[str, list[str]] = {}
        for video, hashed in self._videos():
            if hashed in repeated:
                uris.setdefault(video.video_id, []).append(video.uri)
        for video_id, found in sorted(uris.items()):
            if len(found) > 1:
                raise duplicate_error(self.spec, video_id, found)

    def _videos(self) -> Iterator[tuple[VideoItem, int]]:
        """The corpus's videos (its shard's) with their ``id_hash``."""
        if self._small is not None:
            for video in self._small:
                yield video, id_hash(video.video_id)
            return
        for video in iter_corpus(self.spec):
            hashed = id_hash(video.video_id)
            if self.shard is None or in_shard(video.video_id, self.shard, hashed):
                yield video, hashed

    def __iter__(self) -> Iterator[Group]:
        if self._small is not None:
            listings = {stage: self.index.listing(stage) for stage in self.stages}
            yield Group(sorted(self._small, key=lambda v: v.video_id), listings)
            return
        buckets = -(-self.count // max(1, self.group_videos // 2))
        with tempfile.TemporaryDirectory(prefix="compose-groups-") as folder:
            spill = _Spill(folder, buckets)
            for video, hashed in self._videos():
                spill.add(hashed, ("", *vars(video).values()))
            built = {}
            for stage in self.stages:

                def put(slot: tuple[str, str], entry: Entry, stage: str = stage) -> None:
                    spill.add(id_hash(slot[0]), (stage, slot[0], slot[1], entry.state, entry.verdict))

                built[stage] = self.index.scan(stage, put)
            spill.flush()
            for bucket in range(buckets):
                yield spill.group(bucket, built)


class _Spill:
    """Records appended to one file per hash bucket (pickled lists: the driver's own temporary files),
    buffered in memory up to ``SPILL_BUFFER_RECORDS``. A record is a video's fields after an empty stage name,
    or a marker's stage, video id, key, state and verdict."""

    def __init__(self, folder: str, buckets: int):
        self.folder = folder
        self.buckets = buckets
        self.pending: dict[int, list[tuple[Any, ...]]] = {}
        self.buffered = 0

    def path(self, bucket: int) -> str:
        return os.path.join(self.folder, f"{bucket:06d}.pickle")

    def add(self, hashed: int, record: tuple[Any, ...]) -> None:
        self.pending.setdefault(hashed % self.buckets, []).append(record)
        self.buffered += 1
        if self.buffered >= SPILL_BUFFER_RECORDS:
            self.flush()

    def flush(self) -> None:
        for bucket, records in self.pending.items():
            with open(self.path(bucket), "ab") as f:
                pickle.dump(records, f, protocol=pickle.HIGHEST_PROTOCOL)
        self.pending.clear()
        self.buffered = 0

    def group(self, bucket: int, built: dict[str, bool]) -> Group:
        videos: list[VideoItem] = []
        listings: dict[str, Listing | None] = {stage: {} if ok else None for stage, ok in built.items()}
        path = self.path(bucket)
        if os.path.exists(path):
            with open(path, "rb") as f:
                while f.peek(1):
                    for record in pickle.load(f):
                        if record[0] == "":
                            videos.append(VideoItem(*record[1:]))
                        elif (listing := listings[record[0]]) is not None:
                            keep(listing, (record[1], record[2]), Entry(record[3], record[4]))
            os.remove(path)
        videos.sort(key=lambda v: v.video_id)
        return Group(videos, listings)
