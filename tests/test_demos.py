"""Own demonstrations (moveint-demos/1 files): format, checks, and the whole user path."""

from __future__ import annotations

import html
import shutil
import subprocess
import sys

import numpy as np
import pytest

from moveint.datasets import info_for_run, load, save_demos
from moveint.datasets.transforms import with_velocity
from moveint.errors import CheckpointError, ConfigError, DataChangedWarning, DataError
from moveint.evaluation.evaluate import evaluate
from moveint.runtime import ReactivePolicy
from moveint.training import TrainConfig, train
from moveint.training import checkpoint as ck

JOINTS = ["shoulder", "elbow", "wrist"]
ROBOT = ["s_pitch", "s_roll", "e_yaw", "e_roll"]


def _demo(action: int, rng: np.random.Generator, frames: int = 60) -> tuple[np.ndarray, np.ndarray, str]:
    t = np.linspace(0, 2 * np.pi, frames)[:, None]
    human = 0.2 * np.sin((action + 1) * t + np.arange(9)) + 0.003 * rng.standard_normal((frames, 9))
    robot = 0.5 * np.sin((action + 1) * t + 0.3 + np.arange(4))
    return human, robot, ["wave", "push"][action]


def _save(path, name: str = "my-demos", n_train: int = 6, seed: int = 0, **kw):
    rng = np.random.default_rng(seed)
    return save_demos(path, name, [_demo(i % 2, rng) for i in range(n_train)],
                      [_demo(i % 2, rng) for i in range(2)], action_names=["wave", "push"],
                      human_joints=JOINTS, robot_joints=ROBOT, sample_rate=30, **kw)


def test_round_trip_builds_the_registered_feature_layout(tmp_path):
    rng = np.random.default_rng(0)
    train_demos = [_demo(i % 2, rng) for i in range(4)]
    path = save_demos(tmp_path / "d.npz", "my-demos", train_demos, train_demos[:1],
                      action_names=["wave", "push"], human_joints=JOINTS, robot_joints=ROBOT,
                      sample_rate=30)
    ds = load(str(path), "train")
    assert ds.name == "my-demos" and len(ds) == 4 and list(ds.actions) == [0, 1, 0, 1]
    # human [pos, vel] with the velocity as the first difference per frame, as NuiSI
    np.testing.assert_array_equal(ds[1].human, with_velocity(train_demos[1][0]))
    np.testing.assert_array_equal(ds[1].robot, train_demos[1][1])
    info = ds.info
    assert info.human_layout[:3] == ("human.shoulder.x", "human.shoulder.y", "human.shoulder.z")
    assert info.human_layout[9] == "human.shoulder.vx" and len(info.human_layout) == 18
    assert info.robot_layout == tuple(f"robot.{j}" for j in ROBOT)
    assert (info.input_dim, info.target_dim) == (90, 20)
    assert (info.error_groups, info.error_coords, info.error_scale) == (4, 1, 1.0)
    assert len(load(str(path), "test")) == 1


def test_cartesian_robot_gets_positions_and_velocities(tmp_path):
    rng = np.random.default_rng(1)
    demos = [(h, h[:, ::-1].copy(), "wave") for h, _, _ in (_demo(0, rng) for _ in range(2))]
    path = save_demos(tmp_path / "c.npz", "hh", demos, demos[:1], action_names=["wave"],
                      human_joints=JOINTS, robot_joints=JOINTS, sample_rate=20,
                      robot_kind="cartesian", robot_units="m")
    ds = load(str(path), "train")
    np.testing.assert_array_equal(ds[0].robot, with_velocity(demos[0][1]))
    assert ds.info.robot_is_cartesian and ds.info.error_groups == 6 and ds.info.error_coords == 3
    assert ds.info.error_scale == 100.0


