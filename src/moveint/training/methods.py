"""One interface for every method (MoVEInt and the baselines): fit, load, predict online.

A method is registered under a name; its run directories carry that name in
``config.json["method"]``, so ``evaluate``, ``reproduce``, ``compare`` and the figures work for
any of them. The reactive runtime (``moveint.runtime``: ``ReactivePolicy.from_run``, ``moveint
play``, ``moveint export``) runs MoVEInt runs only and refuses MILD, Bütepage and HMM-GMR runs
with a ``CheckpointError``: it executes MoVEInt's one-step network (``runtime.weights``).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from moveint.datasets import DatasetInfo, InteractionDataset, Trajectory
from moveint.errors import CheckpointError, ConfigError
from moveint.training import checkpoint as ck


def whole_number(v: object) -> int | None:
    """``v`` as an int if it is a whole number (numpy ints too; not bools or floats), else None."""
    return None if isinstance(v, bool | np.bool_) or not isinstance(v, int | np.integer) else int(v)


def check_plan(seeds: Sequence[int], epochs: int | None = None, what: str = "--seeds"
               ) -> tuple[list[int], int | None]:
    """Seeds and epochs as plain ints, once they can make run directories: seeds whole, >= 0 and
    not repeated (a repeated seed would pool one run twice), ``epochs`` whole and >= 1.
    Raised before any run directory is written."""
    given = " ".join(map(str, seeds))
    whole = [whole_number(s) for s in seeds]
    bad = [s for s, w in zip(seeds, whole, strict=True) if w is None or w < 0]
    if bad:
        raise ConfigError(f"{what} {given}: {bad} must be whole numbers >= 0")
    twice = sorted({w for w in whole if whole.count(w) > 1})
    if twice:
        raise ConfigError(f"{what} {given}: {twice} given more than once; each is one run, "
                          "counted once")
    if epochs is not None and ((n := whole_number(epochs)) is None or n < 1):
        raise ConfigError(f"--epochs {epochs}: must be a whole number >= 1 (400 reproduces the paper)")
    return whole, None if epochs is None else int(epochs)  # type: ignore[return-value]


class Predictor(Protocol):
    """A trained model that predicts a test trajectory the way an online controller would."""

    config: dict[str, Any]  # the run's config.json

    def predict_trajectory(self, traj: Trajectory, info: DatasetInfo) -> dict[str, np.ndarray]:
        """``{"robot": (K, target_dim), ...}`` for the K windows of ``traj``, in order, causally.

        Methods may add keys (e.g. ``alpha`` (K, N), ``components`` (K, N, target_dim)).
        Baselines that use the true action label or a ground-truth first frame at test time (as
        published) read them from ``traj``.
        """
        ...


@dataclass(frozen=True)
class Method:
    name: str
    description: str
    # fit(dataset, run_dir, *, seed, epochs, data_dir, resume, progress) -> run_dir
    fit: Callable[..., Path]
    load: Callable[[Path], Predictor]
    # fit() arguments that do not change what it learns (HMM-GMR's EM runs to convergence:
    # epochs), so a finished run is re-used whatever they are
    ignores: tuple[str, ...] = ()
    # stored_settings(section, config.json[section], run): the settings as runs are compared
    # (MoVEInt fills in the defaults a run took for keys it predates); default: as stored
    stored_settings: Callable[[str, dict[str, Any], Path], dict[str, Any]] = (
        lambda section, settings, run: settings)


_METHODS: dict[str, Method] = {}


def register(method: Method) -> Method:
    _METHODS[method.name] = method
    return method


def get_method(name: str) -> Method:
    _load_builtin()
    if name not in _METHODS:
        raise CheckpointError(f"unknown method '{name}'; known: {', '.join(sorted(_METHODS))}")
    return _METHODS[name]


def method_names() -> list[str]:
    _load_builtin()
    return list(_METHODS)


def load_predictor(run_dir: str | os.PathLike) -> Predictor:
    """The predictor of any run directory, dispatched on ``config.json["method"]``."""
    run = Path(run_dir)
    cfg = ck.load_json(run / ck.CONFIG)
    return get_method(cfg.get("method", "moveint")).load(run)


def require_every_action(ds: InteractionDataset, method: str, why: str) -> None:
    """Refuse to train ``method`` when an action of the dataset has no training trajectory.

    MILD (one HMM per action, picked by the true label at test time) and Bütepage (the action
    one-hot is an input) have nothing to use for an action they never saw.
    """
    seen = set(np.asarray(ds.actions).tolist())
    missing = [n for a, n in enumerate(ds.info.action_names) if a not in seen]
    if missing:
        raise ConfigError(f"{ds.name}: {method} {why}, but action(s) {missing} have no training "
                          "trajectories; add demonstrations of them to the train split, or "
                          "leave them out of action_names")


def predict_dataset(predictor: Predictor, ds: InteractionDataset) -> list[dict[str, np.ndarray]]:
    return [predictor.predict_trajectory(t, ds.info) for t in ds]


def _load_builtin() -> None:
    # Importing a method module registers it; kept lazy so `moveint data ...` stays fast.
    import moveint.training.buetepage_method  # noqa: F401
    import moveint.training.hmm_gmr_method  # noqa: F401
    import moveint.training.mild_method  # noqa: F401
    import moveint.training.moveint_method  # noqa: F401
