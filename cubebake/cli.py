"""The command line: flags, reports and exit codes. No pipeline logic lives here.

Messages go to stderr, machine output (``--json``) to stdout. A :class:`CubebakeError` becomes
its one-line message and its exit code (1 bad input, 2 bad settings); click's own usage errors
exit 2. Heavy modules are imported inside the commands so that ``--help`` is instant.
"""

from __future__ import annotations

import dataclasses
import re
import sys

import click

from . import __version__, settings
from .errors import CubebakeError, Interrupted, exit_now, reported_warnings, stop_on_signals, stop_requested
from .settings import LAYOUTS, MAX_FACE_SIZE, OUT_LAYOUTS, OUTPUT_LAYOUTS


def _fail(err: CubebakeError) -> None:
    if stop_requested() is not None:  # the error is the interrupt's doing: report the interrupt
        raise Interrupted(stop_requested())
    click.echo(f"cubebake: error: {err}", err=True)
    sys.exit(err.exit_code)


def _one_line(text: str) -> str:
    return " ".join(str(text).split()).rstrip(".")


# click 8.2+ raises NoArgsIsHelpError for "cubebake" alone; where click has none, it prints the
# help itself and this clause catches nothing (see docs/dependencies.md)
_NO_ARGS_IS_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())
_DID_YOU_MEAN = re.compile(r"\.? Did you mean ")


