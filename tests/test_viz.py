"""Figures, animations, training curves, the HTML report and the plot/report commands.

Every figure type is rendered for runs trained for a couple of epochs inside the tests, on
``synthetic`` (Cartesian partner) and on the real NuiSI HRI-Pepper data (joint angles).
"""

from __future__ import annotations

import argparse
import base64
import dataclasses
import html
import io
import json
import re
import shutil
import sys

import matplotlib
import numpy as np
import pytest
from PIL import Image

from moveint import viz
from moveint.datasets import registry
from moveint.datasets.safe_npz import load_npz
from moveint.errors import DataChangedWarning, DataError, MoveintWarning, UnpublishedDataWarning
from moveint.evaluation.evaluate import evaluate, format_table
from moveint.training import TrainConfig, train
from moveint.training.methods import load_predictor
from moveint.viz import data as vdata
from moveint.viz.commands import add_commands
from moveint.viz.figures import build_scene

DPI = 40  # small images keep the tests fast; sizes are checked against figsize * dpi
_RUNS: dict[str, object] = {}  # runs trained once per test session, keyed by dataset/seed


def _config(epochs: int, seed: int = 0, refit: bool = False) -> TrainConfig:
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    return TrainConfig(epochs=epochs, seed=seed, **({"refit": refit} if "refit" in names else {}))


def _run(tmp_path_factory, dataset: str, seed: int = 0, data_dir=None, refit: bool = False):
    key = f"{dataset}-{seed}-{refit}"
    if key not in _RUNS:
        out = tmp_path_factory.mktemp(key) / "run"
        _RUNS[key] = train(dataset, out, config=_config(2, seed, refit), data_dir=data_dir,
                           progress=False, tensorboard=False)
    return _RUNS[key]


@pytest.fixture
def syn_run(tmp_path_factory):
    """A synthetic run trained for 2 epochs (with the refit phase when the trainer has one)."""
    return _run(tmp_path_factory, "synthetic", refit=True)


@pytest.fixture
def pepper_run(tmp_path_factory, data_dir):
    """A real NuiSI HRI-Pepper run (joint-angle robot), 2 epochs."""
    return _run(tmp_path_factory, "nuisi-pepper", data_dir=data_dir)


# -- image checks -----------------------------------------------------------------------------

def _rgb(img: Image.Image) -> np.ndarray:
    return np.asarray(img.convert("RGB")).astype(int)


def _count(a: np.ndarray, color: str) -> int:
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    masks = {"red": (r > 200) & (g < 80) & (b < 80), "blue": (b > 200) & (r < 80) & (g < 80),
             "green": (g > 90) & (g < 160) & (r < 60) & (b < 60),  # the paper's (0, 0.5, 0)
             "magenta": (r > 150) & (b > 150) & (g < 60)}
    return int(masks[color].sum())


def _check_png(path, figsize, dpi, colors=("red", "blue")) -> np.ndarray:
    img = Image.open(path)
    assert img.format == "PNG"
    assert img.size == (round(figsize[0] * dpi), round(figsize[1] * dpi))
    a = _rgb(img)
    assert a.std() > 15, "image looks blank"
    assert len(np.unique(a.reshape(-1, 3), axis=0)) > 256, "too few distinct colours"
    for c in colors:
        assert _count(a, c) > 20, f"no {c} lines in {path}"
    return a


