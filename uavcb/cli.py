"""Command-line interface: ``uavcb <command> ...``.

Commands::

    uavcb train --algo hatrpo-ucb [--preset quick|paper] [--resume] [--force] [key=value ...]
    uavcb evaluate RUN_DIR [--mission paper-two-bs]      # two-BS mission, task set, latency
    uavcb list                                           # algorithms, presets, missions
    uavcb figure rate-distance [--out results/] [--bandwidth-hz 10e6]   # paper Fig. 3
    uavcb figure energy-speed  [--out results/]                         # paper Fig. 2

Each figure is saved as ``<out>/<stem>.png`` with its data in ``<out>/<stem>.csv``; a short table
of the same data goes to stdout (the command's product), messages go to stderr through
``logging``. Bad input exits with status 2 and one line ``uavcb: error: <message>`` on stderr.

Each process runs torch on one intra-op thread unless ``UAVCB_NUM_THREADS`` says otherwise
(DESIGN.md: small networks gain nothing from a second thread and lose much under contention).
New commands register themselves in :func:`build_parser` with a ``handler``.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

import torch

from uavcb import __version__
from uavcb.algos.registry import ALGORITHMS
from uavcb.env.missions import MISSIONS, PAPER_MISSION
from uavcb.experiments.physics_figures import (
    DEFAULT_DISTANCES_M,
    DEFAULT_SPEEDS_MPS,
    TABLE_DISTANCES_M,
    TABLE_SPEEDS_MPS,
    power_vs_speed,
    rate_vs_distance,
)
from uavcb.plots import plot_power_speed, plot_rate_distance
from uavcb.scenario import ChannelParams, Scenario

__all__ = ["NUM_THREADS_ENV", "build_parser", "format_table", "main"]

NUM_THREADS_ENV = "UAVCB_NUM_THREADS"
"""Environment variable overriding the number of torch intra-op threads (default 1)."""

EXIT_USAGE = 2
"""Exit status for bad input (as argparse)."""
EXIT_IO = 1
"""Exit status when an output cannot be written."""

logger = logging.getLogger("uavcb")


class UsageError(Exception):
    """Bad command-line input; reported as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise :class:`UsageError` instead of printing usage."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


@dataclass(frozen=True)
class Column:
    """One column of a printed table: header, row key, scale applied, format spec."""

    header: str
    key: str
    scale: float = 1.0
    spec: str = ".4g"


def format_table(rows: Sequence[Mapping[str, object]], columns: Sequence[Column]) -> str:
    """Rows as a right-aligned plain-text table with a header line and a rule."""
    cells = [
        [
            format(value * column.scale, column.spec)
            if isinstance(value := row[column.key], float | int)
            else str(value)
            for column in columns
        ]
        for row in rows
    ]
    headers = [column.header for column in columns]
    widths = [max(len(text) for text in col) for col in zip(headers, *cells, strict=True)]
    lines = [
        "  ".join(text.rjust(width) for text, width in zip(line, widths, strict=True))
        for line in (headers, *cells)
    ]
    lines.insert(1, "  ".join("-" * width for width in widths))
    return "\n".join(lines)


# ----------------------------------------------------------------------------- figure commands

_RATE_COLUMNS = (
    Column("distance (km)", "distance_m", 1e-3, ".1f"),
    Column("elevation (deg)", "elevation_deg", 1.0, ".3f"),
    Column("P_LoS", "los_probability", 1.0, ".4f"),
    Column("gain CB", "gain_cb", 1.0, ".3f"),
    Column("rate CB (bit/s)", "rate_bps_cb", 1.0, ".4e"),
    Column("rate single (bit/s)", "rate_bps_single", 1.0, ".4e"),
)

_POWER_COLUMNS = (
    Column("speed (m/s)", "speed_mps", 1.0, ".2f"),
    Column("", "mark"),
    Column("horizontal (W)", "power_w_horizontal", 1.0, ".2f"),
    Column("climb heur. (W)", "power_w_climb_heuristic", 1.0, ".2f"),
    Column("descent heur. (W)", "power_w_descent_heuristic", 1.0, ".2f"),
    Column("climb mom. (W)", "power_w_climb_momentum", 1.0, ".2f"),
    Column("descent mom. (W)", "power_w_descent_momentum", 1.0, ".2f"),
)


