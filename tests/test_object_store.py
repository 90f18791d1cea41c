"""The store on a real S3-compatible server on loopback (moto in server mode)."""

from __future__ import annotations

import pyarrow.fs as pafs
import pytest

from conftest import CREDENTIALS, run_cli, write_config
from helpers.plugin_stages import read_calls

STAGES = {"decode": {}, "tally": {}, "tally_summary": {}}


def records(fs, stage: str, name: str = "_COMPLETE.json") -> list[str]:
    infos = fs.get_file_info(pafs.FileSelector(f"compose/store/{stage}", recursive=True, allow_not_found=True))
    return sorted(i.path for i in infos if i.base_name == name)


def test_run_rerun_and_interrupted_write_on_s3(s3_store, small_corpus, calls_dir, tmp_path):
    uri, fs = s3_store
    config = write_config(tmp_path / "run.yaml", small_corpus, STAGES, store=uri, plugins=["helpers.plugin_stages"])
    killed = run_cli("run", str(config), "--no-progress", env={**CREDENTIALS, "COMPOSE_TEST_CRASH": "kill:clip1"})
    assert killed.returncode == -9
    assert [p.split("/")[3] for p in records(fs, "tally")] == ["clip0"], (
        "the interrupted write left no completion record"
    )
    partial = [i.path for i in fs.get_file_info(pafs.FileSelector("compose/store/tally/clip1", recursive=True))]
    assert any(p.endswith("part1.parquet") for p in partial)

    (calls_dir / "calls.log").unlink()
    full = run_cli("run", str(config), "--no-progress", env=CREDENTIALS, check=True)
    assert "tally              2       1       0" in full.stdout
    assert [v for s, v in read_calls(calls_dir) if s == "tally"] == ["clip1", "clip2"]
    assert len(records(fs, "decode")) == 3 and len(records(fs, "tally_summary")) == 1

    (calls_dir / "calls.log").unlink()
    cached = run_cli("run", str(config), "--no-progress", env=CREDENTIALS, check=True)
    assert cached.stdout.startswith("3 videos, all cached")
    assert read_calls(calls_dir) == []
    status = run_cli("status", str(config), env=CREDENTIALS, check=True).stdout
    assert "tally              3       0        0" in status


def test_s3_client_timeouts_come_from_the_store_uri(s3_store):
    """``request_timeout`` / ``connect_timeout`` (which pyarrow's URI parser refuses) reach the S3 client, the rest
    of the URI is kept, and the store works; a timeout that is not a number is said to be one."""

    from pipeline.s3_listing import s3_client
    from pipeline.store import Store, StoreError

    uri, _ = s3_store
    store = Store(uri + "&request_timeout=45&connect_timeout=2.5")
    options = store.fs.__reduce__()[1][0]
    assert (options["request_timeout"], options["connect_timeout"]) == (45.0, 2.5)
    assert (
        options["endpoint_override"] == uri.split("endpoint_override=")[1].split("&")[0]
        and store.root == "compose/store"
    )
    store.write_bytes_atomic(store.root + "/probe.txt", b"ok")
    assert store.read_bytes(store.root + "/probe.txt") == b"ok"
    lister = s3_client(options)  # the paged listing's client follows the same options
    assert lister.meta.endpoint_url == "http://" + options["endpoint_override"]
    assert (lister.meta.config.read_timeout, lister.meta.config.connect_timeout) == (45.0, 2.5)
    assert lister.meta.region_name == "us-east-1" and lister.meta.config.s3["addressing_style"] == "path"
    assert list(store.iter_files(store.root)) == ["probe.txt"]
    with pytest.raises(StoreError, match="request_timeout must be seconds"):
        Store(uri + "&request_timeout=soon")


def test_an_s3_folder_is_listed_a_page_at_a_time(s3_store):
    """``iter_files`` on an ``s3://`` store asks for each page of 1,000 keys when the last one is used up (a key
    put after the first name was handed over is listed: pyarrow's listing, taken whole at the start, has not
    got it), and lists what pyarrow lists, files only, flat or recursive."""
    from moto.core import DEFAULT_ACCOUNT_ID
    from moto.s3.models import s3_backends

    from pipeline.store import Store

    uri, _ = s3_store
    store = Store(uri)
    backend = s3_backends[DEFAULT_ACCOUNT_ID]["aws"]  # this process's server: put keys without an HTTP request each
    names = [f"clip{i:05d}~{i:040x}~done" for i in range(2345)]
    for name in names:
        backend.put_object("compose", f"store/stage/_index/{name}", b"")
    backend.put_object("compose", "store/stage/_index/", b"")  # a folder's marker object, as pyarrow makes them
    backend.put_object("compose", "store/stage/_index/nested/deeper.json", b"{}")
    folder = store.root + "/stage/_index"

    stream = store.iter_files(folder)
    first = next(stream)
    backend.put_object("compose", "store/stage/_index/zzz-late", b"")
    listed = [first, *stream]
    assert listed == [*names, "zzz-late"]
    assert sorted(listed) == sorted(store.list_files(folder))
    assert sorted(store.iter_files(folder, recursive=True)) == sorted(store.list_files(folder, recursive=True))
    assert "nested/deeper.json" in store.iter_files(folder, recursive=True)
    assert list(store.iter_files(store.root + "/no-such-stage")) == []


def test_an_s3_listing_that_fails_names_the_store(s3_store):
    from pipeline.s3_listing import paged_lister
    from pipeline.store import Store, StoreError

    uri, _ = s3_store
    missing = Store(uri.replace("s3://compose/", "s3://no-such-bucket/"))
    with pytest.raises(StoreError, match=r"cannot read the store s3://no-such-bucket/store.*NoSuchBucket"):
        list(missing.iter_files(missing.root + "/stage/_index"))
    assumed_role = pafs.S3FileSystem(region="us-east-1", role_arn="arn:aws:iam::123456789012:role/compose")
    assert paged_lister(assumed_role) is None, "a role pyarrow assumes is left to pyarrow's own listing"
