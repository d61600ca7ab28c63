"""The run config: schema, budget presets, resolution of ``key=value`` overrides, and the env and
learner a config builds.

A :class:`TrainConfig` is the whole experiment of one run (algorithm, scenario, env, learner
hyperparameters, budget); :func:`build_config` resolves it from the algorithm registry, a budget
preset of :data:`RUN_BUDGETS` and dotted overrides (OmegaConf), and :func:`load_config` reads the
``config.yaml`` a run saved. Every error is one :class:`ConfigError` line naming the key or file.
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
import yaml
from omegaconf import DictConfig, ListConfig, OmegaConf, open_dict
from omegaconf.errors import ConfigKeyError, OmegaConfBaseException

from uavcb.algos.base import EnvSpec, Learner
from uavcb.env.core import ACTION_DIM, EnvConfig, UVAAEnv
from uavcb.presets import RUN_BUDGETS
from uavcb.registry import ALGORITHMS, AlgorithmSpec, get_algorithm
from uavcb.scenario import Scenario
from uavcb.validation import InputError, check_choice, check_int

__all__ = [
    "RUN_BUDGETS",
    "ConfigError",
    "TrainConfig",
    "build_config",
    "check_overrides",
    "dotted",
    "build_learner",
    "config_to_yaml",
    "load_config",
    "make_env",
    "one_line",
    "override",
    "resume_request",
    "structured",
    "to_dataclass",
]

_DTYPES = {"float32": torch.float32, "float64": torch.float64}


class ConfigError(InputError):
    """A bad configuration key or value (one line, naming the key or the file)."""


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """An experiment: algorithm, scenario, env, learner hyperparameters and the loop's budget."""

    algo: str = "hatrpo-ucb"
    """Registered algorithm name (``uavcb list``)."""
    seed: int = 0
    """Seed of env tasks, network initialisation and action sampling."""
    epochs: int = 2000
    """Training epochs; one epoch = one batch of tasks then one update."""
    tasks_per_epoch: int = 200
    """One-slot episodes per epoch (paper: 2000 x 200 = 4e5 episodes)."""
    eval_every: int = 20
    """Evaluate every this many epochs (and at the last)."""
    eval_tasks: int = 256
    """Size of the fixed evaluation task set."""
    eval_seed: int = 12345
    """Seed of the evaluation task set (the same for every run)."""
    checkpoint_every: int = 100
    """Write a checkpoint every this many epochs (and at the last)."""
    keep_checkpoints: bool = False
    """Keep ``epoch_<k>.pt`` files besides ``latest.pt``."""
    device: str = "cpu"
    """Torch device of the env and the networks."""
    dtype: str = "float32"
    """Floating dtype: float32 or float64."""
    num_threads: int = 1
    """Torch intra-op threads (1 is fastest for 64-unit networks; see docs/design.md)."""
    name: str = ""
    """Run name; empty = '<algo>-s<seed>'."""
    runs_dir: str = "runs"
    """Parent directory of run directories."""
    scenario: Scenario = field(default_factory=Scenario)
    """The physical scenario."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """Observation, global state and reward."""
    learner: Any = None
    """The algorithm's own config dataclass (set from the registry)."""

    def __post_init__(self) -> None:
        check_choice(self, "algo", ALGORITHMS)
        check_int(
            self,
            "epochs",
            "tasks_per_epoch",
            "eval_every",
            "eval_tasks",
            "checkpoint_every",
            "num_threads",
        )
        check_choice(self, "dtype", _DTYPES)
        try:
            torch.device(self.device)
        except RuntimeError as error:
            raise ValueError(f"device is not a torch device: {self.device!r}") from error

    @property
    def run_name(self) -> str:
        """Name of the run directory."""
        return self.name or f"{self.algo}-s{self.seed}"

    @property
    def run_dir(self) -> Path:
        """``runs_dir / run_name``."""
        return Path(self.runs_dir) / self.run_name

    @property
    def torch_dtype(self) -> torch.dtype:
        """The torch dtype."""
        return _DTYPES[self.dtype]


