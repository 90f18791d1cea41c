"""How the engine's own cost grows with the corpus: wall time and store requests per video, driver memory.

Corpora of N videos (hard links to a few small files) through two no-op stages (``bench/scale_stages.py``),
so what is measured is the engine: planning, leases, records, the state index. For each N, each in a
fresh process: the first run, a fully cached rerun and ``compose status``, on a local store and (for
``--s3-videos``) on an S3 server on loopback (moto), whose recorder counts every request. A first run on
moto costs about 0.4 s a video (10 hours for 100,000), so ``--s3-seeded`` corpora are first run on a local
store, whose files are then copied into the bucket as they are (the same keys an S3 run writes); the
cached run and ``compose status`` are measured there. ``--listing`` measures one stage's state index of N
markers in the bucket read by ``Store.iter_files`` (a page at a time) against pyarrow's whole listing
(``Store.list_files``, what ``iter_files`` was on object stores), each in a fresh process, in the same run.

    .venv/bin/python bench/scale.py [--videos 1000 10000] [--s3-videos 1000 3000] [--s3-seeded 100000]
                                    [--listing 100000]

Writes ``bench/results/scale.json`` and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
STAGES = {"scale_source": {}, "scale_step": {}}
LINKS_PER_FILE = 50_000
CREDENTIALS = {"AWS_ACCESS_KEY_ID": "bench", "AWS_SECRET_ACCESS_KEY": "bench", "AWS_DEFAULT_REGION": "us-east-1"}

MEASURE = """
import json, sys, time
sys.path.insert(0, {bench!r})
from child_run import peak_rss_mb
from pipeline.config import load_config
started = time.perf_counter()
if {status!r}:
    from pipeline.status import collect_status
    report = collect_status(load_config({config!r}))
    done = sum(s.done for s in report.stages.values())
else:
    from pipeline.executor import InProcessExecutor
    summary = InProcessExecutor(load_config({config!r}), progress=False).run()
    done = sum(c.done + c.cached for c in summary.stages.values())
    computed = sum(c.done for c in summary.stages.values())
print(json.dumps({{"wall_s": time.perf_counter() - started, "peak_rss_mb": peak_rss_mb(), "slots": done,
                   "computed": computed if not {status!r} else None}}))
"""

LIST = """
import json, sys, time
sys.path.insert(0, {bench!r})
from child_run import peak_rss_mb
from pipeline.store import Store
store = Store({uri!r})
before = peak_rss_mb()
started = time.perf_counter()
names = store.iter_files({folder!r}) if {paged!r} else store.list_files({folder!r})
count = sum(1 for name in names if name.endswith("~done"))
print(json.dumps({{"wall_s": time.perf_counter() - started, "markers": count,
                   "peak_rss_mb": peak_rss_mb(), "growth_mb": peak_rss_mb() - before}}))
