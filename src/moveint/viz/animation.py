"""The Fig. 4 scene as an animation over a trajectory (matplotlib animation, Pillow GIF writer).

Cartesian datasets: the 3D scene (human red, generated partner blue, ground truth black,
components green/magenta/orange) with the arms at the current frame and the wrist trails so
far, beside the mixture weights with a moving time cursor. Joint-angle datasets (Pepper,
YuMi): the observed human arm moving in 3D beside the robot's joint angles and the mixture
weights, each with a moving time cursor.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.figure import Figure

from moveint.datasets import InteractionDataset
from moveint.training.methods import Predictor
from moveint.viz import figures as F
from moveint.viz import style
from moveint.viz.data import (
    TrajectoryPrediction,
    arm_chains,
    joint_columns,
    positions,
    trajectory_prediction,
)

ANIMATION_DPI = 72


def frame_indices(k: int, max_frames: int) -> np.ndarray:
    """At most ``max_frames`` window indices, evenly spread over ``0 .. k-1`` (first and last kept)."""
    n = max(1, min(k, max_frames))
    return np.unique(np.linspace(0, k - 1, n).round().astype(int))


def _set_arm(lines: list, pose: np.ndarray, chains: list[list[int]]) -> None:
    for line, chain in zip(lines, chains, strict=True):
        p = pose[chain]
        line.set_data_3d(p[:, 0], p[:, 1], p[:, 2])


def _set_path(line, path: np.ndarray) -> None:  # noqa: ANN001
    line.set_data_3d(path[:, 0], path[:, 1], path[:, 2])


def _cursors(axes: list) -> list:
    return [ax.axvline(np.nan, color="0.25", lw=1.2, ls="-", alpha=0.8) for ax in axes]


def _move(cursors: list, t: float) -> None:
    for c in cursors:
        c.set_xdata([t, t])


def _cartesian(fig: Figure, tp: TrajectoryPrediction, partner_distance: float | None
               ) -> Callable[[int], None]:
    scene = F.build_scene(tp, partner_distance)
    h = fig.get_figheight()
    has_alpha = tp.alpha is not None
    gs = fig.add_gridspec(1, 2 if has_alpha else 1, width_ratios=[2.0, 1] if has_alpha else [1],
                          left=0.0, right=0.975, top=1 - 1.05 / h, bottom=0.6 / h, wspace=0.08)
    ax = fig.add_subplot(gs[0, 0], projection="3d")
    F._torso(ax, scene.human_torso)
    F._torso(ax, scene.robot_torso)
    hends, rends = F._ends(scene.human_chains), F._ends(scene.robot_chains)
    for e in hends:  # whole paths, faint: where the motion goes
        ax.plot(*scene.human[:, e].T, color=style.HUMAN, lw=0.8, alpha=0.2)
    for e in rends:
        ax.plot(*scene.truth[:, e].T, color=style.TRUTH, lw=0.8, alpha=0.2, ls="--")
        ax.plot(*scene.robot[:, e].T, color=style.ROBOT, lw=0.8, alpha=0.2)
    ncomp = 0 if scene.components is None else scene.components.shape[1]
    colors = style.component_colors(ncomp)
    trails = ([(ax.plot([], [], [], color=style.HUMAN, lw=1.4)[0], scene.human, e) for e in hends]
              + [(ax.plot([], [], [], color=style.TRUTH, lw=1.3, ls="--")[0], scene.truth, e)
                 for e in rends]
              + [(ax.plot([], [], [], color=style.ROBOT, lw=1.6)[0], scene.robot, e) for e in rends])
    arms = []
    for i in range(ncomp):
        arms.append((F._arm(ax, scene.components[0, i], scene.robot_chains, colors[i], lw=1.3,
                            marker=".", alpha=0.8), scene.components[:, i], scene.robot_chains))
    arms += [(F._arm(ax, scene.truth[0], scene.robot_chains, style.TRUTH, lw=1.8, ls="--",
                     marker="o", ms=3), scene.truth, scene.robot_chains),
             (F._arm(ax, scene.human[0], scene.human_chains, style.HUMAN, lw=2.6, marker="o", ms=4),
              scene.human, scene.human_chains),
             (F._arm(ax, scene.robot[0], scene.robot_chains, style.ROBOT, lw=2.6, marker="o", ms=4),
              scene.robot, scene.robot_chains)]
    F.style_3d(ax, scene, zoom=1.15)
    cursors, dots = [], []
    if has_alpha:
        ax_a = fig.add_subplot(gs[0, 1])
        F.draw_alpha(ax_a, tp, title=False)
        ax_a.set_title(f"{F.weights_name(tp)} — action: {tp.action}", fontsize=9)
        for t in ax_a.texts:
            t.set_fontsize(6.5)
        cursors = _cursors([ax_a])
        dots = [ax_a.plot([], [], "o", color=c, ms=5)[0] for c in colors[: tp.alpha.shape[1]]]
    clock = fig.text(0.01, 0.3 / h, "", fontsize=10)

    def update(k: int) -> None:
        for line, path, e in trails:
            _set_path(line, path[: k + 1, e])
        for lines, poses, chains in arms:
            _set_arm(lines, poses[k], chains)
        _move(cursors, tp.time[k])
        for i, d in enumerate(dots):
            d.set_data([tp.time[k]], [tp.alpha[k, i]])
        clock.set_text(f"t = {tp.time[k]:5.2f} s (frame {tp.frames[k]}: the first predicted frame of "
                       f"window {k})")
    return update


def _joints(fig: Figure, tp: TrajectoryPrediction) -> Callable[[int], None]:
    info = tp.info
    h = fig.get_figheight()
    nj = len(info.robot_layout)
    ncols = 2 if nj > 1 else 1
    nrows = math.ceil(nj / ncols)
    outer = fig.add_gridspec(1, 2, width_ratios=[1, 2.1], left=0.0, right=0.985, top=1 - 1.05 / h,
                             bottom=0.55 / h, wspace=0.05)
    right = outer[0, 1].subgridspec(nrows + 1, ncols, height_ratios=[1] * nrows + [1.5],
                                    hspace=0.55, wspace=0.25)
    panels, first = [], None
    for j in range(nj):
        ax = fig.add_subplot(right[j // ncols, j % ncols], sharex=first)
        first = first or ax
        F.draw_series(ax, tp, "", tp.truth[:, j], tp.robot[:, j],
                      None if tp.components is None else tp.components[:, :, j])
        ax.set_title(f"{info.robot_layout[j]} ({info.robot_units})", fontsize=8, pad=2)
        ax.tick_params(labelsize=6, labelbottom=j + ncols >= nj)
        panels.append(ax)
    if tp.alpha is not None:
        ax_a = fig.add_subplot(right[nrows, :], sharex=first)
        F.draw_alpha(ax_a, tp, title=False)
        ax_a.set_ylabel(r"$\alpha_i$", fontsize=8)
        ax_a.set_xlabel("time (s)", fontsize=8)
        ax_a.tick_params(labelsize=6)
        ax_a.legend(loc="upper right", fontsize=6, ncol=tp.alpha.shape[1])
        panels.append(ax_a)
    cursors = _cursors(panels)
    ax3 = fig.add_subplot(outer[0, 0], projection="3d")
    chains = arm_chains([j for j, _ in joint_columns(info.human_layout)])
    human = positions(tp.human, info.human_layout)
    ends = F._ends(chains)
    for e in ends:
        ax3.plot(*human[:, e].T, color=style.HUMAN, lw=0.8, alpha=0.2)
    trails = [ax3.plot([], [], [], color=style.HUMAN, lw=1.4)[0] for _ in ends]
    arm = F._arm(ax3, human[0], chains, style.HUMAN, lw=2.6, marker="o", ms=4)
    F.set_equal_3d(ax3, human.reshape(-1, 3), min_span=0.25, zoom=1.05)
    ax3.view_init(elev=F.ELEV, azim=F.AZIM)
    ax3.tick_params(labelsize=6, pad=0)
    ax3.set_title("observed human arm (own frame)", fontsize=9, pad=0)
    clock = fig.text(0.01, 0.25 / h, "", fontsize=9)

    def update(k: int) -> None:
        for line, e in zip(trails, ends, strict=True):
            _set_path(line, human[: k + 1, e])
        _set_arm(arm, human[k], chains)
        _move(cursors, tp.time[k])
        clock.set_text(f"t = {tp.time[k]:5.2f} s (frame {tp.frames[k]}: the first predicted frame of "
                       f"window {k})")
    return update


def animate_trajectory(run: str | os.PathLike | Predictor, trajectory: int = 0, split: str = "test",
                       data_dir: str | os.PathLike | None = None, out: str | os.PathLike | None = None,
                       *, dataset: InteractionDataset | None = None,
                       partner_distance: float | None = None, max_frames: int = 40,
                       fps: float | None = None, figsize: tuple[float, float] | None = None,
                       dpi: float = ANIMATION_DPI) -> FuncAnimation:
    """Animate one trajectory of a run; with ``out`` (``.gif``) also save it with Pillow.

    At most ``max_frames`` frames, evenly spread over the trajectory; ``fps`` defaults to real
    time (clipped to 2..25). Returns the ``FuncAnimation`` (in a notebook:
    ``IPython.display.HTML(anim.to_jshtml())``). Frames are ``figsize * dpi`` pixels.
    """
    if out is not None:
        _check_gif(out)
    tp = trajectory_prediction(run, trajectory, split, data_dir, dataset)
    if tp.info.robot_is_cartesian:
        fig = F.new_figure(figsize or (9.0, 5.0), dpi)
        update = _cartesian(fig, tp, partner_distance)
    else:
        nj = len(tp.info.robot_layout)
        fig = F.new_figure(figsize or (10.0, 4.2 + 0.45 * math.ceil(nj / 2)), dpi)
        update = _joints(fig, tp)
    F._header(fig, tp, skeleton=tp.info.robot_is_cartesian, fontsize=7.5, rows=2)
    idx = frame_indices(len(tp.time), max_frames)
    duration = len(tp.time) / tp.info.sample_rate
    rate = float(fps) if fps is not None else float(np.clip(len(idx) / max(duration, 1e-9), 2, 25))
    update(int(idx[0]))
    anim = FuncAnimation(fig, lambda i: update(int(i)), frames=[int(i) for i in idx],
                         interval=1000.0 / rate, blit=False, repeat=True,
                         cache_frame_data=False)
    anim.fps = rate  # type: ignore[attr-defined]  # for save_animation
    if out is not None:
        save_animation(anim, out, fps=rate, dpi=dpi)
    return anim


def _check_gif(out: str | os.PathLike) -> Path:
    path = Path(out)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"{path}: animations are written as .gif (Pillow)")
    return path


def save_animation(anim: FuncAnimation, out: str | os.PathLike, fps: float | None = None,
                   dpi: float | None = None) -> Path:
    """Write ``anim`` as a GIF with Pillow (no ffmpeg needed); returns the path."""
    path = _check_gif(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    rate = fps or getattr(anim, "fps", 10.0)
    fig = anim._fig  # noqa: SLF001 - the figure the animation draws on
    anim.save(str(path), writer=PillowWriter(fps=rate), dpi=dpi or fig.dpi,
              savefig_kwargs={"facecolor": "white"})
    return path
