"""Can one camera frame tell where a floating goal is? The depth ambiguity of Meta-World goals seen from a camera.

A camera maps a point to its pixel along the ray from the camera through it; every goal on that ray inside the
task's goal box draws the same pixel (without shadows, which :class:`~sb3_dvla.envs.rendering.FastRenderer` turns
off, nothing else in the frame says how far along the ray the goal sits: reach-v3's sphere is about 3 pixels
across at 64², and moving it 0.16 m along a 1.1 m ray changes that by under half a pixel). For a goal ``g``
drawn uniformly from the box, the ray's segment inside the box ``[t0, t1]`` (distances from the camera, slab
method) holds the goals it cannot be told from; uniform in the box, their density along the ray is ``∝ t²`` (the
pixel's cone widens with ``t``). A policy that heads for one point given the goal's pixel (what
straight-to-goal expert demos teach) meets the goal within the success radius ``r`` with probability at most

    p(g) = max_a ∫_a^{a+2r} t² dt / ∫_{t0}^{t1} t² dt        (1 when t1 - t0 <= 2r)

and ``bound = E_g[p(g)]``. It is not a bound on every policy: an episode ends at its first success, so one that
sweeps the hand along the ray can do better; the demos never do.

Protocol: 4,000 goals per (task, camera), ``default_rng(0)``; cameras ``table`` (the pixel RL runs' preset) and
``corner``; reach-v3 and pick-place-v3 (goal z in [0.05, 0.3]) against push-v3 (goal on the table, z in
[0.01, 0.02]); success radius 0.05 (reach-v3's; pick-place-v3 and push-v3 use 0.07 and 0.05 for the object).

    MUJOCO_GL=egl python benchmarks/probes/goal_ambiguity.py    # writes benchmarks/results/goal_ambiguity.{json,md}
"""

from __future__ import annotations

from typing import Any

import _bench  # noqa: F401  (benchmarks/ on sys.path)
import numpy as np
from common import publish  # benchmarks/common.py

#: task: (goal box low, goal box high, success radius) as the Meta-World v3 envs define them
GOALS = {
    "reach-v3": ((-0.1, 0.8, 0.05), (0.1, 0.9, 0.3), 0.05),
    "pick-place-v3": ((-0.1, 0.8, 0.05), (0.1, 0.9, 0.3), 0.07),
    "push-v3": ((-0.1, 0.8, 0.01), (0.1, 0.9, 0.02), 0.05),
}
CAMERAS, N_GOALS, IMAGE = ("table", "corner"), 4000, 64


def camera_position(task: str, camera: str) -> np.ndarray:
    """``(3,)`` where ``camera`` draws ``task``'s scene from (the midpoint of MuJoCo's two eyes)."""
    import gymnasium as gym

    from sb3_dvla.envs.rendering import FastRenderer

    index = task_index(task)
    env = gym.make("sb3_dvla/MetaWorld-MT10-v3", fixed_task=index)
    env.reset(seed=0)
    base: Any = env.unwrapped
    sim = base._env(index).sim()
    renderer = FastRenderer(sim.model, IMAGE, IMAGE, camera)
    position = renderer.viewpoint(sim.data)[0]
    renderer.close()
    env.close()
    return position


def task_index(task: str) -> int:
    from sb3_dvla.envs.metaworld_tasks import BENCHMARKS

    return list(BENCHMARKS["MT10"]).index(task)


def ray_segment(camera: np.ndarray, goals: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """``(N, 2)`` distances ``[t0, t1]`` from ``camera`` along each ray through ``goals`` ``(N, 3)`` inside the box."""
    direction = goals - camera
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    with np.errstate(divide="ignore"):
        a, b = (low - camera) / direction, (high - camera) / direction
    return np.stack([np.minimum(a, b).max(axis=1), np.maximum(a, b).min(axis=1)], axis=1)


def best_point_success(segment: np.ndarray, radius: float, grid: int = 400) -> np.ndarray:
    """``(N,)`` the most probability mass a window of ``2 radius`` holds along each segment, density ``∝ t²``."""
    t0, t1 = segment[:, :1], segment[:, 1:]
    total = (t1**3 - t0**3) / 3
    starts = t0 + (np.maximum(t1 - t0 - 2 * radius, 0)) * np.linspace(0, 1, grid)[None, :]
    ends = np.minimum(starts + 2 * radius, t1)
    return ((ends**3 - starts**3) / 3 / total).max(axis=1)


def cell(task: str, camera: str) -> dict:
    low, high = (np.array(v, dtype=np.float64) for v in GOALS[task][:2])
    radius = GOALS[task][2]
    goals = np.random.default_rng(0).uniform(low, high, size=(N_GOALS, 3))
    segment = ray_segment(camera_position(task, camera), goals, low, high)
    length = segment[:, 1] - segment[:, 0]
    p = best_point_success(segment, radius)
    median, p90 = (round(float(np.quantile(length, q)), 4) for q in (0.5, 0.9))
    return dict(task=task, camera=camera, radius=radius, goals=N_GOALS, median_segment=median, p90_segment=p90,
                bound=round(float(p.mean()), 3))  # fmt: skip


def markdown(record: dict) -> str:
    lines = [
        "# Depth ambiguity of a goal seen from one camera (benchmarks/probes/goal_ambiguity.py)",
        "",
        f"{record['goals']} goals per row drawn uniformly from the task's goal box (seed 0). *segment*: the length "
        "of the camera ray through the goal inside the goal box (the goals that draw the same pixel); *bound*: the "
        "success of the best single point given the pixel, averaged over goals (module docstring): what a policy "
        "that heads straight for one point can reach.",
        "",
        "| task | camera | success radius | median segment (m) | 90th percentile (m) | bound |",
        "|---|---|---|---|---|---|",
    ]
    lines += [f"| {c['task']} | {c['camera']} | {c['radius']:.2f} | {c['median_segment']:.3f} | "
              f"{c['p90_segment']:.3f} | {c['bound']:.3f} |" for c in record["cells"]]  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> None:
    publish("goal_ambiguity", dict(goals=N_GOALS, cells=[cell(t, c) for t in GOALS for c in CAMERAS]), markdown)


if __name__ == "__main__":
    main()