@pytest.mark.parametrize("change, match", [
    (lambda h, r: (np.where(np.arange(len(h))[:, None] == 7, np.nan, h), r), r"frame 7"),
    (lambda h, r: (h[:, :8], r), r"shape \(60, 8\), expected \(T, 9\)"),
    (lambda h, r: (h[:9], r[:9]), "shorter than two windows"),
    (lambda h, r: (h, r[:-1]), "human has 60 frames but robot 59"),
])
def test_bad_demonstrations_are_named_when_saved(tmp_path, change, match):
    rng = np.random.default_rng(0)
    good = [_demo(0, rng) for _ in range(3)]
    h, r = change(good[2][0], good[2][1])
    bad = [*good[:2], (h, r, "wave")]
    with pytest.raises(DataError, match=match) as exc:
        save_demos(tmp_path / "d.npz", "x", bad, good[:1], action_names=["wave"],
                   human_joints=JOINTS, robot_joints=ROBOT, sample_rate=30)
    assert "train demonstration 2" in str(exc.value) and str(tmp_path / "d.npz") in str(exc.value)
    assert not (tmp_path / "d.npz").exists()


def test_bad_metadata_is_refused(tmp_path):
    rng = np.random.default_rng(0)
    demos = [_demo(0, rng)]
    kw = dict(action_names=["wave"], human_joints=JOINTS, robot_joints=ROBOT, sample_rate=30)
    with pytest.raises(DataError, match="is not one of"):
        save_demos(tmp_path / "d.npz", "x", [(*demos[0][:2], "jump")], demos, **kw)
    with pytest.raises(DataError, match="registered dataset"):
        save_demos(tmp_path / "d.npz", "nuisi-pepper", demos, demos, **kw)
    with pytest.raises(DataError, match="must end in .npz"):
        save_demos(tmp_path / "d.csv", "x", demos, demos, **kw)
    with pytest.raises(DataError, match="test split is empty"):
        save_demos(tmp_path / "d.npz", "x", demos, [], **kw)
    with pytest.raises(DataError, match="robot_kind"):
        save_demos(tmp_path / "d.npz", "x", demos, demos, robot_kind="angles", **kw)


def test_misused_arguments_are_refused_with_the_fix(tmp_path):
    rng = np.random.default_rng(0)
    demos = [_demo(0, rng), _demo(1, rng)]
    kw = dict(action_names=["wave", "push"], human_joints=JOINTS, robot_joints=ROBOT,
              sample_rate=30)
    d = tmp_path / "d.npz"
    cases = [
        (dict(kw, action_names="wave"), demos, r"'action_names' must be a list of names, not 'wave'"),
        (dict(kw, human_joints="wrist"), demos, r"'human_joints' must be a list"),
        (dict(kw, action_names=["wave", "wave"]), demos, r"names \['wave'\] more than once"),
        (dict(kw, window=0), demos, r"window must be a whole number of frames >= 1, not 0"),
        (kw, [(*demos[0][:2], 1.7)], r"action 1.7 is neither one of \['wave', 'push'\] nor a whole"),
        (kw, [demos[0][:2]], r"train demonstration 0: expected a \(human, robot, action\) triple"),
        (kw, [([[0.0] * 9] * 30 + [[0.0] * 8], demos[0][1][:31], "wave")],
         r"train demonstration 0 \(human, x y z per joint\): not a numeric"),
    ]
    for args, train_demos, match in cases:
        with pytest.raises(DataError, match=match):
            save_demos(d, "x", train_demos, demos, **args)
    with pytest.raises(DataError, match="must be a list of .* not one array of shape"):
        save_demos(d, "x", np.zeros((2, 60, 9)), demos, **kw)
    (tmp_path / "adir.npz").mkdir()
    with pytest.raises(DataError, match="is a directory"):
        save_demos(tmp_path / "adir.npz", "x", demos, demos, **kw)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir.npz"]  # nothing left behind
    # accepted: a whole-number float or numpy id, an upper-case suffix
    path = save_demos(tmp_path / "D.NPZ", "x", [(*demos[0][:2], np.int64(1)), (*demos[1][:2], 0.0)],
                      demos, **kw)
    assert list(load(str(path), "train").actions) == [1, 0]


