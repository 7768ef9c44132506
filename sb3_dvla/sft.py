"""Masked-diffusion SFT of ``DVLAPolicy`` on demonstration chunks (multi-task joint training).

The objective and its mask counts are in :mod:`sb3_dvla.sft_loop`. Chunks that run past an episode's end are
padded by repeating its last action (:mod:`sb3_dvla.data.samples`) and carry no loss. Only the denoiser and the
features extractor train; the value head is left to RL. With ``DVLAPolicy(normalize_observations=True)`` the
observation statistics are fitted on the training demos' observations first (:class:`sb3_dvla.ObsStandardizer`).
"""

from __future__ import annotations

import json
import math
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

from sb3_dvla.checkpoints import CheckpointFolder, CheckpointTimer, atomic_save, zip_path
from sb3_dvla.data.collect import METADATA_KEY, minari_root, require_dataset
from sb3_dvla.data.samples import (
    ChunkSamples,
    channels_first,
    load_chunk_samples,
    split_episodes,
    take_observations,
)
from sb3_dvla.data.views import View
from sb3_dvla.diffusion.checks import integer
from sb3_dvla.normalization import ObsStandardizer
from sb3_dvla.policy import DVLAPolicy
from sb3_dvla.sft_loop import EarlyStopping, SFTEpochs, WeightAverage, snapshot
from sb3_dvla.sft_plan import ProgressLines, SFTPlan, duration, stopping_text
from sb3_dvla.sft_resume import RESUME_FILE, SFTState, load_state, restore_rngs, run_key, save_state

DEFAULT_EPOCHS = 200  #: the epoch cap of ``SFTConfig(epochs=None)`` before ``min_updates`` raises it