class _Group(click.Group):
    """The ``cubebake`` group: click's own usage errors (unknown option, bad choice, missing
    argument) are reported like cubebake's, as one line ``cubebake: error: <problem>; <fix>`` with
    exit code 2, instead of click's multi-line usage block."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            code = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except _NO_ARGS_IS_HELP as err:
            err.show()  # "cubebake" alone: the help text, as click shows it
            sys.exit(err.exit_code)
        except click.UsageError as err:
            command = err.ctx.command_path if err.ctx is not None else "cubebake"
            # click 8.2.1: "No such option: --x Did you mean --y?"; 8.5: "No such option '--x'. Did you mean '--y'?"
            problem, *suggestion = _DID_YOU_MEAN.split(_one_line(err.format_message()), maxsplit=1)
            suggestion = suggestion[0] if suggestion else ""
            fix = (
                f"did you mean {suggestion.rstrip('?')}? (see '{command} --help')"
                if suggestion
                else f"see '{command} --help'"
            )
            click.echo(f"cubebake: error: {problem[:1].lower()}{problem[1:]}; {fix}", err=True)
            sys.exit(2)
        except click.ClickException as err:
            click.echo(f"cubebake: error: {_one_line(err.format_message())}", err=True)
            sys.exit(err.exit_code)
        except click.Abort:
            click.echo("cubebake: error: interrupted; outputs already in place were left as they were", err=True)
            sys.exit(130)
        except Interrupted as err:
            _report_interrupt(err.signum)
            sys.exit(128 + err.signum)
        except Exception:
            # a signal that landed in a numba call comes out as a SystemError (or another error)
            if stop_requested() is None:
                raise
            _report_interrupt(stop_requested())
            sys.exit(128 + stop_requested())
        sys.exit(code if isinstance(code, int) else 0)


def _report_interrupt(signum: int) -> None:
    import signal

    name = signal.Signals(signum).name
    click.echo(
        f"cubebake: error: interrupted by {name}; outputs already in place were left as they were, and "
        "this bake's staged files were removed",
        err=True,
    )


class _SectionedCommand(click.Command):
    """A command whose ``--help`` lists its options under headings.

    sections : ((title, (parameter name, ...)), ...); options not named land under "Other options".
    """

    def __init__(self, *args, sections=(), **kwargs):
        super().__init__(*args, **kwargs)
        self.sections = tuple(sections)

    def format_options(self, ctx, formatter):
        records = {}
        help_option = self.get_help_option(ctx)
        for param in self.get_params(ctx):
            record = None if isinstance(param, click.Argument) else param.get_help_record(ctx)
            if record is not None:
                records["help" if param is help_option else param.name] = record
        # one column width for every section, as click's single "Options" list would have
        width = min(max(len(term) for term, _ in records.values()), 30)
        records = {name: (term.ljust(width), text) for name, (term, text) in records.items()}
        placed = set()
        for title, names in self.sections:
            rows = [records[n] for n in names if n in records]
            placed.update(names)
            if rows:
                with formatter.section(title):
                    formatter.write_dl(rows)
        rest = [record for name, record in records.items() if name not in placed]
        if rest:
            with formatter.section("Other options"):
                formatter.write_dl(rest)


def _reported_warnings():
    """Show cubebake's own warnings (e.g. replaced NaN texels) as one line each on stderr, also
    when the command then fails; other libraries' warnings as Python shows them
    (errors.reported_warnings)."""
    return reported_warnings(lambda message: click.echo(f"cubebake: warning: {message}", err=True))


@click.command("inspect", short_help="Show the format, levels and values of a DDS, KTX2 or EXR file.")
@click.argument("paths", metavar="FILE...", nargs=-1, required=True, type=click.Path(dir_okay=True))
@click.option("--json", "as_json", is_flag=True, help="Print machine-readable JSON on stdout.")
@click.option(
    "--validate",
    is_flag=True,
    help="Check each DDS / KTX2 FILE against its container's rules (the KTX 2.0 spec and Khronos "
    "validator's, DirectXTex's): a line per broken rule; exit 1 when any rule is broken.",
)
def inspect_command(paths, as_json, validate):
    """Read a DDS, KTX2 or EXR output back and print its format, levels and value ranges.

    With --validate, check one or more DDS / KTX2 files against the rules of their container
    (docs/container-rules.md) instead.
    """
    if validate:
        _validate(paths, as_json)
        return
    if len(paths) != 1:
        raise click.UsageError("inspect reads one FILE (several only with --validate)")
    try:
        from .inspect import format_report, inspect_file

        info = inspect_file(paths[0])
    except CubebakeError as err:
        _fail(err)
    if as_json:
        from .inspect import to_json

        click.echo(to_json(info))  # strict JSON: NaN and infinities as strings
    else:
        click.echo(format_report(info))


def _validate(paths, as_json: bool) -> None:
    """inspect --validate: every file checked (an unreadable one reported and skipped), exit 1 if any fails."""
    from .inspect import format_validation, to_json, validate_file

    results, status = [], 0
    for path in paths:
        try:
            result = validate_file(path)
        except CubebakeError as err:
            click.echo(f"cubebake: error: {err}", err=True)
            status = max(status, err.exit_code)
            continue
        results.append(result)
        status = max(status, 0 if result["valid"] else 1)
        if not as_json:
            click.echo(format_validation(result))
    if as_json:
        click.echo(to_json({"valid": status == 0, "files": results}))
    sys.exit(status)


@click.group(
    "cubebake", cls=_Group, context_settings={"help_option_names": ["-h", "--help"]}, commands=[inspect_command]
)
@click.version_option(__version__, prog_name="cubebake")
def main() -> None:
    """Prefilter HDR environment maps into engine-ready cubemaps."""


def _given_flags() -> set[str]:
    """The BakeSettings fields whose flags were given (on the command line or in the environment,
    not left at click's default): a flag that has no effect there is an error even when its value
    is the default (``--alpha-max 2048 --gloss-scale 10``)."""
    from click.core import ParameterSource

    ctx = click.get_current_context()
    typed = {
        name
        for name in ctx.params
        if ctx.get_parameter_source(name) not in (ParameterSource.DEFAULT, ParameterSource.DEFAULT_MAP, None)
    }
    return {"range" if name == "range_" else name for name in typed}


def _range(value: str) -> float | None:
    if value == "auto":
        return None
    try:
        return float(value)
    except ValueError:
        raise click.BadParameter(f"{value!r} is neither 'auto' nor a number") from None


_BAKE_SECTIONS = (
    (
        "Output",
        (
            "output_dir",
            "layout_out",
            "formats",
            "encoding",
            "range_",
            "bc6h_quality",
            "dds_legacy",
            "emit_shader",
            "preview",
        ),
    ),
    ("Input", ("layout", "rotate_y", "mirror_x")),
    (
        "Specular MIP chain",
        (
            "size",
            "mips",
            "shape",
            "min_size",
            "lobe",
            "roughness_map",
            "alpha_max",
            "gloss_scale",
            "gloss_bias",
            "keep_base",
            "normalize",
            "exact",
        ),
    ),
    ("Diffuse (spherical harmonics, irradiance cube)", ("sh_order", "sh_window", "sh_window_param", "irradiance_size")),
    (
        "Run",
        (
            "threads",
            "jobs",
            "force",
            "report_path",
            "depfile",
            "max_memory",
            "config",
            "as_json",
            "quiet",
            "scheduler",
            "scheduler_file",
            "dask_local",
            "help",
        ),
    ),
)


def _sections_without(*names: str) -> tuple:
    """bake's option sections without the options ``names`` (for the commands that lack them)."""
    return tuple((title, tuple(n for n in options if n not in names)) for title, options in _BAKE_SECTIONS)


_SETTINGS_OPTIONS = (
    click.option(
        "--size",
        metavar="N",
        type=int,
        default=256,
        show_default=True,
        help=f"Face size of MIP level 0 in texels (1..{MAX_FACE_SIZE}).",
    ),
    click.option(
        "--mips", metavar="M", type=int, default=None, help="Number of MIP levels.  [default: full chain down to 1x1]"
    ),
    click.option(
        "--shape",
        type=click.Choice(settings.SHAPES),
        default="cube",
        show_default=True,
        help="The chain's levels: cube maps, or square octahedral maps (2N texels a side with a "
        "1-texel gutter, as Godot's radiance maps; docs/octahedral.md).",
    ),
    click.option(
        "--lobe",
        type=click.Choice(settings.LOBES),
        default="phong",
        show_default=True,
        help="Prefilter lobe: phong max(R.L,0)^alpha_p, blinn (the reflection lobe of a "
        "Blinn-Phong highlight of power alpha_p, exponent alpha_p/4), or ggx (GGX of roughness r per "
        "level, see --roughness-map; level 0 the mirror).",
    ),
    click.option(
        "--roughness-map",
        type=click.Choice(settings.ROUGHNESS_MAPS),
        default="gltf",
        show_default=True,
        help="With --lobe ggx, the roughness r of level m of M (alpha = r^2): gltf r = m/(M-1) (glTF "
        "Sample Viewer), filament m/(M-1) = r(2-r) (cmgen).",
    ),
    click.option(
        "--min-size",
        metavar="N",
        type=int,
        default=None,
        help="Stop the chain at the first level of N x N faces (Filament's cmgen stops at 16); not with --mips.",
    ),
    click.option(
        "--alpha-max",
        metavar="P",
        type=float,
        default=2048.0,
        show_default=True,
        help="Specular power of the sharpest level (>= 1): alpha_p = alpha_max ** s.",
    ),
    click.option(
        "--gloss-scale",
        metavar="A",
        type=float,
        default=None,
        help="Use the CubeMapGen/cmft gloss mapping alpha_p = 2 ** (A g + B) instead of --alpha-max.  "
        "[default: 10 when --gloss-bias is given]",
    ),
    click.option(
        "--gloss-bias",
        metavar="B",
        type=float,
        default=None,
        help="Bias B of the gloss mapping (see --gloss-scale).  [default: 1 when --gloss-scale is given]",
    ),
    click.option("--keep-base", is_flag=True, help="Keep level 0 unfiltered (the resampled source, a mirror)."),
    click.option(
        "--normalize/--no-normalize",
        default=True,
        show_default=True,
        help="Divide every level by the solid-angle-weighted mean RGB of the input (recorded in the "
        "sidecar as average_rgb).",
    ),
    click.option(
        "--exact", is_flag=True, help="Filter every level from the full-resolution source (slow, reference quality)."
    ),
    click.option(
        "--threads",
        metavar="T",
        type=int,
        default=None,
        help="Limit the number of CPU threads (the output bytes do not depend on it).  [default: all cores]",
    ),
    click.option(
        "--layout",
        type=click.Choice(settings.LAYOUTS),
        default=None,
        help="Force the input layout.  [default: detect from the header and the aspect ratio]",
    ),
    click.option(
        "--rotate-y",
        metavar="DEG",
        type=float,
        default=0.0,
        show_default=True,
        help="Rotate the environment about +Y by DEG degrees (+Z turns towards +X).",
    ),
    click.option(
        "--mirror-x",
        is_flag=True,
        help="Mirror the environment in x, after --rotate-y (three.js, "
        "PlayCanvas, left-handed engines: see docs/conventions.md).",
    ),
    click.option(
        "--sh-order",
        metavar="L",
        type=int,
        default=2,
        show_default=True,
        help=f"Spherical-harmonic order L (0..{settings.MAX_SH_ORDER}); (L+1)^2 coefficients.",
    ),
    click.option(
        "--sh-window",
        type=click.Choice(settings.SH_WINDOWS),
        default="auto",
        show_default=True,
        help="Deringing window for the SH irradiance; auto: none where the irradiance stays non-negative "
        "without one, else the weakest hann that keeps it non-negative.",
    ),
    click.option(
        "--sh-window-param",
        metavar="W",
        type=float,
        default=0.0,
        show_default=True,
        help="Width W in bands of a hann or lanczos window; 0 picks the weakest window that keeps this "
        "map's SH irradiance non-negative.",
    ),
    click.option(
        "--irradiance-size",
        metavar="N",
        type=int,
        default=32,
        show_default=True,
        help="Face size of the diffuse irradiance cube (0 to skip it).",
    ),
    click.option(
        "--encoding",
        type=click.Choice(settings.ENCODING_NAMES),
        default="rgba16f",
        show_default=True,
        help="Texel encoding of the DDS / KTX2 outputs (EXR stores half, or float for rgba32f).",
    ),
    click.option(
        "--format",
        "formats",
        type=click.Choice(settings.CONTAINERS),
        multiple=True,
        help="Output container; repeat for several.  [default: exr]",
    ),
    click.option(
        "--range",
        "range_",
        metavar="R|auto",
        default="auto",
        show_default=True,
        help="Range R of the scaled encodings (rgb10a2, rgba8, rgba8-srgb, rgbm) in multiples of "
        "display white; auto makes the worst level's 99th-percentile decode error smallest.",
    ),
    click.option(
        "--bc6h-quality",
        type=click.Choice(settings.BC6H_QUALITIES),
        default="basic",
        show_default=True,
        help="Profile of the BC6H encoder (ISPC) for --encoding bc6h, fastest first.",
    ),
    click.option("--dds-legacy", is_flag=True, help="Write the pre-DX10 DDS header (rgba8 and rgbm only)."),
    click.option(
        "--preview",
        is_flag=True,
        help="Also render <name>_preview.png (spheres lit by the bake, read back from its encoded files) and "
        "<name>_preview_levels.png / .json (every level), published with the bake (docs/validate-preview.md).",
    ),
    click.option(
        "--emit-shader",
        type=click.Choice(["hlsl", "glsl"]),
        multiple=True,
        help="Also write a shader include matching the bake; repeat for both.",
    ),
    click.option(
        "--max-memory",
        metavar="SIZE",
        default=None,
        help="Refuse the bake when it would need more memory than SIZE (e.g. 4GB, 512MiB), by cubebake's "
        "estimate, made before the pixels are read.  [default: the machine's available memory]",
    ),
)
"""The flags of the BakeSettings fields, shared by every command that bakes or shows settings."""


def _options(options):
    """A decorator that adds the click options ``options`` to a command, in their order."""

    def add(command):
        for option in reversed(options):
            command = option(command)
        return command

    return add


_settings_options = _options(_SETTINGS_OPTIONS)


def _typed_settings(flags: dict) -> dict:
    """The BakeSettings fields given on the command line (or in the environment), by field name,
    as BakeSettings takes them: ``--gloss-scale`` / ``--gloss-bias`` also mean the gloss mapping,
    ``--range auto`` is None."""
    given = _given_flags()
    values = {}
    for name, value in flags.items():
        field = "range" if name == "range_" else name
        if field not in given:
            continue
        if field == "range":
            value = _range(value)
        elif field in ("formats", "emit_shader"):
            value = tuple(value)
        values[field] = value
    if "gloss_scale" in values or "gloss_bias" in values:
        values["mapping"] = "gloss"
    return values


def _flag_layer(flags: dict):
    """The command line's settings as the top layer (cubebake.config)."""
    from .config import Layer

    return Layer("command line", _typed_settings(flags))


def _resolve(flags: dict, config: str | None):
    """The settings of the config file (``--config`` or the one found upward) under the flags."""
    from .config import config_layers, resolve

    return resolve([*config_layers(config), _flag_layer(flags)], _given_flags())


_CONFIG_OPTION = click.option(
    "--config",
    "config",
    metavar="FILE",
    default=None,
    help="Read default settings from FILE (a cubebake.toml, or a pyproject.toml's [tool.cubebake]).  "
    "[default: the nearest one upward from the working folder]",
)

_RUN_OPTIONS = (
    click.option(
        "-j",
        "--jobs",
        metavar="N",
        type=click.IntRange(1),
        default=1,
        show_default=True,
        help="Bake N maps at a time, each in a worker process with --threads kernel threads "
        "(default cores / N); the outputs are the same bytes.",
    ),
    click.option(
        "--force", is_flag=True, help="Bake even the maps whose outputs are up to date (else they are skipped)."
    ),
    click.option(
        "--report",
        "report_path",
        metavar="FILE",
        default=None,
        help="Write a JSON report: per map its input, status, error, outputs with their sha256, and timings.",
    ),
    click.option(
        "--depfile",
        metavar="FILE",
        default=None,
        help="Write a Make / Ninja depfile: each map's outputs depend on its input files, the manifest "
        "and the config file.",
    ),
)


_run_options = _options(_RUN_OPTIONS)


_CLUSTER_OPTIONS = (
    click.option(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="Bake the maps as tasks on the Dask scheduler at ADDRESS (tcp://HOST:PORT), whose workers "
        "see the inputs and DIR at the same paths.  [default: $DASK_SCHEDULER_ADDRESS when set]",
    ),
    click.option(
        "--scheduler-file",
        metavar="PATH",
        default=None,
        help="Like --scheduler, with the address from the file a 'dask scheduler --scheduler-file PATH' wrote.",
    ),
    click.option(
        "--dask-local",
        metavar="N",
        type=int,
        default=None,
        help="Bake the maps on a local Dask cluster of N worker processes (1 thread each), started and stopped here.",
    ),
)
"""--scheduler, --scheduler-file, --dask-local: where the maps bake (cubebake.cluster, docs/dask.md)."""

_cluster_options = _options(_CLUSTER_OPTIONS)


def _scheduler(scheduler, scheduler_file, dask_local):
    """The cubebake.cluster.Scheduler the options (or DASK_SCHEDULER_ADDRESS) ask for, or None."""
    from .cluster import scheduler_from_options

    return scheduler_from_options(scheduler, scheduler_file, dask_local)


def _run(tasks, run, on_result=None) -> list:
    """The results of the tasks, baked here (``run.jobs`` processes) or on the Dask cluster
    ``run.where`` (a cubebake.cluster.Scheduler); a cluster that cannot run them fails the command."""
    from .batch import run_tasks

    if run.where is None:  # the first-compile line (once per machine) unless -q
        notify = (lambda line: None) if run.quiet else None
        return run_tasks(tasks, jobs=run.jobs, on_result=on_result, notify=notify)
    from .cluster import connect, refuse_jobs

    try:
        refuse_jobs(run.jobs)  # before a cluster is started for nothing
        with _reported_warnings(), connect(run.where) as client:  # e.g. cluster.SlowWorkerWarning
            return run_tasks(tasks, jobs=run.jobs, client=client, on_result=on_result)
    except CubebakeError as err:
        _fail(err)


@main.command(
    cls=_SectionedCommand,
    sections=_BAKE_SECTIONS,
    short_help="Prefilter maps into MIP chains, SH and irradiance cubes.",
)
@click.argument("inputs", metavar="IN...", nargs=-1, required=True)
@click.option(
    "-o",
    "--output",
    "output_dir",
    metavar="DIR",
    required=True,
    help="Folder for the outputs (created if missing): one input bakes into DIR, several into DIR/<name>/; "
    "outputs of an earlier bake of the same name are replaced only when the whole bake succeeds.",
)
@click.option(
    "--layout-out",
    type=click.Choice(OUTPUT_LAYOUTS),
    default=None,
    help="Where the outputs of several inputs go: flat, all in DIR; per-input, each in DIR/<name>/.  "
    "[default: flat for one input, per-input for several]",
)
@_settings_options
@_CONFIG_OPTION
@_run_options
@click.option("--json", "as_json", is_flag=True, help="Print the sidecar on stdout (one input only).")
@click.option("-q", "--quiet", is_flag=True, help="Print nothing but warnings and errors (no progress).")
@_cluster_options
def bake(
    inputs,
    output_dir,
    layout_out,
    config,
    jobs,
    force,
    report_path,
    depfile,
    as_json,
    quiet,
    scheduler,
    scheduler_file,
    dask_local,
    **flags,
):
    """Prefilter each environment map IN into a MIP chain, SH coefficients and an irradiance cube.

    IN is a lat-long, cross, strip, angular probe, OpenEXR or DDS cube map, or a six-file pattern
    such as sky_{face}.hdr (px nx py ny pz nz). The outputs and a JSON sidecar go into DIR (with
    several inputs, DIR/<name>/). Several inputs bake in one run; a failed input is reported and
    the others still bake (exit code 1 when any failed). A map whose outputs are up to date (same
    input, settings and cubebake version) is skipped. Settings not given as flags come from the
    config file (see 'cubebake config').
    """
    from .batch import plan

    try:
        where = _scheduler(scheduler, scheduler_file, dask_local)
        resolved = _resolve(flags, config)
        tasks = plan(inputs, output_dir, resolved.settings, layout_out=layout_out, force=force)
        if as_json and len(tasks) > 1:
            raise settings.SettingsError(
                "--json prints the sidecar of one bake, and several inputs were given",
                fix="bake one input with --json, or use --report FILE",
            )
    except CubebakeError as err:
        _fail(err)
    read = [layer.path for layer in resolved.layers if layer.path is not None]
    run = _Run(quiet=quiet, jobs=jobs, report=report_path, depfile=depfile, read=read, where=where)
    if len(tasks) == 1:
        _bake_one(tasks[0], run, as_json)
    else:
        _run_batch(tasks, run)


@main.command(
    cls=_SectionedCommand,
    sections=_sections_without("layout_out"),
    short_help="Bake every asset of a manifest (TOML).",
)
@click.argument("manifest", metavar="MANIFEST")
@click.option(
    "-o",
    "--output",
    "output_dir",
    metavar="DIR",
    required=True,
    help="The output root: each asset bakes into DIR/<its output template> (default DIR/<name>/), "
    "which must stay inside DIR.",
)
@_settings_options
@_CONFIG_OPTION
@_run_options
@click.option("-q", "--quiet", is_flag=True, help="Print nothing but warnings and errors (no progress).")
@_cluster_options
def batch(
    manifest,
    output_dir,
    config,
    jobs,
    force,
    report_path,
    depfile,
    quiet,
    scheduler,
    scheduler_file,
    dask_local,
    **flags,
):
    """Bake every [[asset]] of the TOML file MANIFEST into DIR (docs/batches.md).

    Settings come from the config file, then the manifest's [defaults], then each asset's own
    keys, then the flags given here. Paths in the manifest are relative to it. Everything is
    checked before the first bake: unknown keys, bad values, output folders outside DIR, two
    assets writing the same outputs.
    """
    from .config import config_layers
    from .manifest import plan_manifest

    try:
        where = _scheduler(scheduler, scheduler_file, dask_local)
        below = config_layers(config)
        tasks = plan_manifest(
            manifest, output_dir, below=below, above=[_flag_layer(flags)], given=_given_flags(), force=force
        )
    except CubebakeError as err:
        _fail(err)
    read = [manifest] + [layer.path for layer in below]
    _run_batch(tasks, _Run(quiet=quiet, jobs=jobs, report=report_path, depfile=depfile, read=read, where=where))


@dataclasses.dataclass(frozen=True)
class _Run:
    """How to run and report a list of tasks: ``read`` are the files besides the inputs that the
    settings came from (the depfile's extra prerequisites)."""

    quiet: bool
    jobs: int
    report: str | None
    depfile: str | None
    read: list
    where: object = None  # a cubebake.cluster.Scheduler: bake on that Dask cluster


def _finish(results, run: _Run) -> None:
    """Write the report and the depfile a run asked for."""
    try:
        if run.report is not None:
            from .report import write_report

            write_report(run.report, results)
        if run.depfile is not None:
            from .incremental import depfile_rules
            from .io.depfile import write_depfile

            write_depfile(run.depfile, depfile_rules(results, run.read))
    except CubebakeError as err:
        _fail(err)


def _run_batch(tasks, run: _Run) -> None:
    """Run the tasks with progress (a bar on a terminal, else one line per finished map); exit 1
    when any failed."""
    import time

    start = time.perf_counter()
    with _Progress(len(tasks), run.quiet) as progress:
        results = _run(tasks, run, on_result=progress.done)
    _finish(results, run)
    counts = {status: sum(r.status == status for r in results) for status in ("baked", "skipped", "failed")}
    if not run.quiet:
        rate = len(results) / max(time.perf_counter() - start, 1e-9) * 60.0
        click.echo(
            f"cubebake: {len(results)} maps: {counts['baked']} baked, {counts['skipped']} skipped (up to date), "
            f"{counts['failed']} failed, in {time.perf_counter() - start:.1f} s ({rate:.0f} maps per minute)",
            err=True,
        )
    if counts["failed"]:
        sys.exit(1)


class _Progress:
    """What a run shows as maps finish: on a terminal a progress bar (maps done, failures, ETA)
    with errors and warnings printed above it; elsewhere (logs, pipes) one line per map; with -q
    only errors and warnings."""

    def __init__(self, total: int, quiet: bool):
        self.quiet = quiet
        self.failed = 0
        self.bar = None
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="map", file=sys.stderr, dynamic_ncols=True, smoothing=0.1)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.close()

    def _say(self, line: str) -> None:
        if self.bar is not None:
            self.bar.write(line, file=sys.stderr)
        else:
            click.echo(line, err=True)

    def done(self, result) -> None:
        for line in result.warnings:
            self._say(f"cubebake: warning: {line}")
        if result.status == "failed":
            self.failed += 1
            self._say(f"cubebake: error: {result.error}")
        if self.bar is not None:
            self.bar.set_postfix(failed=self.failed, refresh=False)
            self.bar.update(1)
        elif not self.quiet and result.status != "failed":
            self._say(_asset_line(result))