def test_cartesian_units_default_to_metres(tmp_path):
    rng = np.random.default_rng(1)
    demos = [(h, h[:, ::-1].copy(), "wave") for h, _, _ in (_demo(0, rng) for _ in range(2))]
    path = save_demos(tmp_path / "c.npz", "hh", demos, demos[:1], action_names=["wave"],
                      human_joints=JOINTS, robot_joints=JOINTS, sample_rate=20,
                      robot_kind="cartesian")
    info = load(str(path), "train").info
    assert info.robot_units == "m" and "rad" not in info.error_unit


def test_a_relative_path_is_stored_absolute(tmp_path, monkeypatch):
    """Trained from one directory with a relative path, evaluated from another."""
    (tmp_path / "work").mkdir()
    _save(tmp_path / "work" / "d.npz", n_train=4)
    monkeypatch.chdir(tmp_path / "work")
    run = train("d.npz", tmp_path / "run", config=TrainConfig(epochs=1, val_fraction=0.0),
                progress=False, tensorboard=False)
    assert ck.load_json(run / ck.CONFIG)["data"]["file"] == str(tmp_path / "work" / "d.npz")
    monkeypatch.chdir(tmp_path)
    assert len(evaluate(run, save=False).scores) == 2


def test_unreadable_files_name_the_problem(tmp_path):
    with pytest.raises(DataError, match="no such file"):
        load(str(tmp_path / "missing.npz"))
    np.savez(tmp_path / "other.npz", train_data=np.zeros((3, 3)))
    with pytest.raises(DataError, match="not a moveint demonstrations file"):
        load(str(tmp_path / "other.npz"))
    path = _save(tmp_path / "d.npz")
    arrays = dict(np.load(path))
    del arrays["train/3/robot"]
    np.savez(tmp_path / "cut.npz", **arrays)
    with pytest.raises(DataError, match="missing entry 'train/3/robot'"):
        load(str(tmp_path / "cut.npz"))


def test_train_evaluate_and_deploy_without_the_registry(tmp_path):
    path = _save(tmp_path / "d.npz")
    run = train(str(path), tmp_path / "run", config=TrainConfig(epochs=3), progress=False,
                tensorboard=False)
    cfg = ck.load_json(run / ck.CONFIG)
    assert cfg["dataset"] == "my-demos" and cfg["data"]["file"] == str(path)
    assert info_for_run(cfg) == load(str(path)).info
    first = evaluate(run)
    assert [s.action for s in first.scores] == ["wave", "push"]
    # the robot needs no data file: the run carries the dataset's description
    moved = tmp_path / "elsewhere" / "d.npz"
    moved.parent.mkdir()
    shutil.move(path, moved)
    policy = ReactivePolicy.from_run(run)
    out = policy.step(np.zeros(9))
    assert out is not None
    # a tracker skeleton needs the BodyFrame the demonstrations were made with: NuiSI's by
    # default would be another convention for them
    skel = {"right_shoulder": [0, -0.2, 0], "right_elbow": [0, -0.3, -0.2],
            "right_wrist": [0.2, -0.3, -0.2], "left_shoulder": [0, 0.2, 0]}
    with pytest.raises(ConfigError, match=r"own demonstrations are in the frame they were "
                                          r"recorded in, with the joints human.shoulder, "
                                          r"human.elbow, human.wrist\. Use step\(\)"):
        policy.step_skeleton(skel)
    from moveint.runtime import BodyFrame

    named = ReactivePolicy.from_run(run, body_frame=BodyFrame("right_shoulder"))
    assert named.step_skeleton(skel).status == "warming_up"
    with pytest.raises(DataError, match=r"that file is not there.*--dataset PATH\.npz"):
        evaluate(run)
    again = evaluate(run, dataset=str(moved))
    assert [s.mean for s in again.scores] == [s.mean for s in first.scores]
    other = _save(tmp_path / "o.npz", name="other-demos")
    with pytest.raises(CheckpointError, match="trained on 'my-demos', not 'other-demos'"):
        evaluate(run, dataset=str(other))
    with pytest.raises(CheckpointError, match="trained on 'my-demos', not 'nuisi-pepper'"):
        evaluate(run, dataset="nuisi-pepper")