RENAMED_KEYS: dict[str, str] = {
    "scenario.channel.carrier_frequency": "scenario.channel.carrier_frequency_hz",
}
"""Config keys renamed since version 0.1.0: old dotted key -> new (read from older run dirs)."""


OLD_DEFAULTS: dict[str, dict[str, Any]] = {
    "maddpg": {"learner.critic_dtype": "float32"},
}
"""Keys added since version 0.1.0 whose default differs from what runs did before, per
algorithm: a saved config without the key ran with this value (MADDPG's critics were float32
before bf16 became the default in 0.2.0)."""


ADDED_KEYS: dict[str, Any] = {
    "env.observation_frame": "bs",
    "env.action_mode": "absolute",
    "env.displacement_range_m": 5.0,
    "env.displacement_exponent": 1.0,
    "env.weight_exponent": 1.0,
    "learner.beta_init_concentration": None,
}
"""Keys added in 0.2.0 after run dirs had been written, with the value that reproduces what a
run saved without them did (for every algorithm that has the key: a registry entry's own
value, e.g. HATRPO-UCB-D's ``env.weight_exponent = 3``, applies to runs that saved it only)."""


def _migrated(raw: Any, schema: Any) -> Any:
    """A saved config with the keys of :data:`RENAMED_KEYS` moved to their new names, and the
    keys of :data:`OLD_DEFAULTS` and :data:`ADDED_KEYS` it lacks (and ``schema`` has) set to
    what the run used."""
    missing = object()
    added = {
        key: value
        for key, value in ADDED_KEYS.items()
        if OmegaConf.select(schema, key, default=missing) is not missing
    }
    for key, value in {**added, **OLD_DEFAULTS.get(str(OmegaConf.select(raw, "algo")), {})}.items():
        if OmegaConf.select(raw, key, default=missing) is missing:
            OmegaConf.update(raw, key, value, force_add=True)
    for old, new in RENAMED_KEYS.items():
        value = OmegaConf.select(raw, old, default=None)
        if value is None:
            continue
        parent, _, leaf = old.rpartition(".")
        node = OmegaConf.select(raw, parent) if parent else raw
        with open_dict(node):
            node.pop(leaf)
        OmegaConf.update(raw, new, value, force_add=True)
    return raw


def structured(config: Any) -> DictConfig:
    """The OmegaConf node of a dataclass config, open to overrides on OmegaConf 2.3 and 2.4
    (2.3, hydra's pin, marks the nodes of frozen dataclasses read-only)."""
    node = OmegaConf.structured(config)

    def writable(child: DictConfig) -> None:
        OmegaConf.set_readonly(child, None)
        for value in child.values():
            if isinstance(value, DictConfig):
                writable(value)

    writable(node)
    return node


def to_dataclass(node: Any) -> Any:
    """``OmegaConf.to_object`` with the tuple fields of every nested dataclass as tuples
    (OmegaConf 2.3 returns them as lists, 2.4 as tuples).

    Raises:
        OmegaConfBaseException, ValueError: as ``to_object`` and the dataclasses' validation.
    """

    def with_tuples(config: Any) -> Any:
        hints = typing.get_type_hints(type(config))
        changes = {}
        for item in dataclasses.fields(config):
            value = getattr(config, item.name)
            if isinstance(value, list) and typing.get_origin(hints[item.name]) is tuple:
                changes[item.name] = tuple(value)
            elif dataclasses.is_dataclass(value) and not isinstance(value, type):
                changes[item.name] = with_tuples(value)
        return dataclasses.replace(config, **changes) if changes else config

    return with_tuples(OmegaConf.to_object(node))


def _schema(spec: AlgorithmSpec) -> Any:
    """The structured OmegaConf schema of a run of ``spec`` with its preset applied."""
    base = TrainConfig(algo=spec.name, learner=spec.config_factory())
    return OmegaConf.merge(structured(base), OmegaConf.create(spec.overrides))


