"""``uavcb list``, ``uavcb train`` and ``uavcb evaluate`` through :func:`uavcb.cli.main`: the
outputs, the one-line errors of bad input (corrupt run files, a missing CUDA device, refused
resume changes), internal errors that stay tracebacks, and a ``--help`` that imports no torch."""

from __future__ import annotations

import contextlib
import io
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple, NoReturn

import pytest
import torch

import uavcb
from uavcb.cli import main
from uavcb.env.missions import MISSIONS
from uavcb.registry import ALGORITHMS
from uavcb.runs import RUN_BUDGETS

TINY = [
    "epochs=3",
    "tasks_per_epoch=16",
    "eval_tasks=16",
    "scenario.num_uavs=3",
    "learner.hidden_sizes=[8,8]",
]


class Outcome(NamedTuple):
    code: int
    out: str
    err: str


def _run(argv: list[str]) -> Outcome:
    """Exit status, stdout and stderr of ``uavcb argv``."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return Outcome(code, out.getvalue(), err.getvalue())


def _train_argv(runs_dir: Path, *extra: str, name: str = "x") -> list[str]:
    return [
        "train",
        "--algo",
        "hatrpo-ucb",
        "--no-progress",
        *extra,
        f"runs_dir={runs_dir}",
        f"name={name}",
        *TINY,
    ]


def _assert_one_error_line(outcome: Outcome, *named: str) -> None:
    assert outcome.code == 2, outcome
    assert "Traceback" not in outcome.err
    lines = outcome.err.strip().splitlines()
    assert len(lines) == 1, outcome.err
    assert lines[0].startswith("uavcb: error: "), lines
    for text in named:
        assert text in lines[0], (text, lines[0])


def _assert_mission_table(out: str, runs: int = 1) -> None:
    """The mission table holds each run's two legs (labelled ``HATRPO-UCB [run name]``) and
    LAA's; the task-set table a row per run and per reference, stay's difference zero."""
    assert "Mission paper-two-bs" in out
    table = [re.sub(r" \[[^\]]*\]", "", line) for line in out.splitlines()]
    header = next(line for line in table if "rate (bit/s)" in line)
    assert "method" in header and "energy (J)" in header
    label = ALGORITHMS["hatrpo-ucb"].label  # "HATRPO-UCB"
    assert sum(line.split()[:2] == [label, "1"] for line in table) == runs
    assert sum(line.split()[:2] == [label, "2"] for line in table) == runs
    assert sum(line.split()[:1] == ["LAA"] for line in table) == 3  # two legs, the task set
    task_set = table[next(i for i, line in enumerate(table) if "Task set run-eval" in line) :]
    assert sum(line.split()[:1] == [label] for line in task_set) == runs
    stay = next(line for line in task_set if line.split()[:1] == ["stay"])
    assert stay.split()[2] == "+0.000"
    assert "Decision latency for one task alone:" in out


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Outcome]:
    """A tiny run trained by ``uavcb train`` (read-only: copy it before changing it)."""
    runs_dir = tmp_path_factory.mktemp("cli_runs")
    return runs_dir, _run(_train_argv(runs_dir))


def test_list_prints_algorithms_presets_and_missions() -> None:
    outcome = _run(["list"])
    assert outcome.code == 0 and outcome.err == ""
    for section in ("algorithms:", "presets:", "missions:", "task sets:", "protocols:"):
        assert section in outcome.out
    names = {line.split()[0] for line in outcome.out.splitlines() if line.startswith("  ")}
    assert {"hatrpo-ucb", "hatrpo"} <= names
    assert set(ALGORITHMS) | set(RUN_BUDGETS) | set(MISSIONS) <= names
    assert "epochs=200" in outcome.out and "epochs=2000" in outcome.out


def test_train_writes_the_run_and_prints_the_mission_table(trained: tuple[Path, Outcome]) -> None:
    runs_dir, outcome = trained
    assert outcome.code == 0, outcome.err
    assert "Traceback" not in outcome.err
    _assert_mission_table(outcome.out)
    run_dir = runs_dir / "x"
    for name in (
        "config.yaml",
        "meta.json",
        "metrics.csv",
        "summary.json",
        "evaluation.json",
        "checkpoints/latest.pt",
    ):
        assert (run_dir / name).is_file(), name


def test_train_refuses_an_existing_run_then_force_overwrites(
    trained: tuple[Path, Outcome], tmp_path: Path
) -> None:
    runs_dir = Path(shutil.copytree(trained[0], tmp_path / "runs"))
    before = (runs_dir / "x" / "metrics.csv").read_bytes()
    again = _run(_train_argv(runs_dir))
    _assert_one_error_line(again, "--resume", "--force")
    assert (runs_dir / "x" / "metrics.csv").read_bytes() == before

    forced = _run(_train_argv(runs_dir, "--force", "seed=1"))
    assert forced.code == 0, forced.err
    _assert_mission_table(forced.out)
    assert "seed: 1" in (runs_dir / "x" / "config.yaml").read_text()


def test_evaluate_a_run(trained: tuple[Path, Outcome]) -> None:
    runs_dir, _ = trained
    outcome = _run(["evaluate", str(runs_dir / "x")])
    assert outcome.code == 0, outcome.err
    _assert_mission_table(outcome.out)


def test_evaluate_several_sources_side_by_side(trained: tuple[Path, Outcome]) -> None:
    runs_dir, _ = trained
    outcome = _run(["evaluate", str(runs_dir / "x"), str(runs_dir / "x"), "raa"])
    assert outcome.code == 0, outcome.err
    _assert_mission_table(outcome.out, runs=2)
    assert "[x]" in outcome.out
    assert sum(line.split()[:2] == ["RAA", "1"] for line in outcome.out.splitlines()) == 1


@pytest.mark.parametrize(
    ("overrides", "named"),
    [
        (["learner.max_kll=0.01"], ["max_kll"]),
        (["epochs=abc"], ["epochs", "abc"]),
        (["scenario.num_uavs=1"], ["num_uavs"]),
        (["scenario.h_min_m=150"], ["h_min_m"]),
        (["epochs"], ["key=value", "'epochs'"]),
        (["algo=hatrpo"], ["--algo"]),
    ],
    ids=["unknown_key", "bad_value", "one_uav", "h_min_above_h_max", "no_equals", "algo_key"],
)
def test_train_bad_overrides_exit_2_with_one_line(
    tmp_path: Path, overrides: list[str], named: list[str]
) -> None:
    outcome = _run([*_train_argv(tmp_path), *overrides])
    _assert_one_error_line(outcome, *named)
    assert outcome.out == ""
    assert list(tmp_path.iterdir()) == []  # nothing was written


def test_train_unknown_algorithm_exits_2(tmp_path: Path) -> None:
    outcome = _run(["train", "--algo", "ppo", f"runs_dir={tmp_path}"])
    _assert_one_error_line(outcome, "ppo")


def test_train_resume_without_run_exits_2(tmp_path: Path) -> None:
    outcome = _run(_train_argv(tmp_path, "--resume"))
    _assert_one_error_line(outcome, "checkpoint")


def test_evaluate_a_non_run_directory_exits_2(tmp_path: Path) -> None:
    _assert_one_error_line(_run(["evaluate", str(tmp_path)]), "not a run directory")
    _assert_one_error_line(_run(["evaluate", str(tmp_path / "missing")]), "missing")


def test_evaluate_a_corrupt_checkpoint_exits_2(
    trained: tuple[Path, Outcome], tmp_path: Path
) -> None:
    run_dir = Path(shutil.copytree(trained[0] / "x", tmp_path / "x"))
    (run_dir / "checkpoints" / "latest.pt").write_bytes(b"garbage" * 100)
    _assert_one_error_line(_run(["evaluate", str(run_dir)]), "corrupt checkpoint", "latest.pt")


def test_evaluate_unknown_mission_exits_2(trained: tuple[Path, Outcome]) -> None:
    outcome = _run(["evaluate", str(trained[0] / "x"), "--mission", "moon"])
    _assert_one_error_line(outcome, "moon")


# ----------------------------------------------------------------------------- reliability


@pytest.fixture
def run_copy(trained: tuple[Path, Outcome], tmp_path: Path) -> Path:
    """A private copy of the trained run ``x`` in its own runs directory."""
    return Path(shutil.copytree(trained[0] / "x", tmp_path / "runs" / "x"))


def test_corrupt_config_yaml_is_one_line_naming_the_file(run_copy: Path) -> None:
    """A damaged ``config.yaml`` is a one-line usage error naming the file for ``evaluate`` and
    for ``train --resume``, and the run is left as it was."""
    config = run_copy / "config.yaml"
    config.write_text("epochs: [unclosed\nseed: {\n")
    metrics = (run_copy / "metrics.csv").read_bytes()
    _assert_one_error_line(_run(["evaluate", str(run_copy)]), str(config))
    argv = ["train", "--algo", "hatrpo-ucb", "--resume", "--no-progress"]
    resumed = _run([*argv, "name=x", f"runs_dir={run_copy.parent}"])
    _assert_one_error_line(resumed, str(config))
    assert resumed.out == ""
    assert (run_copy / "metrics.csv").read_bytes() == metrics


def test_cuda_device_without_cuda_is_one_line_and_loses_nothing(
    tmp_path: Path, run_copy: Path
) -> None:
    """``device=cuda`` without CUDA is one line mentioning CUDA, for a new run (nothing is
    written) and under ``--force`` for an existing one (which stays as it was)."""
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    fresh = tmp_path / "fresh"
    outcome = _run(_train_argv(fresh, "device=cuda"))
    _assert_one_error_line(outcome, "CUDA")
    assert outcome.out == "" and not fresh.exists()
    before = {path: path.read_bytes() for path in run_copy.rglob("*") if path.is_file()}
    forced = _run(_train_argv(run_copy.parent, "--force", "device=cuda"))
    _assert_one_error_line(forced, "CUDA")
    assert {path: path.read_bytes() for path in run_copy.rglob("*") if path.is_file()} == before


def test_resume_with_a_changed_hyperparameter_exits_2_naming_it(run_copy: Path) -> None:
    metrics = (run_copy / "metrics.csv").read_bytes()
    outcome = _run(_train_argv(run_copy.parent, "--resume", "learner.max_kl=0.01"))
    _assert_one_error_line(outcome, "learner.max_kl")
    assert outcome.out == ""
    assert (run_copy / "metrics.csv").read_bytes() == metrics


def test_resume_with_more_epochs_continues_the_run(run_copy: Path) -> None:
    """``--resume epochs=5`` continues the 3-epoch run to epoch 5, says so on stderr, and
    prints the new evaluation."""
    outcome = _run([*_train_argv(run_copy.parent, "--resume"), "epochs=5"])
    assert outcome.code == 0, outcome.err
    _assert_mission_table(outcome.out)
    assert "epochs" in outcome.err  # the applied change is logged
    epochs = [line.split(",")[0] for line in (run_copy / "metrics.csv").read_text().split()]
    assert epochs == ["epoch", "0", "1", "2", "3", "4"]
    checkpoint = torch.load(run_copy / "checkpoints" / "latest.pt", weights_only=False)
    assert checkpoint["epoch"] == 5


def test_resume_needs_only_the_run_name(run_copy: Path) -> None:
    """``--resume name=... runs_dir=...`` continues a run in its saved config: a finished run
    has nothing left to train and is evaluated again."""
    argv = ["train", "--algo", "hatrpo-ucb", "--resume", "--no-progress"]
    outcome = _run([*argv, f"runs_dir={run_copy.parent}", "name=x"])
    assert outcome.code == 0, outcome.err
    _assert_mission_table(outcome.out)
    assert len((run_copy / "metrics.csv").read_text().split()) == 1 + 3  # header, 3 epochs


def test_an_internal_error_is_not_a_usage_error(
    trained: tuple[Path, Outcome], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A plain ValueError from inside a command is a bug: it propagates (a traceback), it is not
    turned into ``uavcb: error: ...`` with exit status 2."""
    import uavcb.evaluate
    import uavcb.runs

    def broken(*args: object, **kwargs: object) -> NoReturn:
        raise ValueError("boom")

    monkeypatch.setattr(uavcb.evaluate, "evaluate_policy", broken)  # what every source runs
    with pytest.raises(ValueError, match="boom"):
        main(["evaluate", str(trained[0] / "x")])
    monkeypatch.setattr(uavcb.runs, "build_config", broken)
    with pytest.raises(ValueError, match="boom"):
        main(_train_argv(trained[0] / "never"))