def test_cli_resume_and_reproduce_on_a_demos_file(tmp_path, kill_training):
    import torch

    path = _save(tmp_path / "d.npz")
    cfg = TrainConfig(epochs=3, seed=1)
    full = train(str(path), tmp_path / "full", config=cfg, progress=False, tensorboard=False)
    revive = kill_training(2)
    with pytest.raises(KeyboardInterrupt):
        train(str(path), tmp_path / "cut", config=cfg, progress=False, tensorboard=False)
    revive()

    def cli(*args: str) -> str:
        res = subprocess.run([sys.executable, "-m", "moveint.cli", *args], capture_output=True,
                             text=True, cwd=tmp_path, timeout=600)
        assert res.returncode == 0, res.stderr
        return res.stdout

    cli("train", "--resume", "cut", "--no-eval")  # finds the data through the recorded file
    a, b = ck.load_weights(full / ck.LAST), ck.load_weights(tmp_path / "cut" / ck.LAST)
    assert all(torch.equal(a[k], b[k]) for k in a)
    out = cli("reproduce", "--dataset", str(path), "--seeds", "0", "--epochs", "2", "--out", "rp")
    assert (tmp_path / "rp" / "my-demos" / "moveint-seed0" / ck.BEST).is_file()
    assert "wave" in out and "push" in out


def test_baselines_wiring_for_own_demonstrations(tmp_path):
    from moveint.errors import ConfigError
    from moveint.training.buetepage_method import scenario_for
    from moveint.training.mild_method import stage_of

    info = load(str(_save(tmp_path / "d.npz"))).info
    # no HHI data of its own: the human side is learnt from its human windows, as for Yumi
    assert scenario_for(info).human_side == "robot-partner"
    with pytest.raises(ConfigError, match="no HHI dataset is known for 'my-demos'"):
        scenario_for(info, "hhi")
    assert stage_of(info) == "hri"  # MILD: its own HHI stage on the file, as for Yumi


def test_baselines_refuse_an_action_without_training_demonstrations(tmp_path, capsys):
    """MILD picks the true action's HMM and Bütepage takes the action one-hot: an action seen
    only in the test split is refused with the fix; compare leaves them out with that reason."""
    from moveint.cli import main
    from moveint.errors import ConfigError
    from moveint.training.methods import get_method

    rng = np.random.default_rng(0)
    path = save_demos(tmp_path / "d.npz", "my-demos", [_demo(0, rng) for _ in range(3)],
                      [_demo(0, rng), _demo(1, rng)], action_names=["wave", "push"],
                      human_joints=JOINTS, robot_joints=ROBOT, sample_rate=30)
    for method in ("mild", "buetepage"):
        with pytest.raises(ConfigError, match=r"action\(s\) \['push'\] have no training"):
            get_method(method).fit(str(path), tmp_path / method, epochs=1, progress=False)
    from moveint.errors import MoveintWarning

    with pytest.warns(MoveintWarning, match=r"no training trajectory of \['push'\]"):
        assert main(["compare", "--dataset", str(path), "--methods", "moveint", "mild", "--seeds",
                     "0", "--epochs", "1", "--out", str(tmp_path / "runs"), "--jobs", "1"]) == 0
    out = capsys.readouterr().out
    assert "note (mild): not compared:" in out and "have no training trajectories" in out


def test_figures_need_named_joint_columns():
    from moveint.viz.data import positions

    with pytest.raises(DataError, match="agent.joint.x/y/z"):
        positions(np.zeros((4, 6)), tuple(f"h{k}" for k in range(6)))
    layout = ("human.wrist.x", "human.wrist.y", "human.wrist.z", "human.wrist.vx", "human.wrist.vy",
              "human.wrist.vz")
    assert positions(np.arange(6.0)[None], layout).tolist() == [[[0.0, 1.0, 2.0]]]


