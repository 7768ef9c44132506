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

A camera is one of the scene's own (a name or an id), a :class:`FreeCamera` (a point looked at, a distance and
two angles: MuJoCo's free camera), or the name of a preset in :data:`PRESETS`. Meta-World's ``corner`` cameras
draw the table upside down (as Meta-World's own ``render()`` does), with the arm in front of
the objects; the ``table`` preset looks down at its table from the far corner, upright: the arm behind the
objects, and the handles of doors, drawers and windows seen from the side.

Making a renderer is costly here (software EGL: about 1 s and 60 MB for a Meta-World scene, its textures uploaded
into a new context), and an MT10 process with 16 envs meets 160 (env, task) scenes. :data:`SHARED` keeps one
renderer per (scene, size, camera) for the whole process: envs of the same task hold identical models, and a
frame reads every pose from ``mjData`` (``tests/test_rendering.py`` checks that a shared renderer draws another
env's variation exactly as that env's own renderer would).
"""

from __future__ import annotations

import atexit
from collections import OrderedDict
from collections.abc import Hashable
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class FreeCamera:
    """MuJoCo's free camera (``mjvCamera``): it sits ``distance`` from ``lookat``, seen from ``azimuth`` degrees
    about the vertical axis (0: looking along +x, 90: along +y) and ``elevation`` degrees (negative: from above)."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float

    def mjv(self) -> Any:
        """The ``mujoco.MjvCamera`` of these settings."""
        import mujoco

        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = self.lookat
        camera.distance, camera.azimuth, camera.elevation = self.distance, self.azimuth, self.elevation
        return camera


#: named free cameras; ``table``: Meta-World's table (x in [-0.5, 0.5], y in [0.4, 0.9]) from its far corner
PRESETS: dict[str, FreeCamera] = {
    "table": FreeCamera(lookat=(0.0, 0.7, 0.1), distance=1.1, azimuth=-135.0, elevation=-50.0),
}
Camera = str | int | FreeCamera  #: what a renderer draws from (module docstring)


def resolve_camera(model: Any, camera: Camera) -> str | int | FreeCamera:
    """``camera`` as the renderer uses it: a scene camera's name or id, else the :data:`PRESETS` entry it names.

    :raises ValueError: for a name that is neither a camera of ``model`` nor a preset, or an id out of range.
    """
    import mujoco

    if isinstance(camera, FreeCamera):
        return camera
    if isinstance(camera, str):
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) >= 0:
            return camera
        if camera in PRESETS:
            return PRESETS[camera]
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
        raise ValueError(f"camera {camera!r} is not in the model; its cameras: {names}, presets: {sorted(PRESETS)}")
    if not -1 <= int(camera) < model.ncam:
        raise ValueError(f"camera id {camera} out of range: the model has {model.ncam} cameras (-1: free camera)")
    return int(camera)


