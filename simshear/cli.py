"""The `simshear` command line: a thin shell over the library.

Exit codes: 0 success, 2 invalid config or usage, 3 numerical failure, 4 unreadable or foreign run
file, 130 interrupted. User errors print a few plain lines on stderr and never a traceback
(`simshear --debug ...` shows one).
"""

# ruff: noqa: E402  (the SIGTERM handler below is installed before the slower imports)
from __future__ import annotations

import os
import signal
import sys


def _early_exit(signum, frame):  # noqa: ARG001
    """SIGTERM while starting up (imports, before `main` runs): nothing is written yet, so stop at once
    with the documented code 130 rather than the default 143."""
    os.write(2, b"interrupted\n")
    os._exit(130)


# only as the command line (`simshear ...`, `python -m simshear`), never in a program importing us
if os.path.basename(sys.argv[0] if sys.argv else "") in ("simshear", "__main__.py") and (
    signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
):
    signal.signal(signal.SIGTERM, _early_exit)

from pathlib import Path
from typing import Annotated, Literal

import typer
from typer.exceptions import Abort as TyperAbort
from typer.exceptions import TyperException

from simshear import __version__
from simshear.errors import EXIT_INTERRUPTED, EXIT_IO, EXIT_USAGE, ConfigError, SimshearError, UsageError

app = typer.Typer(
    add_completion=True,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="2D DEM of granular simple shear (Cambridge simple shear device) and its micro-macro analysis.",
)

_state = {"debug": False}

SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set", "-s", metavar="KEY=VALUE", help="override a config key (dotted path, YAML value); repeatable"
    ),
]


def _version(value: bool) -> None:
    if value:
        typer.echo(f"simshear {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    debug: Annotated[bool, typer.Option("--debug", help="show Python tracebacks on errors")] = False,
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="print the version and exit")
    ] = False,
) -> None:
    _state["debug"] = debug


def _echo_plan(cfg) -> None:
    from simshear.plan import plan

    p = plan(cfg)
    typer.echo(f"scene: {p.scene}, {p.n_particles} particles")
    typer.echo("particle masses [kg]: " + ", ".join(f"r={r} m: {m:.5g}" for r, m in p.masses.items()))
    typer.echo(
        "contact stiffness [N/m]: " + ", ".join(f"{k}={v:.4g}" for k, v in p.contact_stiffness.items())
    )
    typer.echo(f"critical timestep: {p.critical_timestep:.4g} s; timestep used: {p.timestep:.4g} s")
    for st in p.stages:
        bound = f"{st['bound']} " if st["bound"] else ""
        typer.echo(f"stage {st['name']}: {bound}{st['time_s']:.4g} s simulated, {bound}{st['steps']:,} steps")
    for note in p.notes:
        typer.echo(f"note: {note}")


@app.command()
def validate(
    configs: Annotated[list[Path], typer.Argument(metavar="CONFIG", help="one or more YAML config files")],
    set_: SetOpt = None,
) -> int:
    """Validate each CONFIG and print its resolved config with the figures derived from it; with several
    files, each under a header line, every file checked (exit 2 if any is invalid)."""
    from simshear import config as cfgmod

    failed, bad = 0, 0
    for k, path in enumerate(configs):
        if len(configs) > 1:
            typer.echo(("" if k == 0 else "\n") + f"==> {path} <==")
        try:
            cfg = cfgmod.load(path, set_ or [])
            # the plan (it loads numba and the engine, about 0.7 s) once the config is valid, so that a
            # mistyped config is reported in about half a second
            from simshear.plan import plan

            plan(cfg)  # refuses what cannot run (budgets, memory, timestep) before printing anything
        except SimshearError as exc:
            if len(configs) == 1 or _state["debug"]:
                raise
            typer.echo(f"error: {exc}", err=True)
            failed, bad = failed or exc.exit_code, bad + 1
            continue
        typer.echo(cfgmod.dump(cfg).rstrip())
        typer.echo("---")
        _echo_plan(cfg)
    if len(configs) > 1:
        typer.echo(f"\n{len(configs) - bad} of {len(configs)} configs valid")
    return failed


