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
