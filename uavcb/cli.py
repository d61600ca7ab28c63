"""Command-line interface: ``uavcb <command> ...``.

Commands::

    uavcb train --algo hatrpo-ucb [--preset quick|paper] [--resume] [--force] [key=value ...]
    uavcb evaluate RUN_DIR [--mission paper-two-bs]      # two-BS mission, task set, latency
    uavcb list                                           # algorithms, presets, missions
    uavcb figure rate-distance [--out results/] [--bandwidth-hz 10e6]   # paper Fig. 3
    uavcb figure energy-speed  [--out results/]                         # paper Fig. 2
    uavcb reproduce phase-error [--run RUN_DIR] [--preset tiny|quick|paper]  # paper Fig. 10
    uavcb reproduce sync-energy [--formation laa|raa|RUN_DIR] [--preset ...] # paper Fig. 11
    uavcb reproduce optimality-gap [--run LABEL=RUN_DIR ...] [--preset ...]  # vs per-task optimum
    uavcb reproduce generalisation [--preset tiny|quick|paper] [--workers 1]  # 0.5-20 km
    uavcb reproduce scaling [--preset tiny|quick|paper] [--workers 1]  # cost vs N, Sec. 4.2.4
    uavcb plot pattern RUN_DIR|laa|raa [--leg 1|2] [--out results/patterns] # beam pattern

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
from functools import partial
from pathlib import Path
from typing import NoReturn

import torch

from uavcb import __version__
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
from uavcb.registry import ALGORITHMS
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

    evaluate = commands.add_parser(
        "evaluate", help="evaluate a run or a fixed baseline (mission, task set, latency)"
    )
    evaluate.add_argument(
        "run_dir",
        metavar="RUN_DIR|laa|raa",
        help="a run directory, or the name of a fixed baseline",
    )
    evaluate.add_argument("--mission", choices=sorted(MISSIONS), default=PAPER_MISSION.name)
    evaluate.set_defaults(handler=_evaluate)

    listing = commands.add_parser("list", help="list algorithms, presets and missions")
    listing.set_defaults(handler=_list)


# ----------------------------------------------------------------------------- physical studies

_PHASE_ERROR_COLUMNS = (
    Column("method", "method"),
    Column("leg", "leg"),
    Column("perfect (bit/s)", "rate_bps_perfect", 1.0, ".4e"),
    Column("gamma min", "gamma_min", 1.0, ".3g"),
    Column("rate there (bit/s)", "rate_bps_at_gamma_min", 1.0, ".4e"),
    Column("of perfect", "fraction_at_gamma_min", 1.0, ".3f"),
    Column("gamma max", "gamma_max", 1.0, ".3g"),
    Column("of perfect", "fraction_at_gamma_max", 1.0, ".4f"),
    Column("gamma_90", "gamma_90", 1.0, ".3g"),
    Column("gamma_99", "gamma_99", 1.0, ".3g"),
)

_SYNC_COLUMNS = (
    Column("leg", "leg"),
    Column("BS dist. (km)", "bs_distance_m", 1e-3, ".3f"),
    Column("beacon range (m)", "beacon_range_m", 1.0, ".2f"),
    Column("UAVs closed (J/gen)", "closed_uav_j_per_gen", 1.0, ".3e"),
    Column("BS closed (J/gen)", "closed_bs_j_per_gen", 1.0, ".3e"),
    Column("open (J/round)", "open_j_per_gen", 1.0, ".3e"),
    Column("UAVs closed @100 (J)", "closed_uav_cum_j_paper", 1.0, ".3e"),
    Column("BS closed @100 (J)", "closed_bs_cum_j_paper", 1.0, ".3e"),
    Column("open @100 (J)", "open_cum_j_paper", 1.0, ".3e"),
    Column("UAVs closed @95% (J)", "closed_uav_cum_j_95", 1.0, ".3e"),
    Column("BS closed @95% (J)", "closed_bs_cum_j_95", 1.0, ".3e"),
)

_PATTERN_COLUMNS = (
    Column("cut", "axis"),
    Column("BS (deg)", "steer_deg", 1.0, ".3f"),
    Column("peak (deg)", "peak_deg", 1.0, ".3f"),
    Column("-3 dB width (deg)", "hpbw_deg", 1.0, ".4g"),
    Column("width as arc (deg)", "hpbw_arc_deg", 1.0, ".4g"),
    Column("PSL (dB)", "psl_db", 1.0, ".2f"),
    Column("PSL at (deg)", "psl_deg", 1.0, ".2f"),
)


def _mission_leg_count(mission_name: str) -> int:
    return len(MISSIONS[mission_name].bs_positions_m)


def _phase_error(args: argparse.Namespace) -> None:
    """``uavcb reproduce phase-error``: paper Fig. 10."""
    from uavcb.experiments.patterns import mission_formations
    from uavcb.experiments.phase_error import PHASE_ERROR_PRESETS, phase_error_study
    from uavcb.plots import plot_phase_error, save_table_csv

    mission = MISSIONS[args.mission]
    learned = [] if args.run is None else mission_formations(args.run, mission)
    scenario = learned[0].scenario if learned else None
    formations = [
        *mission_formations("laa", mission, scenario),
        *mission_formations("raa", mission, scenario),
        *learned,
    ]
    study = phase_error_study(formations, PHASE_ERROR_PRESETS[args.preset])
    num_uavs = int(formations[0].weights.numel())
    paths = plot_phase_error(
        study.rows,
        args.out / "phase_error.png",
        draws=study.draws,
        title=f"Two-BS mission under von Mises phase errors: N = {num_uavs} UAVs, "
        f"{study.draws} draws per $\\gamma$ (paper Fig. 10)",
    )
    summary = save_table_csv(study.summary, args.out / "phase_error_summary.csv")
    logger.info("wrote %s, %s and %s", *paths, summary)
    print(
        f"Mission rate under phase errors (N = {num_uavs}, {study.draws} draws per gamma; "
        "gamma_90/99: closed-form rate at 90 % / 99 % of perfect):"
    )
    print(format_table(study.summary, _PHASE_ERROR_COLUMNS))


def _sync_energy(args: argparse.Namespace) -> None:
    """``uavcb reproduce sync-energy``: paper Fig. 11."""
    from uavcb.experiments.patterns import mission_formations
    from uavcb.experiments.sync_energy import (
        CONVERGENCE_LEVELS,
        ENERGY_BUDGET_J,
        SYNC_ENERGY_PRESETS,
        sync_energy_study,
    )
    from uavcb.plots import plot_sync_energy, save_table_csv

    config = SYNC_ENERGY_PRESETS[args.preset]
    formations = mission_formations(args.formation, MISSIONS[args.mission])
    study = sync_energy_study(formations, config)
    first_law = config.perturbations[0]
    paths = plot_sync_energy(
        study.energy,
        study.convergence,
        args.out / "sync_energy.png",
        num_uavs=study.num_uavs,
        paper_generations=config.energy_generations,
        converged_generation=study.generations_to[first_law][0.95],
        budget_j=ENERGY_BUDGET_J,
        title=f"Synchronisation energy, {study.method} formation, N = {study.num_uavs}: "
        f"first-order radio (50 nJ/bit, 100 pJ/bit/m$^2$), feedback {config.feedback_bits} bit, "
        f"pilot {config.pilot_bits} bit, beacon {config.beacon_bits} bit (paper Fig. 11)",
    )
    summary = save_table_csv(study.summary, args.out / "sync_energy_summary.csv")
    logger.info("wrote %s, %s, %s and %s", *paths, summary)
    print(
        f"One-bit feedback, N = {study.num_uavs}, {config.runs} runs, step "
        f"{config.step_rad:g} rad: first generation where the mean power reaches"
    )
    for law, reached in study.generations_to.items():
        print(
            f"  {law:10s} "
            + ", ".join(
                f"{level:.0%} of coherent: {reached[level] if reached[level] >= 0 else 'not'}"
                for level in CONVERGENCE_LEVELS
            )
            + f" (of {config.generations} generations)"
        )
    print(f"Energy per generation and cumulative ({study.method} formation):")
    print(format_table(study.summary, _SYNC_COLUMNS))
    for entry in study.summary:
        energies = {
            "UAVs (closed loop)": float(entry["closed_uav_cum_j_paper"]),
            "BS feedback (closed loop)": float(entry["closed_bs_cum_j_paper"]),
            "open loop": float(entry["open_cum_j_paper"]),
        }
        print(
            f"leg {entry['leg']}, {config.energy_generations} generations: "
            + ", ".join(
                f"{who} {joules:.3g} J ({'<' if joules < ENERGY_BUDGET_J else '>='} "
                f"{ENERGY_BUDGET_J:g} J)"
                for who, joules in energies.items()
            )
        )


_GENERALISATION_COLUMNS = (
    Column("method", "method"),
    Column("azimuths", "azimuths"),
    Column("distances", "distance_band"),
    Column("from (km)", "distance_low_m", 1e-3, ".3g"),
    Column("to (km)", "distance_high_m", 1e-3, ".3g"),
    Column("rate / LAA", "rate_vs_laa", 1.0, ".4f"),
    Column("95 % CI", "rate_vs_laa_ci_low", 1.0, ".4f"),
    Column("", "rate_vs_laa_ci_high", 1.0, ".4f"),
    Column("energy (J)", "energy_j", 1.0, ".0f"),
    Column("energy / LAA", "energy_vs_laa", 1.0, ".4f"),
    Column("gain", "gain", 1.0, ".3f"),
    Column("reward", "reward", 1.0, ".2f"),
    Column("violations", "violated_pairs", 1.0, ".2f"),
)


def _generalisation(args: argparse.Namespace) -> None:
    """``uavcb reproduce generalisation``: BS distances 0.5-20 km, seen and held-out azimuths."""
    import dataclasses
    import math

    from uavcb.experiments.generalisation import (
        GENERALISATION_PRESETS,
        generalisation_study,
        headline_rows,
    )
    from uavcb.experiments.reproduce import execution_from_args

    config = GENERALISATION_PRESETS[args.preset]
    if args.seeds is not None:
        config = dataclasses.replace(config, seeds=args.seeds)
    study = generalisation_study(
        config, args.runs_dir, args.out, execution_from_args(args), progress=not args.no_progress
    )
    low, high = (d / 1e3 for d in config.train_distance_range_m)
    seen, held_out = (
        " to ".join(f"{math.degrees(a):.0f}" for a in interval) + " deg"
        for interval in (config.train_azimuth_range_rad, config.heldout_azimuth_range_rad)
    )
    print(
        f"Trained on BS {low:g}-{high:g} km at azimuths {seen} (held out: {held_out}); "
        "deterministic actions; per distance band the mean over seeds and tasks "
        "(rate / LAA's rate on the same task with its 95 % bootstrap CI):"
    )
    print(format_table(headline_rows(study.summary), _GENERALISATION_COLUMNS))
    print(f"results in {args.out}")


def _pattern(args: argparse.Namespace) -> None:
    """``uavcb plot pattern``: the beam pattern of a formation steered to a mission BS."""
    import dataclasses
    import math

    from uavcb.experiments.patterns import formation_pattern, mission_formations
    from uavcb.plots import plot_beam_pattern

    legs = _mission_leg_count(args.mission)
    if not 1 <= args.leg <= legs:
        raise UsageError(f"leg must be one of {list(range(1, legs + 1))}, got {args.leg}")
    formation = mission_formations(args.target, MISSIONS[args.mission])[args.leg - 1]
    pattern = formation_pattern(formation, resolution=args.resolution)
    name = formation.method.lower()
    cuts = {"theta": pattern.theta_cut, "phi": pattern.phi_cut}
    paths = plot_beam_pattern(
        {axis: dataclasses.asdict(cut) for axis, cut in cuts.items()},
        dataclasses.asdict(pattern.uv_map),
        dataclasses.asdict(pattern.local_map),
        args.out / f"pattern_{name}_leg{args.leg}.png",
        title=f"{formation.method} formation on leg {args.leg}, steered to BS {args.leg}: "
        f"N = {formation.weights.numel()}, aperture {pattern.aperture_m:.2f} m = "
        f"{pattern.aperture_m / pattern.wavelength_m:.1f} $\\lambda$, gain {pattern.gain:.3f}",
    )
    logger.info("wrote %s and %s", *paths)
    rows = [
        {
            "axis": axis,
            "steer_deg": math.degrees(cut.steer_rad),
            "peak_deg": math.degrees(cut.peak_rad),
            "hpbw_deg": math.degrees(cut.hpbw_rad),
            "hpbw_arc_deg": math.degrees(cut.hpbw_arc_rad),
            "psl_db": cut.psl_db,
            "psl_deg": math.degrees(cut.psl_rad),
        }
        for axis, cut in cuts.items()
    ]
    print(
        f"Beam pattern of {formation.method}, leg {args.leg}: gain {pattern.gain:.4f} "
        f"(peak of the cuts: {pattern.theta_cut.peak_gain:.4f}), BS at theta "
        f"{math.degrees(pattern.theta_bs_rad):.3f} deg, "
        f"phi {math.degrees(pattern.phi_bs_rad):.3f} deg"
    )
    print(format_table(rows, _PATTERN_COLUMNS))


def _add_study_options(parser: argparse.ArgumentParser, default_out: str) -> None:
    parser.add_argument(
        "--preset",
        choices=("tiny", "quick", "paper"),
        default="quick",
        help="budget (default %(default)s; tiny is for tests)",
    )
    parser.add_argument("--mission", choices=sorted(MISSIONS), default=PAPER_MISSION.name)
    parser.add_argument(
        "--out",
        type=Path,
        default=Path(default_out),
        metavar="DIR",
        help="output folder (default %(default)s)",
    )


def _add_reproduce_command(commands: argparse._SubParsersAction) -> argparse._SubParsersAction:
    """The ``uavcb reproduce STUDY`` group; returns its subcommands, where studies register."""
    reproduce = commands.add_parser(
        "reproduce",
        help="reproduce a study of the paper (PNG + CSV) and print a short table",
        description="Reproduce a study of the paper: saves PNG and CSV files under OUT.",
    )
    return reproduce.add_subparsers(dest="study", metavar="STUDY", required=True)


def _add_learning_studies(studies: argparse._SubParsersAction) -> None:
    """``uavcb reproduce convergence|energy|table3|ablation|hyperparameters|all``: sweeps."""
    from uavcb.experiments.reproduce import ALL, ALL_DESCRIPTION, EXPERIMENTS, add_arguments

    for name in (*EXPERIMENTS, ALL):
        description = ALL_DESCRIPTION if name == ALL else EXPERIMENTS[name].description
        sub = studies.add_parser(name, help=description, description=description)
        add_arguments(sub, positional=False)
        sub.set_defaults(handler=partial(_learning_study, name=name))


def _learning_study(args: argparse.Namespace, name: str) -> None:
    from uavcb.experiments.reproduce import run_from_args

    print(f"results in {run_from_args(args, name)}")


def _add_physical_studies(studies: argparse._SubParsersAction) -> None:
    """``uavcb reproduce phase-error`` and ``uavcb reproduce sync-energy``."""
    phase_error = studies.add_parser(
        "phase-error",
        help="mission rate under von Mises phase errors vs gamma (paper Fig. 10)",
        description="Mission rate of LAA, RAA (and a trained run) under von Mises phase "
        "errors: Monte Carlo with 95 %% intervals and the closed form (paper Fig. 10).",
    )
    phase_error.add_argument(
        "--run", type=Path, default=None, metavar="RUN_DIR", help="also a trained run's policy"
    )
    _add_study_options(phase_error, "results/phase_error")
    phase_error.set_defaults(handler=_phase_error)
    sync = studies.add_parser(
        "sync-energy",
        help="energy and convergence of closed/open-loop synchronisation (paper Fig. 11)",
        description="One-bit feedback convergence and the energy of closed-loop (one-bit "
        "feedback) and open-loop (master-slave) synchronisation (paper Fig. 11).",
    )
    sync.add_argument(
        "--formation",
        default="laa",
        metavar="laa|raa|RUN_DIR",
        help="formation whose distances set the energies (default %(default)s)",
    )
    _add_study_options(sync, "results/sync_energy")
    sync.set_defaults(handler=_sync_energy)


def _add_generalisation_study(studies: argparse._SubParsersAction) -> None:
    """``uavcb reproduce generalisation``: the learning studies' options, its own presets and
    --out."""
    from uavcb.experiments.generalisation import GENERALISATION_PRESETS
    from uavcb.experiments.reproduce import add_arguments

    parser = studies.add_parser(
        "generalisation",
        help="rate and energy vs BS distance 0.5-20 km, seen and held-out azimuths",
        description="Train HATRPO-UCB and MAPPO on BS distances 1-10 km with a sector of "
        "azimuths held out; evaluate them, LAA and RAA on BSs 0.5-20 km away at seen and "
        "held-out azimuths (rate, rate relative to LAA, energy, reward, gain, violations).",
        conflict_handler="resolve",  # --preset and --out below replace the learning studies'
    )
    add_arguments(parser, positional=False)
    parser.add_argument(
        "--preset",
        choices=tuple(GENERALISATION_PRESETS),
        default="quick",
        help="; ".join(f"{name}: {c.description}" for name, c in GENERALISATION_PRESETS.items())
        + " (default %(default)s)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results/generalisation"),
        metavar="DIR",
        help="output folder (default %(default)s)",
    )
    parser.set_defaults(handler=_generalisation)


_SCALING_COLUMNS = (
    Column("method", "method"),
    Column("N", "num_uavs"),
    Column("reward", "reward", 1.0, ".2f"),
    Column("rate (bit/s)", "rate_bps", 1.0, ".3e"),
    Column("energy/UAV (J)", "energy_j_per_uav", 1.0, ".0f"),
    Column("gain", "gain", 1.0, ".2f"),
    Column("epoch (ms)", "epoch_s", 1e3, ".1f"),
    Column("peak RSS (MiB)", "peak_rss_mib", 1.0, ".0f"),
    Column("parameters", "parameters", 1.0, ".0f"),
    Column("latency/task (us)", "latency_ms_per_task_batched", 1e3, ".2f"),
)

_SLOPE_COLUMNS = (
    Column("quantity", "label"),
    Column("method", "method"),
    Column("k (y ~ N^k)", "slope", 1.0, ".2f"),
    Column("95 % CI", "ci_low", 1.0, ".2f"),
    Column("", "ci_high", 1.0, ".2f"),
    Column("paper, fixed widths", "exponent_paper_fixed_widths", 1.0, ".0f"),
    Column("paper formula", "exponent_paper_formula", 1.0, ".2f"),
    Column("network MACs", "exponent_macs", 1.0, ".2f"),
)


def _scaling(args: argparse.Namespace) -> None:
    """``uavcb reproduce scaling``: outcome and cost vs swarm size (paper Sec. 4.2.4)."""
    from uavcb.experiments.scaling import run_from_args

    report = run_from_args(args)
    print(f"Scaling with the swarm size N (preset {args.preset}), means over seeds:")
    print(format_table(report.overview, _SCALING_COLUMNS))
    print(
        "Fitted exponents k over all N, beside the paper's complexity (Sec. 4.2.4) with fixed "
        "widths, its formula with the real input widths z_0(N), and the networks' MACs:"
    )
    print(format_table([r for r in report.slopes if r["range"] == "all"], _SLOPE_COLUMNS))
    print(f"results in {report.out_dir}")


def _add_scaling_study(studies: argparse._SubParsersAction) -> None:
    """``uavcb reproduce scaling``: the learning studies' options, its own presets and --out."""
    from uavcb.experiments.reproduce import add_arguments
    from uavcb.experiments.scaling import SCALING_PRESETS

    parser = studies.add_parser(
        "scaling",
        help="reward, rate, energy, time per epoch, memory and latency vs swarm size N "
        "(paper Sec. 4.2.4)",
        description="Train HATRPO-UCB and MAPPO for several swarm sizes N, evaluate them and "
        "LAA; time per epoch per timer, peak memory and decision latency vs N with fitted "
        "log-log slopes beside the paper's complexity analysis (Sec. 4.2.4).",
        conflict_handler="resolve",  # --preset and --out below replace the learning studies'
    )
    add_arguments(parser, positional=False)
    parser.add_argument(
        "--preset",
        choices=tuple(SCALING_PRESETS),
        default="quick",
        help="; ".join(f"{p.name}: {p.description}" for p in SCALING_PRESETS.values())
        + " (default %(default)s)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results/scaling"),
        metavar="DIR",
        help="output folder (default %(default)s)",
    )
    parser.set_defaults(handler=_scaling)