def test_compare_trains_every_neural_baseline_on_own_demonstrations(tmp_path):
    from moveint.evaluation.compare import compare

    path = _save(tmp_path / "d.npz")
    c = compare(str(path), ["moveint", "mild", "buetepage"], [0], tmp_path / "cmp", epochs=2,
                log=lambda *_: None)
    assert c.dataset == "my-demos" and set(c.rows) == {"moveint", "mild", "buetepage"}
    for rows in c.rows.values():
        assert [r.action for r in rows] == ["wave", "push"]
        assert all(np.isfinite(r.mean) for r in rows)
    assert "no published MILD setup" in c.notes["mild"]
    assert (tmp_path / "cmp" / "my-demos" / "mild-hhi-seed0" / ck.BEST).is_file()


@pytest.mark.parametrize("rate", [0, -30, float("inf"), float("nan")])
def test_sample_rate_must_be_a_finite_positive_number(tmp_path, rate):
    """inf used to pass, and the runtime failed later deep in its rate conventions."""
    with pytest.raises(DataError, match="sample_rate must be a finite number of Hz > 0"):
        save_demos(
            tmp_path / "d.npz", "x", [_demo(0, np.random.default_rng(0))],
            [_demo(0, np.random.default_rng(1))], action_names=["wave"], human_joints=JOINTS,
            robot_joints=ROBOT, sample_rate=rate)
    assert not (tmp_path / "d.npz").exists()


def test_a_run_is_not_scored_or_continued_on_changed_demonstrations(tmp_path):
    """The helper-review case: the same dataset name with the action names reversed (scores
    printed under the wrong action), or the file overwritten in place (old weights silently
    continued on new data / old scores re-used for the new file)."""
    path = _save(tmp_path / "d.npz")
    run = train(str(path), tmp_path / "run", config=TrainConfig(epochs=2), progress=False,
                tensorboard=False)
    renamed = save_demos(tmp_path / "r.npz", "my-demos", *_pair(), action_names=["push", "wave"],
                         human_joints=JOINTS, robot_joints=ROBOT, sample_rate=30)
    with pytest.raises(CheckpointError, match=r"action_names \('wave', 'push'\) \(run\) vs "
                                              r"\('push', 'wave'\) \(file\)"):
        evaluate(run, dataset=str(renamed))
    _save(path, seed=5)  # the same description, other recordings, written over the file
    with pytest.warns(DataChangedWarning, match="it changed since"):
        evaluate(run, save=False)
    with pytest.raises(CheckpointError, match="the file was changed or replaced since"):
        train(str(path), run, config=TrainConfig(epochs=3), resume=True, progress=False,
              tensorboard=False)
    # the one check every method's resume / re-use goes through (MILD, Bütepage, HMM-GMR too)
    with pytest.raises(CheckpointError, match="holds a 'moveint' run on 'my-demos', not mild"):
        ck.existing_run(run, "mild", load(str(path)).info, resume=True)


def _pair():
    rng = np.random.default_rng(0)
    return [_demo(i % 2, rng) for i in range(6)], [_demo(i % 2, rng) for i in range(2)]


