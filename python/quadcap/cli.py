"""The `quadcap` command line: options -> one call of a run module -> print.

Run modules are imported inside the commands so that `quadcap --help` starts without SciPy,
h5py or matplotlib. Every usage or config error is one line on stderr with exit code 2. The
library names its parameters, never an option: `in_options` puts a message in the words of the
running command.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NoReturn

import click

from quadcap import interrupt
from quadcap.config import (
    DEFAULT_FOLDS,
    DEFAULT_HORIZON,
    DEFAULT_K_RANGE,
    DEFAULT_SAMPLES,
    DEFAULT_STEPS,
    MEASURES,
    Config,
    TrialSettings,
    config_catalogue,
    config_text,
    named_config,
    reference_document,
)
from quadcap.schema import (
    SEED_LIMIT,
    ConfigError,
    claim_blas_buffer,
    describe,
    draw_seed,
    forget_inputs,
)

DEFAULT_CONFIG = "paper"
FAILURES = ("none", "single", "double")
REPORT_HELP = "Also write the HTML report (quadcap report) beside the results, as <stem>.html."


def in_options(text: str, command: click.Command) -> str:
    """A library message (schema.ConfigError) in the words of `command`: the parameter it starts
    with ("start: ...") and those it names in backticks ("pass `force`") become the command's
    options ("--start: ...", "pass --force"). Config keys, values and other names stay."""
    options = {p.name: "/".join(p.opts) for p in command.params if isinstance(p, click.Option)}
    text = re.sub(r"`(\w+)`", lambda m: options.get(m[1], m[0]), text)
    head, colon, rest = text.partition(": ")
    return options[head] + colon + rest if colon and head in options else text


class _Interrupted(BaseException):
    """An interruption carried past click's main, which would print an empty line on stderr for
    a KeyboardInterrupt before its Abort; `_Cli.main` reports it (`interrupt.by_signal`)."""


class _Command(click.Command):
    """A command whose ConfigErrors name its options (`in_options`)."""

    def invoke(self, ctx: click.Context) -> Any:
        _outputs.clear()
        forget_inputs()
        try:
            refuse_odd_names(self, ctx.params)
            claim_blas_buffer()
            return super().invoke(ctx)
        except ConfigError as exc:
            raise ConfigError(in_options(str(exc), self)) from exc
        except KeyboardInterrupt as exc:
            raise _Interrupted from exc


def refuse_odd_names(command: click.Command, params: dict[str, Any]) -> None:
    """A name no file or address has, as a ConfigError naming the parameter: an empty one
    (`-o ""`, `--config ""`, a CONFIG of "", which would silently select the default), "-"
    (standard input or output, which no command reads or writes: its files are HDF5, PNG and
    HTML; it made a file named "-"), and one with a control character (a newline made a file
    named over two lines, and two-line messages)."""
    for param in command.params:
        value = params.get(param.name or "")
        for text in value if isinstance(value, tuple) else (value,):
            if not isinstance(text, str):
                continue
            name = param.human_readable_name.strip("[]").rstrip(".")
            if isinstance(param, click.Option):
                name = "/".join(param.opts)
            if text == "":
                default = "" if param.required else " (or leave it out for its default)"
                raise ConfigError(f"{name}: got an empty value; expected a non-empty one{default}")
            if text == "-":
                raise ConfigError(
                    f"{name}: got '-' (standard input or output), which quadcap does not use; "
                    "expected a file name"
                )
            if any(ord(c) < 32 or ord(c) == 127 for c in text):
                raise ConfigError(
                    f"{name}: got {describe(text)}, which holds a control character; expected a "
                    "name without one"
                )


class _Cli(click.Group):
    """Turns every usage or config error into one line on stderr with exit code 2, an
    interruption (Ctrl-C, SIGTERM) into "interrupted" and exit code 130."""

    command_class = _Command
    group_class = type  # `quadcap config` is one too, its commands _Command

    def main(self, *args: Any, **kwargs: Any) -> Any:  # type: ignore[override]
        kwargs["standalone_mode"] = False
        interrupt.install()
        try:
            result = super().main(*args, **kwargs)
        except click.exceptions.Exit as exc:
            sys.exit(exc.exit_code)
        except click.Abort:
            interrupted()
        except BaseException as exc:
            if interrupt.by_signal(exc):
                interrupted()
            if isinstance(exc, click.ClickException):
                click.echo(f"quadcap: error: {exc.format_message()}", err=True)
                sys.exit(2)
            if isinstance(exc, ConfigError):  # bad input; any other error is a bug: traceback
                click.echo(f"quadcap: error: {exc}", err=True)
                sys.exit(2)
            if isinstance(exc, OSError) and exc.errno == errno.ENOMEM:  # e.g. a lazy import's
                click.echo(f"quadcap: error: out of memory ({os_error(exc)})", err=True)  # mmap
                sys.exit(1)
            if isinstance(exc, OSError):  # e.g. the disk filled up while writing
                click.echo(f"quadcap: error: {os_error(exc)}", err=True)
                sys.exit(1)
            if isinstance(exc, MemoryError):  # refused by the OS (a limit, or no memory left)
                click.echo(f"quadcap: error: {memory_error(exc)}", err=True)
                sys.exit(1)
            raise
        if interrupt.swallowed():  # a command without outputs (a commit acts on it itself)
            interrupted()
        sys.stdout.flush()
        interrupt.ignore()  # done and flushed: the interpreter's shutdown is not interrupted
        sys.exit(result if isinstance(result, int) else 0)


def os_error(exc: OSError) -> str:
    """An OSError in one line: the file, when it names one, and the reason."""
    reason = exc.strerror or (str(exc).splitlines() or [type(exc).__name__])[0]
    return f"{exc.filename}: {reason}" if exc.filename else reason


def memory_error(exc: MemoryError) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    text = text if len(text) <= 120 else text[:117] + "..."
    return f"out of memory{f' ({text})' if text else ''}"


def interrupted() -> NoReturn:
    click.echo(interrupt.MESSAGE, err=True)
    sys.exit(interrupt.EXIT_CODE)


def config_argument(func: Any) -> Any:
    """An optional CONFIG: a file, or the name of a packaged config or airframe preset
    (default: paper)."""
    return click.argument("config", required=False, metavar="[CONFIG]")(func)


def read_config(config: str | None) -> Config:
    return named_config(config or DEFAULT_CONFIG)


def one_file(output: str | None, option: str = "-o/--output") -> None:
    """A single-file output named with a trailing / is a folder: refused, as check_output does,
    before the command makes a Path of it (which drops the / and wrote a file named figs)."""
    if output and output.endswith(("/", os.sep)):
        from quadcap.formats.hdf5 import check_output

        check_output(output, option)


def output_path(output: str | None, default: str, force: bool, option: str = "-o/--output"):
    """The output file (default: `default` in the working directory), checked before any work:
    its folder must exist, and an existing file is replaced only with --force."""
    from quadcap.formats.hdf5 import check_output

    path = check_output(output or Path.cwd() / default, option, force)  # as typed: a/ is no file
    return claimed(path, option)


# The output files of the command running, by absolute path: the option that named each.
_outputs: dict[str, str] = {}


def claimed(path: Path, option: str) -> Path:
    """`path`, unless another output of this command has its name (`-o run.html --report`,
    `-o run.ulg --ulog run.ulg`): the later file would replace the earlier."""
    key = str(path.absolute())
    if key in _outputs:
        raise ConfigError(
            f"{option}: {path} would be written twice (also as {_outputs[key]}); each output "
            "needs a name of its own"
        )
    _outputs[key] = option
    return path


@contextlib.contextmanager
def progress(label: str, length: int, quiet: bool) -> Iterator[Callable[[int], None]]:
    """A progress bar on stderr when it is a terminal (and not --quiet or --json)."""
    hidden = quiet or not sys.stderr.isatty()
    with click.progressbar(length=length, label=label, file=sys.stderr, hidden=hidden) as bar:
        yield bar.update


@contextlib.contextmanager
def build_notices(quiet: bool) -> Iterator[None]:
    """A rho_T enumeration (facet table) estimated longer than recovery.NOTICE_SECONDS states
    its estimate on stderr before it starts (not with --quiet); on a terminal, one longer than
    a second shows a bar against the estimated time, with its ETA."""
    import time

    from quadcap import recovery
    from quadcap.recovery import duration_text

    def start(est: Any, what: str) -> Callable[[bool], None] | None:
        if quiet:
            return None
        if est.seconds >= recovery.NOTICE_SECONDS:
            size = f", {est.bytes / 1e9:.2g} GB" if est.bytes else ""
            click.echo(
                f"quadcap: {what} with N = {est.steps}: about {duration_text(est.seconds)} "
                f"({est.rows:.3g} table rows{size}; {est.basis}, within about 2x); a "
                "smaller N is faster (docs/config.md: What N costs)",
                err=True,
            )
        if est.seconds < 1.0 or not sys.stderr.isatty():
            return None
        bar = click.progressbar(length=1000, label=f"{what} (estimated time)", file=sys.stderr)
        bar.__enter__()
        began = time.monotonic()

        def tick(done: bool) -> None:
            share = 1000 if done else min(999, int(1000 * (time.monotonic() - began) / est.seconds))
            bar.update(share - bar.pos)
            if done:
                bar.__exit__(None, None, None)

        return tick

    with recovery.announce(start):
        yield


force_option = click.option("--force", is_flag=True, help="Replace an existing output file.")
json_option = click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
quiet_option = click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
seed_option = click.option(
    "--seed",
    type=click.IntRange(0, SEED_LIMIT - 1),
    default=None,
    help="Seed (default: drawn, printed and stored).",
)


@click.group(
    cls=_Cli, context_settings={"show_default": True, "help_option_names": ["-h", "--help"]}
)
@click.version_option(package_name="quadcap")
def main() -> None:
    """Flight-control capability of multicopters with damaged rotors.

    CONFIG is a YAML file or the name of a packaged config or airframe preset (`quadcap config
    list`); an
    airframe alone is a complete config, every other key has a default (docs/config.md).
    The method is described in docs/method.md.

    An output ending in / is a folder: replay and `config copy` write into it (it must exist),
    the commands that write one named file refuse it.
    """


# ---------------------------------------------------------------- configs


@main.group("config")
def config_group() -> None:
    """List, show and copy the packaged configs and airframe presets; print the config
    reference."""


@config_group.command("list")
def config_list() -> None:
    """The packaged configs and the airframe presets, each with its first sentence."""
    import textwrap

    rows = config_catalogue()
    for kind, title in (("config", "packaged configs"), ("preset", "airframe presets")):
        click.echo(f"{title}:")
        for name, what, sentence in rows:
            if what == kind:
                text = textwrap.fill(
                    sentence,
                    100,
                    initial_indent=f"  {name:<15} ",
                    subsequent_indent=" " * 18,
                    break_on_hyphens=False,
                    break_long_words=False,
                )
                click.echo(text)


@config_group.command("show")
@click.argument("name")
@click.option(
    "--figure",
    metavar="FIG.png",
    default=None,
    help="Also draw the airframe from above (rotor numbers and turning senses) into FIG.png.",
)
@force_option
def config_show(name: str, figure: str | None, force: bool) -> None:
    """Print a packaged config, or an airframe preset's whole airframe."""
    _, text = config_text(name)
    if figure is not None:
        out = output_path(figure, "", force, "--figure")
        from quadcap.plotting import check_image_suffix, plot_airframe

        check_image_suffix(out, "--figure")
        plot_airframe(named_config(name).airframe, out)
    click.echo(text, nl=False)
    if figure is not None:
        click.echo(f"wrote {out}")


