"""The ``compose`` command line: the engine's verbs, plus the commands installed packages register.

Engine verbs: ``run``, ``status``, ``submit``, ``stages``, ``export STAGE`` and ``config explain``. Other commands come
from the ``compose.commands`` entry-point group (this project's own ``synth``, ``import``, ``eval``
and ``train`` among them), each a function typer turns into a command. Heavy libraries (PyAV,
OpenCV, torch, Ray, ...) are imported only inside the commands that need them, so ``compose
--help`` is instant.
"""

from __future__ import annotations

import logging
import os
from importlib.metadata import entry_points
from typing import Annotated, Any

import typer

from pipeline.config import LoadedConfig
from pipeline.console import (
    ConfigArg,
    LogFileOption,
    ProgressOption,
    VerboseOption,
    die,
    load,
    parse_assignments,
    setup_logging,
)
from pipeline.store import StoreError

COMMAND_GROUP = "compose.commands"
app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Turn videos of hands handling objects into robot demonstration datasets.",
)


@app.command()
def run(
    config: ConfigArg,
    stage: Annotated[
        list[str] | None,
        typer.Option(
            "--stage",
            help="run only this stage and what it needs; with --force, recompute it and everything downstream",
        ),
    ] = None,
    force: Annotated[
        bool, typer.Option(help="recompute instead of using cached results (all stages, or --stage and its downstream)")
    ] = False,
    progress: ProgressOption = None,
    address: Annotated[
        str | None, typer.Option(help="run on Ray: 'local', 'auto' (a running cluster) or ray://HEAD:10001")
    ] = None,
    shard: Annotated[
        str | None,
        typer.Option(
            help="I/N: only the I-th of N shards of the corpus (by a hash of the video id), for N drivers "
            "sharing one store; corpus-level stages are left for a run without --shard"
        ),
    ] = None,
    verbose: VerboseOption = False,
    log_file: LogFileOption = None,
) -> None:
    """Run the configured stages over the corpus; cached results are reused."""
    from pipeline.corpus import CorpusError, parse_shard
    from pipeline.graph import GraphError
    from pipeline.launch import DriverLost, InvalidRun, make_executor, run_supervised, uses_ray
    from pipeline.ray_executor import RayStartError
    from pipeline.status import collect_status

    setup_logging(verbose, log_file)
    loaded = load(config)
    selected = set(stage or [])
    selection: dict[str, Any] = (
        {"force": selected or {s.name for s in loaded.stages}} if force else {"only": selected or None}
    )
    if shard is not None:
        try:
            selection["shard"] = parse_shard(shard)
        except ValueError as exc:
            die(str(exc))
    ray = uses_ray(loaded, address)  # on Ray the driver runs in a child process, so that its sudden end is reported
    try:
        executor = None if ray else make_executor(loaded, progress=progress, **selection)
    except (CorpusError, GraphError, ValueError) as exc:
        die(str(exc))
    try:
        if executor is None:
            summary = run_supervised(loaded, address, (verbose, log_file), progress=progress, **selection)
        else:
            summary = executor.run()
    except InvalidRun as exc:
        die(str(exc))
    except StoreError as exc:
        die(f"{exc}; work that finished before stays finished", code=1)
    except RayStartError as exc:
        die(f"{exc}. Nothing ran and the store is as it was; {exc.advice}, then run `compose run {config}` again.", 1)
    except DriverLost as lost:
        typer.echo(
            f"error: the Ray driver ended abruptly (exit code {lost.exit_code}): Ray ends its driver when the "
            "node's raylet dies (a Ray process killed, the machine out of memory). Work that finished stays "
            f"finished; run `compose run {config}` again to resume. Where the store stands:",
            err=True,
        )
        typer.echo(collect_status(loaded).render())
        raise typer.Exit(1) from None
    typer.echo(summary.render())
    if summary.failed:
        raise typer.Exit(1)