class FastRenderer:
    """A reused offscreen renderer with the speed settings of the module docstring.

    :param model: the ``mujoco.MjModel`` to draw.
    :param width: frame width in pixels.
    :param height: frame height in pixels.
    :param camera: a camera name or id of the model (``-1``: the free camera), a :class:`FreeCamera`, or a
        :data:`PRESETS` name.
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
        camera: Camera = -1,
        shadows: bool = False,
        reflections: bool = False,
        offsamples: int = 0,
        shadow_size: int = 256,
    ) -> None:
        import mujoco

        if int(width) < 1 or int(height) < 1:
            raise ValueError(f"width and height must be >= 1, got {width} x {height}")
        resolved = resolve_camera(model, camera)
        self._camera = resolved.mjv() if isinstance(resolved, FreeCamera) else resolved
        model.vis.quality.offsamples = int(offsamples)
        model.vis.quality.shadowsize = int(shadow_size)
        self.camera, self.model = camera, model
        self.renderer = mujoco.Renderer(model, int(height), int(width))
        flags = self.renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(shadows)
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = bool(reflections)

    def render(self, data: Any) -> np.ndarray:
        """``(height, width, 3)`` uint8 RGB frame of ``data``'s state."""
        self.renderer.update_scene(data, camera=self._camera)
        return self.renderer.render()

    def viewpoint(self, data: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(3,)`` each: where :meth:`render` draws ``data`` from (the midpoint of MuJoCo's two eyes, ``ipd`` apart),
        its forward and its up direction, in world coordinates."""
        self.renderer.update_scene(data, camera=self._camera)
        gl, other = self.renderer.scene.camera
        return (np.array(gl.pos) + np.array(other.pos)) / 2, np.array(gl.forward), np.array(gl.up)

    def project(self, points: Any, data: Any) -> np.ndarray:
        """``(N, 2)`` pixel ``(column, row)`` of world points ``(N, 3)`` in this renderer's frame of ``data``.

        With the scene camera of :meth:`render` (position ``c``, forward ``f``, up ``u``, right ``r = f x u``; the
        frustum at the near plane ``n``: centre ``x0``, half-width ``w`` (MuJoCo's 0: ``(t - b) W / 2H``), bottom
        ``b`` and top ``t``), a point ``p``
        at ``d = p - c`` lands at ``x = n (d.r) / (d.f)``, ``y = n (d.u) / (d.f)``, column
        ``W (x - x0 + w) / 2w`` and row ``H (t - y) / (t - b)``.
        """
        pos, forward, up = self.viewpoint(data)
        gl = self.renderer.scene.camera[0]
        right = np.cross(forward, up)
        d = np.asarray(points, dtype=np.float64).reshape(-1, 3) - pos
        depth = d @ forward
        x, y = gl.frustum_near * (d @ right) / depth, gl.frustum_near * (d @ up) / depth
        width, height = self.renderer.width, self.renderer.height
        half = gl.frustum_width or (gl.frustum_top - gl.frustum_bottom) / 2 * width / height  # 0: from the aspect
        column = width * (x - gl.frustum_center + half) / (2 * half)
        row = height * (gl.frustum_top - y) / (gl.frustum_top - gl.frustum_bottom)
        return np.stack([column, row], axis=1)

    def close(self) -> None:
        self.renderer.close()


def same_structure(a: Any, b: Any) -> bool:
    """Whether two ``MjModel`` s are the same scene's (what a renderer of one needs to draw the other's data)."""
    sizes = ("nq", "nv", "nbody", "ngeom", "nsite", "ncam", "nlight", "nmesh", "ntex", "nmat")
    return all(getattr(a, n) == getattr(b, n) for n in sizes)


class RendererCache:
    """Process-wide :class:`FastRenderer` s, at most ``capacity``, the least recently used closed first.

    :param capacity: renderers kept (an MT50 process meets 50 scenes).
    """

    def __init__(self, capacity: int = 64) -> None:
        self.capacity = int(capacity)
        self._renderers: OrderedDict[Hashable, FastRenderer] = OrderedDict()
        self.made = 0  #: renderers made so far

    def get(self, key: Hashable, model: Any, width: int, height: int, camera: Camera) -> FastRenderer:
        """The renderer of scene ``key`` at this size and camera, made from ``model`` on first use (or when the
        cached one is another scene's, :func:`same_structure`)."""
        full = (key, int(width), int(height), camera)
        renderer = self._renderers.get(full)
        if renderer is None or not same_structure(renderer.model, model):
            if renderer is not None:
                renderer.close()
            renderer = FastRenderer(model, width, height, camera)
            if not self.made:  # after mujoco's GL module registered its own exit hook: this one runs first, while
                atexit.register(self.clear)  # EGL is still there (a context freed at teardown errs)
            self.made += 1
        self._renderers[full] = renderer
        self._renderers.move_to_end(full)
        while len(self._renderers) > self.capacity:
            self._renderers.popitem(last=False)[1].close()
        return renderer

    def clear(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()

    def __len__(self) -> int:
        return len(self._renderers)


SHARED = RendererCache()  #: the renderers of this process's observation modes
