"""A preallocated ring buffer of joint transitions for off-policy learners (MADDPG).

One row is one joint transition of all N agents (one task's slot): named fields such as
``obs [N, O]``, ``actions [N, A]``, ``reward [N]`` and ``done []``. The storage is allocated once
on the learner's device; :meth:`ReplayBuffer.add` writes a whole batch with one indexed copy per
field, wrapping around and overwriting the oldest rows when full.

Rows are addressed by age: index ``k`` in ``[0, len)`` is the ``k``-th oldest stored row. Sampling
and :meth:`ReplayBuffer.state_dict` use this order, so a buffer restored from a checkpoint (laid
out from row 0) samples exactly the transitions the original would, although its ring starts
elsewhere.

Memory: ``capacity`` times the bytes of one row. The MADDPG learner at N = 16 (O = 38, A = 4,
float32, observation critic) stores obs, next_obs, actions and reward,
``2 * 16 * 38 + 16 * 4 + 16 = 1296`` floats = 5184 bytes, plus a 1-byte ``done``: 518.5 MB at its
default capacity of 1e5 rows, held in memory and written again into every checkpoint
(:meth:`ReplayBuffer.state_dict` stores the filled rows). With the state critic it also stores
state and next_state (S = 67): 13 761 bytes a row, 1.38 GB.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import Tensor

__all__ = ["ReplayBuffer"]


class ReplayBuffer:
    """Fixed-capacity FIFO storage of named tensor fields, sampled uniformly.

    Args:
        capacity: maximum number of rows; the oldest are overwritten beyond it.
        fields: per-row shape of each field by name, e.g. ``{"obs": (N, O), "done": ()}``.
        device: where the storage lives (the learner's device).
        dtype: floating dtype of the fields; ``dtypes`` overrides it per field
            (e.g. ``{"done": torch.bool}``).
    """

    def __init__(
        self,
        capacity: int,
        fields: Mapping[str, tuple[int, ...]],
        *,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
        dtypes: Mapping[str, torch.dtype] | None = None,
    ) -> None:
        if not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"capacity must be an integer >= 1, got {capacity!r}")
        unknown = set(dtypes or {}) - set(fields)
        if unknown:
            raise ValueError(f"dtypes names fields not in fields: {sorted(unknown)}")
        self.capacity = capacity
        self.device = torch.device(device)
        self.storage: dict[str, Tensor] = {
            name: torch.zeros(
                (capacity, *shape), dtype=(dtypes or {}).get(name, dtype), device=self.device
            )
            for name, shape in fields.items()
        }
        self.position = 0
        """Row the next transition is written to."""
        self.size = 0
        """Number of stored rows, ``<= capacity``."""

    def __len__(self) -> int:
        return self.size

    def _rows(self, index: Tensor) -> Tensor:
        """Storage rows of age indices ``index`` (``0`` = oldest)."""
        oldest = (self.position - self.size) % self.capacity
        return (oldest + index) % self.capacity

    def add(self, batch: Mapping[str, Tensor]) -> None:
        """Append ``B`` rows; past capacity the oldest rows are overwritten.

        Args:
            batch: every field, shaped ``[B, *field_shape]`` (any device and dtype; converted).
                With ``B > capacity`` only the last ``capacity`` rows are kept.
        """
        if set(batch) != set(self.storage):
            raise ValueError(
                f"batch fields {sorted(batch)} != buffer fields {sorted(self.storage)}"
            )
        sizes = {int(value.shape[0]) for value in batch.values()}
        if len(sizes) != 1:
            raise ValueError(f"batch fields have different lengths {sorted(sizes)}")
        count = sizes.pop()
        kept = min(count, self.capacity)
        skipped = count - kept
        rows = (self.position + skipped + torch.arange(kept, device=self.device)) % self.capacity
        for name, store in self.storage.items():
            value = batch[name][skipped:]
            if tuple(value.shape[1:]) != tuple(store.shape[1:]):
                raise ValueError(
                    f"batch[{name!r}] rows have shape {tuple(value.shape[1:])}, "
                    f"expected {tuple(store.shape[1:])}"
                )
            store[rows] = value.to(device=self.device, dtype=store.dtype)
        self.position = (self.position + count) % self.capacity
        self.size = min(self.size + count, self.capacity)

    def sample(self, batch_size: int, generator: torch.Generator) -> dict[str, Tensor]:
        """``batch_size`` rows drawn uniformly with replacement from the stored rows.

        Args:
            batch_size: rows to draw.
            generator: RNG of the draw (on the buffer's device); the same generator state gives
                the same rows.

        Returns:
            every field, ``[batch_size, *field_shape]``.
        """
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        age = torch.randint(
            self.size, (batch_size,), generator=generator, device=generator.device
        ).to(self.device)
        rows = self._rows(age)
        return {name: store[rows] for name, store in self.storage.items()}

    def ordered(self) -> dict[str, Tensor]:
        """Every stored row, oldest first: ``[len, *field_shape]`` per field (copies)."""
        rows = self._rows(torch.arange(self.size, device=self.device))
        return {name: store[rows] for name, store in self.storage.items()}

    def state_dict(self) -> dict[str, Any]:
        """The stored rows oldest first (not the empty capacity) and the capacity."""
        return {"capacity": self.capacity, "fields": self.ordered()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict` into a buffer of the same capacity and fields."""
        if state["capacity"] != self.capacity:
            raise ValueError(
                f"checkpoint buffer capacity {state['capacity']} != this buffer's {self.capacity}"
            )
        self.position = self.size = 0
        self.add(state["fields"])