def submission_files(project_root: str, loaded: LoadedConfig) -> list[str]:
    """What ``compose submit`` uploads, relative to the project root: the packages ``pyproject.toml`` lists (their
    files, without caches or hidden files), ``pyproject.toml``, the config file and, when it lies in the project,
    the corpus manifest. Nothing else: no credentials, keys or data that happen to sit in the working tree."""
    import tomllib

    with open(os.path.join(project_root, "pyproject.toml"), "rb") as f:
        packages = tomllib.load(f).get("tool", {}).get("setuptools", {}).get("packages", [])
    files = ["pyproject.toml"]
    for top in sorted({name.split(".")[0] for name in packages}):
        for folder, dirs, names in os.walk(os.path.join(project_root, top)):
            dirs[:] = sorted(d for d in dirs if not d.startswith((".", "__pycache__")))
            files += [
                os.path.relpath(os.path.join(folder, n), project_root) for n in sorted(names) if not n.startswith(".")
            ]
    for path in (loaded.path, loaded.run.corpus):
        relative = os.path.relpath(path, project_root)
        if os.path.isfile(path) and not relative.startswith("..") and relative not in files:
            files.append(relative)
    return files


@app.command()
def submit(
    config: ConfigArg,
    address: Annotated[str, typer.Option(help="the cluster's Ray Jobs address, e.g. http://HEAD:8265")],
    wait: Annotated[bool, typer.Option(help="wait for the job to finish and print its log tail")] = False,
    timeout: Annotated[float, typer.Option(help="with --wait: give up after this many seconds")] = 3600.0,
) -> None:
    """Submit `compose run CONFIG` to a Ray cluster through the Ray Jobs API; prints the job id.

    Uploaded as the job's working directory: the project's packages, pyproject.toml, the config and its
    manifest (listed as they go), so the cluster runs this code; its Python environment must hold the
    project's dependencies (requirements.lock). Follow progress from here with `compose status CONFIG`.
    """
    import shutil
    import tempfile
    import time

    from ray.job_submission import JobStatus, JobSubmissionClient

    loaded = load(config)
    project_root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    relative = os.path.relpath(loaded.path, project_root)
    config_in_job = loaded.path if relative.startswith("..") else relative
    files = submission_files(project_root, loaded)
    with tempfile.TemporaryDirectory(prefix="compose-submit-") as upload:
        for name in files:
            os.makedirs(os.path.dirname(os.path.join(upload, name)), exist_ok=True)
            shutil.copy2(os.path.join(project_root, name), os.path.join(upload, name))
        tops = sorted({name.split(os.sep)[0] for name in files})
        typer.echo(f"uploading {len(files)} files: {', '.join(tops)}", err=True)
        client = JobSubmissionClient(address)
        job_id = client.submit_job(
            entrypoint=f"python -m pipeline.cli run {config_in_job} --address auto --no-progress",
            # faulthandler: a driver killed by a fatal signal still says where, in the job's log.
            runtime_env={"working_dir": upload, "env_vars": {"PYTHONFAULTHANDLER": "1"}},
            metadata={"config": loaded.path},
        )
    typer.echo(job_id)
    if not wait:
        return
    deadline = time.monotonic() + timeout
    terminal = {JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.STOPPED}
    while (state := client.get_job_status(job_id)) not in terminal and time.monotonic() < deadline:
        time.sleep(1.0)
    typer.echo("\n".join(client.get_job_logs(job_id).splitlines()[-20:]))
    typer.echo(f"job {job_id}: {state}")
    if state != JobStatus.SUCCEEDED:
        # A job that fails before its driver prints anything (runtime environment, supervisor) has an empty
        # log: Ray's own account of the failure is in the job's info.
        info = client.get_job_info(job_id)
        reason = f"{getattr(info.error_type, 'value', info.error_type)}: " if info.error_type else ""
        message = (info.message or "no message").splitlines()[0]  # the rest repeats the log printed above
        typer.echo(f"job {job_id} did not succeed: {reason}{message}", err=True)
        raise typer.Exit(1)


