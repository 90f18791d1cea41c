"""Progress from inside a slot: throttled, silent outside a run; third-party warnings kept off the console."""

from __future__ import annotations

import logging
import warnings

from pipeline import progress
from pipeline.console import setup_logging


def test_events_are_throttled_and_the_last_one_follows_an_earlier_one():
    every, none = [], []
    with progress.reporting("mask", "clip", every.append, interval_s=0.0):
        assert list(progress.track(["a", "b", "c"])) == ["a", "b", "c"]
    with progress.reporting("mask", "clip", none.append, interval_s=3600.0):
        for k in range(5):
            progress.advance(k + 1, 5)
    assert [(e.stage, e.video_id, e.done, e.total) for e in every] == [("mask", "clip", k, 3) for k in (1, 2, 3)]
    assert every[-1].eta_s == 0.0
    assert none == [], "work that ends within the interval shows nothing"
    progress.advance(1, 2)  # outside a run: a no-op


def test_third_party_warnings_go_to_the_log_file_not_the_console(tmp_path, capsys):
    log_file = tmp_path / "run.log"
    setup_logging(verbose=False, log_file=str(log_file))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.warn("a library's deprecation notice", DeprecationWarning, stacklevel=1)
        logging.getLogger("compose").debug("a debug message")
        logging.getLogger("compose").info("an info message")
    finally:
        setup_logging(verbose=False)
        for handler in logging.getLogger("compose").handlers:
            handler.flush()
    console = capsys.readouterr().err
    assert "an info message" in console
    assert "deprecation notice" not in console and "a debug message" not in console
    written = log_file.read_text()
    assert "a library's deprecation notice" in written and "a debug message" in written