@config_group.command("copy")
@click.argument("name")
@click.argument("dest", required=False)
@force_option
def config_copy(name: str, dest: str | None, force: bool) -> None:
    """Copy a packaged config (or an airframe preset written out) to DEST: a file, or a folder
    ending in / (default: NAME.yaml in the working directory)."""
    from quadcap.formats.hdf5 import atomic_path, check_name

    file_name, text = config_text(name)
    if dest is not None:
        check_name(dest, "DEST")
    if dest is not None and (dest.endswith(("/", "\\")) or Path(dest).is_dir()):
        if not Path(dest).is_dir():
            raise ConfigError(f"DEST: folder {dest} does not exist")
        dest = str(Path(dest) / file_name)
    out = output_path(dest, file_name, force, "DEST")
    with atomic_path(out) as tmp:
        Path(tmp).write_text(text)
    click.echo(f"wrote {out}")


@config_group.command("reference")
def config_reference() -> None:
    """Print the reference of every config key (Markdown; docs/config.md)."""
    click.echo(reference_document(), nl=False)


# ---------------------------------------------------------------- acai


@main.command()
@config_argument
@click.option(
    "--failures",
    type=click.Choice(FAILURES),
    default="single",
    help="Which rotor failures to tabulate after the healthy case.",
)
@click.option(
    "--give-up",
    type=click.Choice(["yaw", "height"]),
    multiple=True,
    help="Degraded model: drop the yaw (or thrust) channel before judging.",
)
@json_option
def acai(config: str | None, failures: str, give_up: tuple[str, ...], as_json: bool) -> None:
    """ACAI controllability report of CONFIG's airframe (default: the paper quadrotor).

    One row per case: the healthy airframe, then each failure (efficiency 0). ACAI follows the
    published toolbox (negative values outside are -min|d_S|, not distances); the signed distance
    is the Euclidean one; "controllable" needs full Kalman rank and ACAI > 0
    (docs/method.md §4.1-4.2).
    """
    from quadcap import controllability

    cfg = read_config(config)
    cases = controllability.assess(cfg.airframe, failures, give_up)
    if as_json:
        click.echo(
            json.dumps({"airframe": cfg.airframe.name, "cases": [c.as_dict() for c in cases]})
        )
        return
    click.echo(controllability.format_report(cfg.airframe, cases, give_up))


