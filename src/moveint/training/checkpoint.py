"""Run directories: safetensors weights + JSON config (+ resume state), all written atomically.

Layout of a run directory::

    config.json          method, dataset, model and training configs, data file, versions
    model.safetensors    weights selected on the validation split (used by evaluate / runtime)
    last.safetensors     weights after the last finished epoch
    state.pt             weights, optimizer state, epoch, best validation score (for --resume)
    history.jsonl        one line of loss terms and validation error per epoch
    tb/                  TensorBoard event files
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Collection
from pathlib import Path
from typing import Any, TypeVar

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from moveint.datasets.registry import DatasetInfo, data_change, data_record
from moveint.errors import (
    CheckpointError,
    DataError,
    MoveintWarning,
    UnsafeFileError,
    damaged_run_file,
    warn,
)

CONFIG = "config.json"
BEST = "model.safetensors"
LAST = "last.safetensors"
STATE = "state.pt"
HISTORY = "history.jsonl"
SELECTION = "selection.jsonl"  # HMM-GMR's grid of validation errors
LIMITS = "limits.json"  # the runtime's joint limits (runtime.conventions.LIMITS_FILE)
# Everything the library writes into a run directory, for any method (MILD / HMM-GMR hmm.npz,
# HMM-GMR selection.jsonl, the ONNX export and the runtime's limits.json, evaluations, the refit
# and Bütepage-HHI sub-runs)
RUN_ARTEFACTS = (CONFIG, BEST, LAST, STATE, HISTORY, "hmm.npz", SELECTION, "model.onnx", LIMITS,
                 ".lock", "tb", "select", "hhi", "eval_*.json", "eval_*.csv")


# Left in a directory without a config.json, these would be read as a new run's: its history,
# resume state and HMM-GMR grid, and joint limits that would clamp its commands
STALE_WITHOUT_CONFIG = (HISTORY, STATE, SELECTION, LIMITS)


def start_run(run: Path, config: dict[str, Any]) -> None:
    """Write the first ``config.json`` of a new run in ``run``; files that something else left
    there (``STALE_WITHOUT_CONFIG``) are removed first, with a warning naming them: the new run
    would read them as its own (history, resume state) or clamp to limits set for another model."""
    run.mkdir(parents=True, exist_ok=True)
    stale = [n for n in STALE_WITHOUT_CONFIG if (run / n).exists()]
    if stale:
        warn(f"{run}: {', '.join(stale)} without a run's config.json were in the directory; "
             "removed, as the new run would take them for its own"
             + (" (store joint limits with moveint.runtime.save_limits for this run)"
                if "limits.json" in stale else ""), MoveintWarning)
    for name in stale:
        (run / name).unlink()
    save_json(run / CONFIG, config)


def clear_run(run: Path) -> tuple[list[str], list[str]]:
    """Remove what an earlier run wrote into ``run`` (an explicit overwrite, e.g. ``--force``),
    so that nothing of it is later read as the new run's; returns the names removed and the
    names of the other files, which are left in place."""
    import shutil

    removed = []
    for pattern in RUN_ARTEFACTS:
        for p in run.glob(pattern):
            shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
            removed.append(p.name)
    return sorted(removed), sorted(p.name for p in run.iterdir()) if run.is_dir() else []


def _atomic(path: Path, write) -> None:  # noqa: ANN001 - write(tmp_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_json(path: Path, obj: Any) -> None:
    def write(tmp: str) -> None:
        Path(tmp).write_text(json.dumps(obj, indent=2, sort_keys=False) + "\n")
    _atomic(Path(path), write)


def load_json(path: Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: not found; is {path.parent} a moveint run directory "
                              "(made by `moveint train` or `moveint import-checkpoint`)?")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"{path}: not valid JSON ({exc})") from exc


def save_weights(path: Path, state: dict[str, torch.Tensor], meta: dict[str, str] | None = None
                 ) -> None:
    tensors = {k: v.detach().cpu().contiguous() for k, v in state.items()}
    _atomic(Path(path), lambda tmp: save_file(tensors, tmp, metadata=meta))


def resume_hint(run: str | os.PathLike) -> str:
    """How to continue a stopped run: MoVEInt runs by ``train --resume``; the baselines' runs are
    made by ``compare`` / ``reproduce``, which continue them when given the same command."""
    run = Path(run)
    try:
        cfg = json.loads((run / CONFIG).read_text())
    except (OSError, json.JSONDecodeError):
        cfg = {}
    if cfg.get("method", "moveint") == "moveint":
        return f"resume it with `moveint train --resume {run}`"
    return ("re-run the `moveint compare` command that trained it: finished runs are re-used and a "
            "stopped one continues from its last saved epoch")


def load_weights(path: Path) -> dict[str, torch.Tensor]:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: weights not found; the run may not have finished an "
                              f"epoch yet ({resume_hint(path.parent)})")
    try:
        return load_file(str(path))
    except SafetensorError as exc:
        raise damaged_run_file(path, exc) from exc


def load_run_npz(path: Path) -> dict[str, Any]:
    """A run's own ``.npz`` arrays (e.g. HMMs), read safely; a damaged file says what to do."""
    from moveint.datasets.safe_npz import load_npz

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: not found; the run has not finished "
                              f"({resume_hint(path.parent)})")
    try:
        return load_npz(path)
    except UnsafeFileError:
        raise
    except DataError as exc:  # its cause, not its advice (which is about data files)
        raise damaged_run_file(path, exc.__cause__ or exc) from exc