@pytest.mark.parametrize("flag", ["--version", "--help"])
def test_version_and_help_import_neither_torch_nor_matplotlib(flag: str) -> None:
    """``uavcb --version`` and ``--help`` answer in a fresh interpreter without importing the
    heavy libraries (the last line: exit status, torch imported, matplotlib imported)."""
    code = (
        "import sys\n"
        "from uavcb.cli import main\n"
        f"status = main([{flag!r}])\n"
        "print(status, 'torch' in sys.modules, 'matplotlib' in sys.modules)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert lines[-1] == "0 False False", done.stdout
    if flag == "--version":
        assert lines[0] == f"uavcb {uavcb.__version__}"
    else:
        for command in ("train", "evaluate", "list", "reproduce"):
            assert command in done.stdout, command


def _printed(argv: list[str]) -> str:
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert main(argv) == 0
    return stdout.getvalue()


def test_show_config_lists_every_key_with_its_value_and_doc(tmp_path: Path) -> None:
    """Every key an override can set is printed with its resolved value and its one-line doc
    (and nothing is trained)."""
    from dataclasses import fields, is_dataclass

    from uavcb.runs import build_config

    argv = ["--preset", "quick", "scenario.channel.carrier_frequency_hz=915e6"]
    printed = _printed(
        ["train", "--algo", "hatrpo-ucb", "--show-config", *argv, f"runs_dir={tmp_path}"]
    )
    lines = {
        key: value.split("  # ", 1)
        for key, value in (line.split(" = ", 1) for line in printed.splitlines())
    }
    assert lines["scenario.channel.carrier_frequency_hz"][0].strip() == "915000000.0"
    assert "[Hz]" in lines["scenario.channel.carrier_frequency_hz"][1]
    assert lines["epochs"][0].strip() == "200"  # the quick budget
    assert all(len(value) == 2 and value[1] for value in lines.values())  # every key has a doc

    def leaves(config: object, prefix: str = "") -> list[str]:
        names = []
        for item in fields(config):  # type: ignore[arg-type]
            value = getattr(config, item.name)
            path = f"{prefix}{item.name}"
            names += leaves(value, path + ".") if is_dataclass(value) else [path]
        return names

    assert list(lines) == leaves(build_config("hatrpo-ucb", "quick", []))
    assert not any(tmp_path.iterdir())


def test_show_config_of_a_study_is_its_resolved_preset() -> None:
    printed = _printed(
        ["reproduce", "versus-stay", "--preset", "tiny", "gap_tasks=5", "--show-config"]
    )
    assert printed.splitlines()[0] == "# versus-stay"
    assert "\ngap_tasks = 5 " in printed and "\nrobust_search.budget = 800 " in printed


def test_evaluate_scores_named_baselines_in_the_runs_scenario(
    trained: tuple[Path, Outcome],
) -> None:
    """``uavcb evaluate RUN stay laa``: the baselines on the run's tasks (its N), one row each
    (not a second "stay" and "LAA" row from the paper scenario)."""
    runs_dir, _ = trained
    outcome = _run(["evaluate", str(runs_dir / "x"), "stay", "laa"])
    assert outcome.code == 0, outcome.err
    task_set = outcome.out.split("Task set run-eval")[1].splitlines()[3:]
    rows = {
        line.split()[0]: line.split()
        for line in task_set
        if line.split()[:1] in (["stay"], ["LAA"])
    }
    counts = [line.split()[0] for line in task_set].count
    assert counts("stay") == 1 and counts("LAA") == 1
    num_uavs = int(
        next(item for item in TINY if item.startswith("scenario.num_uavs=")).split("=")[1]
    )
    assert float(rows["stay"][5]) == pytest.approx(num_uavs, rel=0.05)  # gain of N far-apart UAVs
    assert float(rows["stay"][4]) == 0.0  # stay flies nowhere
    assert float(rows["stay"][2]) == 0.0  # "vs stay" of stay itself


def _task_set_rows(out: str) -> dict[str, list[str]]:
    """The task-set table's rows by method (the run's label without its directory)."""
    table = [
        re.sub(r" \[[^\]]*\]", "", line) for line in out.split("Task set run-eval")[1].splitlines()
    ]
    return {line.split()[0]: line.split() for line in table[3:] if line.split()}


def test_summary_carries_the_number_uavcb_evaluate_reports(trained: tuple[Path, Outcome]) -> None:
    """One run, one protocol number: summary.json's deployed_eval is what uavcb evaluate prints
    (final_eval is the raw training curve's, and says so)."""
    runs_dir, outcome = trained
    summary = json.loads((runs_dir / "x" / "summary.json").read_text())
    assert summary["protocols"] == {
        "task_set": "run-eval",
        "initial_eval": "raw",
        "final_eval": "raw",
        "deployed_eval": "deployed",
    }
    evaluation = json.loads((runs_dir / "x" / "evaluation.json").read_text())
    assert evaluation["protocol"] == "deployed" and evaluation["task_set_name"] == "run-eval"
    for key, value in evaluation["task_set"].items():
        assert summary["deployed_eval"][key] == pytest.approx(value, rel=1e-6, abs=1e-9), key
    row = _task_set_rows(outcome.out)[ALGORITHMS["hatrpo-ucb"].label]
    assert float(row[1]) == pytest.approx(summary["deployed_eval"]["eval/reward"], abs=1e-3)


def test_evaluate_takes_overrides_of_the_evaluation(
    trained: tuple[Path, Outcome], tmp_path: Path
) -> None:
    """``uavcb evaluate RUN stay key=value``: the hover error lowers every gain (it was ignored),
    a custom mission without code, nothing of the run overwritten, other keys refused."""
    run_dir = Path(shutil.copytree(trained[0] / "x", tmp_path / "x"))
    nominal = _run(["evaluate", str(run_dir), "stay"])  # rewrites evaluation.json
    before = (run_dir / "evaluation.json").read_bytes()
    erring = _run(
        [
            "evaluate",
            str(run_dir),
            "stay",
            "scenario.position_error_std_m=0.02",
            "mission.bs_positions_m=[[3000,0,0],[0,-3000,0]]",
        ]
    )
    assert erring.code == 0, erring.err
    assert "bs_positions_m=[[3000,0,0],[0,-3000,0]]" in erring.out  # the mission is named
    for method in ("stay", ALGORITHMS["hatrpo-ucb"].label):
        gain, gain_erring = (float(_task_set_rows(o.out)[method][5]) for o in (nominal, erring))
        assert gain_erring < 0.7 * gain, method  # open loop at 2 cm, 2.4 GHz: rho^2 = 0.45
    assert (run_dir / "evaluation.json").read_bytes() == before
    refused = _run(["evaluate", str(run_dir), "scenario.num_uavs=4"])
    _assert_one_error_line(refused, "scenario.num_uavs=4", "scenario.position_error_std_m")
    bad_mission = _run(["evaluate", str(run_dir), "mission.bs=[1,2,3]"])
    _assert_one_error_line(bad_mission, "bs_positions_m")


def test_training_sees_the_hover_error(trained: tuple[Path, Outcome], tmp_path: Path) -> None:
    """``scenario.position_error_std_m`` acts in training (it trained exactly as 0.0)."""
    outcome = _run(_train_argv(tmp_path, "--no-evaluation", "scenario.position_error_std_m=0.02"))
    assert outcome.code == 0, outcome.err
    nominal = json.loads((trained[0] / "x" / "summary.json").read_text())
    erring = json.loads((tmp_path / "x" / "summary.json").read_text())
    for protocol in ("initial_eval", "deployed_eval"):
        assert erring[protocol]["eval/gain"] < 0.9 * nominal[protocol]["eval/gain"], protocol


def test_evaluate_at_an_energy_preference(tmp_path: Path) -> None:
    """``uavcb evaluate RUN laa preference.energy_scale=S``: a conditioned run is told S and the
    baselines are scored at S (energy dearer at S < 1: LAA's reward drops, stay's cannot);
    bad values are one-line errors."""
    argv = _train_argv(tmp_path, "--no-evaluation", name="pc")
    argv[argv.index("hatrpo-ucb")] = "hatrpo-ucb-pc"
    assert _run(argv).code == 0
    run_dir = str(tmp_path / "pc")
    rows = {
        scale: _task_set_rows(
            _run(["evaluate", run_dir, "laa", f"preference.energy_scale={scale}"]).out
        )
        for scale in (0.25, 4.0)
    }
    laa = ALGORITHMS["laa"].label
    assert float(rows[0.25][laa][1]) < float(rows[4.0][laa][1]) - 1.0
    assert float(rows[0.25]["stay"][1]) == pytest.approx(float(rows[4.0]["stay"][1]), abs=1e-3)
    for value, named in (("-1", "finite number > 0"), ("abc", "must be a number")):
        outcome = _run(["evaluate", run_dir, f"preference.energy_scale={value}"])
        _assert_one_error_line(outcome, "preference.energy_scale", named)