def _to_config(node: Any, where: str = "") -> TrainConfig:
    try:
        config = to_dataclass(node)
    except OmegaConfBaseException as error:
        raise ConfigError(where + one_line(error)) from error
    except ValueError as error:  # a dataclass's own validation
        raise ConfigError(where + str(error)) from error
    if not isinstance(config, TrainConfig):
        raise ConfigError(where + "configuration does not describe a TrainConfig")
    return config


def one_line(error: OmegaConfBaseException) -> str:
    """An OmegaConf error as one line that names the offending key; for an unknown key, also
    the valid keys of its section and the closest key anywhere in the config."""
    message = str(error).splitlines()[0] if str(error) else type(error).__name__
    key = str(getattr(error, "full_key", None) or "")
    line = f"{key}: {message}" if key and key not in message else message
    section = getattr(error, "parent_node", None)
    if isinstance(error, ConfigKeyError) and isinstance(section, DictConfig) and key:
        line += f"; valid keys here: {', '.join(str(name) for name in section.keys())}"
        root = section._get_root()
        candidates = list(dotted(root)) if isinstance(root, DictConfig) else []
        close = difflib.get_close_matches(key, candidates, n=1, cutoff=0.5)
        leaf = key.rsplit(".", 1)[-1]
        same_leaf = [name for name in candidates if name.rsplit(".", 1)[-1] == leaf]
        if same_leaf or close:
            line += f"; did you mean {(same_leaf or close)[0]}?"
    return line


