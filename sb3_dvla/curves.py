"""Learning curves from SB3 ``Monitor`` files: success vs simulator steps, mean ± std over seeds.

One run is a folder of ``*.monitor.csv`` files (rl-zoo writes one per env in its run folder), read with SB3's
``monitor.load_results`` (each file's ``t`` is offset by its header's ``t_start``). Its episodes are ordered by
finishing time ``t``; the x value of an episode is the cumulative number of simulator steps of the
finished episodes, ``Σ inner_steps`` (chunked envs; monitor ``info_keywords`` must include ``inner_steps``) or
``Σ l`` (unchunked envs, one simulator step per decision). The y value is the rolling mean of ``is_success`` over
the last ``window`` episodes, from the ``window``-th finished episode on. Seeds of one group are interpolated onto a
common grid, up to the shortest run.
"""

from __future__ import annotations

import glob
import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd


def load_episodes(run: str | Path) -> pd.DataFrame:
    """All episodes of a run folder, by finishing time, with columns ``t`` (seconds since the folder's first
    monitor started), ``time`` (Unix time), ``is_success`` and ``env_steps``, and ``task_id`` where the monitors
    record it (multi-task envs: ``info["task_id"]`` in ``info_keywords``).

    :raises FileNotFoundError: if the folder has no monitor file.
    :raises ValueError: if the monitor files hold episodes but no ``is_success`` column.
    """
    from stable_baselines3.common.monitor import load_results

    files = sorted(Path(run).glob("*.monitor.csv"))
    if not files:
        raise FileNotFoundError(f"no *.monitor.csv in {run}: train with rl-zoo (-f LOGS) or wrap envs in Monitor")
    frame = load_results(str(run))  # SB3's reader: every file's t offset by its t_start, sorted by t
    if frame.empty:  # a process cut before any episode ended (e.g. a resumed run's first minutes)
        return pd.DataFrame({"t": [], "time": [], "is_success": [], "env_steps": []}, dtype=float)
    if "is_success" not in frame:
        raise ValueError(f"{run}: monitor files have no is_success; set monitor_kwargs info_keywords=('is_success',)")
    t_start = min(_monitor_header(f)["t_start"] for f in files)  # what load_results subtracted from every t
    steps = frame["inner_steps"] if "inner_steps" in frame else frame["l"]
    columns = {"t": frame["t"], "time": frame["t"] + t_start, "is_success": frame["is_success"].astype(float),
               "env_steps": steps.cumsum()}  # fmt: skip
    if "task_id" in frame:
        columns["task_id"] = frame["task_id"].astype(int)
    return pd.DataFrame(columns).reset_index(drop=True)


def _monitor_header(path: Path) -> dict:
    """The JSON of a monitor file's first line (``#{"t_start": ..., "env_id": ...}``)."""
    with path.open() as handle:
        return json.loads(handle.readline()[1:])


def load_resumed_episodes(
    folders: Sequence[str | Path], starts: Sequence[tuple[float | None, float]] = ()
) -> pd.DataFrame:
    """:func:`load_episodes` of a run that was resumed into new log folders (``..._1``, ``..._2``, in order): each
    folder's ``env_steps`` and ``t`` continue from where the previous folder's ended; a folder in which no episode
    ended adds nothing.

    :param starts: the run's ``(saved_at, started_at)`` Unix times, one per start of training
        (:func:`sb3_dvla.callbacks.resume.read_starts` of its checkpoint folder). The next start after a folder's
        last episode carried over only what was checkpointed up to its ``saved_at`` (0: nothing), so the folder's
        episodes that ended later are dropped: that work was discarded and redone, and counting it would add up to
        one update's simulator steps and wall time per restart.
    """
    frames, steps, t = [], 0.0, 0.0
    for folder in folders:
        frame = load_episodes(folder)
        if frame.empty:
            continue
        end = float(frame["time"].iloc[-1])
        carried = min((s for s in starts if s[1] > end), key=lambda s: s[1], default=(None, 0.0))[0]
        if carried is not None:
            frame = frame[frame["time"] <= carried]
            if frame.empty:
                continue
        frame = frame.assign(env_steps=frame["env_steps"] + steps, t=frame["t"] + t)
        steps, t = float(frame["env_steps"].iloc[-1]), float(frame["t"].iloc[-1])
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


