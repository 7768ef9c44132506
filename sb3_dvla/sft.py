"""Masked-diffusion SFT of ``DVLAPolicy`` on demonstration chunks (multi-task joint training).

Shape legend: ``B`` batch, ``L = H·D`` tokens, ``V`` bins, ``K`` denoising steps.

Objective (masked-token cross-entropy, MaskGIT / MDLM style): a demonstrated chunk is tokenized to ``x_0``; a
masked count ``m`` is drawn; ``m`` random positions are replaced by ``[MASK]`` giving ``x̃``; the loss is

    ℓ = - (1 / m) Σ_{i masked} log p_θ(x_0^i | x̃, s).

Mask counts follow the states the sampler visits: draw ``K`` uniformly from ``train_steps`` (e.g. 1, 2, 4), then a
step ``k`` uniformly in ``[0, K)``, and mask ``m = L - Σ_{j<k} n_j`` positions, the count still masked when step
``k`` of a ``K``-step schedule runs. Every K-step decoding state count is thus covered, the fully masked first pass
included. Chunks that run past an episode's end are padded by repeating its last action (``sb3_dvla.data.samples``);
padded positions are masked and predicted like the others but carry no loss. Only the denoiser and the features
extractor train; the value head is left to RL. With ``DVLAPolicy(normalize_observations=True)`` the observation
statistics are fitted on the training demos' observations first (:class:`sb3_dvla.ObsStandardizer`).
"""

from __future__ import annotations

import json
import time
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_dvla.data.collect import METADATA_KEY, minari_root, require_dataset
from sb3_dvla.data.samples import ChunkSamples, load_chunk_samples, take_observations
from sb3_dvla.diffusion.schedule import reveal_counts
from sb3_dvla.normalization import ObsStandardizer
from sb3_dvla.policy import DVLAPolicy


@dataclass
class SFTConfig:
    """SFT settings."""

    epochs: int = 200  #: the most passes over the training samples (early stopping usually ends sooner)
    batch_size: int = 256
    learning_rate: float = 1e-3  #: AdamW
    weight_decay: float = 0.01
    betas: tuple[float, float] = (0.9, 0.95)
    val_fraction: float = 0.1  #: share of *episodes* held out for validation
    train_steps: tuple[int, ...] = (1, 2, 4)  #: the K values whose sampler states the masks cover
    chunk_size: int = 8  #: H
    drop_partial_chunks: bool = False  #: train only on chunks that lie inside their episode
    max_episodes: int | None = None  #: demos used per dataset (the first ones); None = all
    checkpoint_every: int = 1  #: epochs between checkpoints
    #: early stopping: stop once the validation loss has not improved for this many epochs and keep the weights
    #: of the best epoch (None or 0: train all ``epochs`` and keep the last; needs ``val_fraction > 0``)
    patience: int | None = 10
    #: a fresh policy standardises its observations with the training demos' statistics (ObsStandardizer) ...
    normalize_observations: bool = True
    obs_min_std: float = 0.05  #: ... with ``σ`` floored at this (observation units); see ObsStandardizer.min_std
    seed: int = 0
    policy_kwargs: dict[str, Any] = field(default_factory=dict)  #: DVLAPolicy kwargs (n_bins, embed_dim, ...)
    progress_bar: bool = True


@dataclass
class SFTResult:
    """What :func:`train_sft` produced."""

    model_path: str
    env_id: str
    datasets: list[str]
    n_train: int
    n_val: int
    history: list[dict[str, float]]
    best_epoch: int  #: the epoch whose weights were saved (the last one without early stopping)

    @property
    def kept(self) -> dict[str, float]:
        """The history row of the saved weights."""
        return self.history[self.best_epoch - 1]


def dataset_env(dataset_id: str, root: str | Path) -> tuple[str, dict[str, Any]]:
    """``(env_id, env_kwargs)`` recorded by ``sb3-dvla collect`` in a dataset's metadata."""
    import minari

    require_dataset(root, dataset_id)
    with minari_root(Path(root)):
        meta = json.loads(minari.load_dataset(dataset_id).storage.metadata[METADATA_KEY])
    return meta["env_id"], meta["env_kwargs"]