M = TypeVar("M", bound=torch.nn.Module)


def load_run(run_dir: str | os.PathLike, method: str, build: Callable[[dict[str, Any]], M],
             weights: str = BEST) -> tuple[M, dict[str, Any]]:
    """The model of a ``method`` run directory in eval mode, and its config.

    ``build`` makes the module from ``config.json["model"]``; a config without ``method`` is an
    early MoVEInt run.
    """
    run = Path(run_dir)
    cfg = load_json(run / CONFIG)
    if cfg.get("method", "moveint") != method:
        raise CheckpointError(f"{run}: method '{cfg.get('method')}' is not {method}")
    model = build(cfg["model"])
    try:
        model.load_state_dict(load_weights(run / weights))
    except RuntimeError as exc:
        raise CheckpointError(f"{run / weights}: weights do not fit the config ({exc})") from exc
    model.eval()
    return model, cfg


def save_state(path: Path, state: dict[str, Any]) -> None:
    _atomic(Path(path), lambda tmp: torch.save(state, tmp))


def save_npz(path: Path, arrays: dict[str, Any]) -> None:
    """Numeric arrays to an .npz file, atomically (read back with ``datasets.safe_npz.load_npz``)."""
    import numpy as np

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
    _atomic(Path(path), write)


def trim_history(run: Path, keep: Callable[[dict[str, Any]], bool]) -> None:
    """Keep only the ``history.jsonl`` rows ``keep`` accepts: on resume, the rows of epochs
    written after the resume state (a kill while an epoch was being saved) are re-run."""
    path = Path(run) / HISTORY
    if not path.exists():
        return
    def kept(line: str) -> bool:
        try:
            return keep(json.loads(line))
        except json.JSONDecodeError:  # a row cut short by the kill: its epoch is re-run
            return False
    rows = [r for r in path.read_text().splitlines() if r and kept(r)]
    _atomic(path, lambda tmp: Path(tmp).write_text("".join(r + "\n" for r in rows)))


def load_state(path: Path) -> dict[str, Any]:
    # weights_only: the resume state holds only tensors, numbers, strings, lists and dicts.
    return torch.load(path, map_location="cpu", weights_only=True)


def unfinished_note(run_dir: str | os.PathLike) -> str | None:
    """A warning for a training run that stopped before its last epoch, else None.

    Such a run is usable (its best epoch so far is saved) but is not the configured model.
    Imported runs have no training state and give None.
    """
    run = Path(run_dir)
    if not (run / STATE).is_file() or not (run / CONFIG).is_file():
        return None
    cfg = load_json(run / CONFIG)
    if "train" not in cfg:
        return None
    state = load_state(run / STATE)
    if state.get("finished"):
        return None
    if cfg.get("method", "moveint") != "moveint":
        return (f"note: {run} stopped before its last epoch; these results use its last saved "
                f"epoch. To finish it, {resume_hint(run)}.")
    total = cfg.get("refit", {}).get("epochs") or cfg["train"].get("epochs")
    return (f"note: {run} stopped after epoch {state['epoch'] + 1} of {total}; these results use "
            f"its best epoch so far ({state['best_epoch'] + 1}). Finish it with "
            f"`moveint train --resume {run}`.")


