"""One self-contained HTML page about runs: Table II beside the paper, curves, Fig. 4 per action.

Everything is inline (CSS, base64 PNG images); the page loads nothing and links nowhere, so it
can be mailed or attached to an issue as a single file.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from PIL import Image

import moveint
from moveint.datasets import InteractionDataset, registry
from moveint.errors import CheckpointError, MoveintError
from moveint.evaluation.columns import num, pm
from moveint.evaluation.evaluate import EvalResult, check_fits, result_for
from moveint.evaluation.paper import paper_value
from moveint.evaluation.reproduce import SeedSummary, summarise
from moveint.training import checkpoint as ck
from moveint.training.methods import get_method, load_predictor
from moveint.viz.data import from_prediction, load_split
from moveint.viz.figures import figure_for, plot_training_curves

REPORT_DPI = 80


@dataclass
class RunReport:
    """What the report shows about one run."""

    run: Path
    config: dict
    result: EvalResult
    curves_png: bytes | None = None
    curves_note: str = ""
    figures: list[tuple[str, str, bytes]] = field(default_factory=list)  # (action, caption, png)


def figure_png(fig: Figure, dpi: float | None = None, compact: bool = True) -> bytes:
    """PNG bytes of ``fig`` (``figsize * dpi`` pixels); ``compact``: a 256-colour palette (~4x smaller)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi or fig.dpi, facecolor="white")
    if not compact:
        return buf.getvalue()
    img = Image.open(io.BytesIO(buf.getvalue())).convert("RGB")
    img = img.quantize(256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
    out = io.BytesIO()
    img.save(out, format="PNG", optimize=True)
    return out.getvalue()


def _img(png: bytes, alt: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _pm(mean: float | None, std: float | None = None) -> str:
    if mean is None or not np.isfinite(mean):
        return "–"
    return num(mean) if std is None else pm(mean, std)


def _ratio(ours: float, paper: float | None) -> str:
    return f"{ours / paper:.2f}" if paper else "–"


def analyse_run(run: str | os.PathLike, split: str = "test",
                data_dir: str | os.PathLike | None = None, figures: bool = True,
                dpi: float = REPORT_DPI, partner_distance: float | None = None,
                _cache: dict | None = None, source: str | None = None) -> RunReport:
    """Predict every trajectory of ``split`` once: Table II scores, curves, one figure per action.

    ``source``: where to read the run's data from (as ``evaluate --dataset``)."""
    run = Path(run)
    predictor = load_predictor(run)
    cfg = predictor.config
    # keyed on the file too: two runs may share an own dataset's name but not its file
    key = (cfg.get("dataset"), split, str(registry.resolve_data_dir(cfg, data_dir)),
           source or registry.dataset_source(cfg))
    cache = _cache if _cache is not None else {}

    def cached(split: str) -> InteractionDataset:
        k = (*key[:1], split, *key[2:])
        if k not in cache:
            cache[k] = load_split(cfg, split, data_dir, source)
        return cache[k]

    ds = cached(split)
    check_fits(run, cfg, ds)
    outs = [predictor.predict_trajectory(t, ds.info) for t in ds]
    method = str(cfg.get("method", "moveint"))
    result = result_for(run, cfg, ds, [o["robot"] for o in outs], data_dir, source,
                        train=lambda: cached("train"))  # N runs of one dataset: read once
    rep = RunReport(run, cfg, result)
    try:
        rep.curves_png = figure_png(plot_training_curves(run, dpi=dpi))
    except MoveintError as exc:  # e.g. HMM-GMR: no epochs, so no curves
        rep.curves_note = str(exc)
    if figures:
        actions = ds.actions
        for a, name in enumerate(ds.info.action_names):
            hits = np.flatnonzero(actions == a)
            if not len(hits):
                continue
            i = int(hits[0])
            tp = from_prediction(outs[i], ds[i], ds, i, method)
            fig = figure_for(tp, partner_distance, dpi=dpi)
            caption = (f"{ds.name}, {split} trajectory {i} (the first of action '{name}', "
                       f"{ds[i].length} frames)")
            rep.figures.append((name, caption, figure_png(fig)))
    return rep


_CSS = """
body { font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; margin: 2em auto;
       max-width: 1450px; padding: 0 1em; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.3em; border-bottom: 1px solid #ccc; margin-top: 2em; }
h3 { font-size: 1.1em; margin-top: 1.5em; }
table { border-collapse: collapse; margin: .6em 0 1em; font-size: .92em; }
th, td { border: 1px solid #ccc; padding: .3em .7em; text-align: right; }
th { background: #f2f2f2; } td:first-child, th:first-child { text-align: left; }
.meta { color: #555; font-size: .9em; } .note { color: #666; font-style: italic; }
figure { margin: 1em 0 2em; } figcaption { color: #444; font-size: .9em; margin-top: .3em; }
img { max-width: 100%; height: auto; border: 1px solid #eee; }
.better { color: #0a6e0a; } .worse { color: #a33; }
"""


def _cls(ours: float, paper: float | None) -> str:
    if not paper:
        return ""
    return ' class="better"' if ours <= paper else ' class="worse"'


def _note(text: str) -> str:
    return f"<p class='note'>{html.escape(text)}</p>" if text else ""


def _table(head: list[str], rows: list[list[str]], note: str) -> str:
    """An HTML table: ``head`` (escaped here), ``rows`` of ready ``<td>`` cells, then ``note``."""
    ths = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    trs = "".join("<tr>" + "".join(cells) + "</tr>" for cells in rows)
    return f"<table><tr>{ths}</tr>{trs}</table>" + _note(note)


def _td(text: object, cls: str = "") -> str:
    return f"<td{cls}>{text}</td>"


def _run_table(r: EvalResult) -> str:
    # Paper columns only where they compare: the published test split (EvalResult.paper_note).
    note = r.paper_note()
    head = ["action", "trajectories", "windows", "ours: mean ± std"]
    if not note:
        head += [f"paper Table II ({r.method})", "ours / paper"]
    rows = []
    for s in r.scores:
        cells = [_td(html.escape(s.action)), _td(s.trajectories), _td(s.windows)]
        if note:
            rows.append([*cells, _td(_pm(s.mean, s.std))])
            continue
        p = paper_value(r.dataset, s.action, r.method)
        ref = p[0] if p else None
        rows.append([*cells, _td(_pm(s.mean, s.std), _cls(s.mean, ref)),
                     _td(_pm(*p) if p else "–"), _td(_ratio(s.mean, ref))])
    dev = f"{r.method} deviates from the published setup: {r.deviation}" if r.deviation else ""
    return _table(head, rows, note) + _note(r.unseen_note()) + _note(dev)


def _seed_table(rows: list[SeedSummary], results: list[EvalResult]) -> str:
    r0 = results[0]
    note = next((n for n in (r.paper_note() for r in results) if n), "")
    head = ["action", "ours: mean ± std across seeds", "per-seed means"]
    if not note:
        head += ["paper Table II", "ours / paper", "original code, from scratch", "ours / original"]
    out = []
    for s in rows:
        per = " ".join(num(v, s.mean) for v in s.per_seed)
        if note:
            out.append([_td(html.escape(s.action)), _td(s.cell()), _td(per)])
            continue
        p = paper_value(r0.dataset, s.action, r0.method)
        out.append([_td(html.escape(s.action)), _td(s.cell(), _cls(s.mean, s.paper)),
                    _td(per), _td(_pm(*p) if p else "–"), _td(_ratio(s.mean, s.paper)),
                    _td(_pm(s.original)), _td(_ratio(s.mean, s.original))])
    return _table(head, out, note)


def _seed(rep: RunReport) -> object:
    return (rep.config.get("train") or {}).get("seed")


def _differing(a: dict, b: dict, skip: frozenset[str] | set[str] = frozenset()) -> str:
    """``"k a vs b, ..."`` for the keys both dicts hold with other values (``skip`` aside)."""
    keys = sorted(ck.differing_keys(a, b, skip))
    return ", ".join(f"{k} {a[k]} vs {b[k]}" for k in keys)


def _settings(rep: RunReport) -> tuple[dict, dict]:
    """(model, train) settings as compared; a MoVEInt run's with its defaults filled in."""
    m = get_method(rep.result.method)
    return (m.stored_settings("model", rep.config.get("model") or {}, rep.run),
            m.stored_settings("train", rep.config.get("train") or {}, rep.run))


def _not_poolable(rep: RunReport, ref: RunReport) -> str:
    """Why ``rep`` is not another seed of ``ref``'s setting, or "" if it is.

    Settings are compared as a run is re-used (``checkpoint.check_settings``): a MoVEInt run's
    settings with the defaults it took for keys it predates, then the keys both configs store;
    how a run was computed (``EXECUTION_ONLY``) does not count.
    """
    a, b = rep.config, ref.config
    if (rep.result.dataset, rep.result.method) != (ref.result.dataset, ref.result.method):
        return "another dataset or method"
    sha_a, sha_b = (a.get("data") or {}).get("sha256"), (b.get("data") or {}).get("sha256")
    if sha_a and sha_b and sha_a != sha_b:
        return "another data file (sha256)"
    try:
        (ma, ta), (mb, tb) = _settings(rep), _settings(ref)
    except CheckpointError as e:
        return str(e)
    model = _differing(ma, mb)
    if model:
        return f"other model settings (this run's vs that one's): {model}"
    ignored = set(get_method(rep.result.method).ignores)  # e.g. HMM-GMR: epochs do not apply
    train = _differing(ta, tb, ck.EXECUTION_ONLY | {"seed"} | ignored)
    if train:
        return f"other training settings (this run's vs that one's): {train}"
    if _seed(rep) is None or _seed(ref) is None:
        return "no training seed in config.json (an imported checkpoint?), so not a known other seed"
    return ""


def _same_run(run: Path) -> Path:
    return Path(run).resolve()


def _unique(reports: Sequence[RunReport]) -> list[RunReport]:
    """The first report of each run directory, in order."""
    out: dict[Path, RunReport] = {}
    for rep in reports:
        out.setdefault(_same_run(rep.run), rep)
    return list(out.values())


def group_runs(reports: Sequence[RunReport]) -> tuple[list[list[RunReport]], list[str]]:
    """Runs that are seeds of one setting, grouped; and one note per run that was not pooled.

    A run directory counts once (paths resolved), and a group never holds a seed twice: two runs
    of one seed are a copy or a re-run, not two samples of the seed distribution.
    """
    groups: list[list[RunReport]] = []
    notes: list[str] = []
    seen: dict[Path, RunReport] = {}
    for rep in reports:
        where = _same_run(rep.run)
        if where in seen:
            notes.append(f"{seen[where].run} was given more than once; counted once")
            continue
        seen[where] = rep
        reasons = []
        for g in groups:
            why = _not_poolable(rep, g[0])
            if not why and any(_seed(o) == _seed(rep) for o in g):
                why = f"same seed {_seed(rep)} as {next(o.run for o in g if _seed(o) == _seed(rep))}"
            if not why:
                g.append(rep)
                break
            if (rep.result.dataset, rep.result.method) == (g[0].result.dataset, g[0].result.method):
                reasons.append(f"not pooled with {g[0].run}: {why}")
        else:
            groups.append([rep])
            notes += [f"{rep.run} {r}" for r in reasons]
    return groups, notes


def _describe(cfg: dict, seed: bool = True) -> str:
    train = cfg.get("train", {})
    bits = [f"method <b>{html.escape(str(cfg.get('method', 'moveint')))}</b>",
            f"dataset <b>{html.escape(str(cfg.get('dataset')))}</b>"]
    for k in ("epochs", "seed", "lr", "lr_schedule"):
        if k in train and (seed or k != "seed"):
            bits.append(f"{k} {html.escape(str(train[k]))}")
    if train.get("recipe", "paper") != "paper":  # e.g. the original code's recipe
        bits.append(f"recipe <b>{html.escape(str(train['recipe']))}</b>")
    if "refit" in cfg and seed:  # the refit's epoch count is chosen per seed
        bits.append(f"refit on all training trajectories for {cfg['refit'].get('epochs')} epochs "
                    "(chosen on the validation split)")
    model = cfg.get("model", {})
    if "num_components" in model:
        bits.append(f"{model['num_components']} components, latent {model.get('latent_dim')}")
    data = cfg.get("data", {}) or {}
    if data.get("sha256"):
        bits.append(f"data sha256 {html.escape(str(data['sha256'])[:12])}…")
    return ", ".join(bits)


def render_html(reports: list[RunReport], title: str = "moveint report") -> str:
    """The report page for already analysed runs."""
    split = reports[0].result.split if reports else "test"
    now = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}"
             f"</title><style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>",
             f"<p class='meta'>moveint {moveint.__version__}, generated {now}; {len(reports)} run(s), "
             f"Table II measure on the <b>{html.escape(split)}</b> split (PROTOCOL.md §3: per window the "
             "squared error summed over coordinates, averaged over joints and frames; windows pooled "
             "per action; Cartesian rows ×100 = the paper's 'cm', joint angles in rad²). "
             "Paper values: the MoVEInt paper's Table II for the run's method. Green: at or below the "
             "paper, red: above.</p>"]
    groups, notes = group_runs(reports)
    multi = [g for g in groups if len(g) > 1]
    if multi or notes:
        parts.append("<h2>Across runs (seeds)</h2>")
        parts.append("<p class='meta'>Runs are pooled only when they are different seeds of one "
                     "setting: same dataset, data file, method, model and training settings.</p>")
    for g in multi:
        results = [r.result for r in g]
        r0 = results[0]
        parts.append(f"<h3>{html.escape(r0.dataset)} · {html.escape(r0.method)} — {len(g)} seeds "
                     f"({', '.join(html.escape(str(_seed(r))) for r in g)}), mean ± std (population) "
                     f"of the per-seed means; unit {html.escape(r0.unit)}</h3>")
        parts.append(f"<p class='meta'>{_describe(g[0].config, seed=False)}</p>")
        parts.append(_seed_table(summarise(results), results))
        parts.append("<p class='meta'>runs: " + ", ".join(html.escape(str(r.run)) for r in g) + "</p>")
    parts += [_note(n) for n in notes]
    for rep in _unique(reports):
        r = rep.result
        parts.append(f"<h2>{html.escape(r.dataset)} · {html.escape(r.method)} — "
                     f"{html.escape(str(rep.run))}</h2>")
        parts.append(f"<p class='meta'>{_describe(rep.config)}</p>")
        parts.append(f"<h3>Table II measure per action ({html.escape(r.split)} split); unit "
                     f"{html.escape(r.unit)}</h3>")
        parts.append(_run_table(r))
        parts.append("<h3>Training curves</h3>")
        if rep.curves_png is not None:
            parts.append(f"<figure>{_img(rep.curves_png, 'training curves')}<figcaption>Every term "
                         "of history.jsonl per epoch (a refit run also shows its selection run, "
                         "dashed).</figcaption></figure>")
        else:
            parts.append(f"<p class='note'>{html.escape(rep.curves_note)}</p>")
        if rep.figures:
            parts.append("<h3>One trajectory per action (the paper's Fig. 4 layout)</h3>")
        extra = (", mixture components green / magenta / orange" if r.method == "moveint" else
                 "; a weights panel, where shown, holds the method's per-step weights (HMM "
                 "state probabilities for MILD and HMM-GMR), not mixture components")
        for action, caption, png in rep.figures:
            parts.append(f"<figure>{_img(png, f'{r.dataset} {action}')}<figcaption>"
                         f"{html.escape(caption)}. Human red, generated robot blue, ground truth "
                         f"black{extra}.</figcaption></figure>")
    parts.append("</body></html>\n")
    return "\n".join(parts)


