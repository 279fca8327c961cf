"""Training, resume, evaluation and the CLI end to end (synthetic and a short real run)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from safetensors import safe_open

import moveint.datasets as mds
from moveint.cli import main
from moveint.errors import CheckpointError, ConfigError, MoveintWarning
from moveint.evaluation.evaluate import evaluate, load_model, score
from moveint.training import TrainConfig, train, trainer
from moveint.training import checkpoint as ck


def _weights(run, name=ck.LAST):
    return ck.load_weights(run / name)


def test_fixed_seed_is_deterministic(tmp_path):
    cfg = TrainConfig(epochs=2, seed=3, refit=False)
    a = train("synthetic", tmp_path / "a", config=cfg, progress=False, tensorboard=False)
    b = train("synthetic", tmp_path / "b", config=cfg, progress=False, tensorboard=False)
    wa, wb = _weights(a), _weights(b)
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    c = train("synthetic", tmp_path / "c", config=TrainConfig(epochs=2, seed=4, refit=False), progress=False,
              tensorboard=False)
    assert not torch.equal(_weights(c)["robot_decoder.4.weight"], wa["robot_decoder.4.weight"])


@pytest.mark.parametrize("ema", [None, 0.99])
def test_resume_after_kill_matches_uninterrupted(tmp_path, kill_training, ema):
    cfg = TrainConfig(epochs=4, seed=1, refit=False, ema_decay=ema)
    full = train("synthetic", tmp_path / "full", config=cfg, progress=False, tensorboard=False)

    revive = kill_training(3)  # the process is killed during epoch 2 (0-based)
    with pytest.raises(KeyboardInterrupt):
        train("synthetic", tmp_path / "cut", config=cfg, progress=False, tensorboard=False)
    assert ck.load_state(tmp_path / "cut" / ck.STATE)["epoch"] == 1
    revive()
    with pytest.raises(CheckpointError, match="--resume"):
        train("synthetic", tmp_path / "cut", config=cfg, progress=False)
    train("synthetic", tmp_path / "cut", resume=True, progress=False, tensorboard=False)
    w1, w2 = _weights(full), _weights(tmp_path / "cut")
    assert all(torch.equal(w1[k], w2[k]) for k in w1)
    b1, b2 = _weights(full, ck.BEST), _weights(tmp_path / "cut", ck.BEST)
    assert all(torch.equal(b1[k], b2[k]) for k in b1)
    rows = [json.loads(line) for line in (tmp_path / "cut" / ck.HISTORY).read_text().splitlines()]
    assert [r["epoch"] for r in rows] == [0, 1, 2, 3]


def test_a_kill_while_the_epoch_is_being_saved_resumes_to_the_same_weights(tmp_path, monkeypatch):
    """Killed after epoch 1's weights and history row were written but before its resume state:
    the resumed run redoes epoch 1 from epoch 0's state (weights and optimizer together)."""
    cfg = TrainConfig(epochs=3, seed=2, refit=False)
    full = train("synthetic", tmp_path / "full", config=cfg, progress=False, tensorboard=False)
    real, calls = ck.save_state, {"n": 0}

    def dies(*a, **k):  # noqa: ANN002, ANN003, ANN202
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(ck, "save_state", dies)
    with pytest.raises(KeyboardInterrupt):
        train("synthetic", tmp_path / "cut", config=cfg, progress=False, tensorboard=False)
    monkeypatch.setattr(ck, "save_state", real)
    cut = tmp_path / "cut"
    with open(cut / ck.HISTORY, "a") as f:
        f.write('{"epoch": 2, "lo')  # and a row the kill cut short
    assert ck.load_state(cut / ck.STATE)["epoch"] == 0
    with safe_open(str(cut / ck.LAST), "pt") as f:
        assert f.metadata()["epoch"] == "1"  # the weights ran ahead of the resume state
    train("synthetic", cut, resume=True, progress=False, tensorboard=False)
    for name in (ck.LAST, ck.BEST):
        w1, w2 = _weights(full, name), _weights(cut, name)
        assert all(torch.equal(w1[k], w2[k]) for k in w1)
    rows = [json.loads(line) for line in (cut / ck.HISTORY).read_text().splitlines()]
    assert [r["epoch"] for r in rows] == [0, 1, 2]
    before = [(p.name, p.stat().st_mtime_ns) for p in sorted(cut.iterdir()) if p.is_file()]
    train("synthetic", cut, resume=True, progress=False, tensorboard=False)  # finished: re-used
    assert [(p.name, p.stat().st_mtime_ns) for p in sorted(cut.iterdir()) if p.is_file()] == before