def test_millimetres_are_converted_or_refused_and_names_cannot_escape(tmp_path):
    """mm used to be only a label: a model trained on 1000x positions learned nothing (24-28 rad^2,
    as predicting zero) and the runtime then refused its inputs."""
    train_demos, test_demos = _pair()
    in_mm = [(h * 1000, r, a) for h, r, a in train_demos]
    kw = dict(action_names=["wave", "push"], human_joints=JOINTS, robot_joints=ROBOT, sample_rate=30)
    with pytest.raises(DataError, match=r"millimetres or centimetres\? Pass human_units='mm'"):
        save_demos(tmp_path / "a.npz", "mm-demos", in_mm, test_demos, **kw)
    test_mm = [(h * 1000, r, a) for h, r, a in test_demos]
    path = save_demos(tmp_path / "a.npz", "mm-demos", in_mm, test_mm, human_units="mm", **kw)
    ds = load(str(path))
    np.testing.assert_allclose(ds[0].human[:, :9], train_demos[0][0], rtol=1e-12)
    assert ds.info.human_units.startswith("m ")
    with pytest.raises(DataError, match="human_units='inch'"):
        save_demos(tmp_path / "b.npz", "x", train_demos, test_demos, human_units="inch", **kw)
    for bad in ("../escape", "a/b", ".hidden"):
        with pytest.raises(DataError, match="cannot name a folder"):
            save_demos(tmp_path / "c.npz", bad, train_demos, test_demos, **kw)
    # a file of the old writer: labelled mm, stored unconverted -> loads, with the fix named
    import json

    from moveint.datasets.safe_npz import load_npz
    from moveint.errors import MoveintWarning

    arrays = dict(load_npz(str(path)))
    meta = json.loads(str(arrays["__meta__"]))
    meta.pop("human_units_given")
    arrays["__meta__"] = np.array(json.dumps({**meta, "human_units": "mm"}))
    np.savez(tmp_path / "old.npz", **arrays)
    with pytest.warns(MoveintWarning, match="stored unconverted"):
        load(str(tmp_path / "old.npz"))


def test_near_misses_of_a_demonstrations_path_get_a_hint(tmp_path, monkeypatch):
    path = _save(tmp_path / "d.npz")
    with pytest.raises(DataError, match=r"did you mean '.*d\.npz'"):
        load(str(path)[:-4])
    with pytest.raises(DataError, match="moveint data from-csv"):
        load(str(tmp_path / "rec.csv"))
    with pytest.raises(DataError, match="moveint data from-csv"):
        load(str(tmp_path))  # a folder of recordings
    (tmp_path / "rec.npz").write_text("time,x\n0,1\n")  # a CSV renamed
    with pytest.raises(DataError, match="your own demonstrations: write them with"):
        load(str(tmp_path / "rec.npz"))


def test_plot_and_report_read_a_moved_demonstrations_file(tmp_path, capsys):
    """The moved-file message says 'pass --dataset PATH.npz'; plot and report had no such option."""
    import matplotlib

    matplotlib.use("Agg")
    from moveint.cli import main

    path = _save(tmp_path / "d.npz")
    run = train(str(path), tmp_path / "run", config=TrainConfig(epochs=1), progress=False,
                tensorboard=False)
    moved = tmp_path / "elsewhere.npz"
    shutil.move(path, moved)
    assert main(["plot", str(run), "--out", str(tmp_path / "p.png")]) == 2
    assert "--dataset PATH.npz" in capsys.readouterr().err
    assert main(["plot", str(run), "--dataset", str(moved), "--out", str(tmp_path / "p.png")]) == 0
    assert main(["report", str(run), "--dataset", str(moved), "--no-figures",
                 "--out", str(tmp_path / "r.html")]) == 0
    assert "push" in (tmp_path / "r.html").read_text() and (tmp_path / "p.png").stat().st_size > 0


