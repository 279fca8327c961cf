"""Nested cross-validation on training trajectories (moveint.evaluation.crossval)."""

import json

import numpy as np
import pytest

import moveint.datasets as mds
from moveint.errors import CheckpointError
from moveint.evaluation.crossval import FoldResult, cross_validate, held_out_fold, paired_ratios
from moveint.evaluation.measure import ActionScore
from moveint.training.trainer import TrainConfig


def test_folds_hold_out_training_trajectories_per_action_and_never_the_test_split():
    ds = mds.load("synthetic", "train")
    for fold in (1, 2, 3):
        inner, held = held_out_fold(ds, fold)
        assert inner.split == held.split == "train"
        inner_ids, held_ids = {t.index for t in inner}, {t.index for t in held}
        assert not inner_ids & held_ids and inner_ids | held_ids == {t.index for t in ds}
        assert set(held.actions) == set(ds.actions)  # every action is held out
    # folds differ from each other and from the default validation split (seed 0)
    assert len({tuple(t.index for t in held_out_fold(ds, f)[1]) for f in (1, 2, 3)}) == 3


def test_cross_validate_trains_on_inner_trajectories_and_scores_the_held_out_fold(tmp_path):
    res = cross_validate("synthetic", tmp_path, config=TrainConfig(epochs=2), folds=(1,), seeds=(0, 1))
    assert [(r.fold, r.seed) for r in res] == [(1, 0), (1, 1)]
    inner, held = held_out_fold(mds.load("synthetic", "train"), 1)
    cfg = json.loads((tmp_path / "fold1-seed0" / "config.json").read_text())
    fitted = set(cfg["splits"]["fit"]) | set(cfg["splits"]["val"])
    # run indices are positions in the inner dataset: as many as it has, none held out
    assert len(fitted) == len(inner)
    assert [s.action for s in res[0].scores] == list(held.info.action_names)
    assert all(np.isfinite(s.mean) and s.windows > 0 for s in res[0].scores)
    again = cross_validate("synthetic", tmp_path, config=TrainConfig(epochs=2), folds=(1,), seeds=(0,))
    assert again[0].mean == res[0].mean  # finished runs are re-used
    # ... for their own setting only: another lr under the same root is refused, not scored
    with pytest.raises(CheckpointError, match=r"lr 0.0005 \(run\) vs 0.05 \(asked\)"):
        cross_validate("synthetic", tmp_path, config=TrainConfig(epochs=2, lr=5e-2), folds=(1,),
                       seeds=(0,))


def _res(fold, seed, values):
    scores = [ActionScore(a, v, 0.0, 1, 1) for a, v in zip("ab", values, strict=True)]
    return FoldResult(fold, seed, "", scores)


def test_paired_ratios_is_the_geometric_mean_of_matching_pairs():
    ref = [_res(1, 0, [1.0, 2.0]), _res(2, 0, [1.0, 1.0])]
    study = [_res(1, 0, [2.0, 2.0]), _res(2, 0, [0.5, 1.0]), _res(3, 0, [9.0, 9.0])]
    r = paired_ratios(study, ref)
    assert r["a"] == pytest.approx(1.0) and r["b"] == pytest.approx(1.0)
    assert r["mean"] == pytest.approx(np.sqrt((2.0 / 1.5) * (0.75 / 1.0)))
    with pytest.raises(ValueError, match="no \\(fold, seed\\) pair"):
        paired_ratios([_res(5, 0, [1, 1])], ref)


def test_cli_cross_validate_trains_the_setting_and_the_reference_and_prints_paired_ratios(
        tmp_path, capsys):
    from moveint.cli import main

    study, ref = tmp_path / "lr", tmp_path / "base"
    argv = ["cross-validate", "--dataset", "synthetic", "--out", str(study), "--against", str(ref),
            "--lr", "1e-3", "--epochs", "2", "--folds", "1", "2", "--seeds", "0", "--jobs", "1"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    saved = {r: json.loads((r / "fold1-seed0" / "config.json").read_text())["train"]
             for r in (study, ref)}
    assert saved[study]["lr"] == 1e-3 and saved[ref]["lr"] == TrainConfig().lr
    assert "the test split is not read" in out and f"paired ratio vs {ref}" in out
    ratio_line = out.strip().splitlines()[-2].split()
    assert len(ratio_line) == 5 and all(float(v) > 0 for v in ratio_line)  # 4 actions + mean
    record = json.loads((study / "crossval.json").read_text())
    assert record["setting"] == {"lr": 1e-3} and record["against"] == str(ref)
    assert record["dataset"] == "synthetic" and record["data_file"] is None  # the name, not a path
    assert record["paired_ratios"]["mean"] == pytest.approx(float(ratio_line[-1]), abs=5e-4)
    rows = [ln.split() for ln in out.splitlines() if ln[:1].isdigit()]
    assert [r[:2] for r in rows] == [["1", "0"], ["2", "0"]] * 2  # reference table, then study
    heads = [ln for ln in out.splitlines() if ln.startswith("cross-validation on")]
    assert heads[0].endswith(f"; reference: {ref} (the defaults)")
    assert heads[1].endswith(f"; setting: {study} (lr 0.001)")
    printed_study_means = [float(r[-1]) for r in rows[2:]]
    assert [r["mean"] for r in record["results"]] == pytest.approx(printed_study_means, abs=5e-5)


def test_parallel_cross_validation_gives_the_serial_results(tmp_path):
    kw = dict(config=TrainConfig(epochs=2), folds=(1,), seeds=(0, 1))
    serial = cross_validate("synthetic", tmp_path / "serial", **kw)
    parallel = cross_validate("synthetic", tmp_path / "parallel", jobs=2, **kw)
    assert [(r.fold, r.seed) for r in parallel] == [(1, 0), (1, 1)]
    assert [r.mean for r in parallel] == [r.mean for r in serial]


def test_folds_that_cannot_score_every_action_are_refused_before_training(tmp_path):
    """2 training trajectories per action: a 25 % hold-out scored nothing and printed 'mean nan'."""
    from test_demos import _save

    from moveint.errors import ConfigError

    path = str(_save(tmp_path / "few.npz", n_train=4))
    with pytest.raises(ConfigError, match=r"fold 1 holds out no trajectory of \['wave', 'push'\]"):
        cross_validate(path, tmp_path / "cv", config=TrainConfig(epochs=1))
    assert not (tmp_path / "cv").exists()


def test_cross_validate_records_the_file_it_read(tmp_path, data_dir, capsys):
    from moveint.cli import main
    from moveint.datasets import load

    argv = ["cross-validate", "--dataset", "nuisi-pepper", "--data-dir", str(data_dir), "--out",
            str(tmp_path / "cv"), "--epochs", "1", "--folds", "1", "--seeds", "0"]
    assert main(argv) == 0
    record = json.loads((tmp_path / "cv" / "crossval.json").read_text())
    info = load("nuisi-pepper", "train", data_dir).info
    assert record["data_file"] == info.file and str(data_dir) in record["data_file"]
    assert record["data_sha256"] == info.sha256 and len(info.sha256) == 64