# The commands declare their options as typer parameters, one declaration each (the shared ones are the
# *Opt aliases): declarations of the same shape in different commands are the form, not repeated logic.
@app.command()
def run(
    path: Annotated[Path, typer.Argument(help="YAML config file, or with --resume the run file to continue")],
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="output HDF5 file [default: <name>.h5]")
    ] = None,
    set_: SetOpt = None,
    resume: Annotated[
        bool,
        typer.Option(
            "--resume", help="continue the interrupted or failed run in PATH (.h5); --set numerics.*"
        ),
    ] = False,
    overwrite: Annotated[
        bool,
        typer.Option(
            "--overwrite", help="replace an existing run file (kept until the new run's first flush)"
        ),
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="print nothing but errors")] = False,
) -> None:
    """Run a scene from its config and write every result to one HDF5 file."""
    # the runner (numba and the engine: about 0.7 s) is imported once the input is known to be valid,
    # so that a mistyped config or option is reported in about half a second
    if resume:
        if out or overwrite:
            raise ConfigError(
                "--resume continues a run in its own file: --out and --overwrite are not allowed"
            )
        from simshear import runner

        summary = runner.resume(_plain_path(path, "PATH"), quiet=quiet, overrides=set_ or [])
    else:
        from simshear import config as cfgmod

        cfg = cfgmod.load(path, set_ or [])
        # the default output: the current folder, the name (plain file-name text, see config.NAME_RULE)
        target = _plain_path(out, "--out") if out is not None else Path(f"{cfg.name}.h5")
        if not quiet:
            _echo_plan(cfg)
        from simshear import runner

        summary = runner.run_config(cfg, target, quiet=quiet, overwrite=overwrite)
    if not quiet:
        typer.echo(summary.line())
    for w in summary.warnings:
        typer.echo(f"warning: {w}", err=True)


def _plain_path(path: Path, what: str) -> Path:
    """Refuse a path that cannot name a file (a NUL byte, control characters) before anything is
    touched; Python would otherwise fail half-way, after creating some of it."""
    text = str(path)
    if any(ord(ch) < 32 for ch in text):
        raise ConfigError(
            f"{what} {text!r}: contains control characters (e.g. a NUL byte); give a plain file path"
        )
    return path


RunsArg = Annotated[
    list[Path],
    typer.Argument(metavar="RUN.h5", help="one or more run files (.h5), overlaid; or one sweep directory"),
]
OutOpt = Annotated[
    Path | None,
    typer.Option("--out", "-o", metavar="DIR", help="output directory [default: <run>_analysis]"),
]
StrainsOpt = Annotated[
    str,
    typer.Option(
        "--strains", metavar="G1,G2,...", help="shear strains of the rose diagrams, comma-separated"
    ),
]
# The choices of the analysis options (simshear.analysis.options holds the same, tested equal; it is not
# imported here so that the command line starts without numpy). A bad value is refused by typer, exit 2.
Region = Literal["circle", "all"]
FORMAT_CHOICES = ("png", "pdf", "svg")
BIN_CHOICES = (1, 2, 3, 4, 5, 6, 9, 10, 12, 15, 18, 20, 30, 36, 45, 60)  # the whole-degree widths


def _bins_choice(value: str) -> float:
    """--bins: a width [deg] of at least 1 that divides 180 into at least 3 bins (whole or not)."""
    from simshear.analysis.options import bin_width

    b = bin_width(value)
    if b is None:
        raise typer.BadParameter(
            f"{value!r} is not one of {', '.join(map(str, BIN_CHOICES))} (nor another width [deg] of at "
            "least 1 that divides 180 into at least 3 bins, e.g. 7.5)"
        )
    return b


def _format_choice(value: str) -> str:
    """--format: png, pdf or svg, in any case, with or without a leading dot."""
    from simshear.analysis.options import figure_format

    f = figure_format(value)
    if f is None:
        raise typer.BadParameter(f"{value!r} is not one of {', '.join(map(repr, FORMAT_CHOICES))}.")
    return f