"""


def write_corpus(folder: Path, videos: int) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["video_id,uri"]
    for i in range(videos):
        source = folder / f"source{i // LINKS_PER_FILE}.bin"  # a file system caps a file's hard links (ext4: 65,000)
        if i % LINKS_PER_FILE == 0:
            source.write_bytes(b"\0" * 1024)
        link = folder / f"v{i:07d}.bin"
        os.link(source, link)
        lines.append(f"v{i:07d},{link.name}")
    manifest = folder / "manifest.csv"
    manifest.write_text("\n".join(lines) + "\n")
    return manifest


def measure(config: Path, status: bool, env: dict[str, str]) -> dict:
    code = MEASURE.format(bench=str(HERE), status=status, config=str(config))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"measurement failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


class RecordedS3:
    """moto's S3 server on a free loopback port with its request recorder (set up before moto is imported)."""

    def __init__(self, folder: Path):
        self.recording = folder / "requests.jsonl"
        os.environ["MOTO_RECORDER_FILEPATH"] = str(self.recording)
        import logging

        from moto.server import ThreadedMotoServer

        logging.getLogger("werkzeug").setLevel(logging.ERROR)  # a line per request otherwise

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.server = ThreadedMotoServer(ip_address="127.0.0.1", port=self.port)
        self.server.start()
        os.environ.update(CREDENTIALS)
        import pyarrow.fs as pafs

        pafs.S3FileSystem(
            endpoint_override=f"127.0.0.1:{self.port}", scheme="http", region="us-east-1", allow_bucket_creation=True
        ).create_dir("bench")

    def uri(self, name: str) -> str:
        """A store in the bucket; moto lists a page by scanning the whole bucket, seconds for 100,000 videos'
        objects, beyond the S3 client's default 3 s request timeout."""
        query = f"endpoint_override=127.0.0.1:{self.port}&scheme=http&region=us-east-1&request_timeout=600"
        return f"s3://bench/{name}?{query}"

    def _api(self, action: str) -> None:
        import urllib.request

        url = f"http://127.0.0.1:{self.port}/moto-api/recorder/{action}"
        urllib.request.urlopen(urllib.request.Request(url, method="POST")).read()

    def count(self, run) -> tuple[dict, int]:
        """``run()``'s result and the number of requests the server got meanwhile."""
        self._api("reset-recording")
        self._api("start-recording")
        try:
            result = run()
        finally:
            self._api("stop-recording")
        with open(self.recording) as f:
            return result, sum(1 for line in f if line.strip())

    def stop(self) -> None:
        self.server.stop()

    def seed(self, local_store: Path, name: str) -> float:
        """Put a local store's files into the bucket under ``name``, not recorded; returns the seconds. Through
        moto's backend in this process: a PUT per file over HTTP runs at about 20 files a second here."""
        from moto.core import DEFAULT_ACCOUNT_ID
        from moto.s3.models import s3_backends

        started = time.perf_counter()
        backend = s3_backends[DEFAULT_ACCOUNT_ID]["aws"]
        for folder, _, files in os.walk(local_store):
            prefix = Path(folder).relative_to(local_store).as_posix()
            for file in files:
                key = f"{name}/{file}" if prefix == "." else f"{name}/{prefix}/{file}"
                backend.put_object("bench", key, (Path(folder) / file).read_bytes())
        return time.perf_counter() - started

    def seed_markers(self, name: str, markers: int) -> str:
        """``markers`` done markers of a stage's state index under ``name`` (not recorded); its folder."""
        from moto.core import DEFAULT_ACCOUNT_ID
        from moto.s3.models import s3_backends

        backend = s3_backends[DEFAULT_ACCOUNT_ID]["aws"]
        for i in range(markers):
            backend.put_object("bench", f"{name}/stage/_index/v{i:07d}~{i:040x}~done", b"")
        return f"bench/{name}/stage/_index"


def bench_listing(markers: int, env: dict[str, str], s3: RecordedS3) -> dict:
    """One stage's index of ``markers`` read page by page and whole, each in a fresh process."""
    folder = s3.seed_markers(f"listing_{markers}", markers)
    row: dict = {"markers": markers}
    for name, paged in (("whole", False), ("paged", True)):
        code = LIST.format(bench=str(HERE), uri=s3.uri(f"listing_{markers}"), folder=folder, paged=paged)
        run = lambda code=code: subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=False
        )
        out, requests = s3.count(run)
        if out.returncode != 0:
            raise SystemExit(f"listing failed:\n{out.stderr[-3000:]}")
        row[name] = {**json.loads(out.stdout.strip().splitlines()[-1]), "requests": requests}
    return row


def write_config(folder: Path, manifest: Path, store: str, name: str = "run") -> Path:
    config = folder / f"{name}.yaml"
    config.write_text(
        yaml.safe_dump({"store": store, "corpus": str(manifest), "plugins": ["scale_stages"], "stages": STAGES})
    )
    return config


def bench_corpus(folder: Path, videos: int, store: str, env: dict[str, str], s3: RecordedS3 | None) -> dict:
    config = write_config(folder, write_corpus(folder / "corpus", videos), store)
    row: dict = {"videos": videos, "store": "s3" if s3 else "local"}
    for name, status in (("first", False), ("cached", False), ("status", True)):
        started = time.perf_counter()
        if s3 is None:
            result, requests = measure(config, status, env), None
        else:
            result, requests = s3.count(lambda status=status: measure(config, status, env))
        row[name] = {**result, "process_s": time.perf_counter() - started, "requests": requests}
    return row