@dataclass
class SFTConfig:
    """SFT settings."""

    #: the most passes over the training samples (early stopping usually ends sooner); None: DEFAULT_EPOCHS, raised
    #: to cover ``min_updates`` plus ``patience`` epochs. A number is a hard cap, even below ``min_updates``
    epochs: int | None = None
    batch_size: int = 256
    learning_rate: float = 1e-3  #: AdamW
    weight_decay: float = 0.01
    betas: tuple[float, float] = (0.9, 0.95)
    val_fraction: float = 0.1  #: share of *episodes* held out for validation
    train_steps: tuple[int, ...] = (1, 2, 4)  #: the K values whose sampler states the masks cover
    chunk_size: int = 8  #: H
    drop_partial_chunks: bool = False  #: train only on chunks that lie inside their episode
    max_episodes: int | None = None  #: demos used per dataset (the first ones); None = all
    #: the most gradient steps (minibatches) in all, a cap on the epochs (at least one epoch runs); None: no cap
    #: beyond ``epochs``
    max_updates: int | None = None
    #: the most minutes of training (wall clock, checked after each epoch); None: no limit. A run that this ends
    #: depends on the machine's speed (its zip records ``stopped_by="time"``)
    max_minutes: float | None = None
    #: epochs between checkpoints in ``<out>.checkpoints/`` (None: one per minute of training)
    checkpoint_every: int | None = None
    #: epoch checkpoints kept, the newest ones (0: none); ``best.zip``, the best validation epoch, is kept beside
    keep_checkpoints: int = 1
    #: seconds between progress lines when there is no progress bar (0: print nothing, not even the plan)
    report_every: float = 30.0
    #: early stopping: stop once the watched validation value has not improved for this many epochs and keep the
    #: weights of the best epoch (None or 0: train all ``epochs`` and keep the last; needs ``val_fraction > 0``)
    patience: int | None = 20
    #: what early stopping watches: ``"val_accuracy"`` (the masked tokens' argmax accuracy, higher is better) or
    #: ``"val_loss"`` (lower is better; on small datasets it bottoms out long before greedy success peaks)
    early_stopping_monitor: str = "val_accuracy"
    #: early stopping watches (and may end the run, keeping its best epoch) only from this many gradient steps on;
    #: ``epochs=None`` is raised to reach them plus ``patience`` epochs (on a few demos an epoch is a handful of
    #: minibatches and the validation set one or two episodes; 0: watch from the first epoch)
    min_updates: int = 4000
    #: a fresh policy standardises its observations with the training demos' statistics (ObsStandardizer) ...
    normalize_observations: bool = True
    obs_min_std: float = 0.05  #: ... with ``σ`` floored at this (observation units); see ObsStandardizer.min_std
    #: augmentation: std of Gaussian noise added to the policy's observation features on training minibatches
    #: (standardised units when the policy standardises; validation and the saved policy see no noise)
    obs_noise: float = 0.0
    #: augmentation of image observations: a random shift of up to this many pixels (DrQ,
    #: :func:`sb3_dvla.encoders.augment.random_shift`) on training minibatches (0: none)
    image_shift: int = 0
    #: ordinal soft targets: σ (in bins) of the Gaussian over neighbouring bins that replaces each one-hot target
    #: on training minibatches (0: plain cross-entropy; validation always scores the one-hot loss)
    target_sigma: float = 2.0
    #: keep the mean of the weights of the kept epoch and the epochs before it, this many in all (1: the kept
    #: epoch's own weights); smooths the epoch-to-epoch swings of greedy success that early stopping picks from
    average_last: int = 1
    #: the observation mode the demos are seen through and the model acts on: "state", "pixels" or
    #: "pixels+proprio" (image modes replay the demos to render them, :mod:`sb3_dvla.data.views`)
    obs_mode: str = "state"
    #: the task's instruction tokens instead of the one-hot task id (:mod:`sb3_dvla.envs.instructions`)
    instruction: bool = False
    #: augmentation of instructions (needs ``instruction``): each training minibatch shows every sample one of its
    #: task's training texts, the instruction or one of its three ``PHRASINGS``, drawn uniformly
    #: (:class:`sb3_dvla.encoders.rephrase.Rephrase`); never a held-out paraphrase. A fresh policy's embedding
    #: then holds the phrasings' words (``MultimodalTokens(instruction_phrasings=True)``)
    instruction_phrasings: bool = False
    camera: str | None = None  #: the camera of image modes (None: the suite's default)
    image_size: int = 64  #: the side of image observations in pixels
    seed: int = 0
    policy_kwargs: dict[str, Any] = field(default_factory=dict)  #: DVLAPolicy kwargs (n_bins, embed_dim, ...)

    @property
    def view(self) -> View:
        """The :class:`~sb3_dvla.data.views.View` of :attr:`obs_mode`, :attr:`instruction`, :attr:`camera` and
        :attr:`image_size`."""
        return View(self.obs_mode, self.instruction, self.camera, self.image_size)

    progress_bar: bool = True


def epoch_budget(config: SFTConfig, batches: int) -> tuple[int, int]:
    """``(epochs to train, the first epoch early stopping watches)`` at ``batches`` gradient steps per epoch.

    Early stopping watches from epoch ``w = ceil(min_updates / batches)`` on. ``epochs=None`` trains
    ``max(DEFAULT_EPOCHS, w + patience)`` epochs (``DEFAULT_EPOCHS`` when ``min_updates`` is 0); an explicit
    ``epochs = E`` trains at most ``E`` and watches from ``min(w, E)``, so the last epoch is always watched.
    """
    if config.epochs is not None and config.epochs < 1:
        raise ValueError(f"epochs must be >= 1 (or None: the default budget), got {config.epochs}")
    if config.min_updates < 0:
        raise ValueError(f"min_updates must be >= 0, got {config.min_updates}")
    watched = math.ceil(config.min_updates / batches)
    if config.epochs is not None:
        return config.epochs, min(watched, config.epochs)
    return max(DEFAULT_EPOCHS, (watched + (config.patience or 0)) if config.min_updates else 0), watched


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