_OPTIMALITY_GAP_COLUMNS = (
    Column("method", "method"),
    Column("reward (% opt.)", "reward_pct_mean", 1.0, ".2f"),
    Column("95 % CI", "reward_pct_ci_low", 1.0, ".2f"),
    Column("", "reward_pct_ci_high", 1.0, ".2f"),
    Column("rate (% opt.)", "rate_pct_mean", 1.0, ".2f"),
    Column("energy (J)", "total_energy_j_mean", 1.0, ".0f"),
    Column("energy (% opt.)", "energy_pct_mean", 1.0, ".4g"),
    Column("reward", "reward_mean", 1.0, ".3f"),
    Column("violations", "violated_pairs_mean", 1.0, ".2f"),
    Column("latency (ms/task)", "latency_ms_per_task", 1.0, ".3g"),
)


def _run_spec(text: str) -> tuple[str, Path]:
    """``LABEL=RUN_DIR`` of ``--run``."""
    label, sep, path = text.partition("=")
    if not (sep and label.strip() and path.strip()):
        raise argparse.ArgumentTypeError(f"--run must look like LABEL=RUN_DIR, got {text!r}")
    return label.strip(), Path(path.strip())


def _optimality_gap(args: argparse.Namespace) -> None:
    """``uavcb reproduce optimality-gap``: learned policies against per-task optimisation."""
    from uavcb.experiments.optimality_gap import (
        OPTIMALITY_GAP_PRESETS,
        optimality_gap_study,
        write_outputs,
    )

    runs = dict(args.run)
    if len(runs) != len(args.run):
        raise UsageError(f"--run labels must be unique, got {[label for label, _ in args.run]}")
    config = OPTIMALITY_GAP_PRESETS[args.preset]
    study = optimality_gap_study(config, runs, progress=sys.stderr.isatty())
    paths = write_outputs(study, args.out, runs)
    logger.info("wrote %s", ", ".join(str(path) for path in paths))
    print(
        f"Optimality gap on {config.tasks} tasks (N = {config.num_uavs}): mean over tasks with "
        "95 % bootstrap CI, relative to the best of CMA-ES / DE per task "
        f"({config.cmaes.budget} / {config.de.budget} evaluations per task):"
    )
    print(format_table(study.summary, _OPTIMALITY_GAP_COLUMNS))
    print(f"results in {args.out}")