BinsOpt = Annotated[
    float,
    typer.Option(
        "--bins",
        parser=_bins_choice,
        metavar="<deg>",
        help="bin width of the distributions [deg]: " + ", ".join(map(str, BIN_CHOICES)) + " (divides 180)",
    ),
]
RegionOpt = Annotated[
    Region, typer.Option("--region", help="contacts used: 'circle' (measurement circle) or 'all'")
]
FormatOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--format",
        parser=_format_choice,
        metavar="[png|pdf|svg]",
        help="figure format: png, pdf or svg; repeatable [default: png]",
    ),
]


PARTS_ALL = ("series", "fabric", "qp", "dilatancy")
FiguresOpt = Annotated[
    Literal["auto", "all", "ensemble", "none"],
    typer.Option(
        "--figures",
        help="what is drawn: 'all', 'ensemble' (only the ensembles' and the sweep's figures), 'none'; "
        "'auto': 'ensemble' for a sweep directory or realisations, else 'all'",
    ),
]
AnalysisJobsOpt = Annotated[
    int, typer.Option("--jobs", "-j", help="worker processes for the runs (1: in this process)")
]
NoCacheOpt = Annotated[
    bool,
    typer.Option("--no-cache", help="compute every run's numbers, neither reading nor writing the cache"),
]


def _analyze(parts, runs, out, strains, bins, region, fmt, figures="auto", jobs=1, no_cache=False) -> None:
    from simshear.analysis.report import analyze_runs, parse_options
    from simshear.executors import check_jobs

    out = _plain_path(out, "--out") if out is not None else None

    opts = parse_options(strains=strains, bins=bins, region=region, formats=fmt or ["png"])
    opts.update(figures=figures, jobs=check_jobs(jobs), cache=not no_cache)
    if any(p.is_dir() for p in runs):  # a sweep directory: its own analysis (issue 12)
        from simshear.analysis.sweep import analyze_sweep

        if len(runs) > 1:
            raise ConfigError("a sweep directory is analysed alone: give one directory, or run files")
        result = analyze_sweep(runs[0], out, parts=parts, **opts)
    else:
        result = analyze_runs(runs, out, parts=parts, **opts)
    for line in result.lines():
        typer.echo(line)


def _analysis_command(name: str, parts: tuple[str, ...], doc: str) -> None:
    """Register the command `name`: the analysis `parts` of run files or a sweep directory (one
    signature for the four analysis commands)."""

    def command(
        runs: RunsArg,
        out: OutOpt = None,
        strains: StrainsOpt = "0,0.04,0.09,0.13",
        bins: BinsOpt = 10.0,
        region: RegionOpt = "circle",
        fmt: FormatOpt = None,
        figures: FiguresOpt = "auto",
        jobs: AnalysisJobsOpt = 1,
        no_cache: NoCacheOpt = False,
    ) -> None:
        _analyze(parts, runs, out, strains, bins, region, fmt, figures, jobs, no_cache)

    command.__doc__ = doc
    app.command(name)(command)


_analysis_command(
    "analyze",
    PARTS_ALL,
    """The paper's whole analysis: series.csv, summary.json and Figs 4, 5, 7-13; runs that differ only in
    seed (and name) also get an ensemble section: mean +- standard error and the paper's findings.""",
)
_analysis_command(
    "fabric",
    ("series", "fabric"),
    "Contact-normal and contact-force distributions, Fourier fits and rose diagrams (Figs 7-11).",
)
_analysis_command(
    "qp",
    ("series", "qp"),
    "The stress-force-fabric decomposition of q/p: measured vs Eq 14 vs Eq 16 (Fig 12).",
)
_analysis_command(
    "dilatancy",
    ("series", "dilatancy"),
    "Stress-dilatancy: d eps_v / d eps_s against q/p beside Eq 21 and Taylor's Eq 22 (Fig 13).",
)