def _check_gif(path, figsize, dpi, min_frames=3) -> list[np.ndarray]:
    img = Image.open(path)
    assert img.format == "GIF"
    assert img.size == (round(figsize[0] * dpi), round(figsize[1] * dpi))
    assert img.n_frames >= min_frames
    frames = []
    for i in range(img.n_frames):
        img.seek(i)
        frames.append(_rgb(img))
    assert any(np.abs(f - frames[0]).sum() > 0 for f in frames[1:]), "the animation does not move"
    mid = frames[len(frames) // 2]
    assert mid.std() > 15 and len(np.unique(mid.reshape(-1, 3), axis=0)) > 20
    assert _count(mid, "red") > 10 and _count(mid, "blue") > 10
    return frames


class NoMixture:
    """A baseline-like predictor: only ``robot``, no ``alpha`` / ``components``."""

    def __init__(self, run) -> None:
        self._p = load_predictor(run)
        self.config = dict(self._p.config, method="mild")

    def predict_trajectory(self, traj, info):
        return {"robot": self._p.predict_trajectory(traj, info)["robot"]}


# -- geometry and colours ---------------------------------------------------------------------

def test_component_colors_start_with_the_papers_and_stay_distinct():
    c = viz.component_colors(12)
    assert c[:3] == [(0.0, 0.5, 0.0), (0.75, 0.0, 0.75), (1.0, 0.6470588235294118, 0.0)]
    assert len(set(c)) == 12
    for col in c:  # never confusable with the human (red), robot (blue) or ground truth (black)
        assert col not in [(1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)]


def test_place_partner_faces_the_human():
    shoulder, forward = np.array([0.0, -0.17, 0.0]), np.array([0.3, -0.17, 0.0])
    placed = viz.place_partner(np.stack([shoulder, forward]), 1.0)
    np.testing.assert_allclose(placed[0], [1.0, 0.17, 0.0])
    assert placed[1, 0] < placed[0, 0]  # reaching forward means reaching towards the human
    assert vdata.partner_distance_for("handover-hhi", None) is None  # shared mocap frame
    assert vdata.partner_distance_for("nuisi-hhi", None) == 1.0


def test_layouts_become_arms():
    hhi = registry.info("nuisi-hhi")
    joints = vdata.joint_columns(hhi.robot_layout)
    assert [j for j, _ in joints] == ["shoulder", "elbow", "wrist"]
    assert joints[2][1] == [6, 7, 8]  # positions, not velocities
    assert vdata.arm_chains(["shoulder", "elbow", "wrist"]) == [[0, 1, 2]]
    # own data with a torso joint: the pelvis is not drawn as a link of the arm
    assert vdata.arm_chains(["shoulder", "elbow", "wrist", "pelvis"]) == [[0, 1, 2], [3]]
    assert vdata.arm_chains(["LUArm", "LFArm", "LHand", "RUArm", "RFArm", "RHand"]) == [[0, 1, 2],
                                                                                      [3, 4, 5]]


# -- figures ----------------------------------------------------------------------------------

def test_cartesian_figure_synthetic(syn_run, tmp_path):
    backend = matplotlib.rcParams._get_backend_or_none()
    had_pyplot = "matplotlib.pyplot" in sys.modules
    fig = viz.plot_trajectory(syn_run, trajectory=4, dpi=DPI, out=tmp_path / "t.png")
    figsize = tuple(fig.get_size_inches())
    a = _check_png(tmp_path / "t.png", figsize, DPI, colors=("red", "blue", "green", "magenta"))
    assert a.shape[:2] == (round(figsize[1] * DPI), round(figsize[0] * DPI))
    assert any(ax.name == "3d" for ax in fig.axes)
    texts = [ax.get_title() for ax in fig.axes] + [fig.get_suptitle()]
    action = registry.load("synthetic", "test")[4]
    name = registry.info("synthetic").action_names[action.action]
    assert any(name in t and "mixture weights" in t for t in texts)  # the alpha panel
    assert any("trajectory 4" in t for t in texts)
    # the library never switches the global backend nor needs pyplot
    assert matplotlib.rcParams._get_backend_or_none() == backend
    assert had_pyplot or "matplotlib.pyplot" not in sys.modules


def test_figure_from_a_loaded_predictor_and_custom_distance(syn_run, tmp_path):
    tp = viz.trajectory_prediction(load_predictor(syn_run), 0)
    ds = registry.load("synthetic", "test")
    k = ds[0].length + 1 - 2 * 5
    assert tp.robot.shape == (k, 18) and tp.alpha.shape == (k, 3)
    assert tp.components.shape == (k, 3, 18)
    np.testing.assert_array_equal(tp.truth, ds[0].robot[5: 5 + k])  # frame k+w of each window
    near, far = build_scene(tp, partner_distance=0.6), build_scene(tp, partner_distance=2.0)
    np.testing.assert_allclose(far.truth[..., 0] - near.truth[..., 0], 1.4)
    np.testing.assert_allclose(far.human, near.human)  # the human stays in its own frame
    np.testing.assert_allclose(near.robot[..., 1], -tp.robot[:, [1, 4, 7]])  # turned 180° about z


def test_predictor_without_mixture_skips_those_panels(syn_run, tmp_path):
    fig = viz.plot_trajectory(NoMixture(syn_run), 1, dpi=DPI, out=tmp_path / "bare.png")
    a = _check_png(tmp_path / "bare.png", tuple(fig.get_size_inches()), DPI)
    assert _count(a, "green") == 0 and _count(a, "magenta") == 0  # no component was drawn
    assert not any("mixture weights" in ax.get_title() for ax in fig.axes)
    assert "mild" in fig.get_suptitle()
    viz.animate_trajectory(NoMixture(syn_run), 1, out=tmp_path / "bare.gif", max_frames=3, dpi=DPI)
    assert Image.open(tmp_path / "bare.gif").n_frames == 3


class HMMLike(NoMixture):
    """A MILD-like predictor: ``robot`` and the HMM forward variable as ``alpha``."""

    def predict_trajectory(self, traj, info):
        out = self._p.predict_trajectory(traj, info)
        return {"robot": out["robot"], "alpha": out["alpha"]}


def test_hmm_baselines_show_state_probabilities_not_mixture_components(syn_run):
    fig = viz.plot_trajectory(HMMLike(syn_run), 1, dpi=DPI)
    titles = [ax.get_title() for ax in fig.axes]
    assert any("HMM state probabilities" in t for t in titles)
    assert not any("mixture weights" in t for t in titles)
    assert not any("mixture component" in t.get_text() for t in fig.texts)
    moveint_fig = viz.plot_trajectory(syn_run, 1, dpi=DPI)
    assert any("mixture weights" in ax.get_title() for ax in moveint_fig.axes)


def test_bad_trajectory_index_is_a_clear_error(syn_run):
    with pytest.raises(DataError, match="has 12 trajectories"):
        viz.plot_trajectory(syn_run, trajectory=99)
    # no Python negative indexing: `plot -k -1` would be saved as "...test-1.png"
    with pytest.raises(DataError, match="there is no trajectory -1"):
        viz.plot_trajectory(syn_run, trajectory=-1)


def test_animation_synthetic(syn_run, tmp_path):
    anim = viz.animate_trajectory(syn_run, 2, out=tmp_path / "a.gif", max_frames=5, dpi=DPI)
    figsize = tuple(anim._fig.get_size_inches())
    assert len(_check_gif(tmp_path / "a.gif", figsize, DPI)) == 5
    with pytest.raises(ValueError, match="gif"):
        viz.animate_trajectory(syn_run, 2, out=tmp_path / "a.mp4", max_frames=2, dpi=DPI)


def test_training_curves_show_every_loss_term(syn_run, tmp_path):
    fig = viz.plot_training_curves(syn_run, dpi=DPI, out=tmp_path / "c.png")
    _check_png(tmp_path / "c.png", tuple(fig.get_size_inches()), DPI, colors=("blue",))
    titles = " ".join(ax.get_title() for ax in fig.axes)
    for term in ("total loss", "VAE", "BC", "KL", "separation", "validation error"):
        assert term in titles
    if (syn_run / "select").is_dir():  # refit run: the selection run's curves are shown too
        labels = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().texts]
        assert any("selection run" in t for t in labels)


