"""The paper's Fig. 4 for any run and trajectory, and training curves; matplotlib, no pyplot.

Figures are ``matplotlib.figure.Figure`` objects with an Agg canvas: they render without a
display and never touch the global backend, so they work the same in scripts and notebooks.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator, NullFormatter

from moveint.datasets import InteractionDataset
from moveint.errors import CheckpointError
from moveint.training import checkpoint as ck
from moveint.training.methods import Predictor
from moveint.viz import style
from moveint.viz.data import (
    TrajectoryPrediction,
    arm_chains,
    joint_columns,
    partner_distance_for,
    place_partner,
    positions,
    torso,
    trajectory_prediction,
)

CARTESIAN_FIGSIZE = (14.0, 7.5)
DEFAULT_DPI = 100


def new_figure(figsize: tuple[float, float], dpi: float = DEFAULT_DPI) -> Figure:
    """A figure with its own Agg canvas (no pyplot, no global backend change)."""
    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, out: str | os.PathLike, dpi: float | None = None) -> Path:
    """Write ``fig`` (format from the suffix, e.g. .png, .pdf, .svg); returns the path.

    The image is exactly ``figsize * dpi`` pixels (no tight bounding box).
    """
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi or fig.dpi, facecolor="white")
    return path


def _time_caption(tp: TrajectoryPrediction) -> str:
    w = tp.info.window
    return (f"Time axis: the first predicted frame k+{w} of each window k (a window predicts "
            f"robot frames k+{w}..k+{2 * w - 1} from human frames k..k+{w - 1}); "
            f"{tp.info.sample_rate:g} Hz.")


# -- 3D scene (Cartesian agents) ------------------------------------------------------------

@dataclass
class Scene:
    """Joint positions of every agent in one frame, ``(K, J, 3)`` each (components ``(K, N, J, 3)``)."""

    human: np.ndarray
    truth: np.ndarray
    robot: np.ndarray
    components: np.ndarray | None
    human_chains: list[list[int]]
    robot_chains: list[list[int]]
    distance: float | None  # partner placement along x, None: shared frame
    human_torso: np.ndarray | None
    robot_torso: np.ndarray | None

    def points(self) -> np.ndarray:
        parts = [self.human.reshape(-1, 3), self.truth.reshape(-1, 3), self.robot.reshape(-1, 3)]
        if self.components is not None:
            parts.append(self.components.reshape(-1, 3))
        for t in (self.human_torso, self.robot_torso):
            if t is not None:
                parts.append(t)
        return np.concatenate(parts)


def build_scene(tp: TrajectoryPrediction, partner_distance: float | None = None) -> Scene:
    """Positions of the human, the generated and true partner arm and the components, in one frame.

    Body-frame datasets: the partner is rotated 180° about z and placed ``partner_distance`` m
    (default 1.0) along the human's x axis (see ``data.place_partner``).
    """
    info = tp.info
    if not info.robot_is_cartesian:
        raise ValueError(f"{info.name}: the robot is not Cartesian; no 3D scene of its arm")
    dist = partner_distance_for(info.name, partner_distance)
    place = (lambda p: p) if dist is None else (lambda p: place_partner(p, dist))
    hj = [j for j, _ in joint_columns(info.human_layout)]
    rj = [j for j, _ in joint_columns(info.robot_layout)]
    human = positions(tp.human, info.human_layout)
    truth = place(positions(tp.truth, info.robot_layout))
    robot = place(positions(tp.robot, info.robot_layout))
    comps = None if tp.components is None else place(positions(tp.components, info.robot_layout))
    h_torso = r_torso = None
    if dist is not None:  # body frames: the first joint of the first chain is the right shoulder
        h_torso = torso(human[0, arm_chains(hj)[0][0]])
        r_torso = place(torso(positions(tp.truth, info.robot_layout)[0, arm_chains(rj)[0][0]]))
    return Scene(human, truth, robot, comps, arm_chains(hj), arm_chains(rj), dist, h_torso, r_torso)


def set_equal_3d(ax, points: np.ndarray, margin: float = 0.03, min_span: float = 0.3,  # noqa: ANN001
                 zoom: float = 1.0) -> None:
    """Equal metric scale on all three axes around ``points`` ``(M, 3)``; at most 5 ticks each."""
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5))
    pts = points[np.isfinite(points).all(axis=1)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, span = (lo + hi) / 2, np.maximum(hi - lo, min_span) + 2 * margin
    ax.set_xlim(centre[0] - span[0] / 2, centre[0] + span[0] / 2)
    ax.set_ylim(centre[1] - span[1] / 2, centre[1] + span[1] / 2)
    ax.set_zlim(centre[2] - span[2] / 2, centre[2] + span[2] / 2)
    ax.set_box_aspect(tuple(span), zoom=zoom)


def _arm(ax, pose: np.ndarray, chains: list[list[int]], color, **kw: Any):  # noqa: ANN001, ANN202
    lines = []
    for chain in chains:
        p = pose[chain]
        lines += ax.plot(p[:, 0], p[:, 1], p[:, 2], color=color, **kw)
    return lines


def _torso(ax, t: np.ndarray | None) -> None:  # noqa: ANN001
    if t is None:
        return
    ax.plot(t[:2, 0], t[:2, 1], t[:2, 2], color=style.TORSO, lw=3, alpha=0.6, solid_capstyle="round")
    ax.plot(t[2:, 0], t[2:, 1], t[2:, 2], color=style.TORSO, lw=3, alpha=0.6, solid_capstyle="round")


def _ends(chains: list[list[int]]) -> list[int]:
    return [c[-1] for c in chains]


def legend_handles(n_components: int, skeleton: bool = True) -> list[Line2D]:
    """Legend entries in the paper's colours (human, generated, ground truth, components)."""
    m = "o" if skeleton else None
    handles = [Line2D([], [], color=style.HUMAN, lw=2, marker=m, label="human (observed)"),
               Line2D([], [], color=style.ROBOT, lw=2, marker=m, label="generated (MoVEInt)"),
               Line2D([], [], color=style.TRUTH, lw=1.6, ls="--", marker=m, label="ground truth")]
    for i, c in enumerate(style.component_colors(n_components)):
        handles.append(Line2D([], [], color=c, lw=1.4, label=f"component {i + 1}"))
    return handles


