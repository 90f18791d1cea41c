"""A folder of an ``s3://`` store listed page by page.

pyarrow's ``get_file_info`` hands back a listing whole: about 0.9 KB a file as Python objects, so a stage's
state index at a million videos would be about 900 MB in the driver while it is read. S3's ListObjectsV2
returns 1,000 keys a page; botocore's paginator asks for the next page when the last one is used up, so this
listing holds one page at a time with the same number of requests (its timestamps are left unparsed: parsing
each key's date took most of the client's time, about 0.18 s a page). The client is made from the options of
the store's own pyarrow ``S3FileSystem`` (endpoint, region, credentials, timeouts, addressing, proxy, CA
file), so both clients reach the same bucket the same way; where the store's filesystem takes its
credentials by assuming a role (``role_arn``), which botocore would do differently, ``paged_lister`` gives
None and the store lists through pyarrow.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pyarrow.fs as pafs

PagedLister = Callable[[str, bool], Iterator[str]]
"""``(folder, recursive)`` -> the paths of the files under ``folder`` relative to it, page by page."""


def paged_lister(fs: pafs.FileSystem) -> PagedLister | None:
    """A page-by-page lister for ``fs`` if it is an ``S3FileSystem`` whose options botocore can follow, else None."""
    if not isinstance(fs, pafs.S3FileSystem):
        return None
    options: dict[str, Any] = fs.__reduce__()[1][0]  # the filesystem's options as S3FileSystem's keywords
    if options.get("role_arn"):
        return None
    from botocore.exceptions import BotoCoreError, ClientError

    client = s3_client(options)

    def listing(folder: str, recursive: bool) -> Iterator[str]:
        bucket, _, key = folder.strip("/").partition("/")
        prefix = key + "/" if key else ""
        request = {"Bucket": bucket, "Prefix": prefix} | ({} if recursive else {"Delimiter": "/"})
        try:
            for page in client.get_paginator("list_objects_v2").paginate(**request):
                for entry in page.get("Contents", ()):
                    name = entry["Key"][len(prefix) :]
                    if name and not name.endswith("/"):  # a folder's marker object is no file
                        yield name
        except (BotoCoreError, ClientError) as exc:
            raise OSError(f"listing s3://{bucket}/{prefix}: {exc}") from exc

    return listing


def s3_client(options: dict[str, Any]) -> Any:
    """A botocore S3 client that reaches the bucket as a pyarrow ``S3FileSystem`` with ``options`` does."""
    import botocore.session
    from botocore import UNSIGNED
    from botocore.config import Config

    scheme = options.get("scheme") or "https"
    endpoint = options.get("endpoint_override")
    proxy = options.get("proxy_options") or {}
    addressing = "virtual" if options.get("force_virtual_addressing") else "path" if endpoint else "auto"
    settings: dict[str, Any] = {"retries": {"mode": "standard"}, "s3": {"addressing_style": addressing}}
    if options.get("anonymous"):
        settings["signature_version"] = UNSIGNED
    if float(options.get("connect_timeout", -1)) > 0:
        settings["connect_timeout"] = float(options["connect_timeout"])
    if float(options.get("request_timeout", -1)) > 0:
        settings["read_timeout"] = float(options["request_timeout"])
    if proxy.get("host"):
        user = f"{proxy['username']}:{proxy.get('password', '')}@" if proxy.get("username") else ""
        port = f":{proxy['port']}" if int(proxy.get("port", -1)) > 0 else ""
        settings["proxies"] = {scheme: f"{proxy.get('scheme') or 'http'}://{user}{proxy['host']}{port}"}
    credentials = (
        {
            "aws_access_key_id": options["access_key"],
            "aws_secret_access_key": options["secret_key"],
            "aws_session_token": options.get("session_token") or None,
        }
        if options.get("access_key")
        else {}
    )
    session = botocore.session.get_session()
    session.get_component("response_parser_factory").set_parser_defaults(timestamp_parser=str)  # dates unused
    return session.create_client(
        "s3",
        region_name=options.get("region") or None,
        endpoint_url=(endpoint if "://" in endpoint else f"{scheme}://{endpoint}") if endpoint else None,
        use_ssl=scheme == "https",
        verify=options.get("tls_ca_file_path") or None,
        config=Config(**settings),
        **credentials,
    )