def _asset_line(result) -> str:
    if result.status == "skipped":
        return f"skipped {result.input}: up to date in {result.output_dir} (--force bakes it again)"
    return f"baked {result.input} -> {result.output_dir} ({result.timings['total']:.2f} s)"


@main.command(
    "config",
    cls=_SectionedCommand,
    sections=_sections_without("output_dir", "layout_out", "jobs", "force", "report_path", "depfile"),
    short_help="Show the effective settings.",
)
@_settings_options
@_CONFIG_OPTION
@click.option("--json", "as_json", is_flag=True, help="Print the settings and their sources as JSON on stdout.")
def config_command(config, as_json, **flags):
    """Print the settings a bake here would use, and where each came from: default, the config file
    (cubebake.toml or pyproject.toml [tool.cubebake], the nearest upward from the working folder,
    or --config), or the command line (these flags)."""
    import json

    try:
        resolved = _resolve(flags, config)
    except CubebakeError as err:
        _fail(err)
    values = {name: getattr(resolved.settings, name) for name in resolved.sources}
    if as_json:
        click.echo(json.dumps({"settings": values, "sources": resolved.sources}, indent=2, sort_keys=True))
        return
    files = [layer.path for layer in resolved.layers if layer.path is not None]
    click.echo(f"# config file: {files[0] if files else 'none found'}")
    width = max(len(f"{name} = {json.dumps(value)}") for name, value in values.items())
    for name, value in values.items():
        source = resolved.sources[name]
        if source == "command line":
            flag = "--gloss-scale / --gloss-bias" if name == "mapping" else settings.flag_name(name)
            source = f"{flag} on the command line"
        click.echo(f"{f'{name} = {json.dumps(value)}':<{width}}  # {source}")


