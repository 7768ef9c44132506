"""The pieces of the SFT loop: mask counts, the masked-token loss, one epoch, early stopping and weight averaging.

Shape legend: ``B`` batch, ``L = H·D`` tokens, ``V`` bins, ``K`` denoising steps.

Objective (masked-token cross-entropy, MaskGIT / MDLM style): a demonstrated chunk is tokenized to ``x_0``; a
masked count ``m`` is drawn; ``m`` random positions are replaced by ``[MASK]`` giving ``x̃``; the loss is

    ℓ = - (1 / m) Σ_{i masked} log p_θ(x_0^i | x̃, s).

Mask counts follow the states the sampler visits: draw ``K`` uniformly from ``train_steps`` (e.g. 1, 2, 4), then a
step ``k`` uniformly in ``[0, K)``, and mask ``m = L - Σ_{j<k} n_j`` positions, the count still masked when step
``k`` of a ``K``-step schedule runs. Every K-step decoding state count is thus covered, the fully masked first pass
included. Padded positions (past an episode's end) are masked and predicted like the others but carry no loss.

Ordinal soft targets (``target_sigma = σ > 0``, training minibatches only): a token is a bin of an ordered action
axis, so the one-hot target of bin ``x_0^i`` is replaced by ``q(v) ∝ exp(-(v - x_0^i)² / (2σ²))`` over the ``V``
bins, and ``ℓ = -(1 / m) Σ_{i masked} Σ_v q(v) log p_θ(v | x̃, s)``. A prediction one bin off then costs less than
one far off, as in an MSE regression (HL-Gauss-style label smoothing). Validation scores the one-hot loss.
"""

from __future__ import annotations

import time
import warnings
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space

from sb3_dvla.data.samples import ChunkSamples, batch_obs
from sb3_dvla.diffusion.schedule import reveal_counts
from sb3_dvla.encoders.pretrained import FeatureMemo, frozen_feature_memo
from sb3_dvla.policy import DVLAPolicy


def mask_counts(n_tokens: int, train_steps: Sequence[int], size: int, rng: np.random.Generator) -> np.ndarray:
    """``(size,)`` masked counts ``m`` drawn as in the module docstring (each in ``[1, L]``)."""
    # table[j, k]: tokens revealed before step k of a train_steps[j]-step schedule (zero-padded past its K)
    table = np.zeros((len(train_steps), max(train_steps)), dtype=np.int64)
    for j, k in enumerate(train_steps):
        table[j, :k] = np.concatenate([[0], np.cumsum(reveal_counts(n_tokens, k))[:-1]])
    ks = rng.integers(len(train_steps), size=size)
    steps = rng.integers(0, np.asarray(train_steps)[ks])
    return n_tokens - table[ks, steps]


def ordinal_targets(tokens: th.Tensor, n_bins: int, sigma: float) -> th.Tensor:
    """``(B, L, V)`` soft targets ``q(v) ∝ exp(-(v - x_0)² / (2σ²))`` of the ``(B, L)`` bins ``x_0`` (rows sum to 1)."""
    bins = th.arange(n_bins, device=tokens.device, dtype=th.float32)  # (V,)
    distance = bins - tokens.unsqueeze(-1).to(th.float32)  # (B, L, V)
    return (-0.5 * (distance / sigma) ** 2).softmax(-1)


