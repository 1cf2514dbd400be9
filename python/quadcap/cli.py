"""The `quadcap` command line. Commands read validated configs, call the core and print."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import click

from quadcap import controllability
from quadcap.config import load_config, packaged_config

DEFAULT_CONFIG = "paper.yaml"


class _Cli(click.Group):
    """Turns every usage or config error into one line on stderr with exit code 2."""

    def main(self, *args: Any, **kwargs: Any) -> Any:  # type: ignore[override]
        kwargs["standalone_mode"] = False
        try:
            result = super().main(*args, **kwargs)
        except click.exceptions.Exit as exc:
            sys.exit(exc.exit_code)
        except click.Abort:
            click.echo("quadcap: aborted", err=True)
            sys.exit(1)
        except click.ClickException as exc:
            click.echo(f"quadcap: error: {exc.format_message()}", err=True)
            sys.exit(2)
        except ValueError as exc:  # ConfigError and the core's argument checks
            click.echo(f"quadcap: error: {exc}", err=True)
            sys.exit(2)
        sys.exit(result if isinstance(result, int) else 0)


def config_argument(func: Any) -> Any:
    """An optional CONFIG argument that defaults to the packaged paper scenario."""
    return click.argument(
        "config", required=False, type=click.Path(dir_okay=False), metavar="[CONFIG]"
    )(func)


def resolve_config(config: str | None) -> str:
    return str(config) if config else str(packaged_config(DEFAULT_CONFIG))


@click.group(
    cls=_Cli, context_settings={"show_default": True, "help_option_names": ["-h", "--help"]}
)
@click.version_option(package_name="quadcap")
def main() -> None:
    """Flight-control capability of multicopters with damaged rotors."""


@main.command()
@config_argument
@click.option(
    "--failures",
    type=click.Choice(list(controllability.FAILURES)),
    default="single",
    help="Which rotor failures to tabulate after the healthy case.",
)
@click.option(
    "--give-up",
    type=click.Choice(["yaw", "height"]),
    multiple=True,
    help="Degraded model: drop the yaw (or thrust) channel before judging.",
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of a table.")
def acai(config: str | None, failures: str, give_up: tuple[str, ...], as_json: bool) -> None:
    """ACAI controllability report of CONFIG's airframe (default: the packaged paper quadrotor).

    One row per case: the healthy airframe, then each failure (efficiency 0). ACAI follows the
    published toolbox (negative values outside are -min|d_S|, not distances); the signed distance
    is the Euclidean one; "controllable" needs full Kalman rank and ACAI > 0.
    """
    cfg = load_config(resolve_config(config))
    cases = controllability.assess(cfg.airframe, failures, give_up)
    if as_json:
        click.echo(
            json.dumps({"airframe": cfg.airframe.name, "cases": [c.as_dict() for c in cases]})
        )
        return
    model = "full model" if not give_up else "giving up " + " and ".join(give_up)
    click.echo(f"{cfg.airframe.name}: {cfg.airframe.rotor_count} rotors, {model}")
    click.echo(f"{'failed':>10}  {'ACAI':>10}  {'signed dist':>11}  {'rank':>6}  controllable")
    for c in cases:
        failed = ",".join(map(str, c.failed)) or "none"
        click.echo(
            f"{failed:>10}  {c.acai:>10.4f}  {c.signed_distance:>11.4f}  "
            f"{c.rank:>3}/{c.states:<2}  {'yes' if c.controllable else 'no'}"
        )


@main.command()
@config_argument
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False),
    default=None,
    help="HDF5 results file (default: <config name>.h5 in the working directory).",
)
@click.option(
    "--seed",
    type=click.IntRange(0, 2**63 - 1),
    default=None,
    help="Noise seed (default: the config's sim.seed, else a fresh random one).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object.")
def simulate(config: str | None, output: str | None, seed: int | None, as_json: bool) -> None:
    """Run the real-time assessment scenario of CONFIG (default: the packaged paper scenario).

    Simulates the damaged vehicle at 1 kHz in C++ (truth, PD control, fault EKF, rotor health,
    rho_hat, capability P), writes the time series to an HDF5 file and prints the summary:
    fault onset, first P = 0, first altitude error > 1 m, the lead time between them, the
    k_hat RMS error and the crash time (if any).
    """
    from quadcap import scenario

    path = resolve_config(config)
    cfg = load_config(path)
    run = scenario.simulate(cfg, seed)
    out = Path(output) if output else Path.cwd() / (Path(path).stem + ".h5")
    scenario.write_results(run, out, cfg.text)
    if as_json:
        click.echo(json.dumps({**run.summary, "output": str(out)}))
        return
    click.echo(scenario.format_summary(run.summary))
    click.echo(f"wrote {out}")


@main.command()
@click.argument("results", type=click.Path(exists=True, dir_okay=False))
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False),
    default=None,
    help="Image file (default: RESULTS with the suffix .png).",
)
def plot(results: str, output: str | None) -> None:
    """Plot RESULTS (from `quadcap simulate`): the paper's figures 3 and 4 in one image."""
    from quadcap.plotting import plot_results

    out = Path(output) if output else Path(results).with_suffix(".png")
    click.echo(f"wrote {plot_results(results, out)}")
