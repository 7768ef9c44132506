"""Single-task SFT settings on Meta-World tasks, against the continuous BC anchor on the same demos and episodes.

For each task (a Meta-World task name such as ``reach-v3``, or a Fetch id such as ``FetchPickAndPlace-v4``) and
each ``--demos`` count ``n``: the first ``n`` scripted-expert demos (``collect_demos``, reset seeds 0..n-1,
training pool, kept on success), then for each SFT setting one ``train_sft`` run (chunk 8, masks for K in
{1, 2, 4}, seed 0) and the continuous BC anchor (``sb3_dvla.bc``, defaults, seed 0) on the same demos.
Evaluation: the shared harness, evaluation pool, ``--episodes`` per task, 10 envs, seed 0 (so every model sees
the same variations), K = 2 greedy and sampled for DVLA, greedy for the anchor (it is deterministic). Cells
already in the result file are skipped, so the script resumes.

    python benchmarks/sft_sweep.py [--tasks reach-v3,push-v3,assembly-v3,basketball-v3,plate-slide-v3]
        [--settings default,lr1e-3-e40,...] [--demos 50] [--episodes 50] [--out benchmarks/results/sft_sweep]
    python benchmarks/sft_sweep.py --tasks FetchPickAndPlace-v4,FetchPush-v4 --settings default --out ...
    python benchmarks/sft_sweep.py --tasks reach-v3,push-v3 --settings default --demos 10,50,200   # demo curve
    python benchmarks/sft_sweep.py --tasks basketball-v3 --settings es-acc20,soft2 --seeds 1,2   # SFT seeds

``--seeds``: training seeds (default 0) of the settings and of the BC anchor (``BCConfig.seed``); seed ``s > 0``
of a setting is stored as setting ``<name>@s<s>`` (the evaluation episodes are the same for every seed), and the
page adds a per-setting mean over the seeds run.

``--rebuild-models``: on a checkout without ``<out>/models/`` (it is not committed), retrain the requested
recorded cells (DVLA and BC anchor) whose model is missing and check that each scores its recorded per-episode
outcomes.

Writes ``<out>/cells.json`` (every cell: task, demos, setting, greedy, sampled, train / val loss, seconds) and
``<out>/results.md`` (per demo count: setting x task table with the average, the anchor row first; with
several counts, a demos x task table of the anchor and each setting).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from common import machine  # benchmarks/common.py

ROOT = Path(__file__).resolve().parents[1]


def norm_floor(min_std: float) -> dict[str, Any]:
    """DVLAPolicy kwargs: observations standardised in the policy with ``σ`` floored at ``min_std``."""
    return dict(normalize_observations=True, features_extractor_kwargs=dict(min_std=min_std))


TASKS = ("reach-v3", "push-v3", "assembly-v3", "basketball-v3", "plate-slide-v3")  # the last three: not in MT10
# the settings before early stopping and in-policy standardisation became the defaults state both switches off
OFF = dict(patience=None, normalize_observations=False)
PIXELS = dict(obs_mode="pixels+proprio", instruction=True)  #: the observation mode of the pixel settings
ENCODERS = {"kp": "cnn-keypoints", "effnet": "efficientnet-lite0", "effnet-ft": "efficientnet-lite0-finetune"}
"""``pixels-instr-table-<suffix>``: the table-camera pixel defaults with another ``MultimodalTokens`` image encoder
(``cnn-keypoints``: 16 spatial-softmax keypoints beside the grid tokens; ImageNet EfficientNet-Lite0 from its wheel,
frozen or fine-tuned)."""


def pixel_setting(image_encoder: str = "cnn", words: str = "learned", **overrides: Any) -> dict[str, Any]:
    """The table-camera pixel defaults (``pixels-instr-table``) with an image encoder, an instruction embedding
    (``MultimodalTokens(instruction_embedding=...)``) and other SFT overrides."""
    setting = {**PIXELS, "camera": "table", "target_sigma": 2.0, "min_updates": 4000, "image_shift": 4, **overrides}
    extractor = {"image_encoder": image_encoder} if image_encoder != "cnn" else {}
    extractor |= {"instruction_embedding": words} if words != "learned" else {}
    if extractor:
        setting["policy_kwargs"] = dict(features_extractor_kwargs=extractor)
    return setting


SETTINGS: dict[str, dict[str, Any]] = {  # SFTConfig overrides; policy_kwargs for DVLAPolicy
    "lr3e-4-e20-old-default": dict(learning_rate=3e-4, epochs=20, **OFF),
    "lr1e-3-e40": dict(learning_rate=1e-3, epochs=40, **OFF),
    "lr1e-3-e100": dict(learning_rate=1e-3, epochs=100, **OFF),
    "lr1e-3-e40-norm": dict(learning_rate=1e-3, epochs=40, patience=None, policy_kwargs=norm_floor(0.0)),
    "lr1e-3-e100-norm": dict(learning_rate=1e-3, epochs=100, patience=None, policy_kwargs=norm_floor(0.0)),
    # σ floored at 1 cm / 5 cm: features that barely move in the demos are not magnified (ObsStandardizer.min_std)
    **{
        f"lr1e-3-e{e}-norm-floor{f}": dict(
            learning_rate=1e-3, epochs=e, patience=None, policy_kwargs=norm_floor(float(f))
        )
        for e in (40, 100)
        for f in ("0.01", "0.05")
    },
    # early stopping on the validation loss (10 epochs' patience, best epoch kept) inside a 200-epoch budget
    "lr1e-3-e200-es10-norm-floor0.05": dict(
        learning_rate=1e-3, epochs=200, patience=10, early_stopping_monitor="val_loss", policy_kwargs=norm_floor(0.05)
    ),
    "lr1e-3-e200-es10": dict(
        learning_rate=1e-3, epochs=200, patience=10, early_stopping_monitor="val_loss", normalize_observations=False
    ),
    # candidates on top of the defaults: noise on the standardised observation (augmentation), more conditioning
    # tokens, a wider and deeper transformer, stronger weight decay
    "obs-noise0.1": dict(obs_noise=0.1),
    "obs-noise0.3": dict(obs_noise=0.3),
    "cond4": dict(policy_kwargs=dict(n_cond_tokens=4)),
    "e128-l4": dict(policy_kwargs=dict(embed_dim=128, n_layers=4)),
    "wd0.1": dict(weight_decay=0.1),
    # early stopping on the validation token accuracy: on FetchPickAndPlace the validation loss is lowest at
    # epoch 69 while greedy success still rises to epoch 200-300 (0.26 at 50, 0.52 at 200; sft_epoch_probe.py)
    "es-acc20": dict(early_stopping_monitor="val_accuracy", patience=20),
    "es-acc20-e128-l4": dict(
        early_stopping_monitor="val_accuracy", patience=20, policy_kwargs=dict(embed_dim=128, n_layers=4)
    ),
    # an odd bin count puts a bin centre at 0: with 64 bins "hold still" decodes to +-1/64 of the action range
    # (29 % / 32 % of FetchPickAndPlace's expert x / y actions lie within that of 0; sft_epoch_probe.py)
    "es-acc20-v65": dict(early_stopping_monitor="val_accuracy", patience=20, policy_kwargs=dict(n_bins=65)),
    # FetchPickAndPlace's 1,153 training chunks make 5 minibatches an epoch: es-acc20 ran into the 200-epoch cap
    "es-acc20-e400": dict(early_stopping_monitor="val_accuracy", patience=20, epochs=400),
    # no stop before 2,000 gradient steps: push-v3 from 10 demos stopped at epoch 42 (4 minibatches an epoch)
    "es-acc20-min2000": dict(early_stopping_monitor="val_accuracy", patience=20, min_updates=2000),
    # ordinal soft targets (a Gaussian over neighbouring bins, σ in bins): a near miss costs less than a far one,
    # as in the continuous BC anchor's MSE, which beats the one-hot loss on FetchPickAndPlace from 50 demos
    "soft1": dict(target_sigma=1.0),
    "soft2": dict(target_sigma=2.0),
    "soft4": dict(target_sigma=4.0),
    # soft2 kept epoch 2 on reach-v3 / FetchPickAndPlace from 10 demos (a 1-episode validation set): watch from
    # 2,000 gradient steps on
    "soft2-min2000": dict(target_sigma=2.0, min_updates=2000),
    # soft2-min2000 kept the last or nearly last epoch on Fetch (FetchPickAndPlace 420 of 420, 408 / 411 of 420 at
    # seeds 1 / 2): its validation accuracy was still rising when early stopping first looked
    "soft2-min4000": dict(target_sigma=2.0, min_updates=4000),
    # the defaults with the weights averaged over the kept epoch and the 19 before it: the DART MT10 joint model's
    # reach-v3 greedy success swings between epochs, and early stopping keeps one epoch (docs/sft_anchors.md)
    "soft2-min4000-avg20": dict(target_sigma=2.0, min_updates=4000, average_last=20),
    # a ReLU MLP between the standardised observation and the conditioning map (the BC anchor's 256 x 256 trunk)
    "mlp256": dict(policy_kwargs=dict(features_extractor_kwargs=dict(hidden=(256, 256)))),
    "soft2-mlp256": dict(target_sigma=2.0, policy_kwargs=dict(features_extractor_kwargs=dict(hidden=(256, 256)))),
    # MT10 only (its observations end with the 10-dim one-hot task id): explicit task conditioning, a per-task copy
    # of the standardised observation (ObsStandardizer(task_dims=10)), so that the conditioning map is per task;
    # and the MLP encoder, in which the one-hot and the state interact before the conditioning map
    "soft2-min4000-task": dict(
        target_sigma=2.0, min_updates=4000, policy_kwargs=dict(features_extractor_kwargs=dict(task_dims=10))
    ),
    # 10x the default AdamW weight decay (0.01), on top of the defaults: regularisation for 10 demos per task
    "soft2-min4000-wd0.1": dict(target_sigma=2.0, min_updates=4000, weight_decay=0.1),
    "soft2-min4000-mlp256": dict(
        target_sigma=2.0, min_updates=4000, policy_kwargs=dict(features_extractor_kwargs=dict(hidden=(256, 256)))
    ),
    # the ordinal output head (a discretised Gaussian over the ordered bins added to the free logits): reach-v3's
    # DVLA fails on high goals (success distance bottoming out at 5-7 cm, then pushing +y past the goal)
    "soft2-min4000-ordinal": dict(target_sigma=2.0, min_updates=4000, policy_kwargs=dict(output_head="ordinal")),
    # finer bins: 64 bins of width 2/64 put a mean |quantisation error| of 0.008 on every action, the size of the
    # reach-v3 model's whole error on expert states from new goals (0.009-0.020; the regression's 0.004-0.033);
    # sigma in bins, so soft4 at 128 bins is the same absolute width as soft2 at 64
    "soft2-min4000-v128": dict(target_sigma=2.0, min_updates=4000, policy_kwargs=dict(n_bins=128)),
    "soft4-min4000-v128": dict(target_sigma=4.0, min_updates=4000, policy_kwargs=dict(n_bins=128)),
    "soft8-min4000-v256": dict(target_sigma=8.0, min_updates=4000, policy_kwargs=dict(n_bins=256)),
    # the observation floor under the current defaults (SFTConfig.obs_min_std, 0.05 by default; the BC anchor
    # standardises without a floor): reach-v3's goal y spans about 10 cm, so 0.05 flattens it
    "soft2-min4000-floor0.01": dict(target_sigma=2.0, min_updates=4000, obs_min_std=0.01),
    "soft2-min4000-floor0": dict(target_sigma=2.0, min_updates=4000, obs_min_std=0.0),
    "soft2-min4000-floor0.1": dict(target_sigma=2.0, min_updates=4000, obs_min_std=0.1),
    "soft2-min4000-floor0.2": dict(target_sigma=2.0, min_updates=4000, obs_min_std=0.2),
    # augmentation on top of the defaults (obs-noise* above ran one-hot, without min_updates, and stopped at epoch
    # 22 on push-v3 from 10 demos): the defaults' 10-demo push-v3 model scores under the BC anchor (0.36 vs 0.56)
    **{f"soft2-min4000-noise{n}": dict(target_sigma=2.0, min_updates=4000, obs_noise=float(n)) for n in ("0.1", "0.3")},
    # the defaults seeing the demos as the corner camera's 64² frames, the hand position and gripper, and the task's
    # instruction instead of its one-hot id (sb3_dvla.data.views; MultimodalTokens: the from-scratch CNN), with
    # DrQ's random shift of up to 4 pixels
    "pixels-instr": dict(PIXELS, target_sigma=2.0, min_updates=4000, image_shift=4),
    # the same from the ``table`` free camera (sb3_dvla.envs.rendering.PRESETS): the corner camera sees the table
    # upside down past the arm, a puck about 10 pixels of a 64² frame; from the far corner the arm stands behind it
    "pixels-instr-table": pixel_setting(),
    # the table camera without random shifts: a shift of up to 4 pixels moves a small target as far as a 2 cm move
    # of the puck does, while the proprio hand position is not shifted
    "pixels-instr-table-noshift": pixel_setting(image_shift=0),
    # the encoders without shifts, against -noshift: a frozen backbone then computes each demo frame once
    # (sb3_dvla.encoders.pretrained.frozen_feature_memo), where a shifted frame is new every epoch
    **{f"pixels-instr-table-{suffix}": pixel_setting(encoder, image_shift=0) for suffix, encoder in ENCODERS.items()},
    # wordllama's frozen static embeddings of the instruction words (held-out paraphrase words have vectors too)
    "pixels-instr-table-wordllama": pixel_setting(words="wordllama"),
    # instruction augmentation (SFTConfig.instruction_phrasings): each training sample shows its instruction or one
    # of three training phrasings (sb3_dvla.envs.instructions.PHRASINGS, never a held-out paraphrase); trained on
    # one phrasing per task, the 50-demo models fall 0.43-0.53 under the held-out paraphrases (pixel_language*.md)
    **{
        f"pixels-instr-table-noshift{suffix}-phrasings": pixel_setting(
            words=words, image_shift=0, instruction_phrasings=True
        )
        for suffix, words in (("", "learned"), ("-wordllama", "wordllama"))
    },
}
# the settings before ordinal soft targets and min_updates became the defaults (2026-12-17) ran one-hot, without a
# gradient-step floor: each states both, unless it sets them itself
ONE_HOT = dict(target_sigma=0.0, min_updates=0)
SETTINGS = {name: {**ONE_HOT, **overrides} for name, overrides in SETTINGS.items()}
ANCHOR = "continuous BC anchor"
#: the setting that the ``sb3-dvla sft`` defaults (``SFTConfig()``) reproduce; :func:`check_defaults` holds it
DEFAULT_SETTING = "soft2-min4000"


SWEEP_DEMOS = 50  #: the demo count of the original sweep (its cells and model files carry no count)


SEED = "@s"  #: ``<setting>@s<seed>``: a setting trained with SFT seed ``seed > 0``


def seeded(setting: str, seed: int) -> str:
    """The cell name of ``setting`` at SFT seed ``seed`` (seed 0: the setting's own name)."""
    return setting if seed == 0 else f"{setting}{SEED}{seed}"


def split_seed(name: str) -> tuple[str, int]:
    """``(setting, seed)`` of a cell name (:func:`seeded`'s inverse)."""
    setting, _, seed = name.partition(SEED)
    return setting, int(seed or 0)


def sft_config(setting: str | None, demos: int | None = None) -> Any:
    """The ``SFTConfig`` of a (possibly seeded, :func:`seeded`) setting (None: no overrides): chunk 8, masks for K
    in {1, 2, 4}, its seed (0 unless named), no progress bar, its overrides; the first ``demos`` episodes of the
    dataset (all when None)."""
    from sb3_dvla.sft import SFTConfig

    base, seed = split_seed(setting) if setting is not None else (None, 0)
    overrides = SETTINGS[base] if base is not None else {}
    return SFTConfig(chunk_size=8, train_steps=(1, 2, 4), seed=seed, progress_bar=False, max_episodes=demos,
                     **overrides)  # fmt: skip


def check_defaults() -> None:
    """Fail when ``SFTConfig``'s defaults moved away from :data:`DEFAULT_SETTING` (its overrides must change
    nothing on a config without overrides)."""
    from dataclasses import replace

    base = sft_config(None)
    if replace(base, **SETTINGS[DEFAULT_SETTING]) != base:
        raise RuntimeError(
            f"SFTConfig's defaults are no longer the {DEFAULT_SETTING!r} setting: update DEFAULT_SETTING"
        )


def label(setting: str) -> str:
    """A table row's name: the setting, marked when it is what ``sb3-dvla sft`` does by default."""
    return f"{setting} (the `sb3-dvla sft` defaults)" if setting == DEFAULT_SETTING else setting


def env_id_of(task: str) -> str:
    """``reach-v3`` -> ``sb3_dvla/MetaWorld-reach-v3``; ``FetchPush-v4`` -> ``sb3_dvla/FetchPush-v4``."""
    return f"sb3_dvla/{task}" if task.startswith("Fetch") else f"sb3_dvla/MetaWorld-{task}"


def dart_tag(action_noise: float) -> str:
    """``dart<100σ>`` naming DART demos (``collect_demos(action_noise=σ)``) in dataset ids and stores; ``""`` for 0."""
    return f"dart{round(100 * action_noise)}" if action_noise else ""


def demos_kind(cells: list[dict[str, Any]]) -> str:
    """A page title's note of the demos its cells were trained on: ``"DART demos (action noise σ), "`` or ``""``."""
    noise = sorted({c.get("action_noise", 0.0) for c in cells})
    return f"DART demos (action noise {', '.join(map(str, noise))}), " if any(noise) else ""


def outcome_row(task: str, env_id: str, outcomes: str) -> Any:
    """Greedy per-episode outcomes (``"1"`` / ``"0"``) as an ``EvalRow`` (K = 2) with its rate and Wilson interval,
    for :func:`sb3_dvla.evaluation.paired_difference`."""
    from sb3_dvla.evaluation import EvalRow, wilson_interval

    n, k = len(outcomes), outcomes.count("1")
    return EvalRow(task, env_id, None, 2, "deterministic", n, k, k / n, *wilson_interval(k, n), outcomes)


def demos(task: str, root: Path, n: int, action_noise: float = 0.0) -> str:
    """A dataset id holding at least the task's first ``n`` demos, collected once: the original 50-demo sweep
    dataset for ``n <= 50``, else one of ``n`` demos; with ``action_noise = σ > 0`` DART demos
    (``collect_demos(action_noise=σ)``), named ``sweep-dart<100σ>-...``."""
    from sb3_dvla.data import collect_demos
    from sb3_dvla.data.collect import require_dataset

    size = max(n, SWEEP_DEMOS)
    suffix = ("" if size == SWEEP_DEMOS else f"{size}-") + (f"{dart_tag(action_noise)}-" if action_noise else "")
    dataset_id = f"sb3_dvla/{env_id_of(task).split('/')[1].lower()}/sweep-{suffix}expert-v0"
    try:
        require_dataset(root, dataset_id)
    except FileNotFoundError:
        result = collect_demos(env_id_of(task), size, seeds=range(size), root=root, dataset_id=dataset_id,
                               progress_bar=False, action_noise=action_noise)  # fmt: skip
        print(f"{task}: kept {result.kept}/{result.attempted} expert demos", flush=True)
    return dataset_id


def model_stem(task: str, n_demos: int) -> str:
    """The start of a cell's model file name under ``<out>/models`` (the original sweep's carry no count)."""
    return task if n_demos == SWEEP_DEMOS else f"{task}-{n_demos}demos"


def model_path(out: Path, task: str, n_demos: int, setting: str) -> Path:
    """The model file of a cell of the store ``out``: a DVLA cell's SFT zip, a BC anchor cell's torch file."""
    stem = model_stem(task, n_demos)
    if split_seed(setting)[0] == ANCHOR:
        return out / "models" / f"{stem}-bc{setting[len(ANCHOR) :]}.pt"
    return out / "models" / f"{stem}-{setting}.zip"


def cell(
    task: str, setting: str, n_demos: int, dataset_id: str, root: Path, out: Path, episodes: int
) -> dict[str, Any]:
    from stable_baselines3 import PPO

    from sb3_dvla.bc import BCConfig, train_bc
    from sb3_dvla.evaluation import evaluate_model, evaluate_units, task_units
    from sb3_dvla.sft import train_sft

    env_id = env_id_of(task)
    start = time.perf_counter()
    kwargs: dict[str, Any] = dict(n_envs=10, seed=0)
    base, seed = split_seed(setting)
    if base == ANCHOR:
        agent = train_bc([dataset_id], model_path(out, task, n_demos, setting), root=root,
                         config=BCConfig(max_episodes=n_demos, seed=seed))  # fmt: skip
        rows = evaluate_units(lambda _k: agent, task_units([env_id]), [0], episodes, modes=["deterministic"],
                              chunk_size=8, **kwargs)  # fmt: skip
        seconds = round(time.perf_counter() - start, 1)
        return dict(task=task, demos=n_demos, setting=setting, greedy=rows[0].success_rate, sampled=None,
                    seconds=seconds, machine=machine(), outcomes=rows[0].outcomes)  # fmt: skip
    overrides = dict(SETTINGS[base])
    path = model_path(out, task, n_demos, setting)
    result = train_sft([dataset_id], path, root=root, config=sft_config(setting, n_demos))
    model = PPO.load(path, device="cpu")
    by_mode = {r.mode: r for r in evaluate_model(model, [env_id], [2], episodes, **kwargs)}
    last = result.kept  # the saved epoch's row (the best validation epoch with early stopping)
    return dict(
        task=task,
        demos=n_demos,
        setting=setting,
        config={k: v for k, v in overrides.items()},
        greedy=by_mode["deterministic"].success_rate,
        sampled=by_mode["stochastic"].success_rate,
        train_loss=round(last["train_loss"], 4),
        val_loss=round(last["val_loss"], 4) if "val_loss" in last else None,
        epochs_run=len(result.history),
        best_epoch=result.best_epoch,
        seconds=round(time.perf_counter() - start, 1),
        machine=machine(),
        outcomes=by_mode["deterministic"].outcomes,
    )


def demos_of(c: dict[str, Any]) -> int:
    return int(c.get("demos", SWEEP_DEMOS))


def find_cell(cells: list[dict[str, Any]], task: str, setting: str, n_demos: int) -> dict[str, Any] | None:
    found = [c for c in cells if c["task"] == task and c["setting"] == setting and demos_of(c) == n_demos]
    return found[0] if found else None


def greedy(cells: list[dict[str, Any]], task: str, setting: str, n_demos: int) -> float | None:
    found = find_cell(cells, task, setting, n_demos)
    return found["greedy"] if found else None


def row(name: str, values: list[float | None]) -> str:
    """One markdown row with the average (only once every value is there)."""
    shown = ["-" if v is None else f"{v:.2f}" for v in values]
    done = [v for v in values if v is not None]
    avg = f"**{np.mean(done):.2f}**" if done and len(done) == len(values) else "-"
    return f"| {name} | " + " | ".join(shown) + f" | {avg} |"


def table(cells: list[dict[str, Any]], tasks: list[str], settings: list[str], n_demos: int) -> str:
    """Setting x task greedy success at one demo count, the anchor first."""
    lines = ["| setting | " + " | ".join(tasks) + " | **avg** |", "|---" * (len(tasks) + 2) + "|"]
    for setting in [ANCHOR, *settings]:
        lines.append(row(label(setting), [greedy(cells, t, setting, n_demos) for t in tasks]))
    return "\n".join(lines)


def seeds_section(cells: list[dict[str, Any]], named: list[str], n_demos: int) -> str:
    """Greedy success per SFT seed of the settings run at several seeds, and their mean over seeds, on the tasks
    each was run on (the same evaluation episodes for every seed)."""
    bases = list(dict.fromkeys(split_seed(n)[0] for n in named))
    lines = []
    for base in bases:
        runs = [base, *(n for n in named if split_seed(n)[0] == base)]
        tasks = [t for t in dict.fromkeys(c["task"] for c in cells)
                 if all(greedy(cells, t, r, n_demos) is not None for r in runs)]  # fmt: skip
        if not tasks:
            continue
        lines += [f"**{label(base)}**, seeds {', '.join(str(split_seed(r)[1]) for r in runs)}:", "",
                  "| seed | " + " | ".join(tasks) + " | **avg** |", "|---" * (len(tasks) + 2) + "|"]  # fmt: skip
        values = [[greedy(cells, t, r, n_demos) for t in tasks] for r in runs]
        lines += [row(str(split_seed(r)[1]), v) for r, v in zip(runs, values, strict=True)]
        lines += [row("mean", [float(np.mean(col)) for col in zip(*values, strict=True)]), ""]  # type: ignore[arg-type]
    return f"# SFT seeds ({n_demos} demos, the same evaluation episodes)\n\n" + "\n".join(lines)


def demo_curve(cells: list[dict[str, Any]], tasks: list[str], settings: list[str], counts: list[int]) -> str:
    """(setting, demos) x task greedy success: how each model grows with the demos."""
    lines = ["| model | demos | " + " | ".join(tasks) + " | **avg** |", "|---" * (len(tasks) + 3) + "|"]
    for setting in [ANCHOR, *settings]:
        for n in counts:
            lines.append(row(f"{label(setting)} | {n}", [greedy(cells, t, setting, n) for t in tasks]))
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--settings", default=",".join(SETTINGS))
    parser.add_argument("--demos", default=str(SWEEP_DEMOS), help="demo counts, comma separated: 10,50,200")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seeds", default="0", help="SFT and BC-anchor seeds, comma separated (seed > 0: cells "
                        "<setting>@s<seed>)")  # fmt: skip
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "sft_sweep"))
    parser.add_argument("--action-noise", type=float, default=0.0, help="DART demos (collect_demos(action_noise=)); "
                        "use a separate --out: a store holds one kind of demos")  # fmt: skip
    parser.add_argument("--rebuild-models", action="store_true", help="retrain the recorded cells of the "
                        "requested tasks / settings / demos whose model file is missing (models/ is not committed) "
                        "and check that they score the recorded outcomes episode for episode")  # fmt: skip
    args = parser.parse_args()
    th.set_num_threads(1)
    check_defaults()
    out = Path(args.out)
    (out / "models").mkdir(parents=True, exist_ok=True)
    root = out / "datasets"
    store = out / "cells.json"
    tasks, settings = args.tasks.split(","), args.settings.split(",")
    counts = [int(n) for n in args.demos.split(",")]
    seeds = [int(s) for s in args.seeds.split(",")]
    names = [seeded(setting, seed) for seed in seeds for setting in [ANCHOR, *settings]]
    for task in tasks:
        dataset_id = demos(task, root, max(counts), args.action_noise)
        for n_demos in counts:
            for setting in names:
                if args.rebuild_models:
                    rebuild(task, setting, n_demos, dataset_id, root, out, args.episodes)
                    continue
                if greedy(read_cells(store), task, setting, n_demos) is not None:
                    continue
                new = cell(task, setting, n_demos, dataset_id, root, out, args.episodes)
                if args.action_noise:
                    new["action_noise"] = args.action_noise
                add_cell(store, new)
                print({k: v for k, v in new.items() if k != "outcomes"}, flush=True)
    (out / "results.md").write_text(page(read_cells(store), args.episodes))  # another sweep's cells too
    print((out / "results.md").read_text())