def _rate_distance(args: argparse.Namespace) -> None:
    """``uavcb figure rate-distance``: paper Fig. 3."""
    scenario = Scenario(channel=ChannelParams(bandwidth_hz=args.bandwidth_hz))
    data = rate_vs_distance(scenario, DEFAULT_DISTANCES_M)
    channel = scenario.channel
    title = (
        f"N = {data.num_uavs} UAVs at {data.altitude_m:g} m, B = {data.bandwidth_hz / 1e6:g} MHz, "
        f"$f_c$ = {channel.carrier_frequency / 1e9:g} GHz, C = {channel.los_C:g}, "
        f"D = {channel.los_D:g}"
    )
    paths = plot_rate_distance(
        data.rows,
        args.out / "rate_distance.png",
        num_uavs=data.num_uavs,
        total_power_w=data.total_power_w,
        single_power_w=data.single_power_w,
        references=[(ref.label, ref.rate_bps, ref.distance_m) for ref in data.references],
        title=title,
    )
    logger.info("wrote %s and %s", *paths)
    table = rate_vs_distance(scenario, TABLE_DISTANCES_M)
    print(
        f"Rate vs BS distance: N = {data.num_uavs}, P_t = {data.total_power_w:g} W, "
        f"altitude {data.altitude_m:g} m, B = {data.bandwidth_hz / 1e6:g} MHz"
    )
    print(format_table(table.rows, _RATE_COLUMNS))
    for ref in data.references:
        print(
            f"paper Table III LAA {ref.label}: {ref.rate_bps:.4g} bit/s "
            f"at {ref.distance_m / 1e3:.3f} km"
        )


def _energy_speed(args: argparse.Namespace) -> None:
    """``uavcb figure energy-speed``: paper Fig. 2."""
    scenario = Scenario()
    data = power_vs_speed(scenario, DEFAULT_SPEEDS_MPS)
    paths = plot_power_speed(
        data.rows,
        args.out / "energy_speed.png",
        v_me_mps=data.v_me_mps,
        v_mr_mps=data.v_mr_mps,
        title=f"Rotary-wing UAV, m = {data.mass_kg:g} kg (Zeng 2019 rotor)",
    )
    logger.info("wrote %s and %s", *paths)
    table = power_vs_speed(scenario, TABLE_SPEEDS_MPS)
    print(
        f"Propulsion power vs speed: V_me = {data.v_me_mps:.4f} m/s, V_mr = {data.v_mr_mps:.4f} m/s"
    )
    print(format_table(table.rows, _POWER_COLUMNS))


@dataclass(frozen=True)
class _Figure:
    help: str
    handler: Callable[[argparse.Namespace], None]
    add_options: Callable[[argparse.ArgumentParser], None] = lambda parser: None


def _rate_distance_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--bandwidth-hz",
        type=float,
        default=ChannelParams().bandwidth_hz,
        metavar="HZ",
        help="transmission bandwidth B [Hz] (default %(default)g; the paper gives none)",
    )


FIGURES: dict[str, _Figure] = {
    "rate-distance": _Figure(
        help="rate of a 16-UAV CB array and of one UAV vs BS distance (paper Fig. 3)",
        handler=_rate_distance,
        add_options=_rate_distance_options,
    ),
    "energy-speed": _Figure(
        help="horizontal / climb / descent propulsion power vs speed (paper Fig. 2)",
        handler=_energy_speed,
    ),
}
"""Figures of ``uavcb figure NAME``."""


def _add_figure_command(commands: argparse._SubParsersAction) -> None:
    figure = commands.add_parser(
        "figure",
        help="draw a figure of the paper (PNG + CSV) and print a short table",
        description="Draw a figure of the paper: saves OUT/<name>.png and OUT/<name>.csv.",
    )
    names = figure.add_subparsers(dest="figure", metavar="FIGURE", required=True)
    for name, spec in FIGURES.items():
        sub = names.add_parser(name, help=spec.help, description=spec.help)
        sub.add_argument(
            "--out",
            type=Path,
            default=Path("results"),
            metavar="DIR",
            help="output folder (default %(default)s)",
        )
        spec.add_options(sub)
        sub.set_defaults(handler=spec.handler)


# ----------------------------------------------------------------------------- learning commands

_LEG_COLUMNS = (
    Column("method", "method"),
    Column("leg", "leg"),
    Column("rate (bit/s)", "rate_bps", 1.0, ".4e"),
    Column("energy (J)", "energy_j", 1.0, ".0f"),
    Column("gain", "gain", 1.0, ".3f"),
    Column("violations", "violated_pairs", 1.0, ".0f"),
)


def _train(args: argparse.Namespace) -> None:
    """``uavcb train``: train a learner into ``runs/<name>/`` and print its evaluation."""
    from uavcb.evaluate import evaluate_run
    from uavcb.train import build_config, train

    config = build_config(args.algo, args.preset, args.overrides)
    if args.force and config.run_dir.exists():
        logger.info("overwriting %s (--force)", config.run_dir)
    run_dir = train(config, resume=args.resume, force=args.force, progress=not args.no_progress)
    logger.info("run saved in %s", run_dir)
    _print_evaluation(evaluate_run(run_dir))