Starts = Sequence[tuple[float | None, float]]  #: ``(saved_at, started_at)`` per start (see load_resumed_episodes)
StartsOf = Callable[[Path], Starts]  #: a run folder -> the starts its checkpoint folder logged


def load_run(folder: str | Path, starts: Starts = ()) -> pd.DataFrame:
    """The episodes of one run: a folder of monitor files, or an rl-zoo algorithm folder (``logs/ppo``) whose
    ``<env>_<n>`` subfolders are one run resumed into new folders (joined by :func:`load_resumed_episodes`, which
    drops with ``starts`` what a restart redid)."""
    path = Path(folder)
    if any(path.glob("*.monitor.csv")):
        return load_episodes(path)
    parts = [f for f in path.glob("*_[0-9]*") if f.is_dir() and any(f.glob("*.monitor.csv"))]
    if not parts:
        raise FileNotFoundError(f"no *.monitor.csv in {path} or its <env>_<n> subfolders")
    ordered: list[Path] = sorted(parts, key=lambda f: int(f.name.rpartition("_")[2]))
    return load_resumed_episodes(ordered, starts)


def rolling_success(episodes: pd.DataFrame, window: int, x: str = "env_steps") -> tuple[np.ndarray, np.ndarray]:
    """A run's rolling success at full resolution: ``(xs, ys)``, one point per finished episode from the
    ``window``-th on, ``xs`` its column ``x`` (``env_steps`` or ``t``), ``ys`` the mean of ``is_success`` over the
    last ``window`` episodes.

    The curve starts at the ``window``-th finished episode: earlier averages would over-weight the successes,
    which finish first when success ends an episode.

    :raises ValueError: with fewer than ``window`` finished episodes.
    """
    rolling = episodes["is_success"].rolling(window, min_periods=window).mean().to_numpy()
    valid = ~np.isnan(rolling)
    if not valid.any():
        raise ValueError(f"fewer than window={window} finished episodes; pass a smaller --window")
    return episodes[x].to_numpy(dtype=float)[valid], rolling[valid]


def success_curve(episodes: pd.DataFrame, grid: np.ndarray, window: int) -> np.ndarray:
    """Rolling success over ``window`` finished episodes (:func:`rolling_success`), interpolated at ``grid``
    simulator steps."""
    return np.interp(grid, *rolling_success(episodes, window))


def run_curve(episodes: pd.DataFrame, window: int, x: str = "env_steps", n_points: int = 300) -> dict[str, list]:
    """One run's curve, small enough to keep per run: :func:`rolling_success` interpolated at ``n_points`` evenly
    spaced values of ``x`` from its first to its last point, as ``{x: grid, "success": values}`` (``x`` rounded to
    0.1, success to 1e-5). :func:`mean_curve` averages such curves over seeds."""
    xs, ys = rolling_success(episodes, window, x)
    grid = np.linspace(xs[0], xs[-1], n_points)
    return rounded_curve(x, grid, np.interp(grid, xs, ys))


def rounded_curve(x: str, grid: Sequence[float] | np.ndarray, success: Sequence[float] | np.ndarray) -> dict:
    """A curve as :func:`run_curve` stores one: ``{x: grid, "success": values}``, x rounded to 0.1, success to
    1e-5."""
    return {x: np.round(np.asarray(grid, float), 1).tolist(), "success": np.round(np.asarray(success), 5).tolist()}


def mean_curve(curves: Sequence[Mapping[str, Any]], x: str = "env_steps", n_points: int = 200) -> dict:
    """Runs' curves ``{x: values, "success": values}`` (x increasing) as one group's points: each run linearly
    interpolated onto the grid of ``n_points`` from the latest first x to the earliest last x (up to the shortest
    run), then ``{x: grid, "mean", "std", "n_runs"}`` over runs (std with ``ddof=0``)."""
    first, last = max(c[x][0] for c in curves), min(c[x][-1] for c in curves)
    grid = np.linspace(first, last, n_points)
    values = np.stack([np.interp(grid, c[x], c["success"]) for c in curves])  # (runs, n_points)
    return {x: grid.tolist(), "mean": values.mean(0).tolist(), "std": values.std(0).tolist(), "n_runs": len(curves)}