def masked_token_loss(
    policy: DVLAPolicy,
    obs: Any,
    tokens: th.Tensor,
    n_masked: th.Tensor,
    valid: th.Tensor,
    obs_noise: float = 0.0,
    target_sigma: float = 0.0,
) -> tuple[th.Tensor, th.Tensor]:
    """Cross-entropy on ``n_masked`` random positions per row, and the argmax accuracy there.

    With ``obs_noise = s > 0`` the observation features ``f`` are replaced by ``f + s ε``, ``ε ~ N(0, I)``
    (augmentation; ``f`` is standardised when the policy standardises its observations). With
    ``target_sigma = σ > 0`` the targets are the ordinal soft targets ``q`` of the module docstring.

    :param obs: observation batch (tensor or dict of tensors), as the policy takes it.
    :param tokens: ``(B, L)`` int64 demonstrated tokens ``x_0``.
    :param n_masked: ``(B,)`` masked counts.
    :param valid: ``(B, L)`` bool, false on padding past the episode end (no loss there).
    :param obs_noise: ``s``, the augmentation noise's std (0: none).
    :param target_sigma: ``σ`` in bins (0: one-hot targets).
    """
    b, n_tokens = tokens.shape
    rank = th.rand(b, n_tokens, device=tokens.device).argsort(dim=1).argsort(dim=1)  # random position ranks
    masked = rank < n_masked.unsqueeze(1)  # (B, L)
    x = th.where(masked, th.full_like(tokens, policy.denoiser.mask_id), tokens)
    features = policy.extract_features(obs)
    assert isinstance(features, th.Tensor)
    if obs_noise > 0:
        features = features + obs_noise * th.randn_like(features)  # (B, F)
    logits, _ = policy.denoiser(policy.denoiser.condition(features), x)  # (B, L, V)
    if target_sigma > 0:
        nll = -(ordinal_targets(tokens, logits.shape[-1], target_sigma) * logits.log_softmax(-1)).sum(-1)  # (B, L)
    else:
        nll = th.nn.functional.cross_entropy(logits.transpose(1, 2), tokens, reduction="none")  # (B, L)
    scored = masked & valid
    loss = ((nll * scored).sum(1) / scored.sum(1).clamp(min=1)).mean()
    accuracy = ((logits.argmax(-1) == tokens) & scored).sum() / scored.sum().clamp(min=1)
    return loss, accuracy


def shift_images(obs: Any, space: spaces.Space, pad: int) -> Any:
    """``obs`` with every image key (SB3's ``is_image_space``) randomly shifted by up to ``pad`` pixels
    (:func:`sb3_dvla.encoders.augment.random_shift`); other keys, and non-``Dict`` observations, as they are."""
    from sb3_dvla.encoders.augment import random_shift

    if not isinstance(obs, dict) or not isinstance(space, spaces.Dict):
        return obs
    return {k: random_shift(v, pad) if is_image_space(space[k], check_channels=False) else v for k, v in obs.items()}


def instruction_rephrase(policy: DVLAPolicy) -> Any:
    """The :class:`~sb3_dvla.encoders.rephrase.Rephrase` of a policy whose instruction embedding holds the
    training phrasings' words.

    :raises ValueError: for a policy without instructions, or one whose embedding lacks those words (a zip
        trained without ``instruction_phrasings``), saying what to change.
    """
    from sb3_dvla.encoders.rephrase import Rephrase
    from sb3_dvla.encoders.words import WordTokens

    encoders = getattr(policy.features_extractor, "encoders", {})
    words = encoders["instruction"] if "instruction" in encoders else None  # noqa: SIM401 (an nn.ModuleDict)
    if not isinstance(words, WordTokens):
        raise ValueError("instruction_phrasings augments instructions: the policy reads none (use --instruction)")
    if not words.phrasings:
        raise ValueError("instruction_phrasings needs an instruction embedding that holds the phrasings' words: "
                         "this policy (an --init zip trained without them?) has none; SFT a fresh model, or pass "
                         "policy_kwargs=dict(features_extractor_kwargs=dict(instruction_phrasings=True))")  # fmt: skip
    return Rephrase()


