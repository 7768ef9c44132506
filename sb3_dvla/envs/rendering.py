"""Fast offscreen camera frames of a MuJoCo scene, for pixel observations (one frame per decision).

Meta-World's own renderer draws every frame with a 4096² shadow map, reflections and 4× multisampling, most of
its cost fixed per frame whatever the size; ``benchmarks/results/render_cost.md`` splits a frame's time setting by
setting (drawing, multisample read-back). :class:`FastRenderer` keeps one ``mujoco.Renderer``
(and its GL context) for the env's life and turns off what a 64² policy input does not need:

- shadows (``mjRND_SHADOW``) and reflections (``mjRND_REFLECTION``) off, and the shadow map shrunk to
  ``shadow_size`` (it is allocated with the context even when shadows are off);
- ``offsamples`` multisamples (0: no MSAA) for the offscreen buffer.

The model's ``vis.quality`` is changed in place, before the context is made: another renderer of the same model
made afterwards (the env's own ``render()``) sees the same settings.

    renderer = FastRenderer(env.unwrapped._env.model, width=64, height=64, camera="corner")
    frame = renderer.render(env.unwrapped._env.data)   # (64, 64, 3) uint8
"""

from __future__ import annotations

from typing import Any

import numpy as np


class FastRenderer:
    """A reused offscreen renderer with the speed settings of the module docstring.

    :param model: the ``mujoco.MjModel`` to draw.
    :param width: frame width in pixels.
    :param height: frame height in pixels.
    :param camera: a camera name or id of the model (``-1``: the free camera).
    :param shadows: keep shadows (off by default).
    :param reflections: keep reflections (off by default).
    :param offsamples: multisamples of the offscreen buffer (0: none).
    :param shadow_size: side of the shadow map (drawn only with ``shadows``).
    :raises ValueError: for a size below 1 or a camera the model does not have.
    """

    def __init__(
        self,
        model: Any,
        width: int = 64,
        height: int = 64,
        camera: str | int = -1,
        shadows: bool = False,
        reflections: bool = False,
        offsamples: int = 0,
        shadow_size: int = 256,
    ) -> None:
        import mujoco

        if int(width) < 1 or int(height) < 1:
            raise ValueError(f"width and height must be >= 1, got {width} x {height}")
        if isinstance(camera, str) and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
            raise ValueError(f"camera {camera!r} is not in the model; its cameras: {names}")
        model.vis.quality.offsamples = int(offsamples)
        model.vis.quality.shadowsize = int(shadow_size)
        self.camera = camera
        self.renderer = mujoco.Renderer(model, int(height), int(width))
        flags = self.renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(shadows)
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = bool(reflections)

    def render(self, data: Any) -> np.ndarray:
        """``(height, width, 3)`` uint8 RGB frame of ``data``'s state."""
        self.renderer.update_scene(data, camera=self.camera)
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()
