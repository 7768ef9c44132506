"""Resolve the number of denoising steps ``K`` per observation (fixed, or per task for hybrid decoding).

Shape legend: ``B`` batch, ``L`` tokens, ``K_max`` the largest ``K`` in use.

``denoising_steps`` is either an int (one ``K`` for every decision) or a mapping ``task_id -> K`` with an
optional ``"default"`` entry. The task id is read from the raw observation:

- Dict observations: ``obs[task_key]`` (default key ``"task_id"``), either a scalar id or a one-hot vector;
- Box observations: the one-hot block ``obs[..., task_slice[0]:task_slice[1]]``.

A one-hot block is read with ``argmax``, which survives ``VecNormalize`` (the hot entry is the only
positive one after centring). The ``K`` of every stored decision is recoverable from the stored path
itself (:attr:`sb3_dvla.diffusion.path.DenoisingPath.n_steps`), so replay never needs this resolver.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch as th

from sb3_dvla.diffusion.checks import integer
from sb3_dvla.diffusion.schedule import reveal_counts

StepsSpec = int | Mapping[int | str, int]


class DenoisingSteps:
    """Maps observations to per-row ``K`` and to the ``(B, K_max)`` table of reveal counts.

    :param spec: an int, or a mapping from task id (int, or a string of one) to ``K``, with optional
        ``"default"`` for tasks not listed.
    :param n_tokens: ``L``.
    :param schedule: schedule name, see :mod:`sb3_dvla.diffusion.schedule`.
    :param task_key: Dict-observation key holding the task id.
    :param task_slice: ``(start, stop)`` of the one-hot task block in a Box observation.
    :raises ValueError: for a K outside ``[1, L]``, a bad mapping key, or a mapping with nowhere to read a task id.
    """

    def __init__(
        self,
        spec: StepsSpec,
        n_tokens: int,
        schedule: str = "cosine",
        task_key: str = "task_id",
        task_slice: tuple[int, int] | None = None,
    ) -> None:
        self.task_key = task_key
        self.task_slice: tuple[int, int] | None = (int(task_slice[0]), int(task_slice[1])) if task_slice else None
        self.default: int | None
        if isinstance(spec, Mapping):
            per_task: dict[int, int] = {}
            default = None
            for key, value in spec.items():
                if key == "default":
                    default = integer("denoising_steps['default']", value)
                    continue
                try:
                    task = int(key)
                except (TypeError, ValueError):
                    raise ValueError(
                        f"denoising_steps keys must be integer task ids or 'default', got {key!r}"
                    ) from None
                per_task[task] = integer(f"denoising_steps[{key!r}]", value)
            if not per_task and default is None:
                raise ValueError("denoising_steps mapping is empty: give at least a 'default' K")
            self.per_task, self.default = per_task, default
        else:
            self.per_task, self.default = {}, integer("denoising_steps", spec)
        ks = sorted({*self.per_task.values(), *([self.default] if self.default is not None else [])})
        # Validates every K against L (raises for K < 1 or K > L).
        self._counts = {k: reveal_counts(n_tokens, k, schedule) for k in ks}
        self.max_steps = max(ks)
        table = th.zeros(self.max_steps + 1, self.max_steps, dtype=th.long)
        for k, counts in self._counts.items():
            table[k, :k] = th.tensor(counts)
        self.count_table = table  # (K_max + 1, K_max): row K is the schedule of a K-step path
        # task id -> K, -1 where a task has no K (only possible without a default)
        self._fill = self.default if self.default is not None else -1
        self._lookup = th.full((max(self.per_task, default=-1) + 1,), self._fill, dtype=th.long)
        for task, k in self.per_task.items():
            if task < 0:
                raise ValueError(f"task ids must be >= 0, got {task}")
            self._lookup[task] = k

    @property
    def is_per_task(self) -> bool:
        """Whether ``K`` depends on the observation."""
        return bool(self.per_task)

    def task_ids(self, obs: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
        """``(B,)`` int64 task ids read from a raw observation batch."""
        if isinstance(obs, dict):
            if self.task_key not in obs:
                fix = ("an instruction observation has no task id: decode every task with one K, e.g. "
                       "--policy-kwargs \"dict(denoising_steps=2)\"" if "instruction" in obs
                       else "set task_key= to the key holding the task id")  # fmt: skip
                raise ValueError(f"per-task denoising_steps reads obs[{self.task_key!r}], but the observation has "
                                 f"keys {sorted(obs)}; {fix}")  # fmt: skip
            raw = obs[self.task_key]
        else:
            if self.task_slice is None:
                raise ValueError(
                    "per-task denoising_steps with a Box observation needs task_slice=(start, stop), the "
                    "position of the one-hot task block in the observation"
                )
            raw = obs[..., self.task_slice[0] : self.task_slice[1]]
        raw = raw.reshape(raw.shape[0], -1)
        return raw.argmax(dim=-1) if raw.shape[-1] > 1 else raw[:, 0].round().long()

    def for_obs(self, obs: th.Tensor | dict[str, th.Tensor], batch_size: int, device: th.device) -> th.Tensor:
        """``(B,)`` int64 ``K`` for each observation."""
        if not self.is_per_task:
            assert self.default is not None
            return th.full((batch_size,), self.default, dtype=th.long, device=device)
        ids = self.task_ids(obs)
        lookup = self._lookup.to(ids.device)
        known = (ids >= 0) & (ids < lookup.numel())
        ks = th.where(known, lookup[ids.clamp(0, lookup.numel() - 1)], th.full_like(ids, self._fill))
        if bool((ks < 0).any()):
            raise ValueError(
                f"task ids {sorted(set(ids[ks < 0].tolist()))} have no entry in denoising_steps "
                f"{self.per_task}; add them or a 'default' K"
            )
        return ks

    def for_task(self, task_id: int | None) -> int:
        """``K`` of one task id (``None``: a single-task env, which uses the default).

        :raises ValueError: if the task has no ``K`` and there is no default.
        """
        k = self.per_task.get(task_id, self.default) if task_id is not None else self.default
        if k is None:
            raise ValueError(f"task {task_id} has no entry in denoising_steps {self.per_task} and there is no default")
        return k

    def counts(self, n_steps: th.Tensor) -> th.Tensor:
        """``(B, K_max)`` reveal counts for per-row ``K``."""
        return self.count_table.to(n_steps.device)[n_steps]

    def to_spec(self) -> StepsSpec:
        """The constructor argument, for save/load."""
        if not self.is_per_task:
            assert self.default is not None
            return self.default
        spec: dict[int | str, int] = {task: k for task, k in self.per_task.items()}
        if self.default is not None:
            spec["default"] = self.default
        return spec