def test_joint_angle_figures_real_pepper(pepper_run, data_dir, tmp_path):
    fig = viz.plot_trajectory(pepper_run, 3, data_dir=data_dir, dpi=DPI, out=tmp_path / "p.png")
    _check_png(tmp_path / "p.png", tuple(fig.get_size_inches()), DPI,
               colors=("red", "blue", "green", "magenta"))
    titles = [ax.get_title() for ax in fig.axes]
    for joint in registry.info("nuisi-pepper").robot_layout:  # one panel per robot joint
        assert joint in titles
    assert any("handshake" in t for t in titles)  # test trajectory 3 is a handshake
    anim = viz.animate_trajectory(pepper_run, 3, data_dir=data_dir, out=tmp_path / "p.gif",
                                  max_frames=4, dpi=DPI)
    _check_gif(tmp_path / "p.gif", tuple(anim._fig.get_size_inches()), DPI)


# -- report -----------------------------------------------------------------------------------

def _check_self_contained(text: str) -> list[bytes]:
    assert "href=" not in text
    srcs = re.findall(r'src="([^"]*)"', text)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert not re.search(r"(?i)<(script|link|iframe)|url\(|@import|https?://", text)
    pngs = [base64.b64decode(s.split(",", 1)[1]) for s in srcs]
    for png in pngs:
        img = Image.open(io.BytesIO(png))
        assert img.format == "PNG" and img.size[0] > 100
    return pngs