def sft_policy_kwargs(config: SFTConfig) -> dict[str, Any]:
    """``DVLAPolicy`` kwargs of a fresh SFT model: ``config.policy_kwargs`` over the standardisation defaults
    (``normalize_observations``, ``min_std``), which a ``features_extractor_class`` of the user's turns off."""
    kwargs = dict(config.policy_kwargs)
    if config.instruction_phrasings:
        if not config.instruction:
            raise ValueError("instruction_phrasings augments instructions: it needs instruction=True")
        extractor = {**kwargs.get("features_extractor_kwargs", {}), "instruction_phrasings": True}
        kwargs["features_extractor_kwargs"] = extractor
    if not config.view.is_stored:  # Dict observations: the policy's MultimodalTokens tokens (or the user's)
        return kwargs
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
    make_kwargs: dict[str, Any] = {k: v for k, v in env_kwargs.items() if k != "fixed_task"}
    make_kwargs.update(config.view.make_kwargs(), chunk_size=config.chunk_size)
    venv = DummyVecEnv([lambda: gym.make(env_id, **make_kwargs)])
    if init is None:
        return PPO("DVLAPolicy", venv, seed=config.seed, policy_kwargs=sft_policy_kwargs(config), verbose=0)
    model = PPO.load(init, env=None)
    assert model.action_space.shape is not None
    if model.action_space.shape != venv.action_space.shape or model.observation_space != venv.observation_space:
        raise ValueError(
            f"{init} acts on {model.action_space.shape} chunks of {model.observation_space}, the data needs "
            f"{venv.action_space.shape} of {venv.observation_space}: use --chunk-size {model.action_space.shape[0]} "
            "and the observation mode it was trained on (--obs-mode, --instruction), or SFT a fresh model"
        )
    model.set_env(venv)
    return model


def check_samples_fit(samples: ChunkSamples, policy: DVLAPolicy, obs_space: gym.spaces.Space) -> None:
    """Raise a ``ValueError`` if the demos' action dims or (Box) observation shape differ from the policy's."""
    if samples.chunks.shape[-1] != policy.tokenizer.action_dim:
        raise ValueError(
            f"the data has {samples.chunks.shape[-1]}-dim actions, the policy {policy.tokenizer.action_dim}"
        )
    first = samples.observations if not isinstance(samples.observations, dict) else None
    if first is not None and first.shape[1:] != obs_space.shape:
        raise ValueError(
            f"the data's observations are {first.shape[1:]}, the env's {obs_space.shape}: the datasets "
            "come from different envs; SFT jointly only on datasets of one observation space"
        )


def sft_info(
    datasets: Sequence[str], envs: list[tuple[str, dict[str, Any]]], config: SFTConfig, epochs_run: int, best: int
) -> dict[str, Any]:
    """What an SFT zip records: datasets, the env it acts in (the first dataset's), config, epochs and tasks."""
    env_id, env_kwargs = envs[0]
    if len({eid for eid, _ in envs}) > 1:
        warnings.warn(
            f"datasets come from several env ids {sorted({e for e, _ in envs})}; the model acts in {env_id}",
            stacklevel=3,
        )
    tasks = [list(t) for t in sorted({(eid, kw.get("fixed_task")) for eid, kw in envs}, key=str)]  # [id, task]
    return dict(datasets=list(datasets), env_id=env_id, env_kwargs=env_kwargs, config=asdict(config),
                epochs_run=epochs_run, best_epoch=best, tasks=tasks)  # fmt: skip