@app.command()
def status(
    config: ConfigArg,
    all_failures: Annotated[
        bool, typer.Option(help="list every failure with its message, not only the first 50 (one read each)")
    ] = False,
) -> None:
    """Per stage, how many videos are done / failed / pending, and why the failed videos failed."""
    from pipeline.corpus import CorpusError
    from pipeline.graph import GraphError
    from pipeline.status import collect_status

    loaded = load(config)
    try:
        report = collect_status(loaded, all_failures=all_failures)
    except (CorpusError, GraphError) as exc:
        die(str(exc))
    except StoreError as exc:
        die(str(exc), code=1)
    typer.echo(report.render())


@app.command()
def export(
    stage: Annotated[str, typer.Argument(help="the stage whose result to publish, e.g. lerobot, mcap, report")],
    config: ConfigArg,
    out: Annotated[
        str, typer.Option(help="folder to write; replaced as a whole, only once the new one is complete and valid")
    ],
    overwrite: Annotated[bool, typer.Option(help="replace an existing folder at --out")] = False,
    set_: Annotated[
        list[str] | None,
        typer.Option("--set", help="override a parameter of the stage, KEY=VALUE (YAML value); repeatable"),
    ] = None,
    progress: ProgressOption = None,
    verbose: VerboseOption = False,
    log_file: LogFileOption = None,
) -> None:
    """Run STAGE (added with defaults when the config lacks it; cached) and publish its result at --out.

    The result is written to a staging folder beside --out, checked by the stage, and only then
    renamed into place, so an interrupted or invalid export never leaves half a result.
    """
    from pipeline.config import ConfigError
    from pipeline.corpus import CorpusError
    from pipeline.graph import GraphError
    from pipeline.publish import export as run_export
    from pipeline.registry import get
    from pipeline.stage import PublishError

    setup_logging(verbose, log_file)
    loaded = load(config)
    try:
        get(stage)
    except KeyError as exc:
        die(str(exc.args[0]))
    try:
        result = run_export(loaded, stage, out, overwrite, parse_assignments(set_ or []), progress)
    except (ConfigError, CorpusError, GraphError, PublishError) as exc:
        die(str(exc))
    typer.echo(result.summary.render(), err=True)
    for line in result.lines:
        typer.echo(line)
    typer.echo(f"wrote {result.out}")


@app.command()
def stages() -> None:
    """List the stages this installation provides: scope, version, what each reads, and which export."""
    from pipeline import registry
    from pipeline.stage import can_publish

    for name in registry.available():
        cls = registry.get(name)
        reads = ", ".join(str(a) for a in cls.inputs) or "(source video)"
        typer.echo(f"{name:<14}{cls.scope:<8}v{cls.version:<4}{'export' if can_publish(cls) else '':<8}reads: {reads}")


config_app = typer.Typer(no_args_is_help=True, help="Inspect run configs.")
app.add_typer(config_app, name="config")


@config_app.command("explain")
def config_explain(
    name: Annotated[
        str | None, typer.Argument(help="a stage, or 'run' for the top-level keys; all of them when left out")
    ] = None,
) -> None:
    """Print every config key with its type, default and description (from the parameter models)."""
    from pipeline import registry
    from pipeline.explain import RUN, explain, render

    if name not in (None, RUN):
        try:
            registry.get(str(name))
        except KeyError as exc:
            die(str(exc.args[0]))
    typer.echo(render(explain(name)), nl=False)


def register_commands(target: typer.Typer) -> None:
    """Add every command of the ``compose.commands`` entry-point group; one that fails to load is skipped."""
    taken = {c.name or getattr(c.callback, "__name__", "") for c in target.registered_commands}
    for ep in sorted(entry_points(group=COMMAND_GROUP), key=lambda e: e.name):
        if ep.name in taken:
            continue
        try:
            target.command(ep.name)(ep.load())
        except Exception as exc:  # noqa: BLE001  (deliberate: a broken plugin must not take the whole CLI down)
            logging.getLogger("compose").warning("command %r (%s) could not be loaded: %s", ep.name, ep.value, exc)
        taken.add(ep.name)


def main() -> None:
    setup_logging(verbose=False)  # commands with -v / --log-file set it up again with theirs
    register_commands(app)
    app()


if __name__ == "__main__":
    main()
