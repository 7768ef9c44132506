"""What pixels and an instruction cost against state, on MT10 (issue 45's cost table). One run, idle cores.

Rows:

- **frames**: ms per 64² frame of the ``corner`` camera, Meta-World's own renderer (``env.render()``) against
  :class:`sb3_dvla.envs.rendering.FastRenderer` (``render_cost.py``'s measurement: the same reset scene, after a
  warm-up);
- **learn()**: one paper-group update at K = 2 (16 envs x 1,024 decisions = 16,384, 1 epoch of 512-decision
  minibatches, same-variation groups of 8 with RLOO advantages, the recipe's optimiser) from a fresh ``DVLAPolicy``
  on ``sb3_dvla/MetaWorld-MT10-v3`` (Farama's env: EnvPool has no pixels), once with the state observation and once
  with ``obs_mode="pixels+proprio", instruction=True`` (``MultimodalTokens``: the from-scratch CNN), each in a
  fresh process on one torch thread: wall seconds, decisions/s, simulator steps/s (the executed inner steps,
  ``info["chunk_steps"]``), and the process's peak RSS (``ru_maxrss``); both again with ``max_scenes=2`` (each env
  keeps two task scenes, :class:`sb3_dvla.envs.metaworld.MetaWorldMultiTask`);
- **disk**: the cached pixel views of the MT10 50-demo datasets (``sb3_dvla.data.views``), bytes per demo and per
  frame, where ``mt10_sft.py --settings pixels-instr`` built them.

    MUJOCO_GL=egl python benchmarks/pixel_cost.py [--frames 200] [--decisions 16384]

Writes ``benchmarks/results/pixel_cost.{json,md}``.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from common import RESULTS, machine, publish  # benchmarks/common.py

ENV = "sb3_dvla/MetaWorld-MT10-v3"
PIXELS: dict[str, Any] = dict(obs_mode="pixels+proprio", instruction=True)
SCENES = 2  #: the bounded rows' max_scenes (MetaWorldMultiTask: task scenes kept per env)
MODES: dict[str, dict[str, Any]] = {
    "state": {},
    "pixels+proprio, instruction": PIXELS,
    f"state, max_scenes={SCENES}": dict(max_scenes=SCENES),
    f"pixels+proprio, instruction, max_scenes={SCENES}": dict(PIXELS, max_scenes=SCENES),
}
DATASETS = RESULTS / "mt10_sft" / "datasets"


def learn_row(mode: str, decisions: int) -> dict[str, Any]:
    """One paper-group update in this process (the child of :func:`main`): its cost."""
    import torch as th
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    import sb3_dvla
    from sb3_dvla.callbacks.group_advantage import GroupAdvantage

    th.set_num_threads(1)

    class InnerSteps(BaseCallback):
        """Counts the simulator steps the chunks executed (``info["chunk_steps"]``)."""

        steps = 0

        def _on_step(self) -> bool:
            self.steps += sum(int(info["chunk_steps"]) for info in self.locals["infos"])
            return True

    venv = sb3_dvla.VariationGroups(make_vec_env(ENV, n_envs=16, seed=0, env_kwargs=MODES[mode]), group_size=8)
    policy_kwargs = dict(denoising_steps=2, value_learning_rate=2e-3, optimizer_class=sb3_dvla.ScaledLRAdamW,
                         optimizer_kwargs=dict(betas=(0.9, 0.95), eps=1e-8, weight_decay=0.01))  # fmt: skip
    model = PPO("DVLAPolicy", venv, n_steps=decisions // 16, batch_size=512, n_epochs=1, learning_rate=3e-5,
                gamma=0.99, gae_lambda=0.95, clip_range=0.2, clip_range_vf=0.2, normalize_advantage=False,
                max_grad_norm=1.0, ent_coef=0.0, seed=0, policy_kwargs=policy_kwargs)  # fmt: skip
    counter = InnerSteps()
    start = time.perf_counter()
    model.learn(decisions, callback=[GroupAdvantage(), counter])
    wall = time.perf_counter() - start
    scenes = sum(int(n) for n in venv.get_attr("scenes_built"))  # every env's MetaWorldMultiTask
    venv.close()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB -> GiB
    return dict(mode=mode, decisions=model.num_timesteps, sim_steps=counter.steps, wall_s=round(wall, 1),
                decisions_per_s=round(model.num_timesteps / wall, 1), sim_steps_per_s=round(counter.steps / wall, 1),
                peak_rss_gib=round(peak, 2), scenes_built=scenes,
                extractor=type(model.policy.features_extractor).__name__)  # fmt: skip


def frame_rows(frames: int) -> list[dict[str, Any]]:
    """ms per 64² frame: Meta-World's renderer and FastRenderer's settings (render_cost.py's functions)."""
    from render_cost import STEPS, default_ms, split_ms  # benchmarks/render_cost.py

    default = default_ms(64, frames)
    fast = split_ms(64, frames, dict(STEPS)["+ 256² shadow map (FastRenderer)"])["total_ms"]
    return [dict(renderer="Meta-World default (env.render)", ms_per_frame=round(default, 2)),
            dict(renderer="FastRenderer", ms_per_frame=round(fast, 2))]  # fmt: skip


def disk_row() -> dict[str, Any] | None:
    """Bytes per demo and per frame of the cached MT10 50-demo pixel views, if built."""
    from sb3_dvla.data.views import View, ViewCache

    view = View(**MODES["pixels+proprio, instruction"])
    ids = [f"sb3_dvla/metaworld-mt10-v3/task{t}-50-expert-v0" for t in range(10)]
    caches = [ViewCache(DATASETS, d, view) for d in ids]
    if not all(any(c.folder.glob("*.npz")) for c in caches):
        return None  # not built for every task (mt10_sft.py --demos 50 --settings pixels-instr builds them)
    files = [p for c in caches for p in c.folder.glob("*.npz")]
    import numpy as np

    frames = 0
    for path in files:
        with np.load(path) as data:
            frames += int(data["__length"])
    total = sum(p.stat().st_size for p in files)
    return dict(demos=len(files), frames=frames, bytes=total, bytes_per_demo=round(total / len(files)),
                bytes_per_frame=round(total / frames, 1), gb_for_50_demos_x_10=round(total / 1e9, 3))  # fmt: skip


def learn_line(r: dict[str, Any]) -> str:
    cells = (r["wall_s"], r["decisions_per_s"], r["sim_steps_per_s"], r["peak_rss_gib"])
    return f"| {r['mode']} | " + " | ".join(f"{c:.2f}" if c < 10 else f"{c:.1f}" for c in cells) + " |"


def markdown(record: dict[str, Any]) -> str:
    lines = [
        "# Pixels + instruction against state: the cost (MT10)",
        "",
        f"Generated by `benchmarks/pixel_cost.py` ({record['protocol']})",
        "",
        "| 64² frame | ms |",
        "|---|---|",
        *[f"| {r['renderer']} | {r['ms_per_frame']:.2f} |" for r in record["frames"]],
        "",
        f"| one paper-group update, K = 2 ({record['decisions']:,} decisions) | wall s | decisions/s | "
        "simulator steps/s | peak RSS GiB |",
        "|---|---|---|---|---|",
        *[learn_line(r) for r in record["learn"]],
    ]
    rows = {r["mode"]: r for r in record["learn"]}
    state, pixels = rows["state"], rows["pixels+proprio, instruction"]
    lines += ["", f"Pixels + instruction run at {state['wall_s'] / pixels['wall_s']:.2f}x the speed of state.",
              "", f"Peak RSS against issue 45's target of 4 GiB for the whole training process, with every task "
              f"scene kept: {'met' if pixels['peak_rss_gib'] <= 4 else 'not met'} at {pixels['peak_rss_gib']:.2f} "
              f"GiB. The state run, whose rollout buffer holds 16,384 x 49 floats, already peaks at "
              f"{state['peak_rss_gib']:.2f} GiB: 16 MT10 envs, each building the Meta-World scene (about 21 MB) of "
              "every task it meets; the pixel rollout's uint8 frames are 16,384 x 12,288 bytes (0.2 GB)."]  # fmt: skip
    bounded = {m: r for m, r in rows.items() if "max_scenes" in m}
    if bounded:
        b_state = next(r for m, r in bounded.items() if m.startswith("state"))
        b_pixels = next(r for m, r in bounded.items() if m.startswith("pixels"))
        n = b_pixels["mode"].rsplit("=", 1)[1]
        lines += ["", f"With `max_scenes={n}` (each env keeps its {n} most recent task scenes and rebuilds the others "
                  f"when an episode needs them; the same episodes), pixels + instruction peak at "
                  f"{b_pixels['peak_rss_gib']:.2f} GiB ({'met' if b_pixels['peak_rss_gib'] <= 4 else 'not met'}) at "
                  f"{b_pixels['wall_s'] / pixels['wall_s']:.2f}x the wall time of keeping every scene, and state at "
                  f"{b_state['peak_rss_gib']:.2f} GiB ({b_state['wall_s'] / state['wall_s']:.2f}x its wall "
                  f"time). The 16 envs built {b_pixels['scenes_built']} task scenes in the bounded pixel run, "
                  f"{pixels['scenes_built']} with every scene kept."]  # fmt: skip
    disk = record.get("disk")
    if disk:
        lines += ["", f"Disk: {disk['demos']} cached MT10 demos ({disk['frames']:,} frames) take "
                  f"{disk['bytes'] / 1e6:.1f} MB: {disk['bytes_per_demo'] / 1e3:.1f} kB per demo, "
                  f"{disk['bytes_per_frame']:.0f} B per frame (target: the 50-demo MT10 set within 1 GB)."]  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--decisions", type=int, default=16_384)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)  # one learn() row, printed as JSON
    args = parser.parse_args()
    if args.child is not None:
        print("ROW " + json.dumps(learn_row(args.child, args.decisions)), flush=True)
        return
    frames = frame_rows(args.frames)
    print(frames, flush=True)
    learn = []
    for mode in MODES:
        done = subprocess.run([sys.executable, str(Path(__file__)), "--child", mode, "--decisions",
                               str(args.decisions)], check=True, capture_output=True, text=True)  # fmt: skip
        learn.append(json.loads(next(x for x in done.stdout.splitlines() if x.startswith("ROW "))[4:]))
        print(learn[-1], flush=True)
    record = dict(env=ENV, decisions=args.decisions, frames=frames, learn=learn, disk=disk_row(), machine=machine(),
                  protocol="one process per learn() row, one torch thread, MUJOCO_GL=egl, idle cores; each learn() "
                  "row is one update from a fresh policy, seed 0")  # fmt: skip
    publish("pixel_cost", record, markdown)


if __name__ == "__main__":
    main()