def _bake_one(task, run: _Run, as_json: bool) -> None:
    """One input: the bake's full report (its levels, range, SH) unless quiet, its exit code."""
    (result,) = _run([dataclasses.replace(task, level_means=not run.quiet)], run)
    for line in result.warnings:
        click.echo(f"cubebake: warning: {line}", err=True)
    _finish([result], run)
    if result.status == "failed":
        click.echo(f"cubebake: error: {result.error}", err=True)
        sys.exit(result.exit_code)
    if as_json:
        from .io.sidecar import dumps

        click.echo(dumps(result.sidecar), nl=False)
    if run.quiet:
        return
    if result.status == "skipped":
        click.echo(_asset_line(result), err=True)
    else:
        _report_bake(result)


def _report_bake(result) -> None:
    side = result.sidecar
    avg = ", ".join(f"{v:.4g}" for v in side["average_rgb"])
    click.echo(
        f"baked {side['input']['path']} ({side['input']['layout']}, {side['input']['width']}x"
        f"{side['input']['height']}) -> {side['face_size']}-texel faces, {side['mip_count']} "
        f"level{'s' if side['mip_count'] != 1 else ''}, "
        f"{side['lobe']} lobe; average RGB {avg}{' divided out' if side['normalized'] else ''}",
        err=True,
    )
    scaled = next((e for e in side["outputs"] if e["role"] == "specular" and e.get("decode_error")), None)
    ggx = side["lobe"] == "ggx"
    if ggx:
        header = "  level  size      r     alpha     terms  mean luminance (solid-angle weighted)"
    else:
        header = "  level  size      s   alpha_p  exponent  mean luminance (solid-angle weighted)"
    if scaled is not None:
        header += f"  {scaled['encoding']} decode error: median   p99"
    click.echo(header, err=True)
    for m, (row, mean) in enumerate(zip(side["levels"], result.level_means)):
        if ggx:
            terms = "(mirror)" if row["components"] is None else f"{row['components']:8d}"
            line = f"  {row['level']:5d} {row['size']:5d} {row['roughness']:6.3f} {row['alpha']:9.5f} {terms:>9} {mean:8.4f}"
        else:
            exponent = "  (base)" if row["exponent"] is None else f"{row['exponent']:9.3f}"
            line = f"  {row['level']:5d} {row['size']:5d} {row['s']:6.3f} {row['alpha_p']:9.3f} {exponent} {mean:8.4f}"
        if scaled is not None:
            error = scaled["decode_error"][m]
            line += f"{'':30}{100 * error['median']:6.2f}% {100 * error['p99']:6.2f}%"
        click.echo(line, err=True)
    if scaled is not None and scaled.get("encoder"):
        encoder = scaled["encoder"]
        click.echo(
            f"  {scaled['encoding']}: {encoder['name']} {encoder['version']}, quality {encoder['quality']}", err=True
        )
    elif scaled is not None:
        click.echo(_range_line(side, scaled), err=True)
    click.echo(_sh_line(side["sh"]), err=True)
    for path, _ in result.outputs:
        click.echo(f"wrote {path}", err=True)