def bench_seeded(folder: Path, videos: int, env: dict[str, str], s3: RecordedS3) -> dict:
    """The first run on a local store, its files copied into the bucket, then the cached run and status there."""
    manifest = write_corpus(folder / "corpus", videos)
    local = write_config(folder, manifest, str(folder / "store"), "local")
    row: dict = {"videos": videos, "store": "s3 (seeded)", "first_local": measure(local, False, env)}
    row["seed_s"] = s3.seed(folder / "store", f"seeded_{videos}")
    config = write_config(folder, manifest, s3.uri(f"seeded_{videos}"))
    for name, status in (("cached", False), ("status", True)):
        started = time.perf_counter()
        result, requests = s3.count(lambda status=status: measure(config, status, env))
        row[name] = {**result, "process_s": time.perf_counter() - started, "requests": requests}
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--videos", type=int, nargs="*", default=[1000, 10000])
    parser.add_argument("--s3-videos", type=int, nargs="*", default=[1000, 3000])
    parser.add_argument("--s3-seeded", type=int, nargs="*", default=[])
    parser.add_argument("--listing", type=int, nargs="*", default=[], help="markers of one stage's index on S3")
    parser.add_argument("--out", type=Path, default=HERE / "results" / "scale.json")
    args = parser.parse_args()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(HERE), os.environ.get("PYTHONPATH")]))}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for videos in args.videos:
            folder = Path(tmp) / f"local_{videos}"
            rows.append(bench_corpus(folder, videos, str(folder / "store"), env, None))
            print(json.dumps(rows[-1]), flush=True)
        if args.s3_videos or args.s3_seeded or args.listing:
            s3 = RecordedS3(Path(tmp))
            env.update(CREDENTIALS)
            try:
                for videos in args.s3_videos:
                    folder = Path(tmp) / f"s3_{videos}"
                    rows.append(bench_corpus(folder, videos, s3.uri(f"store_{videos}"), env, s3))
                    print(json.dumps(rows[-1]), flush=True)
                for videos in args.s3_seeded:
                    rows.append(bench_seeded(Path(tmp) / f"seeded_{videos}", videos, env, s3))
                    print(json.dumps(rows[-1]), flush=True)
                for markers in args.listing:
                    rows.append(bench_listing(markers, env, s3))
                    print(json.dumps(rows[-1]), flush=True)
            finally:
                s3.stop()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rows, indent=1))
    listings, rows = [r for r in rows if "markers" in r], [r for r in rows if "markers" not in r]
    if listings:
        print("\n| markers | whole listing: s, peak MB (growth), requests | paged: s, peak MB (growth), requests |")
        print("|---:|---:|---:|")
        for r in listings:
            cells = [
                f"{m['wall_s']:.1f} s, {m['peak_rss_mb']:.0f} MB (+{m['growth_mb']:.0f}), {m['requests']}"
                for m in (r["whole"], r["paged"])
            ]
            print(f"| {r['markers']} | " + " | ".join(cells) + " |")
    stages = len(STAGES)
    print(f"\n{stages} no-op stages per video; ms per video (driver peak MB); requests per video on S3\n")
    print("| store | videos | first run | cached run | status | status requests (bound) |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in rows:
        n = r["videos"]
        first = r.get("first", r.get("first_local"))
        cells = [f"{1000 * m['wall_s'] / n:.2f} ({m['peak_rss_mb']:.0f} MB)" for m in (first, r["cached"], r["status"])]
        bound = stages * -(-n // 1000) + 10
        requests = "" if r["status"]["requests"] is None else f"{r['status']['requests']} ({bound})"
        if first.get("requests") is not None:
            cells[0] += f", {first['requests'] / n:.1f} req"
        if r["cached"]["requests"] is not None:
            cells[1] += f", {r['cached']['requests']} req in all"
        if "seed_s" in r:
            cells[0] += f" on a local store; copied in {r['seed_s']:.0f} s"
        print(f"| {r['store']} | {n} | " + " | ".join(cells) + f" | {requests} |")


if __name__ == "__main__":
    main()
