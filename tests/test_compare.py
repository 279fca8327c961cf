"""`compare`: across-seed summaries and the saved table formats."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from moveint.cli import main
from moveint.errors import ConfigError


def test_compare_synthetic_tables(tmp_path, capsys):
    root = tmp_path / "runs"
    assert main(["compare", "--dataset", "synthetic", "--methods", "moveint", "--seeds", "0", "1",
                 "--epochs", "2", "--out", str(root), "--jobs", "1"]) == 0
    out = capsys.readouterr().out
    assert "Table II, synthetic" in out and "MoVEInt" in out
    stem = root / "synthetic" / "table2"
    data = json.loads(stem.with_suffix(".json").read_text())
    rows = data["methods"]["moveint"]
    assert [r["action"] for r in rows][:2] == ["wave", "handshake"]
    for r in rows:  # mean and population std across the seeds' per-action means
        assert r["mean"] == pytest.approx(np.mean(r["per_seed"]))
        assert r["std"] == pytest.approx(np.std(r["per_seed"]))
        assert len(r["per_seed"]) == 2
    per_seed = [json.loads((root / "synthetic" / f"moveint-seed{s}" / "eval_test.json").read_text())
                for s in (0, 1)]
    assert rows[0]["per_seed"] == [p["actions"][0]["mean"] for p in per_seed]
    with open(stem.with_suffix(".csv")) as f:
        assert len(list(csv.DictReader(f))) == len(rows)
    tex = stem.with_suffix(".tex").read_text()
    assert r"\begin{tabular}" in tex and r"\pm" in tex and r"\textbf" in tex
    md = stem.with_suffix(".md").read_text()
    assert "| wave |" in md
    # what a fair reading needs beside the numbers: epochs, what each method was given
    assert data["epochs"] == 2 and "validation" in data["protocol"]["moveint"]
    for table in (out, md, tex):
        assert "2 epochs" in table and "moveint" in table and "human windows only" in table
    assert tex.startswith("% synthetic, 2 epochs") and "std over windows" in tex
    # a later call with other methods replaces the table, and says which methods it dropped
    data["methods"]["mild"] = data["methods"]["moveint"]
    stem.with_suffix(".json").write_text(json.dumps(data))
    assert main(["compare", "--dataset", "synthetic", "--methods", "moveint", "--seeds", "0", "1",
                 "--epochs", "2", "--out", str(root), "--jobs", "1"]) == 0
    assert "held mild too; their runs are kept: give --methods moveint mild" in capsys.readouterr().err


def test_compare_checks_method_names_before_training(tmp_path, capsys):
    assert main(["compare", "--dataset", "synthetic", "--methods", "moveint", "MILD", "--seeds",
                 "0", "--epochs", "1", "--out", str(tmp_path)]) == 2
    assert "unknown method(s) ['MILD']; choose from" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing trained, no table written


def test_compare_refuses_runs_trained_with_other_settings(tmp_path, capsys):
    """A finished run under --out with another lr is not silently taken as the default."""
    from moveint.training import TrainConfig, train

    train("synthetic", tmp_path / "synthetic" / "moveint-seed0",
          config=TrainConfig(epochs=1, lr=1e-2), progress=False, tensorboard=False)
    assert main(["compare", "--dataset", "synthetic", "--methods", "moveint", "--seeds", "0",
                 "--epochs", "1", "--out", str(tmp_path), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert "other training settings: lr 0.01 (run) vs 0.0005 (asked)" in err
    assert not (tmp_path / "synthetic" / "table2.json").exists()


def test_other_epochs_refuse_the_whole_comparison_and_keep_the_table(tmp_path, capsys):
    """After a finished compare, --epochs 3 with the same methods: the 2-epoch MoVEInt run is
    refused before anything trains, and the saved table is not replaced by the methods left
    (HMM-GMR, which --epochs does not touch, would have been tabulated alone)."""
    argv = ["compare", "--dataset", "synthetic", "--methods", "hmm-gmr", "moveint", "--seeds",
            "0", "--out", str(tmp_path), "--jobs", "1"]
    assert main([*argv, "--epochs", "2"]) == 0
    table = (tmp_path / "synthetic" / "table2.json").read_text()
    capsys.readouterr()
    assert main([*argv, "--epochs", "3"]) == 2
    assert "epochs 2 (run) vs 3 (asked)" in capsys.readouterr().err
    assert (tmp_path / "synthetic" / "table2.json").read_text() == table
    assert json.loads(table)["methods"].keys() == {"hmm-gmr", "moveint"}


def test_a_method_that_cannot_run_is_left_out_with_its_reason(tmp_path, monkeypatch):
    import moveint.evaluation.compare as cmp
    from moveint.errors import ConfigError

    real = cmp.reproduce

    def refuse_mild(dataset, *a, method="moveint", **k):
        if method == "mild":
            raise ConfigError("MILD has no wiring for 'synthetic' (test)")
        return real(dataset, *a, method=method, **k)

    monkeypatch.setattr(cmp, "reproduce", refuse_mild)
    c = cmp.compare("synthetic", ["mild", "moveint"], [0], tmp_path, epochs=2, log=lambda *_: None)
    assert list(c.rows) == ["moveint"]
    assert c.notes["mild"] == "not compared: MILD has no wiring for 'synthetic' (test)"
    text = cmp.format_text(c)
    assert "MILD" not in text.splitlines()[1] and "note (mild): not compared" in text
    cmp.save(c, tmp_path / "t")  # every format copes with the missing column
    with pytest.raises(ConfigError, match="no wiring"):
        cmp.compare("synthetic", ["mild"], [0], tmp_path, epochs=2, log=lambda *_: None)


def test_own_names_are_escaped_in_the_latex_and_markdown_tables():
    from moveint.evaluation.compare import Comparison, format_latex, format_markdown
    from moveint.evaluation.reproduce import SeedSummary

    rows = {"moveint": [SeedSummary(a, 0.1, 0.01, [0.1], None, None)
                        for a in ("a & b", "100% $x", "pick_up", "x|y")]}
    c = Comparison("lab_data #2", "(rad)^2", [0], rows, {}, "own data")
    tex = format_latex(c)
    assert r"a \& b" in tex and r"100\% \$x" in tex and r"pick\_up" in tex and r"lab\_data \#2" in tex
    body = [line for line in tex.splitlines() if not line.startswith("%")]
    assert all(line.count("&") - line.count(r"\&") == 2 for line in body if "0.100" in line)
    md = format_markdown(c)
    assert r"| x\|y |" in md and md.count("\n| ") == 5  # header + 4 rows, one cell each


def test_compare_says_when_model_selection_had_no_validation_split(tmp_path, capsys):
    """2 demonstrations per action: the 'checkpoint picked on it' protocol line was false."""
    from test_demos import _save

    from moveint.errors import MoveintWarning

    path = str(_save(tmp_path / "few.npz", n_train=4))
    with pytest.warns(MoveintWarning, match="no model selection"):
        assert main(["compare", "--dataset", path, "--methods", "moveint", "--seeds", "0",
                     "--epochs", "1", "--out", str(tmp_path / "runs"), "--jobs", "1"]) == 0
    assert "moveint-seed0: the validation split was empty, so the last epoch was kept" in \
        capsys.readouterr().out


def test_an_interrupted_compare_says_to_run_the_same_command_again(tmp_path, monkeypatch, capsys):
    import moveint.evaluation.compare as cmp

    def stopped(*a: object, **k: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(cmp, "compare", stopped)
    assert main(["compare", "--dataset", "synthetic", "--methods", "mild", "--seeds", "0",
                 "--out", str(tmp_path)]) == 130
    err = capsys.readouterr().err
    assert "run the same command again to continue" in err and "train --resume" not in err


@pytest.mark.parametrize("argv, message", [
    (["compare", "--methods", "mild", "--seeds", "0", "0"], r"\[0\] given more than once"),
    (["compare", "--methods", "buetepage", "--seeds", "0", "--epochs", "0"],
     "--epochs 0: must be a whole number >= 1"),
    (["reproduce", "--seeds", "-1"], r"\[-1\] must be whole numbers >= 0"),
    (["cross-validate", "--seeds", "0", "0"], "given more than once"),
    (["train", "--seed", "-1"], "TrainConfig.seed = -1: must be a whole number >= 0"),
    (["cross-validate", "--against", "{out}"], "is --out itself: the setting would be compared"),
])
def test_impossible_seeds_and_epochs_are_refused_before_a_run_is_written(tmp_path, capsys, argv,
                                                                          message):
    import re

    out = tmp_path / "runs"
    argv = [a.format(out=out) for a in argv]
    assert main([*argv, "--dataset", "synthetic", "--out", str(out)]) == 2
    assert re.search(message, capsys.readouterr().err)
    assert not out.exists()


def test_small_errors_of_own_data_are_not_printed_as_zero():
    from moveint.evaluation.columns import num, pm
    from moveint.evaluation.reproduce import SeedSummary, format_summary

    assert pm(0.050, 0.003) == "0.050 ± 0.003" and num(0.0123) == "0.012"  # Table II's form
    assert pm(0.007, 0.015) == "0.007 ± 0.015" and pm(0.0, 0.0) == "0.000 ± 0.000"
    assert pm(8.3e-05, 2.1e-04) == "8.30e-05 ± 2.10e-04" and num(float("nan")) == "nan"
    rows = [SeedSummary("reach", 8.3e-05, 2.1e-05, [6.2e-05, 1.04e-04], None, None)]
    text = format_summary("my-demos", "rad^2", [0, 1], rows)
    assert "8.30e-05 ± 2.10e-05" in text and "6.20e-05 1.04e-04" in text and "0.000" not in text


def test_seeds_and_epochs_as_numpy_ints_become_plain_ints():
    from moveint.training.methods import check_plan

    seeds, epochs = check_plan(np.arange(3), np.int64(5))
    assert seeds == [0, 1, 2] and epochs == 5 and all(type(s) is int for s in [*seeds, epochs])
    with pytest.raises(ConfigError, match=r"\[0.5, True\] must be whole numbers"):
        check_plan([0.5, True, 1])


def test_a_missing_data_file_is_said_once_before_any_method(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("MOVEINT_DATA_DIR", raising=False)
    assert main(["compare", "--dataset", "nuisi-pepper", "--methods", "mild", "hmm-gmr", "--seeds",
                 "0", "--data-dir", str(tmp_path / "nowhere"), "--out", str(tmp_path / "runs")]) == 2
    out, err = capsys.readouterr()
    assert err.count("file 'nuisi/traj_data.npz' not found") == 1 and "not compared" not in out
    assert not (tmp_path / "runs").exists()



def test_one_seed_has_no_spread_across_seeds():
    """With one seed the std across seeds is undefined: the tables say n/a, not ± 0.000."""
    from moveint.evaluation.compare import Comparison, format_latex, format_markdown, format_text
    from moveint.evaluation.reproduce import SeedSummary, format_summary

    one = SeedSummary("reach", 0.05, 0.0, [0.05], None, None)
    two = SeedSummary("reach", 0.05, 0.01, [0.04, 0.06], None, None)
    assert one.cell() == "0.050 ± n/a" and two.cell() == "0.050 ± 0.010"
    assert "0.050 ± n/a" in format_summary("my-demos", "rad^2", [0], [one])
    c = Comparison("my-demos", "rad^2", [0], {"moveint": [one]}, {}, "own data")
    for text in (format_text(c), format_markdown(c), format_latex(c)):
        assert "n/a" in text and "0.000" not in text
    assert c.to_dict()["methods"]["moveint"][0]["std"] is None  # the JSON too: no std
    own = Comparison("my-demos", "(rad)^2", [0], {"moveint": [one]}, {}, "own data")
    assert r"my-demos ((rad)\textasciicircum{}2)" in format_latex(own)  # an own unit's ^ compiles


def test_a_human_side_trained_on_other_data_is_named_beside_the_table(tmp_path):
    """MILD's / Bütepage's HHI stage on nuisi-hhi for nuisi-pepper (as published): the table
    says which data it read, which MoVEInt and HMM-GMR are not given."""
    from moveint.evaluation.compare import _other_data_notes

    runs = {"mild": {"human_model": {"dataset": "nuisi-hhi"}},
            "buetepage": {"human_side": {"mode": "hhi", "dataset": "nuisi-hhi"}},
            "own": {"human_side": {"mode": "robot-partner"}},
            "same": {"human_model": {"dataset": "nuisi-pepper"}}}
    for name in ("mild", "buetepage"):
        (note,) = _other_data_notes({name: runs[name]}, "nuisi-pepper")
        assert "trained on 'nuisi-hhi' training trajectories" in note and "alone" in note
    assert _other_data_notes({k: runs[k] for k in ("own", "same")}, "nuisi-pepper") == set()