def _generated_label(tp: TrajectoryPrediction) -> str:
    return "generated (MoVEInt)" if tp.method == "moveint" else f"generated ({tp.method})"


def _header(fig: Figure, tp: TrajectoryPrediction, skeleton: bool, fontsize: float = 9,
            rows: int = 1) -> None:
    """Title on the first line, the legend (paper colours) below it, in ``rows`` rows."""
    h = fig.get_figheight()
    handles = legend_handles(tp.num_components if tp.components is not None else 0, skeleton)
    handles[1].set_label(_generated_label(tp))
    fig.suptitle(tp.title, fontsize=fontsize + 4, y=1 - 0.28 / h, va="center")
    fig.legend(handles=handles, loc="upper center", ncol=math.ceil(len(handles) / rows),
               fontsize=fontsize, frameon=False, bbox_to_anchor=(0.5, 1 - 0.45 / h),
               handlelength=2.4, borderpad=0.2, labelspacing=0.25, columnspacing=1.4)


def draw_scene(ax, tp: TrajectoryPrediction, scene: Scene, poses: list[int]) -> None:  # noqa: ANN001
    """The static Fig. 4 scene: wrist paths over the whole trajectory, arms at ``poses``."""
    _torso(ax, scene.human_torso)
    _torso(ax, scene.robot_torso)
    for e in _ends(scene.human_chains):
        ax.plot(*scene.human[:, e].T, color=style.HUMAN, lw=1.4)
    for e in _ends(scene.robot_chains):
        ax.plot(*scene.truth[:, e].T, color=style.TRUTH, lw=1.4, ls="--")
        if scene.components is not None:
            for i, c in enumerate(style.component_colors(scene.components.shape[1])):
                ax.plot(*scene.components[:, i, e].T, color=c, lw=1.1, alpha=0.85)
        ax.plot(*scene.robot[:, e].T, color=style.ROBOT, lw=1.8)
    n = len(poses)
    for rank, k in enumerate(poses):
        op = 0.55 + 0.45 * (rank + 1) / n  # later poses are more opaque
        _arm(ax, scene.human[k], scene.human_chains, style.HUMAN, lw=2.4, marker="o", ms=4, alpha=op)
        _arm(ax, scene.truth[k], scene.robot_chains, style.TRUTH, lw=1.8, ls="--", marker="o",
             ms=3, alpha=op)
        if scene.components is not None:
            for i, c in enumerate(style.component_colors(scene.components.shape[1])):
                _arm(ax, scene.components[k, i], scene.robot_chains, c, lw=1.2, marker=".",
                     alpha=0.8 * op)
        _arm(ax, scene.robot[k], scene.robot_chains, style.ROBOT, lw=2.6, marker="o", ms=4, alpha=op)
        wrist = scene.robot[k, _ends(scene.robot_chains)[0]]
        ax.text(wrist[0], wrist[1], wrist[2] + 0.03, f"{tp.time[k]:.1f} s", fontsize=8,
                color=style.ROBOT, ha="center")
        hw = scene.human[k, _ends(scene.human_chains)[0]]
        ax.text(hw[0], hw[1], hw[2] + 0.03, f"{tp.time[k]:.1f} s", fontsize=8,
                color=style.HUMAN, ha="center")
    style_3d(ax, scene)


