"""The Table II error measure (PROTOCOL.md §3) on hand-computed examples."""

from __future__ import annotations

import numpy as np
import pytest

from moveint.evaluation.evaluate import EvalResult, format_table, save_result
from moveint.evaluation.measure import ActionScore, mean_of_actions, pool_by_action, window_errors
from moveint.evaluation.paper import paper_note, published_counts


def test_cartesian_window_error_hand_computed():
    # w = 2 frames, G = 2 groups, C = 3 coords -> 12 values per window
    target = np.zeros((1, 12))
    pred = np.zeros((1, 12))
    pred[0, 0:3] = [1, 1, 1]  # frame 0, group 0: squared sum 3
    pred[0, 9:12] = [0, 0, 2]  # frame 1, group 1: squared sum 4
    # sum over C -> [[3, 0], [0, 4]]; mean over G and w -> 7 / 4
    assert window_errors(pred, target, 2, 2, 3)[0] == pytest.approx(1.75)


def test_joint_window_error_is_mean_squared_error():
    rng = np.random.default_rng(0)
    pred, target = rng.normal(size=(4, 20)), rng.normal(size=(4, 20))
    np.testing.assert_allclose(window_errors(pred, target, 5, 4, 1),
                               ((pred - target) ** 2).mean(1))


def test_pool_by_action_population_std_and_scale():
    errors = [np.array([1.0, 3.0]), np.array([5.0]), np.array([2.0])]
    scores = pool_by_action(errors, [0, 0, 1], ["a", "b"], scale=100)
    assert scores[0].mean == pytest.approx(300.0)
    assert scores[0].std == pytest.approx(np.std([100, 300, 500]))  # ddof = 0
    assert (scores[0].windows, scores[0].trajectories) == (3, 2)
    assert scores[1].mean == pytest.approx(200.0) and scores[1].std == 0.0
    assert mean_of_actions(scores) == pytest.approx(250.0)


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match="must both be"):
        window_errors(np.zeros((2, 20)), np.zeros((2, 35)), 5, 4, 1)


# -- which results the paper's Table II values are printed beside ------------------------------

def _result(split: str = "test", counts=(3, 3, 3, 2), dataset: str = "nuisi-pepper",
            unit: str = "rad^2") -> EvalResult:
    names = ("wave", "handshake", "rocket", "parachute")
    scores = [ActionScore(a, 0.05, 0.01, 100 * n, n) for a, n in zip(names, counts, strict=True)]
    return EvalResult("run", dataset, split, unit, scores)


PAPER_WAVE = "0.044 ± 0.048"  # MoVEInt, NuiSI HRI-Pepper, wave


def test_paper_values_beside_the_published_test_split():
    table = format_table(_result())
    assert PAPER_WAVE in table and "ratio" in table and "omitted" not in table


def test_no_paper_values_beside_the_train_split(tmp_path):
    result = _result("train", (9, 8, 9, 7))  # the published train counts: still not comparable
    table = format_table(result)
    assert PAPER_WAVE not in table and "ratio" not in table
    assert "paper values omitted: Table II is measured on the test split, this is the 'train'" in table
    save_result(result, tmp_path / "eval_train")
    rows = (tmp_path / "eval_train.csv").read_text().splitlines()
    assert rows[1].split(",")[7:9] == ["", ""]  # paper_mean, paper_std left empty


def test_no_paper_values_beside_a_file_that_is_not_the_published_one():
    table = format_table(_result(counts=(3, 3, 3, 1)))  # one parachute trajectory missing
    assert PAPER_WAVE not in table and "ratio" not in table
    assert "parachute 1" in table and "parachute 2" in table and "not the published data" in table
    assert paper_note("nuisi-pepper", "test", {"wave": 3, "handshake": 3, "rocket": 3}) != ""


def test_datasets_without_paper_values_need_no_note():
    assert paper_note("synthetic", "train", {"wave": 1}) == ""
    assert paper_note("my-handover", "test", {}) == ""


def test_unit_is_not_nested_in_parentheses():
    table = format_table(_result(dataset="nuisi-hhi", unit="x100 (paper's 'cm')"))
    assert "unit x100 (paper's 'cm')" in table.splitlines()[0]
    assert "(x100 (" not in table


def test_published_counts(data_dir):
    """PROTOCOL.md §1's index ranges, checked against the labels of the shipped NuiSI file."""
    import moveint.datasets as mds

    for split in ("train", "test"):
        ds = mds.load("nuisi-pepper", split, data_dir)
        got = {ds.info.action_names[a]: r["trajectories"] for a, r in ds.per_action().items()}
        assert published_counts("nuisi-pepper", split) == got == published_counts("nuisi-hhi", split)
    assert published_counts("buetepage-hhi", "test") == {"wave": 7, "handshake": 8, "rocket": 14,
                                                         "parachute": 10}
    assert published_counts("handover-hhi", "train") == {"bimanual": 105, "unimanual": 63}
    assert published_counts("synthetic", "test") is None


def test_reproduce_and_compare_tables_omit_paper_values_for_other_files():
    from moveint.evaluation.compare import Comparison, format_markdown, format_text
    from moveint.evaluation.reproduce import format_summary, summarise

    for counts, shown in (((3, 3, 3, 2), True), ((3, 3, 3, 1), False)):
        results = [_result(counts=counts), _result(counts=counts)]
        rows = summarise(results)
        assert (rows[0].paper == 0.044 and rows[0].original == 0.045) is shown
        text = format_summary("nuisi-pepper", "rad^2", [0, 1], rows, note=results[0].paper_note())
        assert ("0.044" in text) is shown and ("not the published data" in text) is not shown
        comp = Comparison("nuisi-pepper", "rad^2", [0, 1], {"moveint": rows}, {},
                          results[0].paper_note())
        for table in (format_text(comp), format_markdown(comp)):
            assert (PAPER_WAVE in table) is shown and ("not the published data" in table) is not shown
    assert "(x100 (" not in format_summary("nuisi-hhi", "x100 (paper's 'cm')", [0], rows)