def test_a_damaged_weights_file_is_named_with_the_fix(tmp_path):
    from moveint.runtime import ReactivePolicy

    run = train("synthetic", tmp_path / "r", config=TrainConfig(epochs=1), progress=False,
                tensorboard=False)
    (run / ck.BEST).write_bytes((run / ck.BEST).read_bytes()[:100])  # a cut-short copy
    for use in (lambda: evaluate(run, save=False), lambda: ReactivePolicy.from_run(run, "numpy")):
        with pytest.raises(CheckpointError, match=r"model.safetensors: damaged, it cannot be read "
                                                  r"\(.*header.*\).*Copy the run directory again"):
            use()


def test_reproduce_says_it_resumes_a_stopped_seed(tmp_path, kill_training):
    from moveint.evaluation.reproduce import train_seeds

    revive = kill_training(2)
    with pytest.raises(KeyboardInterrupt):
        train_seeds("synthetic", [0], tmp_path, epochs=3, log=lambda _: None)
    revive()
    lines: list[str] = []
    train_seeds("synthetic", [0, 1], tmp_path, epochs=3, log=lines.append)
    assert any("seed 0: resuming stopped run" in ln for ln in lines)
    assert any("seed 1: training ->" in ln for ln in lines)


def test_warnings_of_worker_processes_are_said_at_the_users_call(tmp_path):
    from test_demos import _save

    from moveint.evaluation.reproduce import train_seeds

    path = str(_save(tmp_path / "few.npz", n_train=4))  # too few to hold out a validation split
    with pytest.warns(MoveintWarning, match="holds out no trajectory at all") as rec:
        train_seeds(path, [0, 1], tmp_path / "runs", epochs=1, jobs=2, log=lambda _: None)
    said = [r for r in rec if "holds out no trajectory" in str(r.message)]
    assert len(said) == 2 and {r.filename for r in said} == {__file__}  # one per worker


def test_validation_split_excludes_test_and_is_recorded(tmp_path):
    run = train("synthetic", tmp_path / "r", config=TrainConfig(epochs=1),
                progress=False, tensorboard=False)
    cfg = json.loads((run / ck.CONFIG).read_text())
    fit, val = cfg["splits"]["fit"], cfg["splits"]["val"]
    n_train = len(mds.load("synthetic", "train"))
    assert sorted(fit + val) == list(range(n_train)) and len(val) >= 4


def test_refit_trains_on_all_training_trajectories_for_the_selected_epochs(tmp_path, monkeypatch):
    # make the selection deterministic and visible: validation is best at epoch 2 of 5
    fake = iter([5.0, 4.0, 1.0, 3.0, 2.0])
    monkeypatch.setattr(trainer, "validation_error", lambda *a, **k: next(fake))
    run = train("synthetic", tmp_path / "r", config=TrainConfig(epochs=5, refit=True),
                progress=False, tensorboard=False)
    cfg = json.loads((run / ck.CONFIG).read_text())
    n_train = len(mds.load("synthetic", "train"))
    assert cfg["refit"]["epochs"] == 3 and cfg["splits"] == {"fit": list(range(n_train)), "val": []}
    assert len(cfg["refit"]["selection_splits"]["val"]) >= 4
    rows = [json.loads(line) for line in (run / ck.HISTORY).read_text().splitlines()]
    assert [r["epoch"] for r in rows] == [0, 1, 2] and rows[-1]["val_error"] is None
    w_best, w_last = _weights(run, ck.BEST), _weights(run)
    assert all(torch.equal(w_best[k], w_last[k]) for k in w_best)  # final model = last epoch
    assert ck.load_state(run / "select" / ck.STATE)["best_epoch"] == 2