@app.command()
def figures(
    dirs: Annotated[
        list[Path],
        typer.Argument(
            metavar="DIR...",
            help="analysis output directories: one run's (series.csv, summary.json) or several runs'",
        ),
    ],
    fmt: FormatOpt = None,
) -> None:
    """Draw the figures of analysed runs again from their series.csv, summary.json and roses.json,
    without recomputing: every figure of one run (Figs 4, 5, 7-13, and the specimen pictures when the
    run file is still where summary.json says), into its directory."""
    from simshear.analysis.options import parse_options
    from simshear.analysis.redraw import redraw

    formats = parse_options(formats=fmt or ["png"])["formats"]
    for d in dirs:
        for line in redraw(d, formats).lines():
            typer.echo(line)


JobsOpt = Annotated[
    int | None,
    typer.Option(
        "--jobs", "-j", help="local worker processes, one run and one numba thread each [default: the cores]"
    ),
]
DaskOpt = Annotated[
    str | None,
    typer.Option(
        "--dask",
        metavar="ADDRESS",
        help="submit the runs to a dask.distributed scheduler; 'local' starts a LocalCluster",
    ),
]


def _executor(jobs: int | None, dask: str | None):
    from simshear.executors import Dask, Local, check_jobs, default_jobs

    n = check_jobs(jobs if jobs is not None else default_jobs())
    return Dask(dask, n) if dask else Local(n)


@app.command()
def study(
    config: Annotated[Path, typer.Argument(help="YAML config file of the scene to study")],
    knob: Annotated[
        list[str] | None,
        typer.Option(
            "--knob", "-k", metavar="NAME=V1,V2,...", help="a knob and its ladder of values; repeatable"
        ),
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="output directory [default: <name>_study]")
    ] = None,
    set_: SetOpt = None,
    replicas: Annotated[
        int,
        typer.Option(
            "--replicas",
            "-r",
            help="realisations per setting (perturbed specimen velocities): errors as ensemble means with "
            "standard errors",
        ),
    ] = 1,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="print nothing but errors")] = False,
    jobs: Annotated[
        int | None,
        typer.Option(
            "--jobs",
            "-j",
            help="local worker processes [default: 1, since the run times are a result of the study and "
            "runs side by side slow each other down]",
        ),
    ] = None,
    dask: DaskOpt = None,
    retry_failed: Annotated[bool, typer.Option("--retry-failed", help="run failed runs again")] = False,
) -> None:
    """Error against run time: run the scene at ladders of accuracy knobs against a reference run (a
    sweep of its settings in DIR/runs: a rerun does only what is missing, resuming interrupted runs)."""
    from simshear.study import run_study

    out = _plain_path(out, "--out") if out is not None else None
    result = run_study(
        config,
        knob or [],
        out,
        overrides=set_ or [],
        quiet=quiet,
        replicas=replicas,
        executor=_executor(jobs if jobs is not None or dask else 1, dask),
        retry_failed=retry_failed,
    )
    for line in result.lines():
        typer.echo(line)