def mask_counts(n_tokens: int, train_steps: Sequence[int], size: int, rng: np.random.Generator) -> np.ndarray:
    """``(size,)`` masked counts ``m`` drawn as in the module docstring (each in ``[1, L]``)."""
    tables = [np.concatenate([[0], np.cumsum(reveal_counts(n_tokens, k))[:-1]]) for k in train_steps]
    ks = rng.integers(len(train_steps), size=size)
    steps = rng.integers(0, np.asarray(train_steps)[ks])
    revealed_before = np.array([tables[i][s] for i, s in zip(ks, steps, strict=True)])
    return n_tokens - revealed_before


def masked_token_loss(
    policy: DVLAPolicy, obs: Any, tokens: th.Tensor, n_masked: th.Tensor, valid: th.Tensor
) -> tuple[th.Tensor, th.Tensor]:
    """Cross-entropy on ``n_masked`` random positions per row, and the argmax accuracy there.

    :param obs: observation batch (tensor or dict of tensors), as the policy takes it.
    :param tokens: ``(B, L)`` int64 demonstrated tokens ``x_0``.
    :param n_masked: ``(B,)`` masked counts.
    :param valid: ``(B, L)`` bool, false on padding past the episode end (no loss there).
    """
    b, n_tokens = tokens.shape
    rank = th.rand(b, n_tokens, device=tokens.device).argsort(dim=1).argsort(dim=1)  # random position ranks
    masked = rank < n_masked.unsqueeze(1)  # (B, L)
    x = th.where(masked, th.full_like(tokens, policy.denoiser.mask_id), tokens)
    features = policy.extract_features(obs)
    assert isinstance(features, th.Tensor)
    logits, _ = policy.denoiser(policy.denoiser.condition(features), x)  # (B, L, V)
    nll = th.nn.functional.cross_entropy(logits.transpose(1, 2), tokens, reduction="none")  # (B, L)
    scored = masked & valid
    loss = ((nll * scored).sum(1) / scored.sum(1).clamp(min=1)).mean()
    accuracy = ((logits.argmax(-1) == tokens) & scored).sum() / scored.sum().clamp(min=1)
    return loss, accuracy