def test_wrong_dataset_is_refused(tmp_path):
    run = train("synthetic", tmp_path / "r", config=TrainConfig(epochs=1),
                progress=False, tensorboard=False)
    with pytest.raises(CheckpointError, match="trained on 'synthetic'"):
        evaluate(run, dataset="nuisi-hhi")
    with pytest.raises(CheckpointError, match="not found"):
        evaluate(tmp_path / "nothing")


def _constant_baseline(name, data_dir):
    """Predict the mean training target for every window: the error to beat."""
    _, y_train = mds.load(name, "train", data_dir).all_samples()
    test = mds.load(name, "test", data_dir)
    const = y_train.mean(0)
    return score(test, [np.broadcast_to(const, test.samples(i)[1].shape)
                        for i in range(len(test))])


@pytest.mark.realdata
def test_short_real_training_beats_constant(tmp_path, data_dir):
    run = train("nuisi-pepper", tmp_path / "np", config=TrainConfig(epochs=40, refit=False),
                data_dir=data_dir, progress=False, tensorboard=False)
    ours = evaluate(run, data_dir=data_dir).scores
    const = _constant_baseline("nuisi-pepper", data_dir)
    for o, c in zip(ours, const, strict=True):
        assert o.mean < 0.6 * c.mean, (o, c)
    assert np.mean([o.mean for o in ours]) < 0.35 * np.mean([c.mean for c in const])


def test_synthetic_end_to_end_through_cli(tmp_path, capsys):
    run = tmp_path / "syn"
    assert main(["train", "--dataset", "synthetic", "--out", str(run), "--epochs", "30"]) == 0
    out = capsys.readouterr().out
    assert "Table II measure" in out and (run / "model.safetensors").is_file()
    assert (run / "eval_test.json").is_file() and (run / "eval_test.csv").is_file()
    assert list((run / "tb").glob("events.out.tfevents.*"))
    result = json.loads((run / "eval_test.json").read_text())
    const = _constant_baseline("synthetic", None)
    for o, c in zip(result["actions"], const, strict=True):
        assert o["mean"] < 0.5 * c.mean  # learnable: far better than a constant
    assert main(["evaluate", str(run)]) == 0
    assert main(["train", "--dataset", "synthetic", "--out", str(run)]) == 2  # never overwrite
    assert "--resume" in capsys.readouterr().err
    root = tmp_path / "rep"
    assert main(["reproduce", "--seeds", "0", "1", "--epochs", "2", "--out", str(root),
                 "--jobs", "1"]) == 0
    text = capsys.readouterr().out
    assert "mean ± std across seeds" in text and "wave" in text
    assert main(["reproduce", "--seeds", "0", "1", "--epochs", "2", "--out", str(root)]) == 0
    assert "re-using finished run" in capsys.readouterr().out
    model, cfg = load_model(root / "synthetic" / "moveint-seed1")
    assert cfg["train"]["seed"] == 1 and cfg["dataset"] == "synthetic"