# How and where a run is computed, not what it learns: these may differ when a run is re-used.
EXECUTION_ONLY = frozenset({"device", "num_threads", "gru_backend", "lstm_backend", "fast",
                            "checkpoint_every"})


def existing_run(run: str | os.PathLike, method: str, info: Any, resume: bool
                 ) -> dict[str, Any] | None:
    """The config of the run already in ``run`` (None if there is none), once it is safe to
    continue or re-use it for ``method`` on the dataset ``info`` (a ``DatasetInfo``).

    Refused with a ``CheckpointError``: an existing run without ``resume``, another method or
    dataset, and a data file whose sha256 differs from the one the run was trained on (the
    file was changed or replaced: resuming would mix two datasets, re-using would report the
    old data's scores for the new file).
    """
    run = Path(run)
    if not (run / CONFIG).exists():
        return None
    if not resume:
        raise CheckpointError(f"{run} already holds a run; pass --resume (resume=True) to "
                              "continue it, or choose a new --out directory")
    saved = load_json(run / CONFIG)
    if saved.get("method", "moveint") != method or saved.get("dataset") != info.name:
        raise CheckpointError(f"{run} holds a '{saved.get('method', 'moveint')}' run on "
                              f"'{saved.get('dataset')}', not {method} on '{info.name}'; use a "
                              "new --out directory")
    changed = data_change(saved, info)
    if changed:
        raise CheckpointError(
            f"{run} {changed}: the file was changed or replaced since. Continuing or re-using "
            "the run would mix the two; train into a new --out directory, or restore the file "
            "the run was trained on.")
    return saved


def versions() -> dict[str, str]:
    """What a run records next to its weights: numerics depend on these builds and the CPU,
    so a fixed seed repeats bit for bit only where they are the same (docs/reproduction.md)."""
    import platform

    import numpy as np

    import moveint

    try:
        import numba
        nb = numba.__version__
    except ImportError:
        nb = "not installed"
    return {"moveint": moveint.__version__, "torch": torch.__version__, "numpy": np.__version__,
            "numba": nb, "python": platform.python_version(), "cpu": _cpu_name()}


def run_config(method: str, info: DatasetInfo, model: dict[str, Any] | None,
               **extra: Any) -> dict[str, Any]:
    """The ``config.json`` every run directory starts with, whatever wrote it (the trainers,
    ``import-checkpoint``): method, dataset, dims, model config, the data file read and its
    hash, the library builds; ``extra`` adds the writer's own keys (train, splits, ...)."""
    return {"method": method, "dataset": info.name, "dims": [info.input_dim, info.target_dim],
            **({"model": model} if model is not None else {}),
            "data": data_record(info), **extra, "versions": versions()}


def _cpu_name() -> str:
    import platform

    try:  # Linux: the model name; elsewhere what platform knows
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def check_settings(run: str | os.PathLike, saved: dict[str, Any], asked: dict[str, Any],
                   what: str = "training settings") -> None:
    """Refuse to continue or re-use the run in ``run`` for settings other than its own.

    Compares the keys both dicts hold (a run written before a setting existed took its default),
    except ``EXECUTION_ONLY``; raises a ``CheckpointError`` listing every difference.
    """
    diff = [f"{k} {saved[k]!r} (run) vs {asked[k]!r} (asked)"
            for k in differing_keys(saved, asked, EXECUTION_ONLY)]
    if diff:
        raise CheckpointError(f"{run} holds a run with other {what}: {'; '.join(diff)}. Re-use "
                              "it only with its own settings, or train into another directory "
                              "(--out)")


def differing_keys(a: dict[str, Any], b: dict[str, Any], skip: Collection[str] = ()) -> list[str]:
    """The keys both dicts hold with other values (compared after a JSON round trip), ``skip``
    aside, in ``b``'s order: one rule for re-using, resuming and pooling runs."""
    return [k for k in b if k in a and k not in skip and _norm(a[k]) != _norm(b[k])]


def _norm(v: Any) -> Any:
    """JSON round trip: tuples come back as lists."""
    return [_norm(x) for x in v] if isinstance(v, list | tuple) else v