def _range_line(side: dict, entry: dict) -> str:
    """The report's line on a scaled encoding's range R: how it was chosen and what it clips
    (the decode error per level is in the table above it)."""
    choice = entry["range_choice"]
    containers = ", ".join(
        e["container"].upper() for e in side["outputs"] if e["role"] == "specular" and e["container"] in ("dds", "ktx2")
    )
    worst = f"{100 * choice['value']:.2f}%"
    how = (
        f"given with --range (the worst level's 99th-percentile decode error is {worst})"
        if choice["method"] == "given"
        else f"chosen to make the worst level's 99th-percentile decode error smallest ({worst})"
    )
    return (
        f"  {entry['encoding']} ({containers}): range R = {entry['range']:g}, {how}; it clips "
        f"{100 * entry['clipped_energy_fraction']:.2f}% of the chain's energy in "
        f"{100 * entry['clipped_texel_fraction']:.2f}% of its texels"
    )


SH_SMOOTH_NOTE = 0.1
"""Mean SH-vs-exact difference (of the mean irradiance) above which the report says why."""


def _sh_line(sh: dict) -> str:
    """The report's line on the diffuse SH: how many coefficients, which window and why, and how
    far the SH irradiance is from the exact irradiance cube, as fractions of the mean irradiance
    (the solid-angle-weighted mean and the largest difference): unlike a per-texel relative
    difference they stay meaningful where the irradiance itself is near 0."""
    window = sh["window"]
    if window["name"] == "none":
        how = "no window"
    else:
        how = f"{window['name']} window W = {window['param']:.3g}"
        if window["requested_param"] == 0:
            how += ", the weakest that keeps it non-negative"
    count = (sh["order"] + 1) ** 2
    line = f"  diffuse light: {count} SH coefficient{'s' if count != 1 else ''} (order {sh['order']}, {how})"
    cmp = sh.get("irradiance_vs_exact")
    if cmp:
        line += (
            f" differ from the exact irradiance cube by {100 * cmp['mean_relative_to_mean']:.2f}% of the mean "
            f"irradiance on average, {100 * cmp['max_relative_to_mean']:.2f}% at most"
        )
        if cmp["mean_relative_to_mean"] > SH_SMOOTH_NOTE:
            line += " (a few SH bands smooth a sun's light; the irradiance cube holds it exactly)"
    return line