@app.command()
def sweep(
    base: Annotated[Path, typer.Argument(help="YAML config file of the base run")],
    grid: Annotated[
        list[str] | None,
        typer.Option(
            "--grid",
            "-g",
            metavar="KEY=V1,V2,...",
            help="a config key and its values; repeatable (cartesian product)",
        ),
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="sweep directory [default: <name>_sweep]")
    ] = None,
    seeds: Annotated[
        int | None, typer.Option("--seeds", help="realisations: seeds 1..N of the specimen")
    ] = None,
    replicas: Annotated[
        int | None, typer.Option("--replicas", "-r", help="realisations: R seeds from the config's seed on")
    ] = None,
    set_: SetOpt = None,
    jobs: JobsOpt = None,
    dask: DaskOpt = None,
    print_commands: Annotated[
        bool,
        typer.Option(
            "--print-commands", help="print one 'simshear run ...' line per missing run; run nothing"
        ),
    ] = False,
    index: Annotated[
        int | None, typer.Option("--index", help="run the I-th run alone (0-based; a SLURM array task)")
    ] = None,
    count: Annotated[bool, typer.Option("--count", help="print the number of runs and exit")] = False,
    collect: Annotated[
        bool, typer.Option("--collect", help="write runs.csv from the run files; run nothing")
    ] = False,
    retry_failed: Annotated[bool, typer.Option("--retry-failed", help="run failed runs again")] = False,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="print nothing but errors and the result")
    ] = False,
) -> int:
    """Parameter sweep: the cartesian product of the grids times the realisations, one run file per
    resolved config in DIR/<hash>.h5 and one row per run in DIR/runs.csv; reruns do only what is missing."""
    from simshear import sweep as sw
    from simshear.config import read_yaml

    modes = [
        m
        for m, on in (
            ("--print-commands", print_commands),
            ("--index", index is not None),
            ("--count", count),
            ("--collect", collect),
            ("--dask", dask is not None),
        )
        if on
    ]
    if len(modes) > 1:
        raise ConfigError(f"{' and '.join(modes)}: give at most one of them")
    if out is None:
        out = Path(f"{read_yaml(base).get('name', base.stem)}_sweep")
    out = _plain_path(out, "--out")
    plan = sw.plan_sweep(base, grid or [], out, overrides=set_ or [], seeds=seeds, replicas=replicas)
    if count:
        typer.echo(len(plan.runs))
        return 0
    if print_commands:
        for line in sw.commands(plan, retry_failed):
            typer.echo(line)
        return 0
    if index is not None:
        result = sw.run_index(plan, index, retry_failed)
    elif collect:
        result = sw.collect(plan)
    else:
        result = sw.run_sweep(plan, _executor(jobs, dask), retry_failed, quiet)
    for line in result.lines():
        typer.echo(line)
    return result.exit_code


@app.command()
def render(
    run_file: Annotated[Path, typer.Argument(metavar="RUN", help="run file (.h5)")],
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="picture: .png, .pdf or .svg [default: <run>_frame<K>.png]"),
    ] = None,
    strain: Annotated[
        float | None, typer.Option("--strain", help="the frame nearest this shear strain")
    ] = None,
    frame: Annotated[
        int | None, typer.Option("--frame", help="frame index (negative from the end) [default: last]")
    ] = None,
    movie: Annotated[
        Path | None, typer.Option("--movie", help="every frame into a movie: .mp4 or .gif")
    ] = None,
    fps: Annotated[float, typer.Option("--fps", help="movie frames per second, 0.01 to 100")] = 4.0,
    force_scale: Annotated[
        float | None,
        typer.Option(
            "--force-scale", help="normal force at the top of the colour scale [N/m] [default: run max]"
        ),
    ] = None,
) -> None:
    """Picture of the specimen: disks to scale, contact forces as lines, walls, measurement circle."""
    from simshear import render as rd
    from simshear.io.hdf5 import read_run

    out = _plain_path(out, "--out") if out is not None else None
    movie = _plain_path(movie, "--movie") if movie is not None else None
    run_ = read_run(run_file)
    results = []
    if movie is not None:
        if strain is not None or frame is not None:
            raise UsageError("--movie draws every frame: --strain and --frame choose one picture")
        results.append(rd.render_movie(run_, movie, fps=fps, force_scale=force_scale))
    if out is not None or movie is None:
        if out is None:
            from simshear.io.frames import frame_index

            out = Path(f"{run_file.stem}_frame{frame_index(run_, frame=frame, strain=strain)}.png")
        results.append(rd.render_frame(run_, out, frame=frame, strain=strain, force_scale=force_scale))
    for r in results:
        for line in r.lines():
            typer.echo(line)


# simshear.io.export.FORMATS (tested equal; not imported here so that the command line starts fast)
ExportFormat = Literal["vtp", "xdmf", "gsd"]


