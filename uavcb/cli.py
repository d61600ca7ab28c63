"""Command-line interface: ``uavcb <command> ...``.

Commands::

    uavcb train --algo hatrpo-ucb [--preset quick|paper] [--resume] [--force] [key=value ...]
    uavcb evaluate RUN_DIR|laa|raa ... [--mission paper-two-bs] [key=value ...]
    uavcb reference [RUN_DIR ...] [--preset tiny|quick] [--out DIR] [key=value ...]
    uavcb list                          # algorithms, presets, missions, task sets, protocols
    uavcb reproduce --list                                   # the studies and their presets
    uavcb reproduce STUDY|all [--preset tiny|quick|paper] [--out results] [key=value ...]

``reproduce`` is generated from the study registry (:data:`uavcb.studies.STUDIES`) and run by
:mod:`uavcb.experiments.runner`: a study writes its figures (PNG with their data as CSV) and
tables into ``<out>/<preset>/<study>/`` and prints its summary table on stdout; ``key=value``
overrides change any field of the study's config (e.g. ``uavcb reproduce phase-error
run=runs/quick-hatrpo-ucb``). Messages go to stderr
through ``logging``. Bad input exits with status 2 and one line ``uavcb: error: <message>``;
failed training runs or unwritable outputs (also a run directory another process is training)
exit with status 1.

Each process runs torch on one intra-op thread unless ``UAVCB_NUM_THREADS`` says otherwise
(docs/design.md: small networks gain nothing from a second thread and lose much under contention).
``uavcb --help`` and ``--version`` import neither torch nor matplotlib.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from uavcb import __version__
from uavcb.presets import RUN_BUDGETS, STUDY_PRESETS
from uavcb.validation import InputError

__all__ = ["NUM_THREADS_ENV", "build_parser", "main", "parse_args"]

NUM_THREADS_ENV = "UAVCB_NUM_THREADS"
"""Environment variable overriding the number of torch intra-op threads (default 1)."""

EXIT_USAGE = 2
"""Exit status for bad input (as argparse)."""
EXIT_FAILED = 1
"""Exit status when training runs failed or an output cannot be written."""

logger = logging.getLogger("uavcb")


class UsageError(Exception):
    """Bad command-line input; reported as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise :class:`UsageError` instead of printing usage, and
    that takes no abbreviated options (an old ``--run`` must not pass for ``--runs-dir``)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """Parse ``argv``; ``key=value`` overrides may stand anywhere after the command, also
    after its options (argparse alone takes positionals in one run only)."""
    args, extra = build_parser().parse_known_args(argv)
    overrides = [item for item in extra if "=" in item and not item.startswith("-")]
    unknown = [item for item in extra if item not in overrides]
    if unknown or (overrides and not hasattr(args, "overrides")):
        raise UsageError(f"unrecognized arguments: {' '.join(unknown or overrides)}")
    if overrides:
        args.overrides = [*args.overrides, *overrides]
    return args


# ----------------------------------------------------------------------------- train, evaluate


def _train(args: argparse.Namespace) -> None:
    """``uavcb train``: train a learner into ``runs/<name>/`` (one per seed with ``--seeds``,
    ``runs/<name>-s<seed>/``) and print its evaluation."""
    from uavcb.evaluate import evaluate_run, format_evaluation
    from uavcb.runs import build_config, resume_request, train_batches

    seeds = None if args.seeds is None else _seed_list(args.seeds)
    config = build_config(args.algo, args.preset, args.overrides)
    if args.show_config:
        from uavcb.fields import format_fields

        print(format_fields(config))
        return
    if seeds is None:
        configs = [config]
    else:
        if any(override.split("=", 1)[0].strip() == "seed" for override in args.overrides):
            raise UsageError("give the seeds either as --seeds or as seed=..., not both")

        def per_seed(seed: int) -> list[str]:
            named = [f"name={config.name}-s{seed}"] if config.name else []
            return [*args.overrides, f"seed={seed}", *named]

        configs = [build_config(args.algo, args.preset, per_seed(seed)) for seed in seeds]
    if args.resume:  # the saved runs with only the changes asked for
        resumed = []
        for requested in configs:
            if not (requested.run_dir / "config.yaml").is_file():
                raise FileNotFoundError(
                    f"cannot resume: no run in {requested.run_dir} (no config, no checkpoint)"
                )
            resumed.append(resume_request(requested.run_dir, args.preset, args.overrides))
            if resumed[-1].algo != args.algo:
                raise UsageError(
                    f"{requested.run_dir} is a run of {resumed[-1].algo}, not of {args.algo}"
                )
        configs = resumed
    run_dirs = train_batches(
        configs, resume=args.resume, force=args.force, progress=not args.no_progress
    )
    for run_dir in run_dirs:
        logger.info("run saved in %s", run_dir)
        if not args.no_evaluation:
            print(format_evaluation(evaluate_run(run_dir)))