@main.command(short_help="Convert a map to another layout (.exr or .hdr).")
@click.argument("input_path", metavar="IN")
@click.argument("output_path", metavar="OUT")
@click.option(
    "--layout",
    type=click.Choice(LAYOUTS),
    default=None,
    help="Force the input layout.  [default: detect from the header and the aspect ratio]",
)
@click.option(
    "--size",
    metavar="N",
    type=click.IntRange(1, MAX_FACE_SIZE),
    default=None,
    help="Output face size, or the height of a latlong output.  [default: matching the input's resolution]",
)
@click.option(
    "--out-layout",
    type=click.Choice(OUT_LAYOUTS),
    default=None,
    help="Output layout.  [default: the input's, or latlong for probe and dds inputs]",
)
@click.option(
    "--rotate-y",
    metavar="DEG",
    type=float,
    default=0.0,
    show_default=True,
    help="Rotate the environment about +Y by DEG degrees (+Z turns towards +X).",
)
@click.option("--mirror-x", is_flag=True, help="Mirror x -> -x (after --rotate-y).")
def convert(input_path, output_path, layout, size, out_layout, rotate_y, mirror_x):
    """Convert an environment map IN to another layout OUT (.exr or .hdr).

    IN may be a six-file pattern such as sky_{face}.hdr (px nx py ny pz nz); with
    --out-layout faces, OUT is such a pattern too.
    """
    from .convert import convert as run

    try:
        with _reported_warnings():
            result = run(
                input_path,
                output_path,
                layout=layout,
                size=size,
                out_layout=out_layout,
                rotate_y=rotate_y,
                mirror_x=mirror_x,
            )
    except CubebakeError as err:
        _fail(err)
    click.echo(
        f"cubebake: {result.input_layout} -> {result.out_layout} ({result.size}): {', '.join(result.outputs)}", err=True
    )