# ---------------------------------------------------------------- simulate and plot


@main.command()
@config_argument
@click.option(
    "-o",
    "--output",
    default=None,
    help="HDF5 results file [default: <config name>.h5 in the working directory].",
)
@seed_option
@click.option(
    "--ulog",
    "ulog_path",
    metavar="FLIGHT.ulg",
    default=None,
    help="Also write the simulated flight as a PX4 log (ULog: PX4's topics, rates and frames, "
    "motor commands as the config's log section reads them, each fault as a logged message); "
    "`quadcap replay FLIGHT.ulg --config CONFIG` assesses it.",
)
@click.option("--report", "with_report", is_flag=True, help=REPORT_HELP)
@force_option
@quiet_option
@json_option
def simulate(
    config: str | None,
    output: str | None,
    seed: int | None,
    ulog_path: str | None,
    with_report: bool,
    force: bool,
    quiet: bool,
    as_json: bool,
) -> None:
    """Run the real-time assessment scenario of CONFIG (default: the paper's).

    Simulates the damaged vehicle at 1 kHz in C++ (truth, control, fault EKF, rotor health,
    rho_hat, capability P), writes the time series to an HDF5 file and prints the summary:
    fault onset, first P = 0, first altitude error > 1 m, the lead time between them, the
    k_hat RMS error and the crash time (if any). The seed is --seed, else sim.seed, else drawn.
    """
    cfg = read_config(config)
    flight = None
    if ulog_path is not None:
        from quadcap.formats.ulog import check_path

        check_path(ulog_path, "--ulog")
    out = output_path(output, f"{cfg.name}.h5", force)
    if ulog_path is not None:
        flight = output_path(ulog_path, "", force, "--ulog")
    page = (
        output_path(str(out.with_suffix(".html")), "", force, "--report") if with_report else None
    )
    from quadcap import scenario  # after the checks: bad input is refused without SciPy

    with build_notices(quiet):  # the facet table, epsilon and the surrogate, before the steps
        plan = scenario.plan(cfg)
    with progress("steps", cfg.sim.steps, quiet or as_json) as update:
        run = scenario.simulate(plan, seed, progress=update, output=out)
    written = [scenario.write_flight_log(run, flight, out)] if flight is not None else []
    if page is not None:
        written += _write_report([out], page)
    if as_json:
        extra = {"ulog": str(flight)} if flight is not None else {}
        click.echo(json.dumps({**run.summary, "output": str(out), **extra}))
        return
    click.echo(scenario.format_summary(run.summary))
    for path in (out, *written):
        click.echo(f"wrote {path}")