class SFTEpochs:
    """One pass of masked-token SFT over a set of sample indices (AdamW on the actor, gradients clipped at 1).

    Each minibatch masks ``n`` of the ``L`` tokens (:func:`mask_counts`) and minimises the cross-entropy of the
    masked, valid ones (:func:`masked_token_loss`).
    """

    def __init__(
        self,
        policy: DVLAPolicy,
        samples: ChunkSamples,
        rng: np.random.Generator,
        *,
        batch_size: int,
        train_steps: Sequence[int],
        learning_rate: float,
        betas: tuple[float, float] = (0.9, 0.999),
        weight_decay: float = 0.0,
        obs_noise: float = 0.0,
        target_sigma: float = 0.0,
        image_shift: int = 0,
        rephrase: bool = False,
    ) -> None:
        self.policy, self.samples, self.rng = policy, samples, rng
        #: instruction augmentation on training minibatches only (:class:`~sb3_dvla.encoders.rephrase.Rephrase`)
        self.rephrase = instruction_rephrase(policy) if rephrase else None
        self.obs_noise = obs_noise  #: augmentation noise on training minibatches only
        self.image_shift = int(image_shift)  #: random image shift in pixels on training minibatches only
        self.target_sigma = target_sigma  #: ordinal soft targets' σ in bins, training minibatches only
        self.batch_size, self.train_steps = batch_size, tuple(train_steps)
        self.tokens = policy.tokenizer.encode(samples.chunks)  # (N, L)
        self.valid = np.repeat(samples.valid, policy.tokenizer.action_dim, axis=1)  # (N, H) -> (N, L)
        self.params = policy.actor_parameters()
        self.optimizer = th.optim.AdamW(self.params, lr=learning_rate, betas=betas, weight_decay=weight_decay)
        self.memo: dict[int, FeatureMemo] = {}  #: frozen image encoders' features of the demo frames

    def epoch(self, epoch: int, train_idx: np.ndarray, val_idx: np.ndarray) -> dict[str, float]:
        """Train on a fresh permutation of ``train_idx``, then score ``val_idx``: the epoch's logged row."""
        start = time.perf_counter()
        train_loss, train_acc = self.run(self.rng.permutation(train_idx), train=True)
        seconds = time.perf_counter() - start
        row = dict(epoch=epoch, train_loss=train_loss, train_accuracy=train_acc, epoch_seconds=seconds,
                   samples_per_second=len(train_idx) / seconds)  # fmt: skip
        if len(val_idx):
            row["val_loss"], row["val_accuracy"] = self.run(val_idx, train=False)
        return row

    def seconds_per_step(self, train_idx: np.ndarray, repeats: int = 3) -> float:
        """The median time of a training minibatch's forward and backward pass (no optimizer step; the gradients
        are cleared and both random streams restored, so the run that follows is the one it would have been)."""
        torch_state, numpy_state = th.random.get_rng_state(), self.rng.bit_generator.state
        policy = self.policy
        policy.set_training_mode(True)
        times = []
        for _ in range(repeats + 1):  # the first call warms up
            start = time.perf_counter()
            self.batch_loss(train_idx[: self.batch_size], train=True)[0].backward()
            times.append(time.perf_counter() - start)
        self.optimizer.zero_grad()
        th.random.set_rng_state(torch_state)
        self.rng.bit_generator.state = numpy_state
        return float(np.median(times[1:]))

    def batch_loss(self, batch: np.ndarray, train: bool) -> tuple[th.Tensor, th.Tensor]:
        """:func:`masked_token_loss` of one minibatch with freshly drawn mask counts (training minibatches: with the
        augmentation noise and the soft targets)."""
        policy = self.policy
        n_masked = th.as_tensor(mask_counts(policy.tokenizer.n_tokens, self.train_steps, len(batch), self.rng))
        obs = batch_obs(self.samples.observations, batch, policy.device)
        if train and self.image_shift:
            obs = shift_images(obs, policy.observation_space, self.image_shift)
        if train and self.rephrase is not None:
            obs = {**obs, "instruction": self.rephrase(obs["instruction"], self.rng)}
        return masked_token_loss(
            policy,
            obs,
            th.as_tensor(self.tokens[batch]),
            n_masked,
            th.as_tensor(self.valid[batch]),
            obs_noise=self.obs_noise if train else 0.0,
            target_sigma=self.target_sigma if train else 0.0,
        )

    def run(self, index: np.ndarray, train: bool) -> tuple[float, float]:
        """Minibatches of ``index`` in order; ``train`` steps the optimizer. Returns the mean loss and accuracy.
        Without image shifts a frozen pretrained image encoder computes each frame's features once
        (:func:`~sb3_dvla.encoders.pretrained.frozen_feature_memo`)."""
        if self.image_shift:
            return self._run(index, train)
        with frozen_feature_memo(self.policy, self.memo):
            return self._run(index, train)

    def _run(self, index: np.ndarray, train: bool) -> tuple[float, float]:
        self.policy.set_training_mode(train)
        losses, accs, weights = [], [], []
        for start in range(0, len(index), self.batch_size):
            batch = index[start : start + self.batch_size]
            with th.set_grad_enabled(train):
                loss, acc = self.batch_loss(batch, train)
            if train:
                self.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.params, 1.0)
                self.optimizer.step()
            losses.append(loss.item())
            accs.append(acc.item())
            weights.append(len(batch))
        return float(np.average(losses, weights=weights)), float(np.average(accs, weights=weights))