def _seed_list(text: str) -> list[int]:
    """``"0-7"``, ``"0,2,5"`` or ``"0-3,8"`` -> the seeds, in order, each once.

    Raises:
        UsageError: not such a list (one line naming it).
    """
    seeds: list[int] = []
    try:
        for part in text.split(","):
            low, _, high = part.strip().partition("-")
            first, last = int(low), int(high) if high else int(low)
            if last < first or first < 0:
                raise ValueError
            seeds.extend(seed for seed in range(first, last + 1) if seed not in seeds)
    except ValueError:
        raise UsageError(
            f"--seeds {text!r}: expected seeds like 0-7, 0,2,5 or 0-3,8 (non-negative)"
        ) from None
    return seeds


def _evaluate(args: argparse.Namespace) -> None:
    """``uavcb evaluate SOURCE [SOURCE ...]``: side by side."""
    from uavcb.evaluate import evaluate_sources, format_evaluation

    sources = [item for item in args.sources if "=" not in item]  # argparse takes all positionals
    overrides = [*(item for item in args.sources if "=" in item), *args.overrides]
    if not sources:
        raise UsageError("name a run directory or a baseline to evaluate")
    print(format_evaluation(*evaluate_sources(sources, args.mission, overrides)))


def _reference(args: argparse.Namespace) -> None:
    """``uavcb reference [RUN ...] [key=value ...]``: stay, the baselines, the runs and the
    global (and robust) reference side by side on the scenario's study task set."""
    from uavcb.reference import (
        check_runs,
        compute_reference,
        format_reference,
        reference_config,
        write_reference,
    )

    runs = check_runs(args.runs)
    config = reference_config(args.preset, list(runs.values()), args.overrides)
    if args.show_config:
        from uavcb.fields import format_fields

        print(format_fields(config))
        return
    out_dir = args.out
    result = compute_reference(config, runs, progress=not args.no_progress)
    print(format_reference(result))
    for path in write_reference(result, out_dir, force=args.force):
        logger.info("wrote %s", path)


def _reference_command(args: argparse.Namespace) -> None:
    """``reference``'s positionals hold both run directories and ``key=value`` items."""
    args.overrides = [*(item for item in args.runs if "=" in item), *args.overrides]
    args.runs = [item for item in args.runs if "=" not in item]
    _reference(args)


def _list(args: argparse.Namespace) -> None:
    """``uavcb list``: what can be trained and evaluated."""
    from uavcb.env.missions import MISSIONS
    from uavcb.registry import ALGORITHMS
    from uavcb.runs.scoring import PROTOCOLS, TASK_SETS

    print("algorithms:")
    for name, spec in ALGORITHMS.items():
        print(f"  {name:12s} {spec.description}")
    print("presets:")
    for name, values in RUN_BUDGETS.items():
        print(f"  {name:12s} " + ", ".join(f"{key}={value}" for key, value in values.items()))
    print("missions:")
    for name, mission in MISSIONS.items():
        print(f"  {name:12s} {len(mission.bs_positions_m)} BSs, start seed {mission.start_seed}")
    print("task sets:")
    for name, description in TASK_SETS.items():
        print(f"  {name:12s} {description}")
    print("protocols:")
    for name, description in PROTOCOLS.items():
        print(f"  {name:12s} {description}")


# ----------------------------------------------------------------------------- reproduce