NUISI_SHA = "ffc98d4b7006a02fc65791573d8a684cf0e80fa95032bfdd525dfdbf26a3a19b"


def test_no_paper_values_beside_a_file_with_another_sha256(tmp_path):
    """The published counts, but not the published bytes (e.g. shifted trajectories)."""
    import json

    counts = {"wave": 3, "handshake": 3, "rocket": 3, "parachute": 2}
    assert paper_note("nuisi-pepper", "test", counts, NUISI_SHA) == ""
    assert paper_note("nuisi-pepper", "test", counts, None) == ""  # not known: counts decide
    note = paper_note("nuisi-pepper", "test", counts, "ab" * 32)
    assert note.startswith("paper values omitted") and "abababababab" in note and "ffc98d4b7006" in note
    assert "\n" not in note
    result = _result()
    result.data_file, result.data_sha256 = "/data/nuisi/traj_data.npz", "ab" * 32
    table = format_table(result)
    assert PAPER_WAVE not in table and "ratio" not in table and note in table
    save_result(result, tmp_path / "eval_test")
    saved = json.loads((tmp_path / "eval_test.json").read_text())
    assert saved["data"] == {"file": "/data/nuisi/traj_data.npz", "sha256": "ab" * 32,
                             "published_sha256": NUISI_SHA}
    assert {"run", "method", "dataset", "split", "unit", "deviation", "actions"} <= set(saved)
    assert (tmp_path / "eval_test.csv").read_text().splitlines()[1].split(",")[7:9] == ["", ""]


def test_evaluate_records_the_data_file_it_read(tmp_path, monkeypatch):
    """evaluate() on a changed NuiSI file with the published test counts: eval_test.json names
    the file and its sha256, and the paper's values are not shown beside it."""
    import hashlib
    import json
    from types import SimpleNamespace

    import moveint.evaluation.evaluate as ev

    def obj(lst):
        a = np.empty(len(lst), dtype=object)
        a[:] = lst
        return a
    walk = [np.cumsum(np.random.default_rng(i).normal(0, 0.01, (30, 18)), 0) for i in range(15)]
    (tmp_path / "nuisi").mkdir()
    path = tmp_path / "nuisi" / "traj_data.npz"
    np.savez_compressed(path, train_data=obj(walk[:4]), train_labels=np.arange(4.0),
                        test_data=obj(walk[4:]), test_labels=np.repeat([0.0, 1, 2, 3], [3, 3, 3, 2]))
    cfg = {"dataset": "nuisi-pepper", "dims": [90, 20], "method": "moveint"}
    monkeypatch.setattr(ev, "load_predictor", lambda run: SimpleNamespace(config=cfg))
    monkeypatch.setattr(ev, "predict_dataset", lambda p, ds: [{"robot": np.zeros_like(ds.samples(i)[1])}
                                                              for i in range(len(ds))])
    run = tmp_path / "run"
    run.mkdir()
    with pytest.warns(UserWarning, match="not the published data"):
        result = ev.evaluate(run, "test", data_dir=tmp_path)
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    saved = json.loads((run / "eval_test.json").read_text())
    assert saved["data"] == {"file": str(path), "sha256": sha, "published_sha256": NUISI_SHA}
    assert [a["trajectories"] for a in saved["actions"]] == [3, 3, 3, 2]  # the published counts
    assert "sha256" in result.paper_note() and PAPER_WAVE not in format_table(result)


def test_tables_of_data_without_paper_values_have_no_column_of_dashes():
    from moveint.evaluation.compare import Comparison, format_text
    from moveint.evaluation.reproduce import format_summary, summarise

    scores = [ActionScore("grasp", 0.1, 0.01, 40, 2), ActionScore("give", 0.2, 0.02, 40, 2)]
    result = EvalResult("run", "my-demos", "test", "(rad)^2", scores)
    for table in (format_table(result),
                  format_summary("my-demos", "(rad)^2", [0], summarise([result])),
                  format_text(Comparison("my-demos", "(rad)^2", [0], {"moveint": summarise([result])}, {}))):
        assert "ours/paper" not in table and "orig. code" not in table and "[-]" not in table
        assert not any(line.rstrip().endswith("-") for line in table.splitlines())
        assert "grasp" in table and "0.100" in table
    assert "ratio" in format_table(_result())  # the published file keeps its columns


def test_own_action_names_of_any_script_or_length_keep_the_columns_aligned():
    from moveint.evaluation.columns import cells
    from moveint.evaluation.reproduce import SeedSummary, format_summary

    names = ("wave", "握手", "👋 wave", "a-very-long-own-action-name-for-a-lab", "cafe\u0301")
    scores = [ActionScore(a, 0.05, 0.01, 100, 3) for a in names]
    table = format_table(EvalResult("run", "my-demos", "test", "rad^2", scores))
    summary = format_summary("my-demos", "rad^2", [0], [SeedSummary(a, 0.05, 0.0, [0.05], None, None)
                                                        for a in names])
    for text in (table, summary):
        rows = text.splitlines()[2:2 + len(names)]  # one row per action, after the header row
        starts = {cells(r[:r.index("0.050")]) for r in rows}
        assert len(starts) == 1, text  # every number starts in the same terminal cell
    assert cells("握手") == 4 and cells("cafe\u0301") == 4