def test_report_scores_each_run_on_its_own_file_and_old_names_still_load(tmp_path):
    import json

    from moveint.datasets.safe_npz import load_npz
    from moveint.viz.report import analyse_run

    a = _save(tmp_path / "a" / "d.npz")
    rng = np.random.default_rng(1)
    b = save_demos(tmp_path / "b" / "d.npz", "my-demos", [(*_demo(i % 2, rng)[:2], i % 2) for i in range(6)],
                   [(*_demo(i % 2, rng)[:2], i % 2) for i in range(2)], action_names=["left", "right"],
                   human_joints=JOINTS, robot_joints=ROBOT, sample_rate=30)
    runs = [train(str(p), tmp_path / f"run{i}", config=TrainConfig(epochs=1), progress=False,
                  tensorboard=False) for i, p in enumerate((a, b))]
    cache: dict = {}
    reps = [analyse_run(r, figures=False, _cache=cache) for r in runs]
    assert [s.action for s in reps[1].result.scores] == ["left", "right"]
    assert [s.mean for s in reps[1].result.scores] == [s.mean for s in evaluate(runs[1], save=False).scores]
    # a file written before names were checked at save time still loads
    arrays = dict(load_npz(str(a)))
    meta = json.loads(str(arrays["__meta__"]))
    arrays["__meta__"] = np.array(json.dumps({**meta, "name": "lab:v2"}))
    np.savez(tmp_path / "old.npz", **arrays)
    assert load(str(tmp_path / "old.npz")).name == "lab:v2"


def test_robot_units_are_converted_or_questioned_like_the_humans(tmp_path):
    from moveint.errors import MoveintWarning

    rng = np.random.default_rng(1)
    demos = [(h, h[:, ::-1].copy(), "wave") for h, _, _ in (_demo(0, rng) for _ in range(2))]
    mm = [(h, 1000 * r, a) for h, r, a in demos]
    kw = dict(action_names=["wave"], human_joints=JOINTS, robot_joints=JOINTS, sample_rate=20,
              robot_kind="cartesian")
    with pytest.raises(DataError, match=r"a robot point is .* m from the origin .*robot_units='mm'"):
        save_demos(tmp_path / "c.npz", "hh", [(h, r + 20000, a) for h, r, a in mm], mm[:1], **kw)
    path = save_demos(tmp_path / "c.npz", "hh", mm, mm[:1], robot_units="millimetres",
                      human_units="Metres", **kw)  # spelled out: the same units
    ds = load(str(path), "train")
    np.testing.assert_allclose(ds[0].robot, with_velocity(demos[0][1]), rtol=1e-12, atol=1e-15)
    assert ds.info.robot_units == "m" and ds.info.error_unit == "x100 (m)^2"
    with pytest.raises(DataError, match="robot_units='rad' for a cartesian robot"):
        save_demos(tmp_path / "c.npz", "hh", demos, demos[:1], robot_units="rad", **kw)
    # joint angles in degrees: warned about as radians, converted when labelled
    joints = [(h, np.degrees(r), a) for h, r, a in (_demo(0, rng) for _ in range(2))]
    kw = dict(action_names=["wave"], human_joints=JOINTS, robot_joints=ROBOT, sample_rate=20)
    with pytest.warns(MoveintWarning, match=r"robot angle is .* rad \(more than a full turn\).*'deg'") as rec:
        save_demos(tmp_path / "j.npz", "jj", joints, joints[:1], **kw)
    assert rec[0].filename == __file__
    with pytest.warns(MoveintWarning, match=r"robot_units='furlongs' is not one of rad, deg; .*"
                                            r"stored as given, unconverted"):
        save_demos(tmp_path / "f.npz", "ff", joints, joints[:1], robot_units="furlongs", **kw)
    for spelled in ("deg", "Degs", "degrees", "°"):
        path = save_demos(tmp_path / "j.npz", "jj", joints, joints[:1], robot_units=spelled, **kw)
        ds = load(str(path), "train")
        np.testing.assert_allclose(ds[0].robot, np.radians(joints[0][1]), rtol=1e-12)
        assert ds.info.robot_units == "rad"
    rad = [(h, np.radians(r), a) for h, r, a in joints]
    path = save_demos(tmp_path / "r.npz", "rr", rad, rad[:1], robot_units="rads", **kw)
    np.testing.assert_allclose(load(str(path), "train")[0].robot, rad[0][1], rtol=1e-12)
    assert load(str(path), "train").info.robot_units == "rad"