#: what early stopping may watch: the validation row's key and whether lower is better
MONITORS = {"val_loss": True, "val_accuracy": False}


class EarlyStopping:
    """Stop after ``patience`` epochs without a better ``monitor`` value (a lower validation loss, or a higher
    validation token accuracy on the masked positions); :meth:`restore` loads the best epoch."""

    def __init__(self, patience: int, monitor: str = "val_loss") -> None:
        if monitor not in MONITORS:
            raise ValueError(f"monitor must be one of {sorted(MONITORS)}, got {monitor!r}")
        self.patience, self.monitor = patience, monitor
        self.best: tuple[float, int, dict[str, th.Tensor]] | None = None  # (score, epoch, weights); lower is better

    @classmethod
    def for_run(
        cls, patience: int | None, n_val: int, why_no_val: str = "", monitor: str = "val_loss"
    ) -> EarlyStopping | None:
        """``None`` when ``patience`` is 0 / None, or (with a warning) when there are no validation samples."""
        patience = patience or None
        if patience is not None and patience < 0:
            raise ValueError(f"patience must be >= 1 (or 0 / None: train all epochs), got {patience}")
        if patience is not None and not n_val:
            warnings.warn(
                f"no validation episodes{why_no_val}: early stopping is off, all epochs train and the last is kept",
                stacklevel=3,
            )
            return None
        return None if patience is None else cls(patience, monitor)

    def should_stop(
        self, epoch: int, row: dict[str, float], policy: DVLAPolicy, keep: WeightAverage | None = None
    ) -> bool:
        """Record epoch ``epoch``'s validation ``row``; true once ``patience`` epochs passed without a better one.

        :param keep: the weights to keep when this epoch is the best: ``keep.mean()`` (default: the policy's own).
        """
        score = row[self.monitor] if MONITORS[self.monitor] else -row[self.monitor]
        if self.best is None or score < self.best[0]:
            self.best = (score, epoch, keep.mean() if keep is not None else snapshot(policy))
            return False
        return epoch - self.best[1] >= self.patience

    def best_value(self) -> tuple[float, int] | None:
        """``(the best watched value, its epoch)`` so far, in the metric's own sign (None before any epoch)."""
        if self.best is None:
            return None
        return (self.best[0] if MONITORS[self.monitor] else -self.best[0]), self.best[1]

    def restore(self, policy: DVLAPolicy) -> int:
        """Load the best epoch's weights into ``policy``; returns that epoch."""
        assert self.best is not None, "restore() before any epoch"
        policy.load_state_dict(self.best[2])
        return self.best[1]


def snapshot(policy: DVLAPolicy) -> dict[str, th.Tensor]:
    """A detached copy of the policy's state dict (what a later optimizer step cannot change)."""
    return {k: v.detach().clone() for k, v in policy.state_dict().items()}


class WeightAverage:
    """The mean of the policy's weights over the last ``n`` epochs (the epoch that ends each one included):

        θ̄_e = (1 / m) Σ_{j = e − m + 1}^{e} θ_j,   m = min(n, e)

    over floating-point tensors (integer buffers: epoch ``e``'s). ``n = 1`` is the epoch's own weights."""

    def __init__(self, n: int) -> None:
        if int(n) != n or n < 1:
            raise ValueError(f"average_last must be an integer >= 1 (1: no averaging), got {n!r}")
        self.window: deque[dict[str, th.Tensor]] = deque(maxlen=int(n))

    def push(self, policy: DVLAPolicy) -> None:
        """Add the policy's weights after an epoch."""
        self.window.append(snapshot(policy))

    def mean(self) -> dict[str, th.Tensor]:
        """``θ̄`` over the epochs pushed so far (at most ``n``)."""
        last = self.window[-1]
        return {
            k: th.stack([w[k] for w in self.window]).mean(0) if v.is_floating_point() else v.clone()
            for k, v in last.items()
        }