def rebuild(task: str, setting: str, n_demos: int, dataset_id: str, root: Path, out: Path, episodes: int) -> None:
    """Retrain a recorded cell (DVLA or BC anchor) whose model file is missing (a fresh clone) and check it against
    the record.

    SFT, BC and the harness are deterministic on CPU given their seeds and code, so the rebuilt model must score
    the recorded per-episode outcomes exactly (a cell recorded by older code may not: see docs/sft_anchors.md).

    :raises RuntimeError: if the outcomes differ.
    """
    recorded = find_cell(read_cells(out / "cells.json"), task, setting, n_demos)
    path = model_path(out, task, n_demos, setting)
    if recorded is None or path.exists():
        return
    new = cell(task, setting, n_demos, dataset_id, root, out, episodes)
    if new["outcomes"] != recorded["outcomes"]:
        raise RuntimeError(f"{path.name}: rebuilt greedy {new['greedy']:.2f}, recorded {recorded['greedy']:.2f}: "
                           "the outcomes differ from the record")  # fmt: skip
    print(f"{path.name}: rebuilt, the recorded outcomes reproduced (greedy {new['greedy']:.2f})", flush=True)


def read_cells(store: Path) -> list[dict[str, Any]]:
    return json.loads(store.read_text()) if store.exists() else []