ELEV, AZIM = 22.0, -108.0  # seen from behind the human's right shoulder; the partner faces us


def style_3d(ax, scene: Scene, elev: float = ELEV, azim: float = AZIM,  # noqa: ANN001
             zoom: float = 1.12) -> None:
    set_equal_3d(ax, scene.points(), zoom=zoom)
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x (m)", labelpad=2)
    ax.set_ylabel("y (m)", labelpad=2)
    ax.set_zlabel("z (m)", labelpad=2)
    ax.tick_params(labelsize=7, pad=0)
    if scene.distance is None:
        frame = "shared recording frame"
    else:
        frame = (f"human's body frame (x fwd, y left, z up); partner at {scene.distance:g} m, "
                 "turned 180°")
    ax.set_title(frame, fontsize=8.5, pad=0)


def pose_indices(k: int, n: int = 3) -> list[int]:
    """``n`` window indices spread over the trajectory (avoiding the resting first/last frames)."""
    if k <= 1 or n <= 1:
        return [max(0, (k - 1) // 2)]
    return sorted({int(round(f * (k - 1))) for f in np.linspace(0.15, 0.85, n)})


# -- 2D panels ------------------------------------------------------------------------------

def dominant_note(tp: TrajectoryPrediction, level: float = 0.97) -> str:
    """A note when one component holds (almost) all the weight all the time: its decoding then
    coincides with the generated (blue) line and is hidden under it."""
    if tp.alpha is None or tp.alpha.shape[1] < 2:
        return ""
    top = tp.alpha.argmax(axis=1)
    if (top == top[0]).all() and (tp.alpha.max(axis=1) >= level).all():
        return (rf"component {top[0] + 1} holds $\alpha \geq {level:g}$ throughout:" "\n"
                "its decoding lies under the generated (blue) line")
    return ""


def weights_name(tp: TrajectoryPrediction, short: bool = False) -> str:
    """What the ``alpha`` panel shows: MoVEInt's mixture weights, or an HMM baseline's state
    probabilities (its forward variable), which are not mixture components of a policy."""
    if tp.method in ("mild", "hmm-gmr"):
        return "state probability" if short else "HMM state probabilities (forward variable)"
    return r"mixture weight $\alpha_i$" if short else r"mixture weights $\alpha_i$"


def draw_alpha(ax, tp: TrajectoryPrediction, title: bool = True) -> None:  # noqa: ANN001
    """Mixture weights over time, one line per component."""
    assert tp.alpha is not None
    for i, c in enumerate(style.component_colors(tp.alpha.shape[1])):
        ax.plot(tp.time, tp.alpha[:, i], color=c, lw=1.8, label=rf"$\alpha_{{{i + 1}}}$")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlim(tp.time[0], tp.time[-1])
    ax.set_ylabel(weights_name(tp, short=True))
    ax.set_xlabel("time (s)")
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(f"{weights_name(tp)} over time — action: {tp.action}", fontsize=10)
    note = dominant_note(tp)
    if note:
        ax.text(0.01, 0.5, note, transform=ax.transAxes, fontsize=8, color="0.3", va="center")
    ax.legend(loc="upper right", fontsize=7, ncol=min(tp.alpha.shape[1], 6), framealpha=0.8)


def _no_panel_note(ax, text: str) -> None:  # noqa: ANN001
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=9,
            color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])