def dotted(node: DictConfig) -> dict[str, Any]:
    """Every leaf of the config ``node`` by dotted key (``scenario.channel.bandwidth_hz``)."""

    def walk(value: Any, prefix: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            return {prefix.rstrip("."): value}
        return {
            key: leaf
            for name, child in value.items()
            for key, leaf in walk(child, f"{prefix}{name}.").items()
        }

    return walk(OmegaConf.to_container(node), "")


def check_overrides(overrides: Sequence[str]) -> None:
    """Each override looks like ``key=value`` and does not choose the algorithm."""
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override must look like key=value, got {item!r}")
        if item.split("=", 1)[0].strip() == "algo":
            raise ConfigError("choose the algorithm with --algo, not algo=...")


def build_config(
    algo: str,
    preset: str | None = None,
    overrides: Sequence[str] = (),
    for_training: bool = True,
) -> TrainConfig:
    """Resolve algorithm preset, run preset and ``key=value`` overrides into a TrainConfig.

    ``for_training=False`` allows fixed policies (formations), which are only evaluated.

    Raises:
        ConfigError: unknown algorithm, preset or key, or a bad value (one line).
    """
    try:
        spec = get_algorithm(algo)
    except KeyError as error:
        raise ConfigError(str(error.args[0])) from error
    if not spec.trainable and for_training:
        raise ConfigError(
            f"{algo} is a fixed policy with nothing to train; use `uavcb evaluate {algo}`"
        )
    return _with_budget_and_overrides(lambda: _schema(spec), preset, overrides)


def _with_budget_and_overrides(
    base: Callable[[], DictConfig | ListConfig], preset: str | None, overrides: Sequence[str]
) -> TrainConfig:
    """The config node ``base()`` with the run budget ``preset`` and ``overrides`` merged on top.

    Raises:
        ConfigError: an unknown preset or key, or a bad value (one line).
    """
    if preset is not None and preset not in RUN_BUDGETS:
        raise ConfigError(f"preset must be one of {sorted(RUN_BUDGETS)}, got {preset!r}")
    check_overrides(overrides)
    try:
        node = base()
        if preset is not None:
            node = OmegaConf.merge(node, OmegaConf.create(RUN_BUDGETS[preset]))
        node = OmegaConf.merge(node, OmegaConf.from_dotlist(list(overrides)))
    except OmegaConfBaseException as error:
        raise ConfigError(one_line(error)) from error
    return _to_config(node)


def resume_request(
    run_dir: Path, preset: str | None = None, overrides: Sequence[str] = ()
) -> TrainConfig:
    """The saved config of ``run_dir`` with ``preset`` and ``overrides`` applied on top: what a
    resumed run is asked to continue with (keys not given keep their saved values).

    Raises:
        ConfigError: no or a corrupt ``config.yaml``, an unknown preset or key, a bad value.
    """
    saved = load_config(Path(run_dir) / "config.yaml")

    def base() -> DictConfig | ListConfig:
        return OmegaConf.merge(_schema(get_algorithm(saved.algo)), structured(saved))

    return _with_budget_and_overrides(base, preset, overrides)


def config_to_yaml(config: TrainConfig) -> str:
    """The resolved config as YAML."""
    return OmegaConf.to_yaml(OmegaConf.structured(config))


def load_config(path: Path) -> TrainConfig:
    """Read a ``config.yaml`` written by a run (validated against the schema).

    Raises:
        ConfigError: the file is missing, is not YAML of a mapping, or fails the schema; the
            message names the file.
    """
    where = f"{path}: "
    try:
        raw = OmegaConf.load(path)
    except (OSError, ValueError, OmegaConfBaseException) as error:
        raise ConfigError(f"cannot read {path}: {' '.join(str(error).split())}") from error
    except yaml.YAMLError as error:
        raise ConfigError(f"{where}not valid YAML ({type(error).__name__})") from error
    if not OmegaConf.is_dict(raw):
        raise ConfigError(f"{where}not a mapping of config keys")
    try:
        spec = get_algorithm(str(OmegaConf.select(raw, "algo")))
    except KeyError as error:
        raise ConfigError(where + str(error.args[0])) from error
    try:
        schema = _schema(spec)
        node = OmegaConf.merge(schema, _migrated(raw, schema))
    except OmegaConfBaseException as error:
        raise ConfigError(where + one_line(error)) from error
    return _to_config(node, where)


def make_env(config: TrainConfig, num_envs: int, seed: int) -> UVAAEnv:
    """An env of ``num_envs`` tasks for ``config``.

    Raises:
        ConfigError: ``config.device`` is a CUDA device and this machine has none.
    """
    if torch.device(config.device).type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device={config.device} but torch finds no CUDA device on this machine")
    return UVAAEnv(
        config.scenario,
        num_envs=num_envs,
        device=config.device,
        seed=seed,
        dtype=config.torch_dtype,
        config=config.env,
    )


def build_learner(
    config: TrainConfig, env: UVAAEnv, seeds: tuple[int, ...] | None = None
) -> Learner:
    """The learner of ``config.algo`` for ``env``'s sizes, seeded by ``config.seed`` (or, for
    a batched algorithm, a learner of one run per seed of ``seeds``)."""
    spec = EnvSpec(
        num_agents=env.num_agents,
        obs_dim=env.observation_dim,
        state_dim=env.state_dim,
        action_dim=ACTION_DIM,
        scenario=env.scenario,
        action_map=env.action_map,
    )
    return get_algorithm(config.algo).build(
        spec,
        config.learner,
        seed=config.seed if seeds is None else seeds,
        device=env.device,
        dtype=env.dtype,
    )


DataclassT = typing.TypeVar("DataclassT")
"""A config type (a dataclass) that :func:`override` returns unchanged in kind."""


def override(config: DataclassT, overrides: Sequence[str]) -> DataclassT:
    """``config`` (a frozen dataclass) with dotted ``key=value`` overrides applied and validated
    by the dataclass's own ``__post_init__``.

    Raises:
        InputError: an override that is not ``key=value``, an unknown key, a value of the wrong
            type or one the config rejects (one line naming the key).
    """
    if not overrides:
        return config
    if not dataclasses.is_dataclass(config):
        raise TypeError(f"overrides need a dataclass config, got {type(config).__name__}")
    for item in overrides:
        if "=" not in item:
            raise InputError(f"override must look like key=value, got {item!r}")
    try:
        node = OmegaConf.merge(structured(config), OmegaConf.from_dotlist(list(overrides)))
        result = to_dataclass(node)
    except OmegaConfBaseException as error:
        raise InputError(one_line(error)) from error
    except ValueError as error:  # the config's own validation
        raise InputError(str(error)) from error
    return result
