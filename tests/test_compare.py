"""`compare`: across-seed summaries and the saved table formats."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from moveint.cli import main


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
    assert tex.startswith(r"\begin{tabular}") and r"\pm" in tex and r"\textbf" in tex
    assert "| wave |" in stem.with_suffix(".md").read_text()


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