def write_report(runs: Sequence[str | os.PathLike], out: str | os.PathLike = "report.html",
                 data_dir: str | os.PathLike | None = None, split: str = "test", *,
                 figures: bool = True, dpi: float = REPORT_DPI,
                 partner_distance: float | None = None, title: str = "moveint report",
                 source: str | None = None) -> Path:
    """Write one self-contained HTML page about ``runs``; returns its path.

    Per run: the Table II measure per action beside the paper's value, the training curves and
    (``figures``) the Fig. 4 layout for the first trajectory of each action. Several runs of one
    dataset and method are also summarised across runs (mean ± std of the per-run means).
    ``source`` reads every run's data from there (a moved demonstrations file).
    """
    if not runs:
        raise ValueError("write_report needs at least one run directory")
    cache: dict = {}
    done: dict[Path, RunReport] = {}  # a directory given twice is analysed once, shown once
    reports = []
    for r in runs:
        key = _same_run(Path(r))
        if key not in done:
            done[key] = analyse_run(r, split, data_dir, figures, dpi, partner_distance, cache,
                                    source)
        reports.append(done[key])
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(render_html(reports, title), encoding="utf-8")
    os.replace(tmp, path)
    return path


__all__ = ["RunReport", "analyse_run", "figure_png", "render_html", "write_report"]