def test_console_script_installed(tmp_path):
    res = subprocess.run([sys.executable, "-m", "moveint.cli", "data", "info", "synthetic"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "[train] 32 trajectories" in res.stdout and "x100" in res.stdout
    res = subprocess.run([sys.executable, "-m", "moveint.cli", "data", "info", "nuisi-pepr"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "Did you mean 'nuisi-pepper'" in res.stderr


def test_initialise_from_another_run_copies_matching_weights(tmp_path):
    from moveint.models import MoVEInt, MoVEIntConfig

    src = train("synthetic", tmp_path / "hhi", config=TrainConfig(epochs=1), progress=False,
                tensorboard=False)
    torch.manual_seed(123)
    net = MoVEInt(MoVEIntConfig(90, 20))  # a Pepper-sized robot side: first/last layers differ
    before = {k: v.clone() for k, v in net.state_dict().items()}
    taken = trainer.initialise_from(net, src)
    w = _weights(src, ck.BEST)
    assert "human_encoder.human_rnn.weight_hh_l0" in taken and "robot_decoder.2.weight" in taken
    assert "robot_encoder.0.weight" not in taken and "robot_decoder.4.weight" not in taken
    for k, v in net.state_dict().items():
        assert torch.equal(v, w[k] if k in taken else before[k]), k
    with pytest.raises(CheckpointError, match="no human-encoder weights"):
        trainer.initialise_from(MoVEInt(MoVEIntConfig(45, 20)), src)


def test_cli_unfinished_run_resume_flags_and_bad_settings(tmp_path, kill_training, capsys):
    """A stopped run says so where it is used; --resume refuses flags that would change it."""
    revive = kill_training(2)
    run = tmp_path / "cut"
    assert main(["train", "--dataset", "synthetic", "--out", str(run), "--epochs", "3",
                 "--no-eval"]) == 130
    revive()
    assert f"resume with `moveint train --resume {run}`" in capsys.readouterr().err
    assert main(["evaluate", str(run)]) == 0
    err = capsys.readouterr().err
    assert f"{run} stopped after epoch 1 of 3" in err and f"moveint train --resume {run}" in err
    assert main(["train", "--resume", str(run), "--epochs", "5", "--no-eval"]) == 2
    err = capsys.readouterr().err
    assert "--epochs 5 (the run has 3)" in err and "--out" in err
    assert ck.load_state(run / ck.STATE)["epoch"] == 0  # nothing trained
    assert main(["train", "--resume", str(run), "--epochs", "3", "--no-eval"]) == 0  # same: fine
    capsys.readouterr()
    assert main(["evaluate", str(run)]) == 0
    assert "stopped after" not in capsys.readouterr().err
    assert main(["train", "--dataset", "synthetic", "--out", str(tmp_path / "z"),
                 "--epochs", "0"]) == 2
    assert "TrainConfig.epochs = 0: must be a whole number >= 1" in capsys.readouterr().err
    assert not (tmp_path / "z").exists()


def test_val_fraction_zero_trains_on_everything_and_keeps_the_last_epoch(tmp_path, capsys):
    """--val-fraction 0 is the original code's protocol: no hold-out, last epoch is the model."""
    ds = mds.load("synthetic", "train")
    fit, val = mds.split_validation(ds, 0.0)
    assert len(val) == 0 and len(fit) == len(ds)
    run = tmp_path / "all"
    assert main(["train", "--dataset", "synthetic", "--out", str(run), "--epochs", "2",
                 "--val-fraction", "0", "--no-eval"]) == 0
    cfg = json.loads((run / ck.CONFIG).read_text())
    assert cfg["train"]["val_fraction"] == 0 and cfg["splits"]["val"] == []
    assert sorted(cfg["splits"]["fit"]) == list(range(len(ds)))
    best, last = _weights(run, ck.BEST), _weights(run, ck.LAST)
    assert all(torch.equal(best[k], last[k]) for k in best)
    rows = [json.loads(line) for line in (run / ck.HISTORY).read_text().splitlines()]
    assert [r["val_error"] for r in rows] == [None, None] and rows[-1]["best_epoch"] == 1
    capsys.readouterr()
    # nothing to select on: patience / refit are refused before a run directory is written
    assert main(["train", "--dataset", "synthetic", "--out", str(tmp_path / "p"), "--epochs", "2",
                 "--val-fraction", "0", "--patience", "3"]) == 2
    assert "val_fraction = 0 holds out no validation" in capsys.readouterr().err
    assert not (tmp_path / "p").exists()


def test_cli_init_from_checks_the_source_first_and_resume_does_not_need_it(tmp_path, capsys,
                                                                           kill_training, monkeypatch):
    src = tmp_path / "src"
    assert main(["train", "--dataset", "synthetic", "--out", str(src), "--epochs", "1",
                 "--no-eval"]) == 0
    capsys.readouterr()
    assert main(["train", "--dataset", "synthetic", "--out", str(tmp_path / "bad"), "--epochs", "1",
                 "--init-from", str(tmp_path / "nowhere")]) == 2
    assert f"{tmp_path / 'nowhere'}: no model.safetensors to initialise from" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()
    # a run started from src: its first epoch starts at src's weights, recorded in config.json
    revive = kill_training(2)  # stops during epoch 1, after epoch 0 was saved
    run = tmp_path / "warm"
    assert main(["train", "--dataset", "synthetic", "--out", str(run), "--epochs", "3",
                 "--init-from", str(src), "--no-eval"]) == 130
    revive()
    cfg = ck.load_json(run / ck.CONFIG)
    assert cfg["train"]["init_from"] == str(src)
    assert cfg["initialised_from"] == {"run": str(src), "copied": len(_weights(src, ck.BEST)),
                                       "not_copied": [], "architecture_taken": []}
    capsys.readouterr()
    assert main(["train", "--resume", str(run), "--out", str(tmp_path / "elsewhere")]) == 2
    assert "drop --out" in capsys.readouterr().err and not (tmp_path / "elsewhere").exists()
    import shutil

    shutil.rmtree(src)  # resuming continues from the run's own weights, not from src
    assert main(["train", "--resume", str(run), "--no-eval"]) == 0
    assert ck.load_state(run / ck.STATE)["finished"]
    monkeypatch.chdir(tmp_path)  # the same source given relative is the same setting
    assert main(["train", "--resume", str(run), "--init-from", "src", "--no-eval"]) == 0
    ref = train("synthetic", tmp_path / "again", config=TrainConfig(epochs=3), progress=False,
                tensorboard=False)
    assert not torch.equal(_weights(ref)["robot_decoder.4.weight"], _weights(run)["robot_decoder.4.weight"])
    # a run of another method is not a source, whatever its tensor names
    ck.save_json(ref / ck.CONFIG, {**ck.load_json(ref / ck.CONFIG), "method": "mild"})
    with pytest.raises(CheckpointError, match="a mild run; --init-from takes a MoVEInt run"):
        train("synthetic", tmp_path / "x", config=TrainConfig(epochs=1, init_from=str(ref)),
              progress=False, tensorboard=False)


def test_patience_without_a_validation_trajectory_is_refused(tmp_path):
    """Own data with 2 trajectories per action: 0.15 rounds to no validation trajectory."""
    from test_demos import _save

    path = str(_save(tmp_path / "few.npz", n_train=4))
    for cfg in (TrainConfig(epochs=2, patience=1), TrainConfig(epochs=2, refit=True)):
        with pytest.raises(ConfigError, match=r"holds out no trajectory .*counts per action: "
                           r"\[2, 2\]\), so patience / refit have nothing to select on"):
            train(path, tmp_path / "r", config=cfg, progress=False, tensorboard=False)
        assert not (tmp_path / "r").exists()
    with pytest.warns(MoveintWarning, match="holds out no trajectory at all: no model selection, "
                                            "the last epoch is kept") as rec:
        train(path, tmp_path / "r", config=TrainConfig(epochs=1), progress=False, tensorboard=False)
    assert {r.filename for r in rec} == {__file__}  # points at the user's call
    assert ck.load_json(tmp_path / "r" / ck.CONFIG)["splits"]["val"] == []


def test_a_diverging_loss_stops_training_and_keeps_the_last_finite_epoch(tmp_path):
    from test_demos import _save

    from moveint.datasets import load
    from moveint.errors import TrainingDivergedError

    ds = load(str(_save(tmp_path / "d.npz")), "train")
    for t in ds:
        t.human[...] *= 1e36  # float32 overflows: the loss is inf from the first step
    with pytest.raises(TrainingDivergedError, match="loss of epoch 0 is not finite.*keeps epoch -1"):
        train(ds, tmp_path / "r", config=TrainConfig(epochs=2), progress=False, tensorboard=False)
    assert not (tmp_path / "r" / ck.LAST).exists()  # nothing non-finite was written


def test_worker_processes_in_a_script_without_main_guard_get_a_clear_error(tmp_path):
    import subprocess
    import sys

    body = "from moveint.training.parallel import run_calls\n"
    call = "print(run_calls(dict, [(), ()], jobs=2))\n"  # dict(progress=False) in each worker
    (tmp_path / "bare.py").write_text(body + call)
    (tmp_path / "guarded.py").write_text(body + 'if __name__ == "__main__":\n    ' + call)
    bare = subprocess.run([sys.executable, "bare.py"], cwd=tmp_path, capture_output=True, text=True)
    assert bare.returncode != 0
    assert "ConfigError" in bare.stderr and 'if __name__ == "__main__":' in bare.stderr
    assert "finished are on disk" in bare.stderr
    ok = subprocess.run([sys.executable, "guarded.py"], cwd=tmp_path, capture_output=True, text=True)
    assert ok.returncode == 0 and ok.stdout.strip() == "[{'progress': False}, {'progress': False}]"


def test_cuda_without_a_gpu_is_a_moveint_error_before_a_run_is_written(tmp_path, capsys):
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    assert main(["train", "--dataset", "synthetic", "--out", str(tmp_path / "r"), "--epochs", "1",
                 "--device", "cuda", "--no-eval"]) == 2
    err = capsys.readouterr().err
    assert "moveint: error: device 'cuda': no CUDA device" in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_a_very_long_trajectory_is_warned_about_before_memory_runs_out(tmp_path, monkeypatch):
    import moveint.training.trainer as tr
    from moveint.errors import MoveintWarning

    monkeypatch.setattr(tr, "LONG_TRAJECTORY", 50)  # synthetic trajectories are ~100 frames
    with pytest.warns(MoveintWarning, match=r"has \d+ frames; a step keeps all its windows") as rec:
        train("synthetic", tmp_path / "r", config=TrainConfig(epochs=1), progress=False,
              tensorboard=False)
    assert rec[0].filename == __file__
    with pytest.warns(MoveintWarning, match="has \\d+ frames") as rec:  # said in the nested selection run
        train("synthetic", tmp_path / "refit", config=TrainConfig(epochs=1, refit=True),
              progress=False, tensorboard=False)
    assert [r.filename for r in rec] == [__file__]  # once, at the user's call


def test_a_stray_state_in_a_new_run_directory_neither_resumes_nor_skips_init_from(tmp_path):
    """A state.pt left without a config.json (another run's): the new run starts fresh, is
    initialised from --init-from as asked, and the stray file is named and removed."""
    import shutil

    from moveint.errors import MoveintWarning

    src = train("synthetic", tmp_path / "src", config=TrainConfig(epochs=1), progress=False,
                tensorboard=False)
    new = tmp_path / "new"
    new.mkdir()
    shutil.copy(src / ck.STATE, new / ck.STATE)
    with pytest.warns(MoveintWarning, match=r"state.pt without a run's config.json .* removed"):
        train("synthetic", new, config=TrainConfig(epochs=1, init_from=str(src)), progress=False,
              tensorboard=False)
    cfg = ck.load_json(new / ck.CONFIG)
    assert cfg["initialised_from"]["copied"] > 0
    assert ck.load_state(new / ck.STATE)["epoch"] == 0  # its own first epoch, finished


def test_recipe_settings_are_checked():
    from moveint import cli, training

    assert set(cli.RECIPES) == set(training.RECIPES)  # the CLI's copy (no torch for --help)
    assert TrainConfig().val_fraction == 0.15 and TrainConfig().recipe == "paper"
    assert TrainConfig(recipe="original").val_fraction == 0.0
    assert TrainConfig(recipe="original", val_fraction=0).val_fraction == 0  # its own value
    with pytest.raises(ConfigError, match="recipe"):
        TrainConfig(recipe="orig")
    with pytest.raises(ConfigError, match="not val_fraction 0.2"):
        TrainConfig(recipe="original", val_fraction=0.2)
    for kw in ({"patience": 5}, {"refit": True}):
        with pytest.raises(ConfigError, match="keeps the last epoch"):
            TrainConfig(recipe="original", **kw)
    # a run written before recipes existed reads as the paper recipe with its own split
    old = {k: v for k, v in TrainConfig().to_dict().items() if k != "recipe"}
    assert TrainConfig.from_dict(old) == TrainConfig()


def test_original_recipe_is_the_original_codes_setup(tmp_path, capsys):
    from moveint.models import MoVEIntConfig

    run = train("synthetic", tmp_path / "o", config=TrainConfig(epochs=2, recipe="original"),
                progress=False, tensorboard=False)
    cfg = json.loads((run / ck.CONFIG).read_text())
    assert cfg["train"]["val_fraction"] == 0.0 and cfg["splits"]["val"] == []
    assert cfg["model"]["head_activation"] and cfg["model"]["decoder_output_activation"]
    assert cfg["model"]["temporal_reduction"] == "original"
    best, last = _weights(run, ck.BEST), _weights(run)
    assert all(torch.equal(best[k], last[k]) for k in best)  # the last epoch, no selection
    assert "original code's recipe" in evaluate(run, "test").deviation
    default = train("synthetic", tmp_path / "p", config=TrainConfig(epochs=2),
                    progress=False, tensorboard=False)
    d = json.loads((default / ck.CONFIG).read_text())
    assert "deviation" not in d and d["model"]["temporal_reduction"] == "paper"
    assert not d["model"]["head_activation"]
    # a model given explicitly is not changed behind the caller's back
    info = mds.load("synthetic", "train").info
    with pytest.raises(ConfigError, match="head_activation False"):
        train("synthetic", tmp_path / "x", model=MoVEIntConfig.for_dataset(info),
              config=TrainConfig(epochs=1, recipe="original"), progress=False, tensorboard=False)
    assert not (tmp_path / "x").exists()
    # --init-from: the source's architecture must be the recipe's; its loss settings are not
    with pytest.raises(ConfigError, match="than the --init-from run .*head_activation False"):
        train("synthetic", tmp_path / "x", config=TrainConfig(epochs=1, recipe="original",
                                                              init_from=str(default)),
              progress=False, tensorboard=False)
    tuned = train("synthetic", tmp_path / "t", config=TrainConfig(epochs=1, recipe="original",
                                                                  init_from=str(run)),
                  progress=False, tensorboard=False)
    assert json.loads((tuned / ck.CONFIG).read_text())["model"]["temporal_reduction"] == "original"
    # a run written before recipes existed (no recipe / temporal_reduction keys), trained on all
    # trajectories: its defaults are filled in, so it is not taken for an original-recipe run
    old = train("synthetic", tmp_path / "old", config=TrainConfig(epochs=1, val_fraction=0.0),
                progress=False, tensorboard=False)
    c = json.loads((old / ck.CONFIG).read_text())
    del c["train"]["recipe"], c["model"]["temporal_reduction"]
    (old / ck.CONFIG).write_text(json.dumps(c))
    with pytest.raises(CheckpointError, match="recipe 'paper' \\(run\\) vs 'original'"):
        train("synthetic", old, config=TrainConfig(epochs=1, recipe="original"), resume=True,
              progress=False, tensorboard=False)
    from moveint.evaluation.reproduce import check_reusable

    with pytest.raises(CheckpointError, match="recipe"):
        check_reusable(old, 0, 1, {"recipe": "original"})
    check_reusable(old, 0, 1, {"recipe": "paper", "val_fraction": 0.0})
    # reproduce keeps the recipe's runs apart from the default's and labels the table
    root = tmp_path / "rep"
    assert main(["reproduce", "--seeds", "0", "--epochs", "2", "--out", str(root), "--jobs", "1",
                 "--recipe", "original"]) == 0
    assert "moveint, the original code's recipe, test split" in capsys.readouterr().out
    assert (root / "synthetic" / "moveint-original-seed0" / ck.CONFIG).is_file()
    assert not (root / "synthetic" / "moveint-seed0").exists()
    # --resume of a directory without a run (killed before its config) starts with the flags
    assert main(["train", "--dataset", "synthetic", "--resume", str(tmp_path / "k"), "--recipe",
                 "original", "--epochs", "1", "--no-eval"]) == 0
    k = json.loads((tmp_path / "k" / ck.CONFIG).read_text())
    assert k["train"]["recipe"] == "original" and k["train"]["epochs"] == 1
    capsys.readouterr()
    assert main(["train", "--dataset", "synthetic", "--out", str(tmp_path / "y"), "--recipe",
                 "original", "--val-fraction", "0.1"]) == 2
    assert "recipe 'original' trains on all training trajectories" in capsys.readouterr().err