@main.command()
@click.argument("results")
@click.option(
    "-o", "--output", default=None, help="Image file [default: RESULTS with the suffix .png]."
)
@click.option("--dpi", type=click.IntRange(30, 600), default=150, help="Resolution.")
@click.option(
    "--separate",
    is_flag=True,
    help="Figures 3 and 4 as two files, <output stem>-fig3.png and -fig4.png (simulate "
    "files only).",
)
@force_option
def plot(results: str, output: str | None, dpi: int, separate: bool, force: bool) -> None:
    """Plot RESULTS: a `quadcap simulate` file as the paper's figures 3 and 4, a `quadcap
    replay` file as one figure of its own (k_hat with the fault events, rho_hat, P, motor
    commands, altitude and climb rate, attitude; t in s of the log clock)."""
    from quadcap.formats.hdf5 import together
    from quadcap.plotting import check_image_suffix, figure_paths, plot_results, results_kind

    results_kind(results)  # input before output: RESULTS must be a results file
    one_file(output)
    out = Path(output) if output else Path(results).with_suffix(".png")
    check_image_suffix(out, "-o/--output")
    for path in figure_paths(out, separate):
        output_path(str(path), path.name, force)
    with together():  # figures 3 and 4 appear together
        written = plot_results(results, out, dpi=dpi, separate=separate)
    for path in written:
        click.echo(f"wrote {path}")


# ---------------------------------------------------------------- replay of flight logs