DEBUG_LOBE_SCALE = "CUBEBAKE_DEBUG_LOBE_SCALE"
"""Environment variable for ``cubebake validate`` only, a deliberately wrong setting that validate
must catch: phong and blinn filter with e = this x alpha_p (e.g. 1 for blinn: no / 4 conversion),
ggx with alpha = r^(2 x this) (e.g. 0.5: alpha = r). Not a flag, so that no --help lists it."""


@main.command(
    cls=_SectionedCommand,
    sections=_sections_without("output_dir", "layout_out", "jobs", "force", "report_path", "depfile"),
    short_help="Check the bake's lobes against the shading model's highlight.",
)
@_settings_options
@_CONFIG_OPTION
@click.option("--plots", "plots", metavar="DIR", default=None, help="Write the profile and width plots (PNG) into DIR.")
@click.option("--json", "json_path", metavar="FILE", default=None, help="Write the validation report as JSON to FILE.")
@click.option("-q", "--quiet", is_flag=True, help="Print only the failures.")
def validate(config, plots, json_path, quiet, **flags):
    """Bake a black environment with one superbright texel (and a small disc) with these settings
    and compare every level with the highlight the shading model gives for its alpha_p (phong:
    the normalized Phong lobe; blinn: the normalized Blinn-Phong BRDF times n.l, viewer in the
    mirror direction) or its roughness (ggx: the split-sum GGX lobe D(h) n.l, n = v = R): peak,
    half-energy width and energy ratios against the tolerances of cubebake.validate. Exit code 1
    when a level fails (docs/validate-preview.md)."""
    import os

    try:
        resolved = _resolve(flags, config)
        from .validate import validate as run_validation
        from .validate import write_plots, write_report

        scale = os.environ.get(DEBUG_LOBE_SCALE)
        try:
            scale = None if scale in (None, "") else float(scale)
        except ValueError:
            raise settings.SettingsError(f"{DEBUG_LOBE_SCALE}={scale!r} is not a number", fix="unset it") from None
        if plots is not None:
            from .validate import pyplot  # the missing extra fails before the bakes, not after

            pyplot()
        notify = (lambda line: None) if quiet else None
        with _reported_warnings():
            report = run_validation(resolved.settings, lobe_scale=scale, notify=notify)
        written = write_plots(report, plots) if plots is not None else []
        if json_path is not None:
            write_report(report, json_path)
    except CubebakeError as err:
        _fail(err)
    if not quiet:
        click.echo(report.format_table(), err=True)
        for path in written + ([json_path] if json_path else []):
            click.echo(f"wrote {path}", err=True)
    if not report.passed:
        for line in report.failures():
            click.echo(f"cubebake: error: validate: {line}", err=True)
        sys.exit(1)


@main.command(short_help="Render spheres lit by a bake, read back from its files (PNG).")
@click.argument("sidecar", metavar="BAKE.json")
@click.option("-o", "--output", "output", metavar="PNG", required=True, help="The picture to write (.png).")
@click.option(
    "--from",
    "container",
    type=click.Choice(settings.CONTAINERS),
    default=None,
    help="Which specular file to read.  [default: ktx2, else dds, else exr]",
)
@click.option("--width", metavar="W", type=int, default=512, show_default=True, help="Picture width in pixels.")
@click.option("--height", metavar="H", type=int, default=256, show_default=True, help="Picture height in pixels.")
@click.option(
    "--ev", metavar="EV", type=float, default=0.0, show_default=True, help="Exposure in stops above the automatic one."
)
@click.option("-q", "--quiet", is_flag=True, help="Print nothing but errors.")
def preview(sidecar, output, container, width, height, ev, quiet):
    """Render two rows of spheres (gold, and a red dielectric) with s from 0 to 1, lit by the bake of
    BAKE.json as an engine would (its specular file decoded, level selection, Schlick Fresnel, SH
    diffuse), over the environment; and beside it a contact sheet of every level
    (<name>_levels.png, with a JSON legend). See docs/validate-preview.md."""
    from .preview import write_preview

    try:
        with _reported_warnings():
            files = write_preview(sidecar, output, container=container, width=width, height=height, ev=ev)
    except CubebakeError as err:
        _fail(err)
    if not quiet:
        click.echo(
            f"wrote {files.picture}, {files.sheet} and {files.legend} (from {files.source.name}, {files.encoding}; "
            f"{files.seconds:.2f} s)",
            err=True,
        )


