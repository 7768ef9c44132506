"""Where a camera frame's time goes, and what :class:`sb3_dvla.envs.rendering.FastRenderer` cuts (issue 45).

reach-v3 (Farama's Meta-World, ``MUJOCO_GL=egl``, software EGL here), camera ``corner``, one torch-free process
on one core, after a warm-up; the scene is the same reset state for every frame. Rows:

- ``metaworld default``: Meta-World's own ``env.render()`` (``render_mode="rgb_array"``) at the size;
- a ``mujoco.Renderer`` of the same model per setting, cumulative: Meta-World's quality (4096² shadow map,
  4x MSAA, shadows and reflections on), then shadows off, reflections off, MSAA off, a 256² shadow map (the last
  is FastRenderer's). For each: ms per frame split into ``update_scene`` (the scene from ``mjData``),
  ``mjr_render`` (drawing, incl. the shadow pass) and ``mjr_readPixels`` (the read-back).

Sizes ``--sizes`` (64, 128 by default); ``--frames`` per row.

    MUJOCO_GL=egl python benchmarks/render_cost.py [--frames 200] [--sizes 64,128]

Writes benchmarks/results/render_cost.json and .md. Idle machine.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from common import RESULTS, machine  # benchmarks/common.py

import sb3_dvla  # noqa: F401

CAMERA = "corner"
STEPS = (  # (label, scene and model settings), cumulative
    ("Meta-World quality", dict(shadows=True, reflections=True, offsamples=4, shadow_size=4096)),
    ("shadows off", dict(shadows=False, reflections=True, offsamples=4, shadow_size=4096)),
    ("+ reflections off", dict(shadows=False, reflections=False, offsamples=4, shadow_size=4096)),
    ("+ MSAA off", dict(shadows=False, reflections=False, offsamples=0, shadow_size=4096)),
    ("+ 256² shadow map (FastRenderer)", dict(shadows=False, reflections=False, offsamples=0, shadow_size=256)),
)


def default_ms(size: int, frames: int) -> float:
    """Meta-World's own renderer, ms per frame."""
    env = gym.make("sb3_dvla/MetaWorld-reach-v3", render_mode="rgb_array", width=size, height=size,
                   camera_name=CAMERA)  # fmt: skip
    env.reset(seed=0)
    for _ in range(5):
        env.render()
    start = time.perf_counter()
    for _ in range(frames):
        env.render()
    ms = (time.perf_counter() - start) / frames * 1e3
    env.close()
    return ms


def split_ms(size: int, frames: int, settings: dict[str, Any]) -> dict[str, float]:
    """ms per frame of one renderer setting: update_scene, mjr_render, mjr_readPixels."""
    env = gym.make("sb3_dvla/MetaWorld-reach-v3")
    env.reset(seed=0)
    sim = env.unwrapped.sim()  # type: ignore[attr-defined]
    model, data = sim.model, sim.data
    model.vis.quality.offsamples = settings["offsamples"]
    model.vis.quality.shadowsize = settings["shadow_size"]
    renderer = mujoco.Renderer(model, size, size)
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = settings["shadows"]
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = settings["reflections"]
    rect, scene, context = renderer._rect, renderer._scene, renderer._mjr_context
    out = np.empty((size, size, 3), dtype=np.uint8)
    times = np.zeros(3)
    for i in range(frames + 5):
        t0 = time.perf_counter()
        renderer.update_scene(data, camera=CAMERA)
        t1 = time.perf_counter()
        mujoco.mjr_render(rect, scene, context)
        t2 = time.perf_counter()
        mujoco.mjr_readPixels(out, None, rect, context)
        t3 = time.perf_counter()
        if i >= 5:
            times += (t1 - t0, t2 - t1, t3 - t2)
    renderer.close()
    env.close()
    update, render, read = (times / frames * 1e3).tolist()
    return dict(update_ms=round(update, 3), render_ms=round(render, 3), readback_ms=round(read, 3),
                total_ms=round(update + render + read, 3))  # fmt: skip


def markdown(record: dict) -> str:
    lines = [
        f"# Camera frame cost ({record['env']}, camera `{record['camera']}`, {record['frames']} frames per row; "
        "benchmarks/render_cost.py)",
        "",
        f"{record['protocol']} Machine: {record['machine']}.",
        "",
        "| size | renderer | update_scene ms | mjr_render ms | read-back ms | ms per frame | x default |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in record["rows"]:
        parts = " | ".join("-" if r.get(k) is None else f"{r[k]:.2f}" for k in ("update_ms", "render_ms",
                                                                                 "readback_ms"))  # fmt: skip
        lines.append(f"| {r['size']}² | {r['renderer']} | {parts} | {r['total_ms']:.2f} | {r['x_default']:.3f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--sizes", default="64,128")
    args = parser.parse_args()
    rows = []
    for size in (int(s) for s in args.sizes.split(",")):
        default = default_ms(size, args.frames)
        rows.append(dict(size=size, renderer="metaworld default (env.render)", total_ms=round(default, 3),
                         x_default=1.0))  # fmt: skip
        for label, settings in STEPS:
            split = split_ms(size, args.frames, settings)
            rows.append(dict(size=size, renderer=label, **split, x_default=round(split["total_ms"] / default, 4)))
            print(rows[-1], flush=True)
    record = dict(env="sb3_dvla/MetaWorld-reach-v3", camera=CAMERA, frames=args.frames, rows=rows,
                  machine=machine(), protocol="One process on one core, MUJOCO_GL=egl; each row after 5 warm-up "
                  "frames, the same reset state drawn every frame; the settings are cumulative.")  # fmt: skip
    (RESULTS / "render_cost.json").write_text(json.dumps(record, indent=1))
    (RESULTS / "render_cost.md").write_text(markdown(record))
    print((RESULTS / "render_cost.md").read_text())


if __name__ == "__main__":
    main()