def draw_series(ax, tp: TrajectoryPrediction, label: str, truth: np.ndarray,  # noqa: ANN001
                robot: np.ndarray, comps: np.ndarray | None) -> None:
    """One robot feature over time: ground truth, generated, and each component's decoding."""
    if comps is not None:
        for i, c in enumerate(style.component_colors(comps.shape[1])):
            ax.plot(tp.time, comps[:, i], color=c, lw=1.0, alpha=0.9)
    ax.plot(tp.time, truth, color=style.TRUTH, lw=1.8, ls="--")
    ax.plot(tp.time, robot, color=style.ROBOT, lw=1.8)
    ax.set_xlim(tp.time[0], tp.time[-1])
    ax.set_ylabel(label, fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)


# -- the figures ----------------------------------------------------------------------------

def _cartesian_figure(tp: TrajectoryPrediction, partner_distance: float | None, n_poses: int,
                      figsize: tuple[float, float] | None, dpi: float) -> Figure:
    info = tp.info
    scene = build_scene(tp, partner_distance)
    fig = new_figure(figsize or CARTESIAN_FIGSIZE, dpi)
    has_alpha = tp.alpha is not None
    rows = 3 + (1 if has_alpha else 0)
    h = fig.get_figheight()
    gs = fig.add_gridspec(rows, 2, width_ratios=[1.3, 1], height_ratios=[1] * 3 + [1.6] * has_alpha,
                          left=0.0, right=0.985, top=1 - 1.05 / h, bottom=0.9 / h, wspace=0.1,
                          hspace=0.3)
    ax3 = fig.add_subplot(gs[:, 0], projection="3d")
    draw_scene(ax3, tp, scene, pose_indices(len(tp.time), n_poses))
    _header(fig, tp, skeleton=True)

    # the partner's (first) end effector over time, in its own body frame
    rjoints = joint_columns(info.robot_layout)
    end = _ends(arm_chains([j for j, _ in rjoints]))[0]
    jname = rjoints[end][0]
    truth = positions(tp.truth, info.robot_layout)[:, end]
    robot = positions(tp.robot, info.robot_layout)[:, end]
    comps = None if tp.components is None else positions(tp.components, info.robot_layout)[:, :, end]
    first = None
    for c in range(3):
        ax = fig.add_subplot(gs[c, 1], sharex=first)
        first = first or ax
        draw_series(ax, tp, f"{jname} {'xyz'[c]} (m)", truth[:, c], robot[:, c],
                    None if comps is None else comps[:, :, c])
        if c == 0:
            ax.set_title(f"partner's {jname} over time (its own body frame, m)", fontsize=10)
        if c < 2 or has_alpha:
            ax.tick_params(labelbottom=False)
        else:
            ax.set_xlabel("time (s)")
    if has_alpha:
        draw_alpha(fig.add_subplot(gs[3, 1], sharex=first), tp)
    fig.text(0.01, 0.25 / h, _time_caption(tp) + f" Arms drawn at {len(pose_indices(len(tp.time), n_poses))}"
             " time steps (labelled, later = more opaque); lines = wrist paths.", fontsize=8,
             color="0.3")
    return fig


def _human_arm_view(ax, tp: TrajectoryPrediction, poses: list[int]) -> None:  # noqa: ANN001
    info = tp.info
    hj = [j for j, _ in joint_columns(info.human_layout)]
    chains = arm_chains(hj)
    human = positions(tp.human, info.human_layout)
    for e in _ends(chains):
        ax.plot(*human[:, e].T, color=style.HUMAN, lw=1.4)
    for rank, k in enumerate(poses):
        _arm(ax, human[k], chains, style.HUMAN, lw=2.4, marker="o", ms=4,
             alpha=0.55 + 0.45 * (rank + 1) / len(poses))
        hw = human[k, _ends(chains)[0]]
        ax.text(hw[0], hw[1], hw[2] + 0.03, f"{tp.time[k]:.1f} s", fontsize=7, color=style.HUMAN)
    set_equal_3d(ax, human.reshape(-1, 3), min_span=0.25)
    ax.view_init(elev=ELEV, azim=AZIM)
    ax.tick_params(labelsize=6, pad=0)
    ax.set_xlabel("x (m)", fontsize=7, labelpad=0)
    ax.set_ylabel("y (m)", fontsize=7, labelpad=0)
    ax.set_zlabel("z (m)", fontsize=7, labelpad=0)
    ax.set_title("observed human arm (own frame)", fontsize=9, pad=0)


