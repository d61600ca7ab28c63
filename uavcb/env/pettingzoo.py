"""PettingZoo ``ParallelEnv`` adapter of one UVAA task, for other MARL libraries.

A thin layer over :class:`~uavcb.env.core.UVAAEnv` with ``num_envs=1``: agents ``"uav_0"`` ..
``"uav_{N-1}"`` all act at once, observations are ``np.float32`` arrays, rewards Python floats.
One episode is one time slot, so every agent terminates after the first
:meth:`UVAAParallelEnv.step` and ``agents`` becomes empty, as PettingZoo asks.

Infos have one fixed schema per agent (:mod:`uavcb.env.schema`): the same keys and shapes at
``reset()`` and ``step()``, scalars as Python floats and vectors as float64 arrays; the outcome
keys are NaN at reset, the start keys are repeated at step, and ``global_state`` (float32
``[S]``) is the agent's own global state, agent-specific by default (what HATRPO-UCB's critic
reads; also :meth:`UVAAParallelEnv.global_state`). So TorchRL's ``PettingZooWrapper``, which
builds its info spec from the reset infos, sees every key it is later given.

Seeding:

* ``parallel_env(seed=s)`` seeds the task generator (a ``torch.Generator`` on the env's device)
  once; ``seed=None`` seeds it from the OS.
* ``reset(seed=s)`` reseeds that generator before drawing the task, ``reset()`` draws the next
  task of the stream: ``reset(seed=s)`` followed by k plain resets gives the same k + 1 tasks
  whatever came before, on the same device and dtype (CPU and CUDA streams differ).
* ``step`` draws no random numbers; the action and observation spaces have their own NumPy
  generators, seeded with ``space.seed(...)`` as in Gymnasium (``reset`` does not touch them).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
import torch
from pettingzoo import ParallelEnv

from uavcb.env import features, schema
from uavcb.env.core import ACTION_DIM, EnvConfig, Observation, Task, UVAAEnv
from uavcb.scenario import Scenario

__all__ = ["UVAAParallelEnv", "parallel_env"]

_FIGURE_SIZE_IN = (9.0, 4.0)
_FIGURE_DPI = 80


class UVAAParallelEnv(ParallelEnv[str, np.ndarray, np.ndarray]):
    """One task of the UVAA collaborative-beamforming game as a PettingZoo ``ParallelEnv``.

    Observation of agent i: ``Box(float32, [O])`` bounded by
    :func:`~uavcb.env.features.observation_bounds` (enhanced: ``O = 5 + 2 (N - 1) + 3``).
    Action: ``Box(float32, [4], 0, 1)``, ``(x, y, z, I)`` mapped affinely to the flight box and
    the excitation weight (values outside [0, 1] are clipped by the core env and counted in
    ``info["clipped_fraction"]``). :meth:`state` is the EP global state ``[4 N + 3]``;
    :meth:`global_state` (and ``info["global_state"]``) the agent's own, in
    :meth:`global_state_space`.

    Args:
        scenario: physical scenario; ``None`` = the paper's (16 UAVs).
        config: observation, global state and reward of the core env; ``None`` = HATRPO-UCB's.
        seed: seed of the task generator (see the module docstring); ``None`` = from the OS.
        render_mode: ``None``, ``"rgb_array"`` (:meth:`render` returns the picture) or
            ``"human"`` (drawn in a matplotlib window at reset, step and :meth:`render`, at
            most ``metadata["render_fps"]`` frames per second; needs an interactive backend).
        device: torch device of the core env.
        dtype: floating dtype of the core env (observations are returned as float32).
    """

    metadata: dict[str, Any] = {
        "render_modes": ["human", "rgb_array"],
        "render_fps": 4,
        "name": "uavcb_uvaa_v0",
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: Scenario | None = None,
        config: EnvConfig | None = None,
        seed: int | None = None,
        render_mode: str | None = None,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        self.core = UVAAEnv(
            scenario, num_envs=1, device=device, seed=seed, dtype=dtype, config=config
        )
        self.scenario = self.core.scenario
        self.render_mode = render_mode
        n = self.core.num_agents
        config = self.core.config
        self.possible_agents = [f"uav_{i}" for i in range(n)]
        self.agents: list[str] = []
        self.observation_spaces = {
            agent: schema.observation_box(config, n) for agent in self.possible_agents
        }
        self.action_spaces = {agent: schema.action_box() for agent in self.possible_agents}
        self.global_state_spaces = {
            agent: schema.state_box(config, n) for agent in self.possible_agents
        }
        self.state_space = schema.state_box(config, n, kind="ep")
        self._formation: tuple[torch.Tensor, torch.Tensor, Observation] | None = None
        """Positions ``[1, N, 3]``, weights ``[1, N]`` and observations of the current formation."""
        self._outcome: dict[str, float] | None = None
        self._window: Any = None

    def observation_space(self, agent: str) -> gymnasium.spaces.Space:
        """The observation ``Box`` of ``agent`` (the same object at every call)."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Space:
        """The action ``Box`` [0, 1]^4 of ``agent`` (the same object at every call)."""
        return self.action_spaces[agent]

    def global_state_space(self, agent: str) -> gymnasium.spaces.Space:
        """The ``Box`` of ``agent``'s own global state (:func:`~uavcb.env.schema.state_box`)."""
        return self.global_state_spaces[agent]

    # ------------------------------------------------------------------ episode
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start a new task: drawn from the scenario's distribution, or ``options["task"]``.

        Args:
            seed: reseeds the task generator first (module docstring).
            options: ``{"task": Task}`` plays the given task (start ``[N, 3]`` or ``[1, N, 3]``,
                weights ``[N]`` or ``[1, N]``, BS ``[3]`` or ``[1, 3]``, metres); other keys are
                ignored (PettingZoo's API test passes arbitrary options).

        Returns:
            Observations per agent and infos per agent (module docstring: the start keys
            ``start_position_m [3]``, ``start_weight``, ``bs_position_m [3]``, the outcome keys
            NaN and ``global_state [S]``).
        """
        task = None if options is None else options.get("task")
        if task is not None and not isinstance(task, Task):
            raise ValueError(f"options['task'] must be a uavcb.env.Task, got {type(task)}")
        observation = self.core.reset(seed=seed, task=task)
        task = self.core.task
        self.agents = list(self.possible_agents)
        self._formation = (task.start_positions, task.start_weights, observation)
        self._outcome = None
        infos = self._per_agent_infos(
            {**schema.agent_infos(task, None), "global_state": observation.state}
        )
        if self.render_mode == "human":
            self.render()
        return self._per_agent_obs(observation.obs), infos

    def step(
        self, actions: dict[str, np.ndarray]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Play the slot: every agent flies to its chosen point and sets its weight.

        Args:
            actions: one ``[4]`` array in [0, 1] per agent, for every agent of ``agents``.

        Returns:
            ``(obs, rewards, terminations, truncations, infos)`` per agent: observations of the
            new formation, rewards (paper Eq. 14), all terminated, none truncated, and infos
            (module docstring) holding the task, the agent's ``global_state`` in the new
            formation and the slot's outcome: the swarm's (``rate_bps``, ``gain``,
            ``total_energy_j``, ``bs_distance_m``, ``elevation_deg``, ``min_distance_m``,
            ``violated_pairs``, ``clipped_fraction``, ``reward/transmission``) and the agent's
            own (``energy_j``, ``flight_time_s``, ``position_m [3]``, ``weight`` and its
            ``reward/<term>``).
        """
        if not self.agents:
            raise RuntimeError("the episode is over: call reset() first")
        missing = [agent for agent in self.agents if agent not in actions]
        unknown = [agent for agent in actions if agent not in self.agents]
        if missing or unknown:
            raise ValueError(
                f"actions must be given for exactly the live agents; "
                f"missing {missing}, unknown {unknown}"
            )
        rows = []
        for agent in self.possible_agents:
            action = np.asarray(actions[agent], dtype=np.float64)
            if action.shape != (ACTION_DIM,):
                raise ValueError(
                    f"action of {agent} must have shape ({ACTION_DIM},), got {action.shape}"
                )
            rows.append(action)
        joint = torch.as_tensor(
            np.stack(rows)[None], dtype=self.core.dtype, device=self.core.device
        )
        result = self.core.step(joint)
        self._formation = (result.info["position_m"], result.info["weight"], result.observation)
        infos = self._per_agent_infos(
            {**schema.agent_infos(self.core.task, result.info), "global_state": result.state}
        )
        self._outcome = infos[self.possible_agents[0]]
        rewards = dict(zip(self.possible_agents, result.reward[0].double().tolist(), strict=True))
        obs = self._per_agent_obs(result.obs)
        terminations = dict.fromkeys(self.possible_agents, True)
        truncations = dict.fromkeys(self.possible_agents, False)
        self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _per_agent_obs(self, obs: torch.Tensor) -> dict[str, np.ndarray]:
        """``[1, N, O]`` tensor -> one float32 ``[O]`` array per agent."""
        array = obs[0].to(torch.float32).cpu().numpy()
        return {agent: array[i].copy() for i, agent in enumerate(self.possible_agents)}

    def _per_agent_infos(self, infos: dict[str, torch.Tensor]) -> dict[str, dict[str, Any]]:
        """``{key: [1, N, *shape]}`` -> one info dict per agent: scalars as floats, vectors as
        float64 arrays (``global_state`` float32)."""
        columns: dict[str, list[Any]] = {}
        for key, value in infos.items():
            dtype = torch.float32 if key == "global_state" else torch.float64
            value = value[0].to(dtype).cpu()
            columns[key] = value.tolist() if value.ndim == 1 else list(value.numpy().copy())
        return {
            agent: {key: column[i] for key, column in columns.items()}
            for i, agent in enumerate(self.possible_agents)
        }

    def state(self) -> np.ndarray:
        """EP global state of the current formation: every UAV's normalised (x, y, z, I) in
        index order and the reference point (``float32 [4 N + 3]``,
        :class:`~uavcb.env.features.StateLayout`), and a conditioned env's preference."""
        positions, weights, _ = self._current_formation()
        task = self.core.task
        geo = features.geometry(positions, task.bs_position, self.scenario, self.core.config.frame)
        obs = features.observe(
            self.core.config.observation_kind,
            positions,
            weights,
            task.bs_position,
            self.scenario,
            geo,
        )
        ep = features.global_state("ep", obs, positions, weights, geo, self.scenario)[0, 0]
        if task.energy_scale is not None:
            ep = torch.cat((ep, features.preference_feature(task.energy_scale)))
        return ep.to(torch.float32).cpu().numpy().copy()

    def global_state(self, agent: str) -> np.ndarray:
        """``agent``'s own global state of the current formation (``float32 [S]``, the kind of
        ``config.global_state``: agent-specific by default), as in ``info["global_state"]``."""
        observation = self._current_formation()[2]
        index = self.possible_agents.index(agent)
        return observation.state[0, index].to(torch.float32).cpu().numpy().copy()

    def _current_formation(self) -> tuple[torch.Tensor, torch.Tensor, Observation]:
        if self._formation is None:
            raise RuntimeError("call reset() before using the environment")
        return self._formation

    def close(self) -> None:
        """Close the ``"human"`` window, if one was opened."""
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """Draw the current formation: ``"rgb_array"`` returns the ``[H, W, 3]`` uint8 picture,
        ``"human"`` shows it in a matplotlib window and returns ``None``.

        Left: top view (x, y) of the flight box, UAVs coloured by excitation weight, an arrow
        toward the BS and the reference point. Right: side view along the BS bearing
        (horizontal distance toward the BS, z). After a step, the title shows rate, gain and
        energy. Drawn on an offscreen Agg canvas (no pyplot state, no display); ``"human"`` then
        shows that picture in one pyplot window, kept until :meth:`close`.
        """
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called without a render_mode; create the env with render_mode='rgb_array'"
            )
            return None
        image = self._draw()
        if self.render_mode == "rgb_array":
            return image
        import matplotlib.pyplot as plt

        if self._window is None:
            figure = plt.figure(figsize=_FIGURE_SIZE_IN, dpi=_FIGURE_DPI)
            axes = figure.add_axes((0.0, 0.0, 1.0, 1.0))
            axes.set_axis_off()
            self._window = (figure, axes.imshow(image))
        else:
            self._window[1].set_data(image)
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def _draw(self) -> np.ndarray:
        """``[H, W, 3]`` uint8 picture of the current formation (:meth:`render`)."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        positions, weights = (t[0].double().cpu().numpy() for t in self._current_formation()[:2])
        bs = self.core.task.bs_position[0].double().cpu().numpy()
        reference = (
            features.reference_point(self.core.task.bs_position, self.scenario)[0]
            .double()
            .cpu()
            .numpy()
        )
        sc = self.scenario
        half = sc.area_length_m / 2
        distance = float(np.linalg.norm(bs[:2]))
        below = abs(bs[0]) <= half and abs(bs[1]) <= half  # the BS stands under the box
        unit = bs[:2] / distance if distance > 0 else np.array([1.0, 0.0])
        height = max(sc.h_max_m - sc.h_min_m, 1.0)
        arrow = {"arrowstyle": "-|>", "color": "tab:red"}

        figure = Figure(figsize=_FIGURE_SIZE_IN, dpi=_FIGURE_DPI)
        canvas = FigureCanvasAgg(figure)
        top, side = figure.subplots(1, 2, gridspec_kw={"width_ratios": (1.0, 1.3)})
        colour = {
            "c": weights,
            "cmap": "viridis",
            "vmin": 0.0,
            "vmax": 1.0,
            "edgecolors": "black",
            "linewidths": 0.5,
            "s": 30,
            "zorder": 3,
        }
        reference_marker = {
            "marker": "X",
            "color": "tab:red",
            "markersize": 9,
            "linestyle": "",
            "zorder": 4,
        }

        top.add_patch(_rectangle((-half, -half), 2 * half, 2 * half))
        top.scatter(positions[:, 0], positions[:, 1], **colour)
        top.plot(*reference[:2], label="reference point", **reference_marker)
        if below:
            top.plot(
                *bs[:2],
                marker="^",
                color="tab:red",
                markersize=8,
                linestyle="",
                label="BS (on the ground)",
                zorder=4,
            )
            where = "BS under the box"
        else:
            top.annotate("", xy=tuple(0.9 * half * unit), xytext=(0.0, 0.0), arrowprops=arrow)
            azimuth_deg = math.degrees(math.atan2(unit[1], unit[0]))
            where = f"BS {distance / 1e3:.2f} km, azimuth {azimuth_deg:.0f} deg"
        margin = 0.1 * half
        top.set_xlim(-half - margin, half + margin)
        top.set_ylim(-half - margin, half + margin)
        top.set_aspect("equal")
        top.set_xlabel("x [m]")
        top.set_ylabel("y [m]")
        top.set_title(f"top view; {where}", fontsize=9)
        top.legend(loc="lower left", fontsize=7)

        along = positions[:, :2] @ unit
        reach = half * (abs(unit[0]) + abs(unit[1]))  # the box's extent along the bearing
        side.add_patch(_rectangle((-reach, sc.h_min_m), 2 * reach, sc.h_max_m - sc.h_min_m))
        points = side.scatter(along, positions[:, 2], **colour)
        side.plot(float(reference[:2] @ unit), reference[2], **reference_marker)
        if below:  # straight down to the BS
            side.annotate(
                "",
                xy=(distance, sc.h_min_m - 0.18 * height),
                xytext=(distance, sc.h_min_m - 0.02 * height),
                arrowprops=arrow,
            )
        else:
            side.annotate(
                "",
                xy=(1.15 * reach, sc.h_min_m + 0.5 * height),
                xytext=(0.75 * reach, sc.h_min_m + 0.5 * height),
                arrowprops=arrow,
            )
        side.set_xlim(-1.2 * reach, 1.2 * reach)
        side.set_ylim(sc.h_min_m - 0.2 * height, sc.h_max_m + 0.2 * height)
        side.set_xlabel("along the BS bearing [m]")
        side.set_ylabel("z [m]")
        side.set_title("side view", fontsize=9)
        figure.colorbar(points, ax=side, label="excitation weight I")

        title = f"{sc.num_uavs} UAVs"
        if self._outcome is not None:
            title += (
                f"   rate {self._outcome['rate_bps'] / 1e6:.3g} Mbit/s   "
                f"gain {self._outcome['gain']:.3g}   "
                f"energy {self._outcome['total_energy_j'] / 1e3:.3g} kJ"
            )
        figure.suptitle(title, fontsize=10)
        figure.tight_layout()
        canvas.draw()
        image = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        figure.clear()
        return image


def _rectangle(corner: tuple[float, float], width: float, height: float) -> Any:
    from matplotlib.patches import Rectangle

    return Rectangle(corner, width, height, fill=False, edgecolor="grey", linestyle="--")


def parallel_env(**kwargs: Any) -> UVAAParallelEnv:
    """The UVAA game as a PettingZoo ``ParallelEnv`` (keyword arguments of
    :class:`UVAAParallelEnv`: scenario, config, seed, render_mode, device, dtype)."""
    return UVAAParallelEnv(**kwargs)