def test_report_real_run_with_paper_values(pepper_run, data_dir, tmp_path):
    out = viz.write_report([pepper_run], tmp_path / "r.html", data_dir=data_dir, dpi=DPI)
    text = out.read_text()
    pngs = _check_self_contained(text)
    assert len(pngs) == 1 + 4  # training curves + one figure per action
    assert text.count("<table") == 1
    for action in ("wave", "handshake", "rocket", "parachute"):
        assert f"<td>{action}</td>" in text
    assert "0.044 ± 0.048" in text and "0.011 ± 0.008" in text  # paper: MoVEInt, Pepper
    assert "rad^2" in text


def test_report_across_seeds(syn_run, tmp_path_factory, tmp_path):
    other = _run(tmp_path_factory, "synthetic", seed=1, refit=True)  # syn_run's setting, seed 1
    out = viz.write_report([syn_run, other], tmp_path / "seeds.html", dpi=DPI, figures=False)
    text = out.read_text()
    assert len(_check_self_contained(text)) == 2  # the curves of each run
    assert "Across runs" in text and text.count("<table") == 3
    per_run = [[s.mean for s in evaluate(run, "test", save=False).scores] for run in (syn_run, other)]
    m, s = np.mean(per_run, axis=0), np.std(per_run, axis=0)
    assert f"{m[0]:.3f} ± {s[0]:.3f}" in text  # mean ± std of the per-seed means


def _copy_run(run, dest, **train):
    """A copy of ``run`` whose config.json stores other training settings (``train``)."""
    shutil.copytree(run, dest)
    cfg = json.loads((dest / "config.json").read_text())
    cfg["train"].update(train)
    (dest / "config.json").write_text(json.dumps(cfg))
    return dest


def test_report_pools_only_other_seeds_of_one_setting(syn_run, tmp_path_factory, tmp_path):
    other = _run(tmp_path_factory, "synthetic", seed=1, refit=True)
    longer = _copy_run(syn_run, tmp_path / "longer", epochs=400)  # seed 0, another setting
    again = _copy_run(syn_run, tmp_path / "again")  # seed 0, same setting: a re-run, not a seed
    twice = syn_run.parent / ".." / syn_run.parent.name / syn_run.name  # the same, another path
    out = viz.write_report([syn_run, longer, twice, other, again], tmp_path / "r.html", dpi=DPI,
                           figures=False)
    text = html.unescape(out.read_text())
    assert text.count("mean ± std across seeds") == 1  # one pooled table: syn_run + other only
    assert "2 seeds (0, 1)" in text
    per_run = [[s.mean for s in evaluate(r, "test", save=False).scores] for r in (syn_run, other)]
    m, sd = np.mean(per_run, axis=0), np.std(per_run, axis=0)
    assert f"{m[0]:.3f} ± {sd[0]:.3f}" in text
    assert re.search(rf"{re.escape(str(longer))} not pooled with {re.escape(str(syn_run))}: "
                     r"other training settings[^<]*epochs 400 vs 2", text)
    assert f"{again} not pooled with {syn_run}: same seed 0" in text
    assert f"{syn_run} was given more than once; counted once" in text
    assert text.count(f"— {syn_run}</h2>") == 1  # its own section once
    assert len(re.findall(r"<h2>synthetic · moveint — ", text)) == 4  # syn_run, longer, other, again


def test_report_paper_columns_only_on_the_published_test_split(pepper_run, data_dir, tmp_path):
    paper = "0.044 ± 0.048"  # MoVEInt's Table II wave value on NuiSI HRI-Pepper
    test = viz.write_report([pepper_run], tmp_path / "test.html", data_dir=data_dir,
                            figures=False).read_text()
    assert paper in test and "paper values omitted" not in test
    train = viz.write_report([pepper_run], tmp_path / "train.html", data_dir=data_dir,
                             split="train", figures=False).read_text()
    assert paper not in train and "ours / paper" not in train
    assert "paper values omitted: Table II is measured on the test split" in html.unescape(train)
    assert paper not in format_table(evaluate(pepper_run, "train", data_dir, save=False))

    # A file that is not the published one: the test split without its last (parachute) trajectory
    arrays = dict(load_npz(str(data_dir / "nuisi" / "traj_data.npz")))
    sub = tmp_path / "subset"
    (sub / "nuisi").mkdir(parents=True)
    kept = np.empty(len(arrays["test_data"]) - 1, dtype=object)
    kept[:] = list(arrays["test_data"][:-1])
    arrays.update(test_data=kept, test_labels=arrays["test_labels"][:-1])
    np.savez_compressed(sub / "nuisi" / "traj_data.npz", **arrays)
    with pytest.warns(MoveintWarning) as caught:  # not the published file, nor the run's
        table = format_table(evaluate(pepper_run, "test", sub, save=False))
    # each once (evaluate also reads the train split, for the unseen-action note)
    assert sorted((type(w.message) for w in caught), key=str) == [DataChangedWarning,
                                                                  UnpublishedDataWarning]
    assert paper not in table and "parachute 1" in table and "not the published data" in table
    with pytest.warns(MoveintWarning, match="not the published data|it changed since"):
        page = html.unescape(viz.write_report([pepper_run], tmp_path / "sub.html", data_dir=sub,
                                              figures=False).read_text())
    assert paper not in page and "not the published data" in page