def _joint_figure(tp: TrajectoryPrediction, n_poses: int, figsize: tuple[float, float] | None,
                  dpi: float) -> Figure:
    info = tp.info
    names = info.robot_layout
    nj = len(names)
    ncols = 2 if nj > 1 else 1
    nrows = math.ceil(nj / ncols)
    fig = new_figure(figsize or (14.0, 1.9 * nrows + 5.0), dpi)
    h = fig.get_figheight()
    gs = fig.add_gridspec(nrows + 1, 2, height_ratios=[1] * nrows + [2.3], left=0.055, right=0.985,
                          top=1 - 1.1 / h, bottom=0.85 / h, hspace=0.32, wspace=0.14)
    first = None
    comps = tp.components
    for j in range(nj):
        ax = fig.add_subplot(gs[j // ncols, j % ncols], sharex=first)
        first = first or ax
        draw_series(ax, tp, info.robot_units, tp.truth[:, j], tp.robot[:, j],
                    None if comps is None else comps[:, :, j])
        ax.set_title(names[j], fontsize=9.5, pad=3)
        if j + ncols < nj:  # another panel below: share its time labels
            ax.tick_params(labelbottom=False)
        else:
            ax.set_xlabel("time (s)", fontsize=8)
    _header(fig, tp, skeleton=False)
    ax3 = fig.add_subplot(gs[nrows, 0], projection="3d")
    _human_arm_view(ax3, tp, pose_indices(len(tp.time), n_poses))
    if tp.alpha is not None:
        draw_alpha(fig.add_subplot(gs[nrows, 1], sharex=first), tp)
    else:
        _no_panel_note(fig.add_subplot(gs[nrows, 1]), f"{tp.method} predicts no mixture weights")
    parts = " and each mixture component decoded" if tp.components is not None else ""
    fig.text(0.01, 0.25 / h, _time_caption(tp) + " Robot joint angles: generated vs ground "
             f"truth{parts}.", fontsize=8, color="0.3")
    return fig


def figure_for(tp: TrajectoryPrediction, partner_distance: float | None = None, n_poses: int = 3,
               figsize: tuple[float, float] | None = None, dpi: float = DEFAULT_DPI) -> Figure:
    """The Fig. 4 layout for an already computed ``TrajectoryPrediction``."""
    if tp.info.robot_is_cartesian:
        return _cartesian_figure(tp, partner_distance, n_poses, figsize, dpi)
    return _joint_figure(tp, n_poses, figsize, dpi)


def plot_trajectory(run: str | os.PathLike | Predictor, trajectory: int = 0, split: str = "test",
                    data_dir: str | os.PathLike | None = None, *,
                    dataset: InteractionDataset | None = None,
                    partner_distance: float | None = None, n_poses: int = 3,
                    figsize: tuple[float, float] | None = None, dpi: float = DEFAULT_DPI,
                    out: str | os.PathLike | None = None) -> Figure:
    """The paper's Fig. 4 for one trajectory of a run (a run directory or a loaded predictor).

    Cartesian datasets: a 3D scene of the human arm (red), the generated partner arm (blue), its
    ground truth (black) and each mixture component decoded (green, magenta, orange, ...), plus
    the partner's wrist over time and the mixture weights. Joint-angle datasets (Pepper, YuMi):
    each robot joint over time, the observed human arm and the mixture weights. ``out`` also
    saves the figure (exactly ``figsize * dpi`` pixels).
    """
    tp = trajectory_prediction(run, trajectory, split, data_dir, dataset)
    fig = figure_for(tp, partner_distance, n_poses, figsize, dpi)
    if out is not None:
        save_figure(fig, out)
    return fig


# -- training curves ------------------------------------------------------------------------

_SKIP = {"epoch", "best_epoch", "seconds"}
_TITLES = {"loss": "total loss", "recon_vae": "reconstruction (VAE)",
           "recon_bc": "reconstruction (BC, from the MDN prior)", "kl": "KL (posterior ‖ MDN prior)",
           "sep": "separation loss L_sep", "val_error": "validation error (Table II measure, unscaled)"}
_ORDER = ["loss", "recon_vae", "recon_bc", "kl", "sep", "val_error"]


def read_history(path: str | os.PathLike) -> list[dict]:
    """Rows of a ``history.jsonl``; an unfinished last line (run still writing) is ignored."""
    rows = []
    for line in Path(path).read_text().splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


def _terms(rows: list[dict]) -> list[str]:
    seen: list[str] = []
    for r in rows:
        for k, v in r.items():
            if k not in _SKIP and k not in seen and (v is None or isinstance(v, (int, float))):
                seen.append(k)
    return sorted(seen, key=lambda k: (_ORDER.index(k) if k in _ORDER else len(_ORDER), k))


def _series(rows: list[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    ep = np.array([r.get("epoch", i) for i, r in enumerate(rows)], dtype=float)
    val = np.array([np.nan if r.get(key) is None else float(r[key]) for r in rows], dtype=float)
    return ep, val


def plot_training_curves(run_dir: str | os.PathLike, figsize: tuple[float, float] | None = None,
                         dpi: float = DEFAULT_DPI, out: str | os.PathLike | None = None) -> Figure:
    """Every loss term of ``history.jsonl`` per epoch, one panel each.

    A refit run (``select/`` sub-run that chose the epoch count on the validation split) also
    shows the selection run's curves, dashed, and the epoch it selected.
    """
    run = Path(run_dir)
    if not (run / ck.HISTORY).is_file():
        if (run / ck.SELECTION).is_file():
            raise CheckpointError(f"HMM-GMR is fitted by EM, without epochs: no training curves "
                                  f"(its grid of validation errors is in {run / ck.SELECTION})")
        raise CheckpointError(f"{run / ck.HISTORY}: not found; is {run} a run directory with at "
                              "least one finished epoch?")
    rows = read_history(run / ck.HISTORY)
    sel_path = run / "select" / ck.HISTORY
    sel = read_history(sel_path) if sel_path.is_file() else []
    terms = [t for t in _terms(rows + sel)
             if np.isfinite(_series(rows, t)[1]).any() or np.isfinite(_series(sel, t)[1]).any()]
    if not terms:
        raise CheckpointError(f"{run / ck.HISTORY}: no loss terms recorded yet")
    ncols = min(3, len(terms))
    nrows = math.ceil(len(terms) / ncols)
    fig = new_figure(figsize or (4.6 * ncols, 2.9 * nrows + 0.7), dpi)
    gs = fig.add_gridspec(nrows, ncols, left=0.07, right=0.98, bottom=0.5 / fig.get_figheight() + 0.04,
                          top=1 - 0.75 / fig.get_figheight(), hspace=0.55, wspace=0.28)
    sel_best = next((r.get("best_epoch") for r in reversed(sel) if r.get("best_epoch") is not None),
                    None)
    best = next((r.get("best_epoch") for r in reversed(rows) if r.get("best_epoch") is not None),
                None)
    for i, term in enumerate(terms):
        ax = fig.add_subplot(gs[i // ncols, i % ncols])
        values = []
        for data, kw in ((sel, dict(color="0.45", ls="--", lw=1.2, label="selection run (select/)")),
                         (rows, dict(color=style.ROBOT, lw=1.5, label="run"))):
            ep, v = _series(data, term)
            if np.isfinite(v).any():
                ax.plot(ep, v, **kw)
                values.append(v[np.isfinite(v)])
        allv = np.concatenate(values)
        if (allv > 0).all() and allv.max() / allv.min() > 30:
            ax.set_yscale("log")
            ax.yaxis.set_minor_formatter(NullFormatter())
        if sel and sel_best is not None:
            ax.axvline(sel_best, color="0.45", ls=":", lw=1, label=f"selected epoch {sel_best}")
        elif best is not None and term == "val_error":
            ax.axvline(best, color=style.ROBOT, ls=":", lw=1, label=f"best epoch {best}")
        ax.set_title(_TITLES.get(term, term), fontsize=9.5)
        ax.set_xlabel("epoch", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        if i == 0 or term == "val_error":
            ax.legend(fontsize=7, loc="upper right")
    cfg = ck.load_json(run / ck.CONFIG) if (run / ck.CONFIG).is_file() else {}
    fig.suptitle(f"training curves — {cfg.get('dataset', '?')} · {cfg.get('method', '?')} · {run}",
                 fontsize=11, y=1 - 0.25 / fig.get_figheight())
    if out is not None:
        save_figure(fig, out)
    return fig