def _slurm_parameter(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` of ``--slurm-parameter`` (the value parsed as JSON where it is)."""
    key, sep, value = text.partition("=")
    if not (sep and key.strip()):
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key.strip(), json.loads(value)
    except ValueError:
        return key.strip(), value


def _list_studies() -> None:
    from uavcb.studies import STUDIES

    for name, study in STUDIES.items():
        print(f"{name:16s} {study.description}")
        print(f"{'':16s} presets: {', '.join(study.presets)}")


def _reproduce(args: argparse.Namespace) -> None:
    """``uavcb reproduce STUDY|all``."""
    if args.list:
        _list_studies()
        return
    if args.study is None:
        raise UsageError("name a study (uavcb reproduce --list shows them) or all")
    from uavcb.experiments.runner import reproduce, select
    from uavcb.experiments.study import StudyContext
    from uavcb.experiments.sweep import Execution, SweepFailed
    from uavcb.studies import STUDIES

    execution = Execution(
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        cluster=args.cluster,
        slurm_parameters=dict(args.slurm_parameters),
        timeout_min=args.timeout_min,
        force=args.force,
        batch_runs=args.batch_runs,
    )
    context = StudyContext(
        runs_dir=args.runs_dir,
        execution=execution,
        progress=not args.no_progress,
    )
    chosen = select(STUDIES, args.study, args.preset, args.overrides, args.seeds)
    if args.plan:
        from uavcb.experiments.runner import format_plan, plan

        print(format_plan(plan(chosen, context)))
        return
    if args.show_config:
        from uavcb.fields import format_fields

        print("\n\n".join(f"# {study.name}\n{format_fields(config)}" for study, config in chosen))
        return
    outputs = reproduce(chosen, context, args.out / args.preset)
    for output in outputs:
        print(output.table)
        print(f"results in {output.out_dir}")
    failures = [output.failure for output in outputs if output.failure]
    if failures:
        raise SweepFailed("; ".join(failures))


def _add_reproduce(commands: argparse._SubParsersAction) -> None:
    reproduce = commands.add_parser(
        "reproduce",
        help="reproduce a figure, table or study (PNG + CSV) and print its summary",
        description="Reproduce a study of the registry (uavcb reproduce --list): files go to "
        "OUT/PRESET/STUDY/. key=value overrides change any field of the study's config.",
    )
    reproduce.add_argument("study", nargs="?", metavar="STUDY|all", help="a study, or all")
    reproduce.add_argument("overrides", nargs="*", metavar="key=value")
    reproduce.add_argument("--list", action="store_true", help="list the studies and presets")
    reproduce.add_argument(
        "--show-config",
        action="store_true",
        help="print every key of the study's resolved config with its value and doc, then exit",
    )
    reproduce.add_argument(
        "--preset",
        choices=STUDY_PRESETS,
        default="quick",
        help="budget (default %(default)s; tiny is for tests)",
    )
    reproduce.add_argument(
        "--out", type=Path, default=Path("results"), help="output root (default: results/)"
    )
    reproduce.add_argument(
        "--runs-dir", type=Path, default=Path("runs"), help="runs root (default: runs/)"
    )
    reproduce.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="seeds of the studies that train (default: preset's)",
    )
    sweep = reproduce.add_argument_group("training runs (studies that train)")
    sweep.add_argument(
        "--backend",
        default="local",
        help="where runs execute: serial (this process), local (worker processes), ray, "
        "slurm (submitit) (default: local)",
    )
    sweep.add_argument("--workers", type=int, default=None, help="parallel runs (default: CPUs)")
    sweep.add_argument("--address", default=None, help="Ray cluster address (default: local)")
    sweep.add_argument(
        "--cluster", default=None, help="submitit cluster: slurm, local or debug (default: auto)"
    )
    sweep.add_argument(
        "--slurm-parameter",
        dest="slurm_parameters",
        type=_slurm_parameter,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="extra submitit parameter, e.g. slurm_partition=gpu (repeatable)",
    )
    sweep.add_argument("--timeout-min", type=int, default=24 * 60, help="Slurm job limit (min)")
    sweep.add_argument(
        "--batch-runs",
        type=int,
        default=1,
        help="train up to this many runs of a batched learner as one process: seeds, reward"
        " weights and scales, BS azimuth ranges, KL radii, learning rates, PPO clips and"
        " entropy weights (default: 1)",
    )
    sweep.add_argument("--force", action="store_true", help="retrain every run from scratch")
    sweep.add_argument(
        "--plan",
        action="store_true",
        help="print which runs are finished and the processes that would train the others "
        "(with --batch-runs), then exit without training",
    )
    reproduce.add_argument("--no-progress", action="store_true", help="hide progress bars")
    reproduce.set_defaults(handler=_reproduce)


# ----------------------------------------------------------------------------- the parser


def build_parser() -> argparse.ArgumentParser:
    """The ``uavcb`` argument parser (errors raise :class:`UsageError`)."""
    parser = _Parser(
        prog="uavcb",
        description="UAV-enabled collaborative beamforming: train and evaluate the "
        "multi-agent learners, reproduce the paper's figures and tables.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument(
        "--log-level",
        choices=("debug", "info", "warning", "error"),
        default="info",
        help="level of messages on stderr (default %(default)s)",
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    train = commands.add_parser(
        "train",
        help="train a learner (runs/<name>/)",
        description="Train a learner; key=value overrides any config field, e.g. seed=3 "
        "scenario.num_uavs=8 learner.max_kl=0.01 (uavcb list shows the algorithms).",
    )
    train.add_argument("--algo", required=True, metavar="ALGO", help="registered algorithm")
    train.add_argument(
        "--preset", choices=tuple(RUN_BUDGETS), default=None, help="budget (default: the paper's)"
    )
    train.add_argument("--resume", action="store_true", help="continue an existing run")
    train.add_argument(
        "--seeds",
        default=None,
        metavar="SEEDS",
        help="train one run per seed, e.g. 0-7 or 0,2,5 (runs/<name>-s<seed>/, trained in one "
        "process on stacked parameters)",
    )
    train.add_argument(
        "--show-config",
        action="store_true",
        help="print every key of the resolved config with its value and doc, then exit",
    )
    train.add_argument("--force", action="store_true", help="overwrite an existing run")
    train.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    train.add_argument(
        "--no-evaluation", action="store_true", help="do not print the evaluation at the end"
    )
    train.add_argument("overrides", nargs="*", metavar="key=value")
    train.set_defaults(handler=_train)

    evaluate = commands.add_parser(
        "evaluate",
        help="evaluate a run or a fixed baseline (mission, task set, latency)",
        description="Score runs and fixed baselines side by side in the first run's scenario, "
        "on its run-eval task set, deployed (uavcb list: task sets, protocols). key=value "
        "changes the evaluation: scenario.position_error_std_m, scenario.position_sync, "
        "scenario.bs_distance_range_m, scenario.bs_azimuth_range_rad, eval_tasks, eval_seed, "
        "mission.<field> (e.g. 'mission.bs_positions_m=[[3000,0,0],[0,3000,0]]').",
    )
    evaluate.add_argument(
        "sources",
        nargs="+",
        metavar="RUN_DIR|laa|raa|stay|key=value",
        help="runs or fixed baselines, reported side by side; key=value overrides",
    )
    evaluate.set_defaults(overrides=[])
    evaluate.add_argument("--mission", default="paper-two-bs", help="mission (uavcb list)")
    evaluate.set_defaults(handler=_evaluate)

    reference = commands.add_parser(
        "reference",
        help="the per-task global (and robust) reference of any scenario beside stay, the "
        "baselines and runs",
        description="Should my swarm fly or stay? Scores stay, LAA, RAA, the given runs and the "
        "global reference (the robust one under a hover error) on the scenario's study task "
        "set and writes OUT/reference.csv, reference_tasks.csv, reference_config.json (never "
        "over existing files without --force). The scenario is the first run's, or the "
        "paper's; key=value changes any field, e.g. scenario.num_uavs=8 "
        "scenario.channel.carrier_frequency_hz=915e6 'scenario.bs_distance_range_m=[3000,3000]' "
        "scenario.position_error_std_m=0.02 scenario.position_sync=closed tasks=4.",
    )
    reference.add_argument("runs", nargs="*", metavar="RUN_DIR|key=value")
    reference.add_argument(
        "--preset", choices=("tiny", "quick"), default="quick", help="budget (default %(default)s)"
    )
    reference.add_argument(
        "--out", type=Path, default=Path("results/reference"), help="output folder"
    )
    reference.add_argument("--force", action="store_true", help="overwrite existing outputs")
    reference.add_argument(
        "--show-config", action="store_true", help="print every key with its value and doc"
    )
    reference.add_argument("--no-progress", action="store_true", help="hide progress bars")
    reference.set_defaults(handler=_reference_command, overrides=[])

    listing = commands.add_parser("list", help="list algorithms, presets and missions")
    listing.set_defaults(handler=_list)
    _add_reproduce(commands)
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
    import torch

    torch.set_num_threads(threads)


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split())


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``uavcb`` with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    stderr_handler = logging.StreamHandler(sys.stderr)
    stderr_handler.setFormatter(logging.Formatter("uavcb: %(message)s"))
    logger.addHandler(stderr_handler)
    try:
        args = parse_args(argv)
        logger.setLevel(args.log_level.upper())
        _set_num_threads()
        args.handler(args)
    except SystemExit as exit_request:  # --help and --version
        return int(exit_request.code or 0)
    except Exception as error:
        status = _exit_status(error)
        if status is None:
            raise
        print(f"uavcb: error: {_one_line(error)}", file=sys.stderr)
        return status
    finally:
        logger.removeHandler(stderr_handler)
    return 0


def _exit_status(error: Exception) -> int | None:
    """The exit status of an error the user can act on; ``None`` for an internal error."""
    if isinstance(error, UsageError | InputError | FileExistsError | FileNotFoundError):
        return EXIT_USAGE
    sweep = sys.modules.get("uavcb.experiments.sweep")  # loaded wherever runs can fail
    if sweep is not None and isinstance(error, sweep.SweepFailed):
        return EXIT_FAILED
    if isinstance(error, OSError):  # an unwritable output, a busy run directory (RunBusy)
        return EXIT_FAILED
    return None


if __name__ == "__main__":
    raise SystemExit(main())