def test_report_unit_is_not_nested_in_parentheses(syn_run, tmp_path_factory, tmp_path):
    other = _run(tmp_path_factory, "synthetic", seed=1, refit=True)
    text = html.unescape(viz.write_report([syn_run, other], tmp_path / "r.html", dpi=DPI,
                                          figures=False).read_text())
    assert "unit x100 (m)^2" in text
    assert "(x100 (" not in text


# -- command line -----------------------------------------------------------------------------

def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="moveint")
    sub = p.add_subparsers(dest="command", required=True)
    data_dir = argparse.ArgumentParser(add_help=False)
    data_dir.add_argument("--data-dir", default=None)
    add_commands(sub, data_dir)
    return p


def _cli(*argv: str) -> None:
    args = _parser().parse_args([str(a) for a in argv])
    args.func(args)


def test_cli_plot_animate_report(syn_run, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    _cli("plot", syn_run, "--trajectory", "3", "--dpi", DPI)  # default name in the current dir
    img = Image.open(tmp_path / f"synthetic-{syn_run.name}-test3.png")
    assert img.format == "PNG" and img.size == (round(14 * DPI), round(7.5 * DPI))
    _cli("plot", syn_run, "--trajectory", "3", "--animate", "--out", tmp_path / "f.gif",
         "--max-frames", "3", "--dpi", DPI)
    assert Image.open(tmp_path / "f.gif").n_frames == 3
    _cli("report", syn_run, "--out", tmp_path / "r.html", "--dpi", DPI, "--no-figures")
    _check_self_contained((tmp_path / "r.html").read_text())
    assert "wrote" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        _cli("plot", syn_run, "--animate", "--out", tmp_path / "x.png")


def test_report_shows_a_runs_deviation_from_the_published_setup(syn_run, tmp_path):
    run = tmp_path / "dev"
    shutil.copytree(syn_run, run)
    cfg = json.loads((run / "config.json").read_text())
    cfg["deviation"] = "human side trained from scratch"
    (run / "config.json").write_text(json.dumps(cfg))
    text = viz.write_report([run], tmp_path / "r.html", dpi=DPI, figures=False).read_text()
    assert "deviates from the published setup: human side trained from scratch" in text


def test_report_does_not_pool_a_pre_recipe_run_with_an_original_recipe_run(tmp_path):
    """An all-data run with the original activations written before recipes existed (no recipe
    or temporal_reduction keys) trained with the paper's temporal term: not a seed of a
    --recipe original run, although the keys both configs hold agree."""
    from moveint.models import MoVEIntConfig
    from moveint.viz.report import analyse_run, group_runs

    kw = dict(progress=False, tensorboard=False)
    new = train("synthetic", tmp_path / "new", config=TrainConfig(epochs=1, recipe="original"), **kw)
    from moveint.datasets import load

    model = MoVEIntConfig.for_dataset(load("synthetic", "train").info, head_activation=True,
                                      decoder_output_activation=True)
    old = train("synthetic", tmp_path / "old", model=model,
                config=TrainConfig(epochs=1, seed=1, val_fraction=0.0), **kw)
    cfg = json.loads((old / "config.json").read_text())
    del cfg["train"]["recipe"], cfg["model"]["temporal_reduction"]
    (old / "config.json").write_text(json.dumps(cfg))
    groups, notes = group_runs([analyse_run(r, figures=False) for r in (new, old)])
    assert len(groups) == 2
    assert any("temporal_reduction paper vs original" in n for n in notes), notes