@main.command("envbrdf", short_help="Write the split-sum table (A, B) of the environment BRDF.")
@click.option(
    "-o",
    "--output",
    "output_path",
    metavar="FILE",
    required=True,
    help="The table: .exr (R, G), .dds or .ktx2 (RG16F / RG32F); FILE's stem .json is the sidecar.",
)
@click.option("--size", metavar="W", type=int, default=64, show_default=True, help="Width: n.v = (i + 0.5) / W.")
@click.option(
    "--height", metavar="H", type=int, default=None, help="Height: s or r = (j + 0.5) / H.  [default: the width]"
)
@click.option(
    "--model",
    type=click.Choice(settings.ENVBRDF_MODELS),
    default="blinn",
    show_default=True,
    help="Specular model: blinn, normalized Blinn-Phong, rows the gloss s (alpha_p = alpha_max ** s); ggx, "
    "rows the perceptual roughness r (alpha = r^2).",
)
@click.option(
    "--visibility",
    type=click.Choice([v for names in settings.ENVBRDF_VISIBILITIES.values() for v in names]),
    default=None,
    help="Visibility term: implicit (the seed's), ksk or smith for blinn; smith-correlated or smith-schlick "
    "for ggx.  "
    "[default: implicit for blinn, smith-correlated for ggx]",
)
@click.option(
    "--multiscatter",
    is_flag=True,
    help="Store Filament's (B, A + B) for its energy compensation 1 + F0 (1 / (A + B) - 1) (ggx only).",
)
@click.option(
    "--alpha-max",
    metavar="P",
    type=float,
    default=2048.0,
    show_default=True,
    help="Blinn-Phong power of the sharpest row, alpha_p = alpha_max ** s (as bake's).",
)
@click.option(
    "--gloss-scale",
    metavar="A",
    type=float,
    default=None,
    help="Use bake's gloss mapping alpha_p = 2 ** (A s + B) instead.  [default: 10 when --gloss-bias is given]",
)
@click.option(
    "--gloss-bias",
    metavar="B",
    type=float,
    default=None,
    help="Bias B of the gloss mapping.  [default: 1 when --gloss-scale is given]",
)
@click.option(
    "--encoding",
    type=click.Choice(settings.ENVBRDF_ENCODINGS),
    default="rgba16f",
    show_default=True,
    help="Texel format: rgba16f, two half channels (RG16F); rgba32f, two floats (RG32F).",
)
@click.option(
    "--emit-shader",
    type=click.Choice(["hlsl", "glsl"]),
    multiple=True,
    help="Also write FILE's stem .hlsl / .glsl with the lookup F0 A + B; repeat for both.",
)
@click.option("-q", "--quiet", is_flag=True, help="Print nothing but warnings and errors.")
def envbrdf_command(
    output_path, size, height, model, visibility, multiscatter, encoding, emit_shader, quiet, **mapping
):
    """Integrate the split sum of the specular BRDF (Karis 2013) into a W x H table FILE: texel
    (row j, column i) holds A in R and B in G, with F0 A + B the BRDF's directional albedo at
    n.v = (i + 0.5) / W and the roughness coordinate (j + 0.5) / H (docs/envbrdf.md)."""
    given = _given_flags()
    fields = {name: value for name, value in mapping.items() if name in given}
    if "gloss_scale" in fields or "gloss_bias" in fields:
        fields["mapping"] = "gloss"
    try:
        from .envbrdf import EnvBrdfSettings, check_given, write_envbrdf

        table_settings = EnvBrdfSettings(
            width=size,
            height=height,
            model=model,
            visibility=visibility,
            multiscatter=multiscatter,
            encoding=encoding,
            **fields,
        )
        check_given(table_settings, given)
        sidecar, written = write_envbrdf(output_path, settings=table_settings, emit_shader=emit_shader)
    except CubebakeError as err:
        _fail(err)
    if quiet:
        return
    lay = sidecar["layout"]
    click.echo(
        f"envbrdf: {table_settings.width} x {table_settings.height} {sidecar['outputs'][0]['format']}, "
        f"{table_settings.model} / {table_settings.visibility}{', multiscatter' if table_settings.multiscatter else ''}: "
        f"R = {lay['r']}, G = {lay['g']}, {lay['columns']}, {lay['rows']}; max A + B {sidecar['max_a_plus_b']:.4f}",
        err=True,
    )
    for path in written:
        click.echo(f"wrote {path}", err=True)


@main.command(short_help="Compile the kernels for this machine once (bakes do it when needed).")
@click.option(
    "--threads", metavar="T", type=click.IntRange(1), default=None, help="Compiling processes.  [default: all cores]"
)
@click.option("--force", is_flag=True, help="Compile even when the kernels are up to date.")
@click.option("-q", "--quiet", is_flag=True, help="Print nothing but warnings and errors.")
def warmup(threads, force, quiet):
    """Compile cubebake's kernels into numba's cache, in parallel, and write the stamp that says
    so (cubebake-kernels-*.json beside the cache). A bake without a valid stamp does this first;
    run it ahead in a build, an image or a container layer so that no bake pays for it."""
    from . import warmup as kernels

    if not force and kernels.is_warm():
        if not quiet:
            click.echo(f"cubebake: the kernels are up to date ({kernels.stamp_path()})", err=True)
        return
    if not quiet:
        click.echo(f"cubebake: compiling the kernels for this machine (usually {kernels.SECONDS_HINT})", err=True)
    done = kernels.warm_up(threads)
    if done.how != "children":
        click.echo(f"cubebake: warning: compiled {done.how}", err=True)
    if not quiet:
        click.echo(
            f"cubebake: compiled {len(done.groups)} kernel groups in {done.seconds:.1f} s; stamp {done.stamp}", err=True
        )


def run() -> None:
    """The ``cubebake`` console command and ``python -m cubebake``: :func:`main` in a process that
    ends with the command (tests and library users call :func:`main` itself). SIGTERM and SIGHUP
    end it like SIGINT (:data:`cubebake.errors.STOP_SIGNALS`).

    Such a process skips work that only matters to a long-lived interpreter. Python's cyclic
    garbage collector is off: numpy arrays are freed by reference counting as before, and the
    cycles left (numba's import-time and compiler objects) die with the process. And once the
    command has finished (its files are complete and renamed into place, its messages written),
    the process ends with ``os._exit`` after flushing stdout and stderr, without the interpreter's
    teardown (a last full collection and the destruction of every module): together 0.15 to 0.5 s
    of a warm 256-face bake, and seconds of a cold one (docs/accuracy-and-speed.md, "Measured
    design choices"). Exit codes and messages are those of :func:`main`; an unexpected exception
    still ends the interpreter normally, with its traceback.
    """
    import gc
    import signal

    from .kernels import prefer_wide_vectors

    prefer_wide_vectors()  # before numba compiles or loads anything (see cubebake.kernels)
    gc.disable()
    stops = []
    try:
        stops = stop_on_signals()
        main(prog_name="cubebake")
        code = 0
    except SystemExit as done:
        code = done.code
    except Interrupted as err:  # outside the command (before it started or after it ended)
        code = 128 + err.signum
    finally:
        for s in stops:  # the command is over: a signal now must not raise in the flush below
            signal.signal(s, signal.SIG_IGN)
    if code is None:
        code = 0
    elif not isinstance(code, int):  # sys.exit("message"): printed, exit status 1, as Python does
        print(code, file=sys.stderr)
        code = 1
    exit_now(code)