def _add_optimality_gap_study(studies: argparse._SubParsersAction) -> None:
    """``uavcb reproduce optimality-gap``."""
    parser = studies.add_parser(
        "optimality-gap",
        help="learned policies and LAA/RAA against per-task optimisers (CMA-ES, DE, NSGA-II)",
        description="Reward, rate and energy of LAA, RAA and trained runs as a percentage of a "
        "per-task optimiser (best of CMA-ES / DE per task) on seeded tasks, with 95 %% "
        "bootstrap intervals, decision latency, and NSGA-II rate-energy Pareto fronts.",
    )
    parser.add_argument(
        "--run",
        type=_run_spec,
        action="append",
        default=[],
        metavar="LABEL=RUN_DIR",
        help="a trained run to compare, under LABEL (repeatable)",
    )
    parser.add_argument(
        "--preset",
        choices=("tiny", "quick", "paper"),
        default="quick",
        help="tasks and budgets (default %(default)s; tiny is for tests)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results/optimality_gap"),
        metavar="DIR",
        help="output folder (default %(default)s)",
    )
    parser.set_defaults(handler=_optimality_gap)


def _add_plot_command(commands: argparse._SubParsersAction) -> None:
    """``uavcb plot pattern``."""
    plot = commands.add_parser("plot", help="plot a formation's properties (PNG + CSV)")
    kinds = plot.add_subparsers(dest="plot", metavar="PLOT", required=True)
    pattern = kinds.add_parser(
        "pattern",
        help="beam pattern |AF|^2 (dB) of a formation steered to a mission BS",
        description="Beam pattern of the formation a method flies on a mission leg: theta "
        "and phi cuts through the BS (-3 dB width, peak side-lobe level) and u-v maps.",
    )
    pattern.add_argument("target", metavar="RUN_DIR|laa|raa", help="a run directory or laa / raa")
    pattern.add_argument("--leg", type=int, default=1, help="mission leg (default %(default)s)")
    pattern.add_argument("--mission", choices=sorted(MISSIONS), default=PAPER_MISSION.name)
    pattern.add_argument(
        "--resolution", type=int, default=401, help="u-v grid points per axis (default %(default)s)"
    )
    pattern.add_argument(
        "--out",
        type=Path,
        default=Path("results/patterns"),
        metavar="DIR",
        help="output folder (default %(default)s)",
    )
    pattern.set_defaults(handler=_pattern)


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
    studies = _add_reproduce_command(commands)
    _add_learning_studies(studies)
    _add_physical_studies(studies)
    _add_optimality_gap_study(studies)
    _add_generalisation_study(studies)
    _add_scaling_study(studies)
    _add_plot_command(commands)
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
    except (OSError, RuntimeError) as error:  # unwritable output, failed sweep cells
        print(f"uavcb: error: {_one_line(error)}", file=sys.stderr)
        return EXIT_IO
    finally:
        logger.removeHandler(stderr_handler)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
