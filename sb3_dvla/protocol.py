"""The three-pool rule: choices on the validation pool, reported figures from the test pool, each model once.

- ``"train"`` variations train (RL rollouts, demonstrations);
- ``"validation"`` variations make every choice: SFT early stopping and weight averaging (on held-out demos of
  training variations), ``select-k``, continuation rounds, temperatures, recipe picks, "best model";
- ``"test"`` variations report: a figure on a results page comes from an evaluation on the test pool, and each
  model is evaluated there once (:class:`TestLedger`), so no choice can have looked at the episodes that report it.

:func:`check_choice_rows` is what a choosing function calls on the rows it chooses from, :func:`check_report_rows`
what a reporter calls on the rows it publishes. Every :class:`sb3_dvla.evaluation.EvalRow` records its pool; rows
written before pools had names carry none and read as ``"validation"`` (the pool then called ``"eval"``).
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import time
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sb3_dvla.checkpoints import atomic_write_bytes
from sb3_dvla.envs.seeding import pool_name

CHOICE_POOL = "validation"
REPORT_POOL = "test"


def row_pool(row: Any) -> str:
    """The pool an evaluation row (an ``EvalRow`` or its dict) came from; ``"validation"`` when it names none."""
    pool = row.get("pool") if isinstance(row, Mapping) else getattr(row, "pool", None)
    return pool_name(pool or CHOICE_POOL)


def check_choice_rows(rows: Iterable[Any], what: str) -> None:
    """Refuse to choose (``what``: e.g. "select-k") from rows of any pool but the validation pool.

    :raises ValueError: naming the pool and what to evaluate on instead.
    """
    pools = sorted({row_pool(r) for r in rows} - {CHOICE_POOL})
    if pools:
        raise ValueError(f"{what} chooses on the validation pool only, and these rows come from {pools}: evaluate on "
                         "seed_pool='validation' for the choice (the test pool only reports)")  # fmt: skip


def check_report_rows(rows: Iterable[Any], what: str) -> None:
    """Refuse to report (``what``: e.g. a page's table) rows of any pool but the test pool.

    :raises ValueError: naming the pool, which choices may have seen.
    """
    pools = sorted({row_pool(r) for r in rows} - {REPORT_POOL})
    if pools:
        raise ValueError(f"{what} reports test-pool figures only, and these rows come from {pools}, where choices "
                         "are made: evaluate the chosen model once on seed_pool='test'")  # fmt: skip


def model_fingerprint(model: Any) -> str:
    """The SHA-256 of a model's policy weights (names, shapes, dtypes and bytes, in order): the same weights give
    the same fingerprint, whatever file or folder they were loaded from. ``model``: an SB3 model (its ``policy``)
    or a torch module (e.g. a BC anchor)."""
    digest = hashlib.sha256()
    for name, tensor in getattr(model, "policy", model).state_dict().items():
        value = tensor.detach().cpu().contiguous()
        digest.update(f"{name}:{tuple(value.shape)}:{value.dtype}".encode())
        digest.update(value.numpy().tobytes())
    return digest.hexdigest()


class TestLedger:
    """A JSON file of the models evaluated on the test pool: ``{fingerprint: {"name", "at"}}``.

    :meth:`check` refuses a model already there before its test-pool evaluation starts, and :meth:`claim` records it
    once the evaluation is done, before anyone sees its figures, so a model is evaluated on the test pool once,
    whatever its file is called. An evaluation cut off before its claim revealed nothing and may run again.
    """

    __test__ = False  # not a pytest class

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def entries(self) -> dict[str, dict[str, Any]]:
        return json.loads(self.path.read_text()) if self.path.exists() else {}

    def check(self, model: Any, name: str) -> str:
        """``model``'s fingerprint, when it has no test-pool evaluation yet.

        :raises ValueError: if the same weights were evaluated on the test pool before.
        """
        fingerprint = model_fingerprint(model)
        first = self.entries().get(fingerprint)
        if first is not None:
            raise ValueError(f"{name}'s weights were evaluated on the test pool already (as {first['name']}, "
                             f"{first['at']}; ledger {self.path}): each model is evaluated there once. Report that "
                             "evaluation, or choose on the validation pool")  # fmt: skip
        return fingerprint

    @contextmanager
    def once(self, model: Any, name: str) -> Iterator[None]:
        """Around a test-pool evaluation of ``model``: :meth:`check` before it, :meth:`claim` after it (not when it
        raised: an evaluation cut off before its claim revealed nothing)."""
        self.check(model, name)
        yield
        self.claim(model, name)

    def claim(self, model: Any, name: str) -> str:
        """Record ``model`` (named ``name`` for the reader) as evaluated on the test pool; returns its fingerprint.

        :raises ValueError: if the same weights were evaluated on the test pool before.
        """
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path.with_name(self.path.name + ".lock"), "w") as lock:  # one writer at a time (POSIX)
            fcntl.flock(lock, fcntl.LOCK_EX)
            fingerprint = self.check(model, name)  # under the lock: another process may have claimed it
            entries = self.entries()
            entries[fingerprint] = dict(name=name, at=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
            atomic_write_bytes(self.path, json.dumps(entries, indent=1, sort_keys=True).encode())
        return fingerprint