def test_an_action_without_training_demonstrations_is_noted_in_the_scores(tmp_path):
    from moveint.errors import MoveintWarning
    from moveint.evaluation.evaluate import evaluate, format_table
    from moveint.training import TrainConfig, train

    rng = np.random.default_rng(3)
    path = save_demos(tmp_path / "d.npz", "my-demos", [_demo(0, rng) for _ in range(3)],
                      [_demo(i % 2, rng) for i in range(2)], action_names=["wave", "push"],
                      human_joints=JOINTS, robot_joints=ROBOT, sample_rate=30)
    with pytest.warns(MoveintWarning, match=r"no training trajectory of \['push'\]"):
        run = train(str(path), tmp_path / "run", config=TrainConfig(epochs=1), progress=False,
                    tensorboard=False)
    result = evaluate(run, save=False)
    assert result.unseen == ["push"] and result.to_dict()["unseen_actions"] == ["push"]
    assert "no training trajectory of ['push']" in format_table(result)
    assert evaluate(run, "train", save=False).unseen == []
    from moveint import viz

    page = html.unescape(viz.write_report([run], tmp_path / "r.html", figures=False).read_text())
    assert result.unseen_note() in page  # the HTML report says it too
    from moveint.evaluation.compare import compare, format_text

    with pytest.warns(MoveintWarning):  # compare's own MoVEInt run: the same warnings
        c = compare(str(path), ["moveint"], [0], tmp_path / "cmp", epochs=1, log=lambda *_: None)
    assert "no training trajectory of ['push']" in c.notes["moveint"]
    assert "never saw" in format_text(c)  # and so does compare's table


def test_cartesian_command_units_and_a_workspace_box(tmp_path):
    """A cartesian robot's command is [points, velocities]: a scalar (lo, hi) box bounds the
    points only, and the export names the velocities' unit (per frame, not per second)."""
    from moveint.runtime.conventions import parse_limits
    from moveint.runtime.export import command_units

    rng = np.random.default_rng(1)
    demos = [(h, h[:, :3].copy(), "wave") for h, _, _ in (_demo(0, rng) for _ in range(2))]
    path = save_demos(tmp_path / "c.npz", "hh", demos, demos[:1], action_names=["wave"],
                      human_joints=JOINTS, robot_joints=["ee"], sample_rate=20,
                      robot_kind="cartesian")
    info = load(str(path), "train").info
    lo, hi = parse_limits((0.0, 0.9), info)
    assert info.robot_layout[3:] == ("robot.ee.vx", "robot.ee.vy", "robot.ee.vz")
    assert (lo[:3] == 0.0).all() and (hi[:3] == 0.9).all()
    assert np.isneginf(lo[3:]).all() and np.isposinf(hi[3:]).all()
    lo, hi = parse_limits(([0.0], [0.9]), info)  # one value in a list: still one box
    assert np.isposinf(hi[3:]).all() and (hi[:3] == 0.9).all()
    lo, hi = parse_limits(([0, 0, 0, -1, -1, -1], [1, 1, 1, 1, 1, 1]), info)  # per entry: as given
    assert (lo[3:] == -1).all()
    assert command_units(info) == "m (pos), m per frame at 20 Hz (vel)"


def test_a_refused_baseline_run_leaves_no_directory_behind(tmp_path):
    """Bütepage needs every action in training (its one-hot input): refused, and the run
    directory it would have used is not left half-made (it read as a broken run)."""
    from moveint.errors import ConfigError
    from moveint.training.methods import get_method

    rng = np.random.default_rng(4)
    path = save_demos(tmp_path / "d.npz", "my-demos", [_demo(0, rng) for _ in range(3)],
                      [_demo(i % 2, rng) for i in range(2)], action_names=["wave", "push"],
                      human_joints=JOINTS, robot_joints=ROBOT, sample_rate=30)
    run = tmp_path / "runs" / "buetepage-seed0"
    with pytest.raises(ConfigError, match=r"action\(s\) \['push'\] have no training"):
        get_method("buetepage").fit(str(path), run, epochs=1, progress=False)
    assert not run.exists()