def split_episodes(
    samples: ChunkSamples, val_fraction: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Train / validation sample indices, holding out a ``val_fraction`` share of whole *episodes*."""
    episodes = np.unique(samples.episode)
    n_val = round(val_fraction * len(episodes)) if len(episodes) > 1 else 0
    val_episodes = rng.choice(episodes, size=n_val, replace=False) if n_val else np.array([], dtype=int)
    is_val = np.isin(samples.episode, val_episodes)
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def batch_obs(observations: Any, index: np.ndarray, device: th.device | str = "cpu") -> Any:
    """Rows ``index`` of the samples' observations as tensors (a dict of them for Dict observations)."""
    rows = take_observations(observations, index)
    if isinstance(rows, dict):
        return {k: th.as_tensor(v, device=device) for k, v in rows.items()}
    return th.as_tensor(rows, device=device)


def sft_policy_kwargs(config: SFTConfig) -> dict[str, Any]:
    """``DVLAPolicy`` kwargs of a fresh SFT model: ``config.policy_kwargs`` over the standardisation defaults
    (``normalize_observations``, ``min_std``), which a ``features_extractor_class`` of the user's turns off."""
    kwargs = dict(config.policy_kwargs)
    if not config.normalize_observations or "features_extractor_class" in kwargs:
        return kwargs
    if not kwargs.get("normalize_observations", True):  # the user's own False
        return kwargs
    extractor = {"min_std": config.obs_min_std, **kwargs.get("features_extractor_kwargs", {})}
    return {"normalize_observations": True, **kwargs, "features_extractor_kwargs": extractor}


def build_model(env_id: str, env_kwargs: dict[str, Any], config: SFTConfig, init: str | Path | None) -> PPO:
    """A PPO(DVLAPolicy) model on the chunked env of the data, fresh or loaded from ``init``.

    :raises ValueError: if ``init``'s chunk layout differs from the data's.
    """
    # the model's env only fixes the spaces: drop the per-task pin of one-env-per-task datasets
    make_kwargs = {k: v for k, v in env_kwargs.items() if k != "fixed_task"} | {"chunk_size": config.chunk_size}
    venv = DummyVecEnv([lambda: gym.make(env_id, **make_kwargs)])
    if init is None:
        return PPO("DVLAPolicy", venv, seed=config.seed, policy_kwargs=sft_policy_kwargs(config), verbose=0)
    model = PPO.load(init, env=None)
    assert model.action_space.shape is not None
    if model.action_space.shape != venv.action_space.shape or model.observation_space != venv.observation_space:
        raise ValueError(
            f"{init} acts on {model.action_space.shape} chunks of {model.observation_space}, the data needs "
            f"{venv.action_space.shape} of {venv.observation_space}: use --chunk-size {model.action_space.shape[0]} "
            "or SFT a fresh model"
        )
    model.set_env(venv)
    return model


def train_sft(
    datasets: Sequence[str],
    out: str | Path,
    *,
    root: str | Path = "datasets",
    config: SFTConfig | None = None,
    init: str | Path | None = None,
    tensorboard_log: str | Path | None = None,
) -> SFTResult:
    """Masked-token SFT of a ``DVLAPolicy`` on one or many Minari datasets; saves an SB3 model zip.

    The zip opens with ``PPO.load`` and RL continues from it; ``model.sft_info`` records the datasets, env and
    tasks. Checkpoints after every epoch go to ``<out>.checkpoints/epoch_<n>.zip``.

    :param datasets: Minari dataset ids (from ``sb3-dvla collect``); all must share observation and action spaces.
    :param out: the model zip to write.
    :param root: Minari datasets root.
    :param init: an existing model zip to continue from.
    :param tensorboard_log: folder for TensorBoard/CSV logs (``sft/train_loss``, ``sft/val_accuracy``, ...).
    :raises ValueError: if the datasets' spaces differ from each other or from ``init``.
    """
    from tqdm.auto import tqdm

    config = config or SFTConfig()
    envs = [dataset_env(d, root) for d in datasets]
    env_id, env_kwargs = envs[0]
    model = build_model(env_id, env_kwargs, config, init)
    policy = model.policy
    assert isinstance(policy, DVLAPolicy)
    samples = load_chunk_samples(datasets, config.chunk_size, root=root, max_episodes=config.max_episodes)
    if samples.chunks.shape[-1] != policy.tokenizer.action_dim:
        raise ValueError(
            f"the data has {samples.chunks.shape[-1]}-dim actions, the policy {policy.tokenizer.action_dim}"
        )
    obs_space = model.observation_space
    first = samples.observations if not isinstance(samples.observations, dict) else None
    if first is not None and first.shape[1:] != obs_space.shape:
        raise ValueError(
            f"the data's observations are {first.shape[1:]}, the env's {obs_space.shape}: the datasets "
            "come from different envs; SFT jointly only on datasets of one observation space"
        )
    tokens_all = policy.tokenizer.encode(samples.chunks)  # (N, L)
    valid_all = np.repeat(samples.valid, policy.tokenizer.action_dim, axis=1)  # (N, H) -> (N, L)
    rng = np.random.default_rng(config.seed)
    th.manual_seed(config.seed)
    train_idx, val_idx = split_episodes(samples, config.val_fraction, rng)
    if config.drop_partial_chunks:
        full: np.ndarray = np.asarray(samples.valid.all(axis=1))
        train_idx, val_idx = train_idx[full[train_idx]], val_idx[full[val_idx]]
    extractor = policy.features_extractor
    if isinstance(extractor, ObsStandardizer) and not bool(extractor.fitted):  # a zip given as init keeps its own
        extractor.fit(take_observations(samples.observations, train_idx))
    params = policy.actor_parameters()
    optimizer = th.optim.AdamW(params, lr=config.learning_rate, betas=config.betas, weight_decay=config.weight_decay)
    logger = configure(str(tensorboard_log), ["tensorboard", "csv"]) if tensorboard_log else None
    checkpoints = Path(f"{Path(out).with_suffix('')}.checkpoints")
    checkpoints.mkdir(parents=True, exist_ok=True)
    device = policy.device
    history: list[dict[str, float]] = []
    patience = config.patience or None
    if patience is not None and patience < 0:
        raise ValueError(f"patience must be >= 1 (or 0 / None: train all epochs), got {patience}")
    if patience is not None and not len(val_idx):
        warnings.warn(
            f"no validation episodes (val_fraction={config.val_fraction}, {len(np.unique(samples.episode))} episodes): "
            "early stopping is off, all epochs train and the last is kept",
            stacklevel=2,
        )
        patience = None
    best: tuple[float, int, dict[str, th.Tensor]] | None = None  # (val loss, epoch, weights)

    def run(index: np.ndarray, train: bool) -> tuple[float, float]:
        policy.set_training_mode(train)
        losses, accs, weights = [], [], []
        for start in range(0, len(index), config.batch_size):
            batch = index[start : start + config.batch_size]
            n_masked = th.as_tensor(mask_counts(policy.tokenizer.n_tokens, config.train_steps, len(batch), rng))
            with th.set_grad_enabled(train):
                loss, acc = masked_token_loss(
                    policy,
                    batch_obs(samples.observations, batch, device),
                    th.as_tensor(tokens_all[batch]),
                    n_masked,
                    th.as_tensor(valid_all[batch]),
                )
            if train:
                optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(params, 1.0)
                optimizer.step()
            losses.append(loss.item())
            accs.append(acc.item())
            weights.append(len(batch))
        return float(np.average(losses, weights=weights)), float(np.average(accs, weights=weights))

    for epoch in tqdm(range(1, config.epochs + 1), desc="sft", disable=not config.progress_bar):
        start = time.perf_counter()
        train_loss, train_acc = run(rng.permutation(train_idx), train=True)
        seconds = time.perf_counter() - start
        row = dict(
            epoch=epoch,
            train_loss=train_loss,
            train_accuracy=train_acc,
            epoch_seconds=seconds,
            samples_per_second=len(train_idx) / seconds,
        )
        if len(val_idx):
            row["val_loss"], row["val_accuracy"] = run(val_idx, train=False)
        history.append(row)
        if logger is not None:
            for key, value in row.items():
                if key != "epoch":
                    logger.record(f"sft/{key}", value)
            logger.dump(step=epoch)
        if epoch % config.checkpoint_every == 0:
            model.save(checkpoints / f"epoch_{epoch}.zip")
        if patience is not None:
            if best is None or row["val_loss"] < best[0]:
                best = (row["val_loss"], epoch, {k: v.detach().clone() for k, v in policy.state_dict().items()})
            elif epoch - best[1] >= patience:
                break
    if best is not None:  # early stopping keeps the best validation epoch
        policy.load_state_dict(best[2])
    best_epoch = best[1] if best is not None else len(history)
    policy.set_training_mode(False)
    # SB3 saves every model attribute: sft_info travels in the zip
    model.sft_info = dict(  # type: ignore[attr-defined]
        datasets=list(datasets),
        env_id=env_id,
        env_kwargs=env_kwargs,
        config=asdict(config),
        epochs_run=len(history),
        best_epoch=best_epoch,
        tasks=[list(t) for t in sorted({(eid, kw.get("fixed_task")) for eid, kw in envs}, key=str)],  # [id, task]
    )
    if len({eid for eid, _ in envs}) > 1:
        warnings.warn(
            f"datasets come from several env ids {sorted({e for e, _ in envs})}; the model acts in {env_id}",
            stacklevel=2,
        )
    model.save(out)
    return SFTResult(str(out), env_id, list(datasets), len(train_idx), len(val_idx), history, best_epoch)