@main.command()
@click.argument("logs", nargs=-1, required=True, metavar="LOG...")
@click.option(
    "--config",
    "config",
    default=None,
    help="Airframe, estimator, assessment and `log` section (a file or a packaged name, "
    "e.g. px4-quadx) [default: each log's vehicle identified from the log, as `quadcap "
    "identify` writes it].",
)
@click.option(
    "-o",
    "--output",
    default=None,
    help="One LOG: its HDF5 file [default: <log name>.h5 in the working directory]; several: "
    "a folder for <log name>.h5 each [default: the working directory]. The events table "
    "goes beside them (events.csv, or <file stem>-events.csv for one LOG).",
)
@click.option(
    "--start",
    type=float,
    default=None,
    help="Start, s of the log clock [default: take-off in vehicle_land_detected].",
)
@click.option(
    "--end",
    type=float,
    default=None,
    help="End, s of the log clock [default: landing in vehicle_land_detected].",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="Local processes for several logs [default: every core].",
)
@click.option(
    "--scheduler",
    metavar="ADDRESS",
    default=None,
    help="Run one task per log on a Dask cluster (needs quadcap[dask]; workers must see the "
    "log paths).",
)
@click.option(
    "--causal",
    is_flag=True,
    help="Events and summary from the causal estimate (what an on-board assessor would have "
    "said at each moment) instead of the smoothed one (the whole log).",
)
@click.option(
    "--reference",
    metavar="HEALTHY_LOG",
    default=None,
    help="A healthy flight of the same vehicle: each rotor's whole-flight health is reported "
    "relative to its own, which removes the CG's place and the trim the two flights share "
    "[default: absolute, with the interval widened for a CG off the middle].",
)
@click.option(
    "--report",
    "with_report",
    is_flag=True,
    help=REPORT_HELP + " Several logs: each log's page and report.html, the fleet page.",
)
@force_option
@click.option(
    "--json",
    "as_json",
    is_flag=True,
    help="Print the summary as JSON: one object for one log; for several (or a folder of "
    "several), a list of one object per log, in order ({log, error} for a log that failed).",
)
@quiet_option
def replay(
    logs: tuple[str, ...],
    config: str | None,
    output: str | None,
    start: float | None,
    end: float | None,
    workers: int | None,
    scheduler: str | None,
    causal: bool,
    reference: str | None,
    with_report: bool,
    force: bool,
    as_json: bool,
    quiet: bool,
) -> None:
    """Assess recorded PX4 flights: LOG is a ULog file (.ulg), a folder of .ulg files, or a
    folder of one log's ulog2csv CSV files.

    Puts the log's states and motor commands on one clock (the body-rate topic's rate), finds
    where the hover model holds (airborne, under control), calibrates the thrust scale on the
    first hover, runs the simulation's fault EKF and its smoother, rotor health k_hat, rho_hat
    and P on them in C++, and reports the fault events (rotor, onset, end, how it ended, health
    with its interval), when control was lost, the capability minimum and why P fell (the
    state outside the ball, or no margin), when hover was infeasible, and each rotor's health
    over the steady flight with its interval (a whole-flight loss where it lies below 1).
    Writes one HDF5 file per log, a CSV table of all events and one of rotor health; a log
    that cannot be assessed is reported in the table and does not stop the others (exit
    code 1).
    """
    from quadcap import replay as rp

    cfg = None if config is None else read_config(config)
    rp.check_window(start, end)  # input before output
    paths = rp.expand_logs(list(logs))
    if reference is not None:
        rp.expand_logs([reference])
    if output and output.endswith(("/", os.sep)) and not Path(output).is_dir():
        raise ConfigError(f"-o/--output: folder {output} does not exist")  # else a file named so
    outputs, table = rp.output_paths(paths, output, force)
    for path in (*outputs, table):
        claimed(path, "-o/--output")
    if with_report:
        from quadcap import report

        page = report.beside(outputs, table)
        for path in dict.fromkeys((*report.check_outputs(outputs, page, force), page)):
            claimed(path, "--report")
    with (
        build_notices(quiet),
        progress("logs", len(paths), quiet or as_json or len(paths) == 1) as update,
    ):
        rows = rp.replay_logs(
            paths, cfg, outputs, table, start, end, workers, scheduler, update, causal, reference
        )
    failed = [r for r in rows if r["status"] != "ok"]
    pages: list[Path] = []
    if with_report:
        done = [Path(r["output"]) for r in rows if r["status"] == "ok"]
        errors = [(r["log"], r["error"]) for r in failed]
        pages = _write_report(done, page, errors)
    if as_json:
        summaries = [r.get("summary") or {"log": r["log"], "error": r["error"]} for r in rows]
        body = summaries[0] if len(rows) == 1 else summaries
        click.echo(json.dumps(body))
    else:
        for r in rows:
            if r["status"] == "ok":
                click.echo(rp.format_summary(r["summary"]))
                click.echo(f"wrote {r['output']}")
        for path in (table, rp.health_table(table), *pages):
            click.echo(f"wrote {path}")
    if cfg is not None:
        from quadcap import vehicle

        for r in rows:  # a config that disagrees with its log does not pass silently
            line = vehicle.disagreement(r["summary"]) if r["status"] == "ok" else None
            if line:
                click.echo(f"quadcap: warning: {line}", err=True)
    command = click.get_current_context().command
    for r in failed:  # each log's error (a table row's text), in this command's words
        click.echo(f"quadcap: error: {in_options(r['error'], command)}", err=True)
    if failed:
        raise SystemExit(1)