def add_cell(store: Path, new: dict[str, Any]) -> None:
    """Append ``new`` to the store. The store is re-read under a lock and replaced
    atomically, so two sweeps on other tasks of the same ``--out`` (one per core) keep each other's cells."""
    import fcntl
    import os

    with open(store.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        cells = [*read_cells(store), new]
        tmp = store.with_suffix(".tmp")
        tmp.write_text(json.dumps(cells, indent=1))
        os.replace(tmp, store)


def page(cells: list[dict[str, Any]], episodes: int) -> str:
    """``results.md`` from every cell of the store (whatever the command line asked for this time): the
    setting x task table at the sweep's demo count, then the demo curve of the tasks run at several counts."""
    tasks = list(dict.fromkeys(c["task"] for c in cells))
    settings = [s for s in SETTINGS if any(c["setting"] == s for c in cells)]
    named = sorted({c["setting"] for c in cells if SEED in c["setting"]}, key=split_seed)
    counts = sorted({demos_of(c) for c in cells})
    main_count = SWEEP_DEMOS if SWEEP_DEMOS in counts else counts[0]
    title = (
        f"# SFT settings vs the continuous BC anchor ({demos_kind(cells)}{main_count} demos per task, {episodes} "
        "evaluation episodes, K = 2 greedy, seed 0; benchmarks/sft_sweep.py)\n\n"
    )
    parts = [title + table(cells, tasks, settings, main_count)]
    if named:
        parts.append(seeds_section(cells, named, main_count))
    curve_tasks = [t for t in tasks if len({demos_of(c) for c in cells if c["task"] == t}) > 1]
    if curve_tasks:
        curve_settings = [s for s in settings if any(demos_of(c) != main_count for c in cells if c["setting"] == s)]
        parts.append(f"# Success against the number of demos ({episodes} evaluation episodes, K = 2 greedy, seed 0)"
                     "\n\n" + demo_curve(cells, curve_tasks, curve_settings, counts))  # fmt: skip
    return "\n\n".join(parts) + "\n"


if __name__ == "__main__":
    main()
