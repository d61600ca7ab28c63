"""A preallocated ring buffer of joint transitions for off-policy learners (MADDPG), holding R
runs' transitions side by side.

One row is one joint transition of all N agents (one task's slot) for each of the R runs: named
fields such as ``obs [R, N, O]``, ``actions [R, N, A]``, ``reward [R, N]`` and ``done [R]``
(per run ``[N, O]``, ... ``[]``). The storage is allocated once on the learner's device;
:meth:`ReplayBuffer.add` writes a whole run-major batch (``[R B, ...]``, run ``r``'s B
transitions rows ``r B .. r B + B - 1``) with one indexed copy per field, wrapping around and
overwriting the oldest rows when full. The runs add the same number of transitions at every
step, so they fill and wrap together.

Rows are addressed by age: index ``k`` in ``[0, len)`` is the ``k``-th oldest stored row. Each
run samples its own ages from its own generator (what it draws alone), and
:meth:`ReplayBuffer.state_dict` saves one run's rows in this order, so a buffer restored from a
checkpoint (laid out from row 0) samples exactly the transitions the original would, although its
ring starts elsewhere; a run's saved buffer is the one a buffer of that run alone saves.

Memory: ``capacity`` times R times the bytes of one run's row. The MADDPG learner at N = 16
(O = 38, A = 4, float32, observation critic) stores obs, next_obs, actions and reward,
``2 * 16 * 38 + 16 * 4 + 16 = 1296`` floats = 5184 bytes, plus a 1-byte ``done``: 518.5 MB per
run at its default capacity of 1e5 rows, held in memory and written again into every checkpoint
(:meth:`ReplayBuffer.state_dict` stores the filled rows). With the state critic it also stores
state and next_state (S = 67): 13 761 bytes a row, 1.38 GB per run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import Tensor

__all__ = ["ReplayBuffer"]


class ReplayBuffer:
    """Fixed-capacity FIFO storage of named tensor fields for R runs, sampled uniformly per run.

    Args:
        capacity: maximum number of rows (of every run); the oldest are overwritten beyond it.
        fields: per-row shape of each field by name for one run, e.g.
            ``{"obs": (N, O), "done": ()}``.
        runs: R, the runs whose transitions the buffer holds (storage ``[capacity, R, *shape]``).
        device: where the storage lives (the learner's device).
        dtype: floating dtype of the fields; ``dtypes`` overrides it per field
            (e.g. ``{"done": torch.bool}``).
    """

    def __init__(
        self,
        capacity: int,
        fields: Mapping[str, tuple[int, ...]],
        *,
        runs: int = 1,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
        dtypes: Mapping[str, torch.dtype] | None = None,
    ) -> None:
        if not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"capacity must be an integer >= 1, got {capacity!r}")
        if not isinstance(runs, int) or runs < 1:
            raise ValueError(f"runs must be an integer >= 1, got {runs!r}")
        unknown = set(dtypes or {}) - set(fields)
        if unknown:
            raise ValueError(f"dtypes names fields not in fields: {sorted(unknown)}")
        self.capacity, self.runs = capacity, runs
        self.device = torch.device(device)
        self.storage: dict[str, Tensor] = {
            name: torch.zeros(
                (capacity, runs, *shape), dtype=(dtypes or {}).get(name, dtype), device=self.device
            )
            for name, shape in fields.items()
        }
        self.position = 0
        """Row the next transition is written to."""
        self.size = 0
        """Number of stored rows (of each run), ``<= capacity``."""

    def __len__(self) -> int:
        return self.size

    def _rows(self, index: Tensor) -> Tensor:
        """Storage rows of age indices ``index`` (``0`` = oldest)."""
        oldest = (self.position - self.size) % self.capacity
        return (oldest + index) % self.capacity

    def add(self, batch: Mapping[str, Tensor]) -> None:
        """Append ``B`` rows to every run; past capacity the oldest rows are overwritten.

        Args:
            batch: every field, run-major ``[R B, *field_shape]`` (any device and dtype;
                converted). With ``B > capacity`` only each run's last ``capacity`` rows are
                kept.
        """
        if set(batch) != set(self.storage):
            raise ValueError(
                f"batch fields {sorted(batch)} != buffer fields {sorted(self.storage)}"
            )
        sizes = {int(value.shape[0]) for value in batch.values()}
        if len(sizes) != 1:
            raise ValueError(f"batch fields have different lengths {sorted(sizes)}")
        total = sizes.pop()
        if total % self.runs:
            raise ValueError(f"batch of {total} rows: not {self.runs} runs' rows")
        count = total // self.runs
        kept = min(count, self.capacity)
        skipped = count - kept
        rows = (self.position + skipped + torch.arange(kept, device=self.device)) % self.capacity
        for name, store in self.storage.items():
            value = batch[name].unflatten(0, (self.runs, count))[:, skipped:]
            if tuple(value.shape[2:]) != tuple(store.shape[2:]):
                raise ValueError(
                    f"batch[{name!r}] rows have shape {tuple(value.shape[2:])}, "
                    f"expected {tuple(store.shape[2:])}"
                )
            store[rows] = value.transpose(0, 1).to(device=self.device, dtype=store.dtype)
        self.position = (self.position + count) % self.capacity
        self.size = min(self.size + count, self.capacity)

    def sample(self, batch_size: int, generators: Sequence[torch.Generator]) -> dict[str, Tensor]:
        """``batch_size`` rows of each run drawn uniformly with replacement from its stored rows.

        Args:
            batch_size: rows to draw per run.
            generators: each run's RNG of the draw (on the buffer's device); run ``r`` draws its
                ages from ``generators[r]`` as a buffer of that run alone draws them, so the same
                generator state gives the same rows.

        Returns:
            every field, ``[batch_size, R, *field_shape]`` (sample ``k`` of each run side by
            side: run ``r``'s ``[batch_size, *field_shape]`` is ``[:, r]``).
        """
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        if len(generators) != self.runs:
            raise ValueError(f"{len(generators)} generators for a buffer of {self.runs} runs")
        ages = torch.stack(
            [
                torch.randint(self.size, (batch_size,), generator=g, device=g.device).to(
                    self.device
                )
                for g in generators
            ],
            dim=1,
        )
        rows = self._rows(ages)  # [batch_size, R]
        runs = torch.arange(self.runs, device=self.device)
        return {name: store[rows, runs] for name, store in self.storage.items()}

    def ordered(self, run: int = 0) -> dict[str, Tensor]:
        """Every stored row of run ``run``, oldest first: ``[len, *field_shape]`` per field
        (copies)."""
        rows = self._rows(torch.arange(self.size, device=self.device))
        return {name: store[rows, run] for name, store in self.storage.items()}

    def state_dict(self, run: int = 0) -> dict[str, Any]:
        """Run ``run``'s stored rows oldest first (not the empty capacity) and the capacity: what
        a buffer of that run alone saves."""
        if not 0 <= run < self.runs:
            raise ValueError(f"run={run}: this buffer holds {self.runs} runs")
        return {"capacity": self.capacity, "fields": self.ordered(run)}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict` into a buffer of one run of the same capacity and
        fields."""
        self.load_run_state_dicts([state])

    def load_run_state_dicts(self, states: Sequence[Mapping[str, Any]]) -> None:
        """Restore one :meth:`state_dict` per run, in run order (the runs hold as many rows)."""
        if len(states) != self.runs:
            raise ValueError(f"{len(states)} states for a buffer of {self.runs} runs")
        for state in states:
            if state["capacity"] != self.capacity:
                raise ValueError(
                    f"checkpoint buffer capacity {state['capacity']} != this buffer's "
                    f"{self.capacity}"
                )
        self.position = self.size = 0
        self.add(
            {name: torch.cat([state["fields"][name] for state in states]) for name in self.storage}
        )
