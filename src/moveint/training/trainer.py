"""Training MoVEInt: one whole trajectory per optimizer step, validation-based model selection.

The validation split is carved out of the training trajectories (per action, fixed seed); the
test split is never loaded here. Every epoch ends with an atomic checkpoint, so a killed run
resumes (``resume=True``) and ends with the same weights as an uninterrupted one: the shuffle
order and Monte-Carlo noise of epoch ``e`` depend only on ``(seed, e)``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch

from moveint import activations as acts
from moveint.datasets import (
    DatasetInfo,
    InteractionDataset,
    hold_out_rule,
    load,
    split_validation,
    uncovered_actions,
)
from moveint.errors import CheckpointError, ConfigError, MoveintWarning, TrainingDivergedError, warn
from moveint.evaluation.measure import selection_error
from moveint.models.config import JsonConfig
from moveint.models.moveint import MoVEInt, MoVEIntConfig
from moveint.training import checkpoint as ck
from moveint.training.methods import whole_number


@dataclass(frozen=True)
class Recipe:
    """A named way of training MoVEInt: the model and training settings it fixes. It names the
    training; the model settings of a run are in its config.json either way."""

    model: dict[str, Any]  # MoVEIntConfig fields
    val_fraction: float
    deviation: str = ""  # how it departs from the published setup (config.json, tables)


RECIPES = {
    # PROTOCOL.md §5; the model is the epoch with the lowest error on a validation split
    "paper": Recipe({}, 0.15),
    # the original code's: all training trajectories, the last epoch, LeakyReLU after the output
    # heads and the decoder output (PROTOCOL.md §7), Eq. (8)'s temporal term summed over components
    "original": Recipe(
        {"head_activation": True, "decoder_output_activation": True,
         "temporal_reduction": "original"}, 0.0,
        "the original code's recipe (all training trajectories, last epoch, its output "
        "activations and temporal-term reduction)"),
}


@dataclass
class TrainConfig(JsonConfig):
    """Optimisation settings (PROTOCOL.md §5 defaults) and model selection."""

    strict_keys: ClassVar[bool] = False  # runs written before a setting existed take its default

    epochs: int = 400
    lr: float = 5e-4
    weight_decay: float = 0.01  # AdamW default
    seed: int = 0
    # per action, of the training trajectories; None: the recipe's (paper 0.15, original 0).
    # Filled in at construction: a copy made with dataclasses.replace(cfg, recipe=R) keeps it,
    # so pass val_fraction=None with a new recipe.
    val_fraction: float | None = None
    val_seed: int = 0  # fixed: every run and method validates on the same trajectories
    patience: int | None = None  # early stop after this many epochs without improvement
    # refit: after selecting the epoch count on the validation split (run in <run>/select), train
    # again from scratch on ALL training trajectories for that many epochs. Off by default: the
    # final model is then the validation-selected one (see docs/reproduction.md for both).
    refit: bool = False
    device: str = "cpu"
    num_threads: int = 1  # tiny matrices: one thread is fastest and leaves a core for a 2nd run
    # exponential moving average of the weights (per optimizer step); validation, selection and
    # the saved model use the averaged weights. None: off.
    ema_decay: float | None = None
    lr_schedule: str = "constant"  # or "cosine": lr decays to lr_min_factor * lr at the end
    lr_min_factor: float = 0.05
    # initialise from another run's weights where names and shapes match (e.g. the human MDN and
    # the inner robot layers of a nuisi-hhi run for nuisi-pepper, as the paper initialised across
    # datasets); None: random initialisation
    init_from: str | None = None
    gru_backend: str = "auto"  # FastGRU kernels: auto (numba, else numpy) or torch (nn.GRU ops)
    recipe: str = "paper"  # RECIPES: "paper" (default) or "original" (the original code's)

    def __post_init__(self) -> None:
        def bad(name: str, want: str) -> ConfigError:
            return ConfigError(f"TrainConfig.{name} = {getattr(self, name)!r}: must be {want}")
        for name in ("seed", "val_seed", "epochs", "patience", "num_threads"):
            if (n := whole_number(getattr(self, name))) is not None:  # np ints: JSON needs int
                setattr(self, name, n)

        def whole(v: object) -> bool:
            return whole_number(v) is not None
        for name in ("seed", "val_seed"):
            if not whole(getattr(self, name)) or getattr(self, name) < 0:
                raise bad(name, "a whole number >= 0")
        if not whole(self.epochs) or self.epochs < 1:
            raise bad("epochs", "a whole number >= 1 (400 reproduces the paper)")
        if not math.isfinite(self.lr) or self.lr <= 0:
            raise bad("lr", "a finite number > 0 (PROTOCOL.md §5: 5e-4)")
        if not math.isfinite(self.weight_decay) or self.weight_decay < 0:
            raise bad("weight_decay", "a finite number >= 0")
        if self.recipe not in RECIPES:
            raise bad("recipe", f"one of {sorted(RECIPES)}")
        recipe = RECIPES[self.recipe]
        if self.val_fraction is None:
            self.val_fraction = recipe.val_fraction
        elif self.recipe == "original" and self.val_fraction != 0:
            raise ConfigError(f"TrainConfig: recipe 'original' trains on all training trajectories "
                              f"(val_fraction 0), not val_fraction {self.val_fraction}: drop "
                              "val_fraction (--val-fraction; with dataclasses.replace, pass "
                              "val_fraction=None), or use recipe 'paper' (--recipe paper)")
        if self.recipe == "original" and (self.patience is not None or self.refit):
            raise ConfigError("TrainConfig: recipe 'original' keeps the last epoch, as the original "
                              "code did; patience / refit (--patience, --refit) select on a "
                              "validation split: drop them, or use recipe 'paper' (--recipe paper)")
        if not 0 <= self.val_fraction < 1:
            raise bad("val_fraction", "in [0, 1): the share of each action's trajectories held out")
        if self.patience is not None and (not whole(self.patience) or self.patience < 1):
            raise bad("patience", "None or a whole number of epochs >= 1")
        if self.val_fraction == 0 and (self.patience is not None or self.refit):
            raise ConfigError("TrainConfig: val_fraction = 0 holds out no validation trajectories, "
                              "so there is nothing to select on: drop patience / refit, or set "
                              "val_fraction > 0")
        if self.lr_schedule not in ("constant", "cosine"):
            raise bad("lr_schedule", "'constant' or 'cosine'")
        if self.ema_decay is not None and not 0 < self.ema_decay < 1:
            raise bad("ema_decay", "None or in (0, 1)")
        if not whole(self.num_threads) or self.num_threads < 1:
            raise bad("num_threads", "a whole number >= 1")


_C = TypeVar("_C", TrainConfig, MoVEIntConfig)
SECTIONS: dict[type, str] = {TrainConfig: "train", MoVEIntConfig: "model"}  # config.json keys


def stored_config(cls: type[_C], settings: dict[str, Any], run: str | os.PathLike) -> _C:
    """A MoVEInt run's stored ``"train"`` or ``"model"`` settings as their config, with the
    defaults it took for keys it predates (e.g. ``recipe``); an invalid one names the run."""
    section = SECTIONS[cls]
    try:
        return cls.from_dict(settings)
    except ConfigError as e:
        raise CheckpointError(f"{run}: the {section} settings in its config.json are not valid "
                              f"for this version ({e}); train a new run instead") from e


def with_defaults(section: str, settings: dict[str, Any], run: str | os.PathLike) -> dict[str, Any]:
    """``stored_config`` as a dict: runs of different versions compare by what they did."""
    if not settings:  # e.g. an imported checkpoint has no training settings
        return settings
    cls = TrainConfig if section == "train" else MoVEIntConfig
    return stored_config(cls, settings, run).to_dict()


def learning_rate(config: TrainConfig, epoch: int, total: int) -> float:
    """Learning rate of ``epoch`` of ``total`` (a pure function: resuming needs no scheduler state)."""
    if config.lr_schedule == "constant":
        return config.lr
    if config.lr_schedule == "cosine":
        m = config.lr_min_factor
        return config.lr * (m + (1 - m) * 0.5 * (1 + math.cos(math.pi * epoch / total)))
    raise ValueError(f"unknown lr_schedule '{config.lr_schedule}' (constant or cosine)")


def initialise_from(net: MoVEInt, source: Path) -> list[str]:
    """Copy the weights of run ``source`` whose names and shapes match; returns their names.

    The source must have been trained on training trajectories only (no test data).
    """
    weights = matching_weights(net, source)
    net.load_state_dict({**net.state_dict(), **weights})
    return list(weights)


def _source_config(source: Path) -> dict[str, Any]:
    """The config.json of an --init-from source ({} when it has none)."""
    return ck.load_json(source / ck.CONFIG) if (source / ck.CONFIG).is_file() else {}


def matching_weights(net: MoVEInt, source: Path) -> dict[str, torch.Tensor]:
    """The tensors of run ``source`` that fit ``net`` by name and shape (checked, read once)."""
    if not (source / ck.BEST).is_file():
        raise CheckpointError(f"{source}: no {ck.BEST} to initialise from; --init-from takes a "
                              "run directory written by `moveint train`")
    src_cfg = _source_config(source)
    if src_cfg.get("method", "moveint") != "moveint":
        raise CheckpointError(f"{source}: a {src_cfg['method']} run; --init-from takes a MoVEInt "
                              "run (its tensor names are MoVEInt's)")
    theirs = src_cfg.get("model", {})
    def same(k: str) -> bool:
        a, b = theirs[k], getattr(net.cfg, k)
        return acts.canonical(a) == acts.canonical(b) if k == "activation" else a == b

    differ = [f"{k} {theirs[k]!r} (source) vs {getattr(net.cfg, k)!r}" for k in
              ("activation", "head_activation", "decoder_output_activation") if k in theirs
              and not same(k)]
    if differ:
        warn(f"{source}: its weights were trained with {'; '.join(differ)} (this model); "
             "they are copied anyway, but start from a different function", MoveintWarning)
    weights = ck.load_weights(source / ck.BEST)
    own = net.state_dict()
    taken = [k for k, v in weights.items() if k in own and own[k].shape == v.shape]
    if "human_encoder.human_encoder.0.weight" not in taken:
        raise CheckpointError(f"{source}: no human-encoder weights of matching shape to "
                              "initialise from: its human input size differs from this model's")
    return {k: weights[k] for k in taken}


LONG_TRAJECTORY = 20_000  # frames (11 min at 30 Hz; the published ones have < 1000)

# what makes the network the function it is; fine-tuning keeps it (the loss settings, the
# input and target sizes and the dataset are the new run's own)
ARCHITECTURE = ("hidden", "latent_dim", "num_components", "activation", "head_activation",
                "decoder_output_activation", "std_floor")


def inherited_architecture(source: Path, info: DatasetInfo) -> tuple[MoVEIntConfig, list[str]]:
    """The dataset's default model with ``source``'s architecture (``ARCHITECTURE``) and the
    fields that differ from the default. Without it an imported original checkpoint (head and
    decoder-output activations, maybe Tanh) would be copied into another network, silently."""
    src = _source_config(source).get("model", {})
    default = MoVEIntConfig.for_dataset(info)
    taken = {k: tuple(src[k]) if k == "hidden" else src[k] for k in ARCHITECTURE if k in src}
    changed = [k for k, v in taken.items() if v != getattr(default, k)]
    return dataclasses.replace(default, **taken), changed


def _with_recipe(model: MoVEIntConfig, recipe: str, given: bool, inherited_from: str | None
                 ) -> MoVEIntConfig:
    """``model`` with the recipe's model settings. A model the caller gave must already have
    them (it is not changed behind the caller's back); one whose architecture was taken from an
    ``--init-from`` run must agree on the architecture (its loss settings are the new run's)."""
    want = RECIPES[recipe].model
    clash = {k: v for k, v in want.items() if getattr(model, k) != v}
    refused = [k for k in clash if given or (inherited_from and k in ARCHITECTURE)]
    if refused:
        whose = "the model config given" if given else f"the --init-from run {inherited_from}"
        raise ConfigError(f"recipe {recipe!r} needs other model settings than {whose}: "
                          + "; ".join(f"{k} {getattr(model, k)!r} (recipe: {want[k]!r})"
                                      for k in refused)
                          + ". Use recipe 'paper' (--recipe paper), or a model (an --init-from "
                          "run, e.g. an imported original checkpoint) with those settings")
    return dataclasses.replace(model, **clash) if clash else model


def epoch_seed(seed: int, epoch: int, stream: int) -> int:
    return int(np.random.SeedSequence([seed, epoch, stream]).generate_state(1, np.uint64)[0] >> 1)


def epoch_bar(progress: bool, total: int, start: int, desc: str):  # noqa: ANN201 - tqdm or None
    """A per-epoch progress bar (tqdm imported only when shown), or None."""
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=start, desc=desc, unit="ep")


def epoch_order(seed: int, epoch: int, n: int, generator: torch.Generator) -> np.ndarray:
    """Epoch ``epoch``'s trajectory order (a permutation of ``n``); re-seeds ``generator`` for its
    Monte-Carlo noise. Both depend only on ``(seed, epoch)``, so a resumed run matches."""
    generator.manual_seed(epoch_seed(seed, epoch, 1))
    return np.random.default_rng(epoch_seed(seed, epoch, 0)).permutation(n)


def to_tensors(ds: InteractionDataset, device: str = "cpu"
               ) -> list[tuple[torch.Tensor, torch.Tensor]]:
    out = []
    for i in range(len(ds)):
        x, y = ds.samples(i)  # read-only arrays: copied (torch.as_tensor would warn)
        out.append((torch.tensor(x, dtype=torch.float32, device=device),
                    torch.tensor(y, dtype=torch.float32, device=device)))
    return out


def validation_error(model: MoVEInt, ds: InteractionDataset,
                     data: list[tuple[torch.Tensor, torch.Tensor]]) -> float:
    """Table II measure on ``ds`` (unscaled), mean over actions of the per-action means."""
    model.eval()
    preds = [model.predict(x)["robot"].cpu().numpy() for x, _ in data]
    model.train()
    return selection_error(preds, [y.cpu().numpy() for _, y in data], ds.actions, ds.info)


class _Log:
    """TensorBoard writer created lazily (importing tensorboard costs ~1 s)."""

    def __init__(self, run_dir: Path, enabled: bool) -> None:
        self.run_dir, self.enabled, self._w = run_dir, enabled, None

    def scalars(self, epoch: int, values: dict[str, float]) -> None:
        if not self.enabled:
            return
        if self._w is None:
            from torch.utils.tensorboard import SummaryWriter

            self._w = SummaryWriter(log_dir=str(self.run_dir / "tb"))
        for k, v in values.items():
            self._w.add_scalar(k, v, epoch)

    def close(self) -> None:
        if self._w is not None:
            self._w.close()


def _warn_about_data(ds: InteractionDataset, val: InteractionDataset, fraction: float) -> None:
    """Say what the training data lacks: memory for a very long trajectory, actions without a
    trajectory, validation trajectories for model selection."""
    longest = max(ds, key=lambda t: t.length)
    if longest.length > LONG_TRAJECTORY:  # one optimizer step holds every window of a trajectory
        warn(f"'{ds.name}': training trajectory {longest.index} has {longest.length} "
             f"frames; a step keeps all its windows' activations (about 12 kB each: "
             f"~{longest.length * 12e-6:.1f} GB here). Cut long recordings into single "
             "interactions (as the published datasets are) if memory runs out",
             MoveintWarning)
    counts = np.bincount(ds.actions, minlength=len(ds.info.action_names))
    absent = [n for n, c in zip(ds.info.action_names, counts, strict=True) if c == 0]
    if absent:
        warn(f"'{ds.name}': no training trajectory of {absent}; the model never sees "
             "those actions, and their test scores say so (evaluate notes them)",
             MoveintWarning)
    if fraction > 0:
        _warn_thin_validation(ds, val, fraction)


def _warn_thin_validation(ds: InteractionDataset, val: InteractionDataset, fraction: float) -> None:
    """Say when model selection has nothing (or not every action) to select on."""
    missing = uncovered_actions(ds, val)
    if not missing:
        return
    what = ("no trajectory at all: no model selection, the last epoch is kept" if not len(val)
            else f"none of {missing}: the checkpoint is selected on the other actions only")
    warn(f"'{ds.name}': val_fraction {fraction} holds out {what} ({hold_out_rule(ds)}). "
         "Record more demonstrations, or pass --val-fraction 0 to train on all of them "
         "knowingly.", MoveintWarning)


def train(dataset: str | InteractionDataset, out_dir: str | os.PathLike, *,
          model: MoVEIntConfig | None = None, config: TrainConfig | None = None,
          resume: bool = False, data_dir: str | os.PathLike | None = None,
          progress: bool = True, tensorboard: bool = True) -> Path:
    """Train MoVEInt on ``dataset``'s training split and write a run directory; returns it.

    ``resume=True`` continues the run in ``out_dir`` (a finished run is returned as is).
    An existing run directory is never overwritten without ``resume``.
    """
    run = Path(out_dir)
    ds = load(dataset, "train", data_dir) if isinstance(dataset, str) else dataset
    if ds.split != "train":
        raise ValueError("train() takes the 'train' split; the test split is for evaluation only")
    saved = ck.existing_run(run, "moveint", ds.info, resume)
    if saved is not None and "train" not in saved:
        what = "an imported checkpoint" if "imported" in saved else "a run without training settings"
        raise CheckpointError(
            f"{run}: {what} has no training state to resume; fine-tune it into a new run with "
            f"`moveint train --dataset {ds.name} --out NEW --init-from {run}`")
    if saved is not None:
        # an explicit config must be the run's own: resuming never changes what is trained
        # against the run's settings with the defaults it took for keys it predates
        own_model = stored_config(MoVEIntConfig, saved["model"], run)
        own_train = stored_config(TrainConfig, saved["train"], run)
        if config is not None:
            ck.check_settings(run, own_train.to_dict(), config.to_dict())
        if model is not None:
            ck.check_settings(run, own_model.to_dict(), model.to_dict(), "model settings")
        model, config = own_model, own_train
    config = config or TrainConfig()
    inherited: list[str] = []
    given = model is not None
    if model is None and config.init_from is not None and saved is None:
        model, inherited = inherited_architecture(Path(config.init_from), ds.info)
    if saved is None:
        model = _with_recipe(model or MoVEIntConfig.for_dataset(ds.info), config.recipe, given,
                             config.init_from)
    if (model.input_dim, model.target_dim) != (ds.info.input_dim, ds.info.target_dim):
        raise CheckpointError(f"model sizes {model.input_dim}->{model.target_dim} do not match "
                              f"dataset '{ds.name}' ({ds.info.input_dim}->{ds.info.target_dim})")
    torch.set_num_threads(config.num_threads)
    device = config.device
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"device {device!r}: no CUDA device is available here (this PyTorch "
                          f"{torch.__version__} build sees none); train with --device cpu")

    n_epochs = config.epochs
    fit, val = split_validation(ds, config.val_fraction, config.val_seed)
    if len(val) == 0 and (config.patience is not None or config.refit):
        raise ConfigError(
            f"'{ds.name}': val_fraction {config.val_fraction} holds out no trajectory "
            f"({hold_out_rule(ds)}), so patience / refit have nothing to select on. "
            "Drop them, or record more demonstrations.")
    if not config.refit:  # with refit, the selection run (same data) says it, once
        _warn_about_data(ds, val, config.val_fraction)
    init_record, init_weights = None, None
    # a resumed run has its own weights; a state.pt without the run's config.json is a stray one
    # (start_run removes it), so a new run is initialised whatever lies in the directory
    if config.init_from is not None and (saved is None or not (run / ck.STATE).exists()):
        with torch.random.fork_rng():  # check the source before a run directory is written
            probe = MoVEInt(model)
        init_weights = matching_weights(probe, Path(config.init_from))
        init_record = {"run": str(config.init_from), "copied": len(init_weights),
                       "not_copied": sorted(set(probe.state_dict()) - set(init_weights)),
                       "architecture_taken": inherited}
    if saved is None:
        ck.start_run(run, ck.run_config(
            "moveint", ds.info, model.to_dict(), train=config.to_dict(),
            observation_stats=ds.position_stats(),  # training split only (runtime checks)
            **({"deviation": dev} if (dev := RECIPES[config.recipe].deviation) else {}),
            **({"initialised_from": init_record} if init_record else {})))
    if config.refit:
        select = train(ds, run / "select", model=model, resume=True, progress=progress,
                       tensorboard=tensorboard,
                       config=dataclasses.replace(config, refit=False))
        n_epochs = ck.load_state(select / ck.STATE)["best_epoch"] + 1
        fit, val = ds, ds.subset([], "val")
        saved = ck.load_json(run / ck.CONFIG)
        if "refit" not in saved:
            saved["refit"] = {"selection_run": "select", "epochs": n_epochs,
                              "selection_splits": ck.load_json(select / ck.CONFIG)["splits"]}
            saved["splits"] = {"fit": [t.index for t in fit], "val": []}
            ck.save_json(run / ck.CONFIG, saved)
    else:
        saved = ck.load_json(run / ck.CONFIG)
        if "splits" not in saved:
            saved["splits"] = {"fit": [t.index for t in fit], "val": [t.index for t in val]}
            ck.save_json(run / ck.CONFIG, saved)
    torch.manual_seed(config.seed)
    net = MoVEInt(model).to(device)
    net.human_encoder.human_rnn.backend = config.gru_backend
    if init_weights is not None:  # read and checked before the run directory was written
        net.load_state_dict({**net.state_dict(), **init_weights})
    # fused: one kernel for all parameters; ~15% faster steps for this many small tensors
    opt = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=config.weight_decay,
                            fused=True)
    ema = None
    if config.ema_decay is not None:
        from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

        ema = AveragedModel(net, multi_avg_fn=get_ema_multi_avg_fn(config.ema_decay))
    start, best, best_epoch, stale = 0, math.inf, -1, 0
    if (run / ck.STATE).exists():
        state = ck.load_state(run / ck.STATE)
        # the weights of the state's epoch (last.safetensors may be one epoch ahead of it when
        # a kill came while the epoch was saved; older runs' states have no "model")
        net.load_state_dict(state["model"] if "model" in state else ck.load_weights(run / ck.LAST))
        opt.load_state_dict(state["optimizer"])
        if ema is not None:
            ema.load_state_dict(state["ema"])
        start, best, best_epoch = state["epoch"] + 1, state["best"], state["best_epoch"]
        stale = state["stale"]
        if state.get("finished"):  # re-used as it is: nothing in the run is written
            return run
        ck.trim_history(run, lambda row: row["epoch"] <= state["epoch"])
    fit_data, val_data = to_tensors(fit, device), to_tensors(val, device)
    log = _Log(run, tensorboard)
    bar = epoch_bar(progress, n_epochs, start, f"train {ds.name}")
    gen = torch.Generator(device=device)
    net.train()
    try:
        for epoch in range(start, n_epochs):
            t_epoch = time.perf_counter()
            order = epoch_order(config.seed, epoch, len(fit), gen)
            for group in opt.param_groups:
                group["lr"] = learning_rate(config, epoch, n_epochs)
            sums = np.zeros(5)
            for i in order:
                x, y = fit_data[i]
                terms = net.loss(x, y, gen)
                opt.zero_grad(set_to_none=True)
                terms.total.backward()
                opt.step()
                if ema is not None:
                    ema.update_parameters(net)
                sums += [t.item() for t in terms]
            terms_mean = dict(zip(("loss", "recon_vae", "recon_bc", "kl", "sep"),
                                  (sums / len(order)).tolist(), strict=True))
            if not np.isfinite(sums).all():  # before anything is saved: the run keeps epoch - 1
                raise TrainingDivergedError(
                    f"{ds.name}: the loss of epoch {epoch} is not finite ({terms_mean}); {run} "
                    f"keeps epoch {epoch - 1}. Inputs far from unit scale (positions in mm?) or "
                    "a learning rate too high (--lr) make training diverge.")
            # without a validation split (the refit phase) the last epoch is the model
            model_out = net if ema is None else ema.module
            val_err = validation_error(model_out, val, val_data) if len(val) else math.nan
            if val_err < best or not len(val):
                best, best_epoch, stale = val_err, epoch, 0
                ck.save_weights(run / ck.BEST, model_out.state_dict(), {"epoch": str(epoch)})
            else:
                stale += 1
            stop = config.patience is not None and stale >= config.patience
            finished = stop or epoch == n_epochs - 1
            row = {"epoch": epoch, **terms_mean, "val_error": val_err if len(val) else None,
                   "best_epoch": best_epoch,
                   "seconds": time.perf_counter() - t_epoch}
            with open(run / ck.HISTORY, "a") as f:
                f.write(json.dumps(row) + "\n")
            ck.save_weights(run / ck.LAST, net.state_dict(), {"epoch": str(epoch)})
            ck.save_state(run / ck.STATE, {"optimizer": opt.state_dict(), "epoch": epoch,
                                           "model": net.state_dict(),
                                           "ema": None if ema is None else ema.state_dict(),
                                           "best": best, "best_epoch": best_epoch,
                                           "stale": stale, "finished": finished})
            log.scalars(epoch, {f"train/{k}": v for k, v in terms_mean.items()}
                        | {"val/error": val_err})
            if bar is not None:
                bar.set_postfix(loss=f"{terms_mean['loss']:.3g}",
                                bc=f"{terms_mean['recon_bc']:.3g}",
                                vae=f"{terms_mean['recon_vae']:.3g}",
                                kl=f"{terms_mean['kl']:.3g}", sep=f"{terms_mean['sep']:.3g}",
                                **({"val": f"{val_err:.3g}"} if len(val) else {}),  # no nan
                                refresh=False)
                bar.update(1)
            if stop:
                break
    finally:
        log.close()
        if bar is not None:
            bar.close()
    return run
