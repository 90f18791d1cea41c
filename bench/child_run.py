"""Run one pipeline configuration in this (fresh) process and print its figures as JSON.

Used by ``bench/run.py`` so each measured run has its own peak resident memory: the high-water mark of
this process's own address space (``VmHWM``), not ``getrusage``'s ``ru_maxrss``, which on Linux carries
the parent's peak across fork and exec.

    python bench/child_run.py CONFIG [--stage S] [--force] [--address local]
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time


def peak_rss_mb() -> float:
    """This process's peak resident memory in MB (its own, since exec)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # kB on Linux, bytes on macOS
    return peak / (1024.0 * 1024.0 if sys.platform == "darwin" else 1024.0)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("config")
    parser.add_argument("--stage", action="append", default=[])
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--ray", action="store_true")
    args = parser.parse_args()
    from pipeline.config import load_config
    from pipeline.launch import make_executor

    loaded = load_config(args.config)
    selection = (
        {"force": set(args.stage) or {s.name for s in loaded.stages}}
        if args.force
        else {"only": set(args.stage) or None}
    )
    started = time.perf_counter()
    summary = make_executor(loaded, address="local" if args.ray else None, progress=False, **selection).run()
    wall = time.perf_counter() - started
    stages = {
        name: {"done": c.done, "cached": c.cached, "failed": c.failed, "seconds": c.seconds, "frames": c.frames}
        for name, c in summary.stages.items()
    }
    print(
        json.dumps(
            {
                "wall_s": wall,
                "run_s": summary.seconds,
                "stages": stages,
                "peak_rss_mb": peak_rss_mb(),
            }
        )
    )


if __name__ == "__main__":
    main()