@app.command()
def export(
    run_file: Annotated[Path, typer.Argument(metavar="RUN", help="run file (.h5)")],
    to: Annotated[
        ExportFormat, typer.Option("--to", help="format: vtp (ParaView), xdmf (ParaView), gsd (OVITO)")
    ],
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="output directory [default: <run>_<format>]")
    ] = None,
) -> None:
    """Files that ParaView and OVITO open: every frame's particles, contacts and walls."""
    from simshear.io.export import export_run

    result = export_run(run_file, to, _plain_path(out, "--out") if out is not None else None)
    for line in result.lines():
        typer.echo(line)


@app.command()
def schema(
    scene: Annotated[
        str | None,
        typer.Argument(metavar="SCENE", help="the scene: simple_shear, biaxial, periodic_shear, particles"),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", "-o", metavar="DIR", help="write DIR/<scene>.schema.json (every scene without SCENE)"
        ),
    ] = None,
) -> None:
    """The JSON Schema of a scene's config, for editors (yaml-language-server) and validators: printed,
    or with --out written as DIR/<scene>.schema.json."""
    from simshear import reference

    if out is None:
        if scene is None:
            raise UsageError(f"give a SCENE ({', '.join(reference.scenes())}) or --out DIR for every scene")
        typer.echo(reference.schema_json(scene), nl=False)
        return
    from simshear.io.outputs import write_text

    out = _plain_path(out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    for name in [scene] if scene is not None else reference.scenes():
        path = write_text(out / f"{name}.schema.json", reference.schema_json(name))
        typer.echo(f"wrote {path}")


def _interrupt(signum, frame):  # noqa: ARG001
    # click turns a KeyboardInterrupt into a plain exit 130 without a word: remember that we raised it
    _state["interrupted"] = True
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Console entry point: runs the app and maps errors to exit codes without tracebacks."""
    rc = _main(argv)
    if argv is None and rc == EXIT_INTERRUPTED:
        # CPython remembers a KeyboardInterrupt raised inside code it ran for a C extension even
        # when we caught it, and then ends the process by SIGINT (-2) instead of exiting 130 (seen
        # 1 time in 40 on SIGTERM during start-up). Everything is closed by now: exit as documented.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(EXIT_INTERRUPTED)
    return rc


def _main(argv: list[str] | None) -> int:
    args = sys.argv[1:] if argv is None else argv
    _state["debug"] = "--debug" in args
    if argv is None:  # the command line: SIGTERM as SIGINT, exit 130 with a word
        signal.signal(signal.SIGTERM, _interrupt)
        signal.signal(signal.SIGINT, _interrupt)
    try:
        rv = app(args=args, prog_name="simshear", standalone_mode=False)
        if _state.get("interrupted"):
            typer.echo("interrupted", err=True)
            return EXIT_INTERRUPTED
        return rv if isinstance(rv, int) else 0
    except (TyperAbort, KeyboardInterrupt):
        if _state["debug"]:
            raise
        typer.echo("interrupted", err=True)
        return EXIT_INTERRUPTED
    except TyperException as exc:  # usage errors: unknown option, missing argument, ...
        show = getattr(exc, "show", None)
        if show is not None:
            show()
        else:
            typer.echo(f"error: {exc.format_message()}", err=True)
        return exc.exit_code if exc.exit_code else EXIT_USAGE
    except SimshearError as exc:
        if _state["debug"]:
            raise
        typer.echo(f"error: {exc}", err=True)
        return exc.exit_code
    except Exception as exc:
        if _state["debug"]:
            raise
        # our interrupt raised inside a C extension may come back as its own error (pydantic-core
        # building a validator while the command's modules import wraps the KeyboardInterrupt in a
        # SchemaError: seen on a fresh clone, SIGTERM 0.3 s into `validate`): a consequence of the
        # signal, so exit 130 as for any interrupt
        if _state.get("interrupted"):
            typer.echo("interrupted", err=True)
            return EXIT_INTERRUPTED
        if not isinstance(exc, OSError):
            raise
        # a file that cannot be written or read: name it, no traceback
        typer.echo(f"error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), err=True)
        return EXIT_IO