@main.command()
@click.argument("log", metavar="LOG")
@click.option(
    "-o",
    "--output",
    default=None,
    help="The vehicle config to write [default: <log name>-vehicle.yaml here].",
)
@force_option
def identify(log: str, output: str | None, force: bool) -> None:
    """Find the vehicle of a flight log (a .ulg file, a ulog2csv folder or an ArduPilot
    DataFlash log) and write it as a config that `quadcap replay LOG --config FILE` takes:
    geometry and thrust curve from the log's parameters, the thrust scale from the first
    hover, the inertia from the rates' response to the commanded moments, estimator and
    assessment defaults. The same vehicle a replay without --config uses; edit what you know
    better."""
    from quadcap import replay as rp
    from quadcap import vehicle
    from quadcap.formats.hdf5 import check_output

    (path,) = rp.expand_logs([log])
    target = check_output(Path(output or f"{rp.log_name(path)}-vehicle.yaml"), "output", force)
    claimed(target, "-o/--output")
    found = vehicle.identify(path)
    target.write_text(found.yaml_text())
    for a in found.inertia:
        click.echo(
            f"J_{a['axis']}: {a['J']:.4g} kg m^2 ({a['source']}; J/(m lever) {a['ratio']:.4g} m "
            f"+- {a['std']:.2g}, R^2 {a['r2']:.2f})"
        )
    for note in found.geometry.notes:
        click.echo(f"assumed: {note}")
    click.echo(f"wrote {target}")


# ---------------------------------------------------------------- report and export


def _write_report(
    results: list[Path], output: Path, failed: list[tuple[str, str]] | None = None
) -> list[Path]:
    from quadcap import report

    if not results and not failed:
        return []
    return report.write_report(results, output, failed or [])


@main.command("report")
@click.argument("results", nargs=-1, required=True, metavar="RESULTS...")
@click.option(
    "-o",
    "--output",
    default=None,
    help="HTML file [default: RESULTS with the suffix .html for one file; report.html in the "
    "working directory for several, each file's page beside it as <results stem>.html].",
)
@force_option
def report_command(results: tuple[str, ...], output: str | None, force: bool) -> None:
    """A self-contained HTML report of RESULTS (replay, simulation, epsilon or fit files, or
    folders of them) that opens offline: linked, zoomable panels with hover read-outs; for
    several files a sortable fleet table linking to each file's page."""
    from quadcap import report

    files = report.expand_results(results)
    one_file(output)
    out = Path(output) if output else report.default_output(files)
    report.check_outputs(files, out, force)
    for path in report.write_report(files, out):
        click.echo(f"wrote {path}")


@main.command("export")
@click.argument("results")
@click.option(
    "--csv",
    "folder",
    required=True,
    metavar="DIR",
    help="Folder for <results stem>-series.csv (and a replay's <stem>-events.csv); created "
    "when missing.",
)
@force_option
def export_command(results: str, folder: str, force: bool) -> None:
    """Export the time series of RESULTS (a simulation or replay file) as CSV: time, rotor
    health k and its deviation k_std, P and rho_hat (formats.series_csv)."""
    from quadcap.formats import series_csv
    from quadcap.formats.hdf5 import output_folder

    kind = series_csv.kind_of(results)
    with output_folder(folder, "--csv") as target:
        for path in series_csv.paths(results, target, kind):
            output_path(str(path), "", force, "--csv")
        written = series_csv.export(results, target)
    for path in written:
        click.echo(f"wrote {path}")


# ---------------------------------------------------------------- rho_T: fits and convergence