def plan_sft(config: SFTConfig, n_train: int, n_val: int, episodes: int, seconds_per_step: float) -> SFTPlan:
    """The run's budget: :func:`epoch_budget`'s epochs, capped by ``max_updates`` (at least one epoch), and the
    time limit ``max_minutes``.

    :raises ValueError: for a ``max_updates`` below 1 or a ``max_minutes`` that is not positive.
    """
    steps = max(1, math.ceil(n_train / config.batch_size))  # gradient steps per epoch
    epochs, first_watched = epoch_budget(config, steps)
    limit = "epochs"
    if config.max_updates is not None:
        capped = max(1, integer("max_updates", config.max_updates, 1) // steps)
        if capped < epochs:
            epochs, first_watched, limit = capped, min(first_watched, capped), "max_updates"
    if config.max_minutes is not None and not config.max_minutes > 0:
        raise ValueError(f"max_minutes must be > 0 (or None: no limit), got {config.max_minutes}")
    seconds = None if config.max_minutes is None else 60.0 * config.max_minutes
    val_batches = math.ceil(n_val / config.batch_size)
    return SFTPlan(n_train, n_val, episodes, steps, epochs, first_watched, seconds, seconds_per_step, val_batches,
                   limit)  # fmt: skip


def resume(
    state: SFTState | None,
    policy: DVLAPolicy,
    epochs: SFTEpochs,
    rng: np.random.Generator,
    history: list[dict[str, float]],
    stopping: EarlyStopping | None,
    keep: WeightAverage | None,
    report: ProgressLines,
) -> int:
    """Load an interrupted run's ``state`` into this one (:mod:`sb3_dvla.sft_resume`); returns the first epoch
    to train (1 without a state)."""
    if state is None:
        return 1
    policy.load_state_dict(state.policy)
    epochs.optimizer.load_state_dict(state.optimizer)
    restore_rngs(state, rng)
    history[:] = state.history
    if stopping is not None:
        stopping.best = state.best
    if keep is not None and state.window is not None:
        keep.window.extend(state.window)
    report.start -= state.seconds  # time limits and the record count the earlier sessions' training too
    return state.epoch + 1


def save_best(model: PPO, checkpoints: CheckpointFolder, best: tuple[int, dict[str, th.Tensor]]) -> int:
    """Write ``best.zip`` with the best epoch's weights ``best = (epoch, state dict)``, then put the model's own
    weights back; returns that epoch."""
    policy = model.policy
    assert isinstance(policy, DVLAPolicy)
    current = snapshot(policy)
    policy.load_state_dict(best[1])
    checkpoints.save_best(model)
    policy.load_state_dict(current)
    return best[0]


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
    tasks, the gradient steps, what ended the run (``stopped_by``: ``early_stopping``, ``epochs``, ``max_updates``
    or ``time``) and its seconds. Before the first step it prints the plan (:class:`sb3_dvla.sft_plan.SFTPlan`:
    samples, steps, ETA); without a progress bar, a progress line every ``report_every`` seconds. Checkpoints
    (:class:`sb3_dvla.checkpoints.CheckpointFolder`, written atomically) go to ``<out>.checkpoints/``: the newest
    ``keep_checkpoints`` of ``epoch_<n>.zip``, and ``best.zip`` with early stopping.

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
    samples = load_chunk_samples(datasets, config.chunk_size, root=root, max_episodes=config.max_episodes,
                                 view=config.view)  # fmt: skip
    samples = samples._replace(observations=channels_first(samples.observations, model.observation_space))
    check_samples_fit(samples, policy, model.observation_space)
    envs = [(eid, {**kwargs, **config.view.make_kwargs()}) for eid, kwargs in envs]  # what the model acts in
    rng = np.random.default_rng(config.seed)
    th.manual_seed(config.seed)
    train_idx, val_idx = split_episodes(samples, config.val_fraction, rng)
    if config.drop_partial_chunks:
        full: np.ndarray = np.asarray(samples.valid.all(axis=1))
        train_idx, val_idx = train_idx[full[train_idx]], val_idx[full[val_idx]]
    extractor = policy.features_extractor
    if isinstance(extractor, ObsStandardizer) and not bool(extractor.fitted):  # a zip given as init keeps its own
        extractor.fit(take_observations(samples.observations, train_idx))
    epochs = SFTEpochs(
        policy,
        samples,
        rng,
        batch_size=config.batch_size,
        train_steps=config.train_steps,
        learning_rate=config.learning_rate,
        betas=config.betas,
        weight_decay=config.weight_decay,
        obs_noise=config.obs_noise,
        image_shift=config.image_shift,
        target_sigma=config.target_sigma,
        rephrase=config.instruction_phrasings,
    )
    logger = configure(str(tensorboard_log), ["tensorboard", "csv"]) if tensorboard_log else None
    history: list[dict[str, float]] = []
    why = f" (val_fraction={config.val_fraction}, {len(np.unique(samples.episode))} episodes)"
    stopping = EarlyStopping.for_run(config.patience, len(val_idx), why, config.early_stopping_monitor)
    plan = plan_sft(config, len(train_idx), len(val_idx), len(np.unique(samples.episode)),
                    epochs.seconds_per_step(train_idx))  # fmt: skip
    if config.report_every:
        monitor = config.early_stopping_monitor if stopping is not None else None
        print(plan.describe(stopping_text(monitor, plan.first_watched, config.patience, plan.steps_per_epoch)),
              flush=True)  # fmt: skip
    checkpoints = CheckpointFolder(f"{zip_path(out).with_suffix('')}.checkpoints", config.keep_checkpoints)
    due = CheckpointTimer(config.checkpoint_every)
    report = ProgressLines(plan, config.report_every if not config.progress_bar else 0.0)
    # None: each kept epoch's own weights, no copies (WeightAverage checks any other value)
    keep = WeightAverage(config.average_last) if config.average_last != 1 else None
    stopped_by, best_saved = plan.limit, None
    resume_path, run_id = checkpoints.folder / RESUME_FILE, run_key(datasets, config, init)
    first = resume(load_state(resume_path, run_id), policy, epochs, rng, history, stopping, keep, report)
    if first > 1 and config.report_every:
        print(f"resuming from {resume_path}: epoch {first - 1} done", flush=True)
    bar = tqdm(total=plan.max_updates, initial=(first - 1) * plan.steps_per_epoch, desc="sft", unit="step",
               disable=not config.progress_bar)  # fmt: skip
    for epoch in range(first, plan.epochs + 1):
        row = epochs.epoch(epoch, train_idx, val_idx)
        history.append(row)
        bar.update(plan.steps_per_epoch)
        if keep is not None:
            keep.push(policy)
        if logger is not None:
            for key, value in row.items():
                if key != "epoch":
                    logger.record(f"sft/{key}", value)
            logger.dump(step=epoch)
        stop = stopping is not None and epoch >= plan.first_watched and stopping.should_stop(epoch, row, policy, keep)
        if stop:
            stopped_by = "early_stopping"
        elif plan.max_seconds is not None and report.elapsed() >= plan.max_seconds:
            stop, stopped_by = True, "time"
        if due(epoch):
            checkpoints.save_epoch(model, epoch)
            if stopping is not None and stopping.best is not None and stopping.best[1] != best_saved:
                best_saved = save_best(model, checkpoints, stopping.best[1:])
            best = stopping.best if stopping is not None else None
            save_state(resume_path, run_id, SFTState(
                epoch, report.elapsed(), history, snapshot(policy), epochs.optimizer.state_dict(),
                dict(rng.bit_generator.state), th.random.get_rng_state(), best,
                list(keep.window) if keep is not None else None))  # fmt: skip
        report(epoch, row, stopping.best_value() if stopping is not None else None)
        if stop:
            break
    bar.close()
    if stopping is not None and stopping.best is not None:
        best_epoch = stopping.restore(policy)
    else:
        best_epoch = len(history)
        if keep is not None:
            policy.load_state_dict(keep.mean())
    resume_path.unlink(missing_ok=True)  # the run is over: nothing left to resume
    policy.set_training_mode(False)
    if policy.reference is not None:  # entropy_term="reference_kl": the SFT result is its own KL reference
        policy.reset_reference()
    info = sft_info(datasets, envs, config, len(history), best_epoch)
    info.update(gradient_steps=len(history) * plan.steps_per_epoch, stopped_by=stopped_by,
                seconds=round(report.elapsed(), 1))  # fmt: skip
    model.sft_info = info  # type: ignore[attr-defined]
    atomic_save(model, out)  # SB3 saves every model attribute: sft_info travels in the zip
    if config.report_every:
        print(f"SFT done: {len(history)} epochs ({len(history) * plan.steps_per_epoch} steps, ended by "
              f"{stopped_by}) in {duration(report.elapsed())}, epoch {best_epoch} kept", flush=True)  # fmt: skip
    return SFTResult(str(out), env_id, list(datasets), len(train_idx), len(val_idx), history, best_epoch)