def _evaluate(args: argparse.Namespace) -> None:
    """``uavcb evaluate RUN_DIR``."""
    from uavcb.evaluate import evaluate_run

    _print_evaluation(evaluate_run(args.run_dir, args.mission))


def _print_evaluation(report: dict) -> None:
    rows = [{"method": report["algo"], **leg} for leg in report["legs"]]
    rows += [{"method": "LAA", **leg} for leg in report["reference_laa"]]
    print(f"Mission {report['mission']} (deterministic actions):")
    print(format_table(rows, _LEG_COLUMNS))
    task_set = report["task_set"]
    print(
        "Task set: "
        + ", ".join(f"{key.split('/')[-1]} {value:.4g}" for key, value in task_set.items())
    )
    print(
        f"Decision latency: {report['latency_ms_single_task']:.3f} ms for one task, "
        f"{report['latency_ms_per_task_batched'] * 1e3:.2f} us per task in a batch"
    )


def _list(args: argparse.Namespace) -> None:
    """``uavcb list``: what can be trained and evaluated."""
    from uavcb.train import RUN_PRESETS

    print("algorithms:")
    for name, spec in ALGORITHMS.items():
        print(f"  {name:12s} {spec.description}")
    print("presets:")
    for name, values in RUN_PRESETS.items():
        print(f"  {name:12s} " + ", ".join(f"{key}={value}" for key, value in values.items()))
    print("missions:")
    for name, mission in MISSIONS.items():
        print(f"  {name:12s} {len(mission.bs_positions_m)} BSs, start seed {mission.start_seed}")


def _add_learning_commands(commands: argparse._SubParsersAction) -> None:
    train = commands.add_parser(
        "train",
        help="train a learner (runs/<name>/)",
        description="Train a learner; key=value overrides any config "
        "field, e.g. seed=3 scenario.num_uavs=8 learner.max_kl=0.01.",
    )
    train.add_argument(
        "--algo",
        required=True,
        choices=sorted(ALGORITHMS),
        metavar="ALGO",
        help="algorithm: " + ", ".join(sorted(ALGORITHMS)),
    )
    train.add_argument(
        "--preset",
        choices=("quick", "paper"),
        default=None,
        help="budget preset (default: the config's own, the paper's scale)",
    )
    train.add_argument("--resume", action="store_true", help="continue an existing run")
    train.add_argument("--force", action="store_true", help="overwrite an existing run")
    train.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    train.add_argument("overrides", nargs="*", metavar="key=value")
    train.set_defaults(handler=_train)

    evaluate = commands.add_parser("evaluate", help="evaluate a run (mission, task set)")
    evaluate.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    evaluate.add_argument("--mission", choices=sorted(MISSIONS), default=PAPER_MISSION.name)
    evaluate.set_defaults(handler=_evaluate)

    listing = commands.add_parser("list", help="list algorithms, presets and missions")
    listing.set_defaults(handler=_list)


def build_parser() -> argparse.ArgumentParser:
    """The ``uavcb`` argument parser (errors raise :class:`UsageError`)."""
    parser = _Parser(
        prog="uavcb",
        description="UAV-enabled collaborative beamforming: train and evaluate the "
        "multi-agent learners, draw the paper's figures.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument(
        "--log-level",
        choices=("debug", "info", "warning", "error"),
        default="info",
        help="level of messages on stderr (default %(default)s)",
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_learning_commands(commands)
    _add_figure_command(commands)
    return parser


# ----------------------------------------------------------------------------- entry point


def _set_num_threads() -> None:
    raw = os.environ.get(NUM_THREADS_ENV, "1")
    try:
        threads = int(raw)
    except ValueError:
        threads = 0
    if threads < 1:
        raise UsageError(f"{NUM_THREADS_ENV} must be an integer >= 1, got {raw!r}")
    torch.set_num_threads(threads)


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split())


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``uavcb`` with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    stderr_handler = logging.StreamHandler(sys.stderr)
    stderr_handler.setFormatter(logging.Formatter("uavcb: %(message)s"))
    logger.addHandler(stderr_handler)
    try:
        _set_num_threads()
        args = build_parser().parse_args(argv)
        logger.setLevel(args.log_level.upper())
        args.handler(args)
    except (UsageError, ValueError, FileExistsError, FileNotFoundError) as error:
        print(f"uavcb: error: {_one_line(error)}", file=sys.stderr)
        return EXIT_USAGE
    except SystemExit as exit_request:  # --help and --version
        return int(exit_request.code or 0)
    except OSError as error:
        print(f"uavcb: error: {_one_line(error)}", file=sys.stderr)
        return EXIT_IO
    finally:
        logger.removeHandler(stderr_handler)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