@main.command("fit-rho")
@config_argument
@click.option(
    "--samples",
    type=click.IntRange(10),
    default=DEFAULT_SAMPLES,
    help="Random damage cases (paper: 300).",
)
@seed_option
@click.option(
    "--measure",
    type=click.Choice(MEASURES),
    default="recovery",
    help="rho_T of the recovery region (docs/method.md 4.3) or ACAI (4.2).",
)
@click.option(
    "--horizon",
    type=float,
    default=None,
    help=f"T in s [default: CONFIG's assessment.T, else {DEFAULT_HORIZON:g}].",
)
@click.option(
    "--steps",
    type=int,
    default=None,
    help=f"N, zero-order-hold steps [default: CONFIG's assessment.N, else {DEFAULT_STEPS}].",
)
@click.option(
    "--k-range",
    type=(float, float),
    default=DEFAULT_K_RANGE,
    help="Sampling box of each rotor's health k_i.",
)
@click.option("--no-clip", is_flag=True, help="Fit the raw (negative) margins, not max(rho, 0).")
@click.option("--folds", type=int, default=DEFAULT_FOLDS, help="Cross-validation folds.")
@click.option(
    "--grid-levels",
    type=int,
    default=None,
    help="Levels per rotor of the multilinear surrogate's grid [default: 9, fewer for m > 4].",
)
@click.option(
    "--allow-large",
    is_flag=True,
    help="Run even when the estimate (the facet table's, or the samples' margins and fits) "
    "exceeds half the memory or 5 min.",
)
@click.option(
    "--scheduler",
    metavar="ADDRESS",
    default=None,
    help="Evaluate the margins on a Dask cluster (needs quadcap[dask]); same numbers.",
)
@click.option("-o", "--output", default=None, help="HDF5 results file (quadcap.formats.fit).")
@click.option("--plot", "plot_path", default=None, help="PNG of rho against tau.")
@force_option
@quiet_option
@json_option
def fit_rho(
    config: str | None,
    samples: int,
    seed: int | None,
    measure: str,
    horizon: float | None,
    steps: int | None,
    k_range: tuple[float, float],
    no_clip: bool,
    folds: int,
    grid_levels: int | None,
    allow_large: bool,
    scheduler: str | None,
    output: str | None,
    plot_path: str | None,
    force: bool,
    quiet: bool,
    as_json: bool,
) -> None:
    """Fit rho_hat(tau), tau = prod k_i, to exact margins of random damage cases
    (docs/method.md §6.1).

    Prints the paper's table 2 (quadratic, double exponential, second-order Fourier: SSE and
    R^2 on all samples, and on held-out samples by cross-validation) and a multilinear
    surrogate on k built from exact margins on a grid. CONFIG needs only an airframe.
    """
    cfg = read_config(config)
    # A scenario's table (its T and N) unless given: the octocopter scenario uses N = 4.
    horizon = cfg.assessment.horizon if horizon is None else horizon
    steps = cfg.assessment.steps if steps is None else steps
    from quadcap import fitting
    from quadcap.formats.hdf5 import together

    fitting.check_options(cfg.airframe, samples, horizon, steps, k_range, folds, grid_levels)
    out = output_path(output, "", force) if output else None
    png = output_path(plot_path, "", force, "--plot") if plot_path else None
    if png is not None:
        from quadcap.plotting import check_image_suffix

        check_image_suffix(png, "--plot")

    if seed is None:
        seed = draw_seed()
    margins = None
    if scheduler is not None:  # connect (or fail) before any work
        from quadcap import cluster

        client = cluster.connect(scheduler)
        click.get_current_context().call_on_close(client.close)
        margins = cluster.ClusterMargins(client, cfg.airframe, measure, horizon, steps)
    with build_notices(quiet), progress("exact margins", samples, quiet or as_json) as update:
        fr = fitting.fit_airframe(
            cfg.airframe,
            samples=samples,
            seed=seed,
            measure=measure,
            horizon=horizon,
            steps=steps,
            k_range=k_range,
            clip=not no_clip,
            folds=folds,
            grid_levels=grid_levels,
            allow_large=allow_large,
            margins=margins,
            progress=update,
        )
    with together():  # the fit file and its figure appear together
        if out is not None:
            fitting.write_fit_results(str(out), fr.result, fr.settings, cfg.text, seed)
        if png is not None:
            from quadcap.plotting import plot_fit

            plot_fit(
                fr.result,
                str(png),
                f"{cfg.airframe.name}: {fr.what}",
                fr.what,
                units=fr.settings["units"],
            )
    if as_json:
        fits = {name: fit.as_dict() for name, fit in fr.result.fits.items()}
        click.echo(
            json.dumps({"samples": samples, "seed": seed, "fits": fits, "settings": fr.settings})
        )
        return
    click.echo(fitting.format_table(fr, cfg.airframe))
    for path in (out, png):
        if path is not None:
            click.echo(f"wrote {path}")