def parse_group(spec: str) -> tuple[str, list[Path]]:
    """``"LABEL=GLOB[,GLOB]"`` (split at the last ``=``, so ``"K=1=logs/k1_*"`` works) or ``"DIR"`` -> label and
    run folders.

    :raises FileNotFoundError: if a pattern matches nothing.
    """
    label, sep, patterns = spec.rpartition("=")
    if not sep:
        label, patterns = Path(spec).name, spec
    runs: list[Path] = []
    for pattern in patterns.split(","):
        matched = sorted(Path(p) for p in glob.glob(pattern) if Path(p).is_dir())
        if not matched:
            raise FileNotFoundError(f"no run folder matches {pattern!r}")
        runs.extend(matched)
    return label, runs


def plot_learning_curves(
    groups: Sequence[str | Path],
    out: str | Path,
    *,
    window: int = 50,
    n_points: int = 200,
    title: str | None = None,
    x: str = "env_steps",
    starts_of: StartsOf | None = None,
) -> Path:
    """Plot one mean ± std band per group and write ``out`` (an image) and ``out`` with ``.json`` (the points).

    :param groups: ``"LABEL=GLOB[,GLOB]"`` or run folders (see :func:`parse_group` and :func:`load_run`); seeds
        of a group are averaged.
    :param x: ``"env_steps"`` (simulator steps) or ``"t"`` (wall-clock seconds of training, from the monitors).
    :param starts_of: each run folder's start log (e.g. ``read_starts`` of its checkpoint folder), so that what a
        restart redid counts once; None: every episode counts.
    """
    points = dict(group_curve(spec, window=window, n_points=n_points, x=x, starts_of=starts_of) for spec in groups)
    return draw_curves(points, out, window=window, title=title)


def group_curve(
    spec: str | Path,
    *,
    window: int = 50,
    n_points: int = 200,
    x: str = "env_steps",
    starts_of: StartsOf | None = None,
) -> tuple[str, dict[str, list[float] | int]]:
    """One group's curve points, as :func:`plot_learning_curves` draws them: its label and ``{x: grid, "mean",
    "std", "n_runs"}`` over its seeds' runs (``spec``: see :func:`parse_group`; ``starts_of``: see there)."""
    if x not in ("env_steps", "t"):
        raise ValueError(f"x must be 'env_steps' or 't', got {x!r}")
    label, runs = parse_group(str(spec))
    episodes = [load_run(r, starts_of(r) if starts_of else ()) for r in runs]
    full = [dict(zip((x, "success"), rolling_success(e, window, x), strict=True)) for e in episodes]
    return label, mean_curve(full, x, n_points)


def draw_curves(
    points: dict[str, dict[str, list[float] | int]], out: str | Path, *, window: int, title: str | None = None
) -> Path:
    """Draw curve points as :func:`plot_learning_curves` computes them (per label: the x values under
    ``"env_steps"`` or ``"t"``, ``mean``, ``std``, ``n_runs``) and write ``out`` and ``out`` with ``.json``."""
    from matplotlib.figure import Figure  # no pyplot: no backend switch, no global figure state

    fig = Figure(figsize=(6.4, 4.0))
    ax = fig.subplots()
    x = "env_steps"
    for label, curve in points.items():
        x = "t" if "t" in curve else "env_steps"
        grid, mean, std = (np.asarray(curve[key], dtype=float) for key in (x, "mean", "std"))
        ax.plot(grid, mean, label=f"{label} (n={curve['n_runs']})")
        ax.fill_between(grid, mean - std, mean + std, alpha=0.2)
    ax.set_xlabel("simulator steps" if x == "env_steps" else "wall time (s)")
    ax.set_ylabel(f"training success (rolling {window} episodes)")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend()
    if title:
        ax.set_title(title)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    out.with_suffix(".json").write_text(json.dumps({"window": window, "groups": points}, indent=1))
    return out