@main.command("rho-convergence")
@config_argument
@click.option(
    "--horizon",
    "horizons",
    type=float,
    multiple=True,
    default=(0.4, 0.8, 1.6),
    help="T in s (repeat for several).",
)
@click.option("--max-steps", type=int, default=10, help="N_max: rho_T for N = 1 .. N_max.")
@click.option(
    "--allow-large",
    is_flag=True,
    help="Run even when the estimate exceeds half the memory or 5 min.",
)
@quiet_option
@json_option
def rho_convergence(
    config: str | None,
    horizons: tuple[float, ...],
    max_steps: int,
    allow_large: bool,
    quiet: bool,
    as_json: bool,
) -> None:
    """rho_T of CONFIG's healthy airframe for N = 1 .. N_max zero-order-hold steps
    (docs/method.md §4.3).

    Piecewise-constant inputs are a subset of all inputs, so rho_T(N) is conservative; it grows
    along refinements N -> 2N and converges as N grows. The change column is relative to the
    largest N computed.
    """
    from quadcap import recovery

    af = read_config(config).airframe
    with progress("rho_T", len(horizons) * max(max_steps, 0), quiet or as_json) as update:
        rows = recovery.convergence(
            af, horizons, max_steps, allow_large=allow_large, progress=update
        )
    if as_json:
        click.echo(json.dumps({"airframe": af.name, "rows": rows}))
        return
    click.echo(f"{af.name}: rho_T of the healthy airframe against the number of steps N")
    click.echo(f"{'T [s]':>6} {'N':>3} {'subsets':>12} {'rho_T':>10} {'vs N_max':>9} {'time':>9}")
    for r in rows:
        click.echo(
            f"{r['T']:>6g} {r['N']:>3} {r['subsets']:>12,} {r['rho']:>10.5f} "
            f"{r['relative_to_max_N']:>+9.2%} {r['seconds'] * 1e3:>7.1f}ms"
        )


# ---------------------------------------------------------------- controller coefficient epsilon


@main.command()
@config_argument
@click.option(
    "--trials",
    type=click.IntRange(min=1),
    default=TrialSettings.trials,
    help="Monte-Carlo trials S.",
)
@seed_option
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="Local threads [default: every core].",
)
@click.option(
    "--scheduler",
    metavar="ADDRESS",
    default=None,
    help="Run the trial chunks on a Dask cluster (e.g. tcp://host:8786; needs quadcap[dask]).",
)
@click.option(
    "--controller",
    type=click.Choice(["pd", "lqr"]),
    default=None,
    help="Controller to assess [default: the config's controller.type].",
)
@click.option(
    "--rho",
    type=float,
    default=None,
    help="Radius of the initial-error ball [default: assessment.epsilon_trials.rho, "
    "else rho_T of the healthy airframe].",
)
@click.option(
    "--tolerance",
    type=float,
    default=None,
    help="Success radius as a fraction of rho, in (0, 1) [default: "
    "assessment.epsilon_trials.tolerance, else 0.1].",
)
@click.option("--chunk", type=click.IntRange(min=1), default=None, help="Trials per task.")
@click.option(
    "--allow-large",
    is_flag=True,
    help="Run even when the trials' estimate (timed on the first 512) exceeds 5 min.",
)
@click.option(
    "-o",
    "--output",
    default=None,
    help="HDF5 results file [default: <config name>-epsilon-<controller>.h5 in the "
    "working directory].",
)
@force_option
@quiet_option
@json_option
def epsilon(
    config: str | None,
    trials: int,
    seed: int | None,
    workers: int | None,
    scheduler: str | None,
    controller: str | None,
    rho: float | None,
    tolerance: float | None,
    chunk: int | None,
    allow_large: bool,
    output: str | None,
    force: bool,
    quiet: bool,
    as_json: bool,
) -> None:
    """Controller coefficient epsilon of CONFIG's controller (docs/method.md §6.2,
    paper eq. 28).

    Draws initial errors with norm uniform in [0, rho] (raw state units) and a uniform
    direction, runs the noise-free nonlinear closed loop of the healthy airframe for the horizon
    (default 0.8 s), and counts a success when the error is back within tolerance * rho of the
    origin. Prints epsilon = successes / trials with a 95% Wilson interval and writes the
    per-trial HDF5 file. Same seed, same numbers, for any --workers, --chunk or --scheduler.
    """
    from quadcap import epsilon as eps

    cfg = read_config(config)
    eps.check_options(  # input before output
        trials, workers=workers, scheduler=scheduler, chunk=chunk, rho=rho, tolerance=tolerance
    )
    name = controller or cfg.controller.type
    out = output_path(output, f"{cfg.name}-epsilon-{name}.h5", force)

    if seed is None:
        seed = draw_seed()
    with build_notices(quiet), progress("trials", trials, quiet or as_json) as update:
        run = eps.measure_epsilon(
            cfg,
            trials,
            seed,
            controller=controller,
            workers=workers,
            scheduler=scheduler,
            chunk=chunk,
            rho=rho,
            tolerance=tolerance,
            allow_large=allow_large,
            progress=update,
        )
    eps.write_epsilon(run, out, cfg.text)
    if as_json:
        click.echo(json.dumps({**run.summary, "output": str(out)}))
        return
    click.echo(eps.format_summary(run.summary))
    click.echo(f"wrote {out}")
