"""Bütepage et al. (2020) behind the common method interface: the four training stages of
BASELINES.md §B2, the scenario wiring, run directories, resume, and the §B3 test procedures.

Stages (each AdamW lr 5e-4, ``epochs`` epochs, no clipping, in this order):

1. ``human_vae``: human VAE on all human windows (both humans in HHI), batches of 100;
2. ``tdm``: tdm_1 and tdm_2 (one optimiser), one trajectory per step, VAE frozen;
3. ``robot_vae``: robot VAE on the robot windows, batches of 100;
4. ``hri``: HRI dynamics, one trajectory per step, teacher forcing, tdm_1 and robot VAE frozen.

Scenarios: HHI (the generated agent is Cartesian, e.g. nuisi-hhi) = stages 1-2, predicted by
test_tdm. HRI-Pepper = the sibling HHI run's human VAE, tdm_1 and tdm_2 (same seed; trained
first if missing) + stages 3-4. HRI-Yumi: the Bütepage-HHI data are not available, so by default
stages 1 and 2 run on HRI-Yumi's own human demonstrations with the robot in the role of the 2nd
agent (``human_side="robot-partner"``: order 1, 3, 2, 4); ``"single"`` trains tdm_1 alone
(KL to its own posterior only). See docs/baselines-buetepage.md.

Run directory: ``config.json``, ``last.safetensors`` + ``state.pt`` (checkpoint every
``checkpoint_every`` epochs and at the end of every stage; resume continues bit-identically),
``model.safetensors`` (the final weights, written when all stages are done), ``history.jsonl``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from moveint.datasets import DatasetInfo, InteractionDataset, Trajectory, load, split_validation
from moveint.datasets.download import sha256_of
from moveint.datasets.windowing import num_windows
from moveint.errors import CheckpointError, ConfigError, TrainingDivergedError
from moveint.evaluation.measure import selection_error
from moveint.models.blocks import reparameterize
from moveint.models.buetepage import (
    Buetepage,
    BuetepageConfig,
    hri_loss,
    one_hot,
    rollout_hri,
    tdm_inputs,
    tdm_loss,
    vae_loss,
    vae_loss_grads,
)
from moveint.models.config import JsonConfig
from moveint.training import checkpoint as ck
from moveint.training.methods import Method, check_plan, register, require_every_action
from moveint.training.trainer import epoch_bar

try:
    import fcntl
except ImportError:  # not POSIX: run directories are not locked
    fcntl = None  # type: ignore[assignment]

METHOD = "buetepage"
STAGE_IDS = {"human_vae": 1, "tdm": 2, "robot_vae": 3, "hri": 4, "import_hhi": 5}
# HRI scenario -> the HHI dataset whose TDM the published pipeline uses (§B2 "Scenario wiring").
HHI_SOURCE = {"nuisi-pepper": "nuisi-hhi", "buetepage-pepper": "buetepage-hhi",
              "buetepage-yumi": "buetepage-hhi"}
HUMAN_SIDES = ("auto", "hhi", "robot-partner", "single")
# Settings that change the result: a re-used run (resume, sibling HHI run) must agree on them.
RESULT_KEYS = ("seed", "epochs", "lr", "weight_decay", "batch_size", "beta", "val_fraction",
               "val_seed")


@dataclass
class BuetepageTrainConfig(JsonConfig):
    """Training settings (BASELINES.md §B2 / §B4 defaults)."""

    strict_keys: ClassVar[bool] = False

    seed: int = 0
    epochs: int = 400  # per stage
    lr: float = 5e-4
    weight_decay: float = 0.01  # AdamW default
    batch_size: int = 100  # VAE stages
    beta: float = 5e-4  # KL weight of the VAE stages and of the HRI stage
    # HRI only: "hhi" = the sibling HHI run's human VAE + TDMs (published wiring; default for
    # Pepper), "robot-partner" / "single" = train them on this dataset's own human windows
    # (default for HRI-Yumi, whose Bütepage-HHI source data are missing). "auto" picks.
    human_side: str = "auto"
    # 0: train on all training trajectories (as published). > 0: carve a validation split
    # (split_validation) that is only reported in history.jsonl (no model selection).
    val_fraction: float = 0.0
    val_seed: int = 0
    num_threads: int = 1
    lstm_backend: str = "auto"  # FastLSTM kernels: auto (numba, else numpy) or torch
    # fast: VAE stages by their analytic numpy gradient, every AdamW step by FlatAdamW (the
    # same math, ~3x faster). False: autograd + torch.optim.AdamW everywhere (reference path).
    fast: bool = True
    checkpoint_every: int = 10  # epochs; and always at the end of a stage

    def __post_init__(self) -> None:
        (self.seed,), self.epochs = check_plan([self.seed], self.epochs, "seed")


# ----------------------------------------------------------------------------------------------
# Scenario
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Scenario:
    kind: str  # "hhi" | "hri"
    human_side: str  # "hhi-stages" (HHI itself) | "hhi" | "robot-partner" | "single"
    stages: tuple[str, ...]
    partner: str  # tdm_2's agent: "human" | "robot" | "none"
    source: str | None = None  # HHI dataset of the human side ("hhi")


def scenario_for(info: DatasetInfo, human_side: str = "auto") -> Scenario:
    """Which stages run, in which order, and where the human side comes from."""
    if human_side not in HUMAN_SIDES:
        raise ConfigError(f"human_side must be one of {HUMAN_SIDES}, not {human_side!r}")
    if info.robot_is_cartesian:
        if human_side not in ("auto", "hhi"):
            raise ConfigError(f"'{info.name}' is an HHI scenario: human_side must be 'auto'")
        return Scenario("hhi", "hhi-stages", ("human_vae", "tdm"), "human")
    if human_side == "auto":
        # Yumi's HHI data (Bütepage HHI) is not here; own demonstrations have none: the human
        # side is then learnt from the dataset's own human windows, as for Yumi
        has_hhi = info.name in HHI_SOURCE and info.name != "buetepage-yumi"
        human_side = "hhi" if has_hhi else "robot-partner"
    if human_side == "hhi":
        if info.name not in HHI_SOURCE:
            raise ConfigError(f"no HHI dataset is known for '{info.name}'; use human_side="
                              "'robot-partner' or 'single'")
        return Scenario("hri", "hhi", ("import_hhi", "robot_vae", "hri"), "human",
                        HHI_SOURCE[info.name])
    if human_side == "robot-partner":
        return Scenario("hri", human_side, ("human_vae", "robot_vae", "tdm", "hri"), "robot")
    return Scenario("hri", human_side, ("human_vae", "tdm", "robot_vae", "hri"), "none")


def _deviation(info: DatasetInfo, sc: Scenario) -> str:
    if sc.human_side == "robot-partner":
        return ("human VAE and tdm_1 trained on this dataset's own human windows with the robot "
                "as tdm_2's partner (stages 1, 3, 2, 4), not taken from a Bütepage-HHI run "
                "(its data are not available)")
    if sc.human_side == "single":
        return ("human VAE and a single-agent tdm_1 (KL to its own posterior, no tdm_2, no JSD) "
                "trained on this dataset's own human windows, not taken from an HHI run")
    return ""


# ----------------------------------------------------------------------------------------------
# Seeding, data
# ----------------------------------------------------------------------------------------------
def stage_seed(seed: int, stage: str, epoch: int, stream: int) -> int:
    """Seed of ``stream`` (0 shuffle, 1 noise) in ``epoch`` of ``stage``: a pure function."""
    ss = np.random.SeedSequence([seed, STAGE_IDS[stage], epoch, stream])
    return int(ss.generate_state(1, np.uint64)[0] >> 1)


@dataclass
class TrajTensors:
    """One trajectory's tensors (float32), K windows."""

    action: int
    human: torch.Tensor  # (T, Fh) per-frame
    robot: torch.Tensor  # (T, Fr) per-frame (the 2nd human in HHI)
    x_h: torch.Tensor  # (K, w Fh) human windows (frames k .. k+w-1)
    x_r: torch.Tensor  # (K, w Fr) target windows (frames k+w .. k+2w-1)

    @property
    def K(self) -> int:
        return len(self.x_h)


def to_tensors(ds: InteractionDataset) -> list[TrajTensors]:
    out = []
    for t in ds:
        x, y = t.samples(ds.info.window)
        if len(x) == 0:
            continue  # too short for one window: no sample (PROTOCOL §2)
        f = torch.float32
        out.append(TrajTensors(t.action, torch.tensor(t.human, dtype=f),
                               torch.tensor(t.robot, dtype=f), torch.tensor(x, dtype=f),
                               torch.tensor(y, dtype=f)))
    return out


# ----------------------------------------------------------------------------------------------
# Prediction
# ----------------------------------------------------------------------------------------------
class BuetepagePredictor:
    """test_tdm (HHI) or test_hri (HRI) of §B3 on one trajectory; uses the true action label
    and, for HRI, the ground-truth first frame of target window 0 (as published)."""

    def __init__(self, model: Buetepage, config: dict[str, Any]) -> None:
        self.model, self.config = model, config

    def predict_trajectory(self, traj: Trajectory, info: DatasetInfo) -> dict[str, np.ndarray]:
        cfg = self.model.cfg
        K = num_windows(traj.length, cfg.window)
        if K == 0:
            return {"robot": np.zeros((0, cfg.target_dim), dtype=np.float32)}
        human = torch.tensor(traj.human, dtype=torch.float32)
        if cfg.kind == "hhi":
            pred = self.model.predict_hhi(human, traj.action, K)
        else:
            robot = torch.tensor(traj.robot, dtype=torch.float32)
            pred = rollout_hri(self.model, human, robot, traj.action, cfg.num_actions, K,
                               cfg.window)
        return {"robot": pred.numpy()}


def _val_error(model: Buetepage, ds: InteractionDataset) -> float:
    """Table II measure (unscaled), unweighted mean over actions, on ``ds``."""
    pred = BuetepagePredictor(model, {})
    info = ds.info
    preds = [pred.predict_trajectory(t, info)["robot"] for t in ds]
    return selection_error(preds, [t.samples(info.window)[1] for t in ds], ds.actions, info)


# ----------------------------------------------------------------------------------------------
# Stages
# ----------------------------------------------------------------------------------------------
StepFn = Callable[[Any, torch.Generator], tuple[torch.Tensor, dict[str, float]]]


def _vae_batches(x: torch.Tensor, batch_size: int, rng: np.random.Generator
                 ) -> list[torch.Tensor]:
    perm = torch.from_numpy(rng.permutation(len(x)))
    return [x[perm[i : i + batch_size]] for i in range(0, len(x), batch_size)]


class FlatAdamW:
    """``torch.optim.AdamW`` (PyTorch defaults, no amsgrad) over one flat numpy buffer.

    The parameters are re-pointed at views of the buffer, so a numpy update is visible to the
    module. Used with ``vae_loss_grads`` for the VAE stages (no autograd, no per-op overhead).
    """

    def __init__(self, params: list[torch.nn.Parameter], lr: float, weight_decay: float,
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        self.lr, self.weight_decay, self.betas, self.eps = lr, weight_decay, betas, eps
        dtype = params[0].detach().numpy().dtype
        self.flat = np.concatenate([p.detach().numpy().ravel() for p in params]).astype(dtype)
        self.views: list[np.ndarray] = []
        offset = 0
        for p in params:
            view = self.flat[offset : offset + p.numel()].reshape(p.shape)
            p.data = torch.from_numpy(view)
            self.views.append(view)
            offset += p.numel()
        self.exp_avg = np.zeros_like(self.flat)
        self.exp_avg_sq = np.zeros_like(self.flat)
        self.steps = 0
        self._tmp = np.empty_like(self.flat)

    def step(self, grads: list[np.ndarray]) -> None:
        """One AdamW update with ``grads`` (shaped like the parameters)."""
        g = np.concatenate([a.ravel() for a in grads]).astype(self.flat.dtype, copy=False)
        b1, b2 = self.betas
        self.steps += 1
        self.flat *= 1 - self.lr * self.weight_decay  # decoupled weight decay
        self.exp_avg += (g - self.exp_avg) * (1 - b1)  # lerp, as torch
        self.exp_avg_sq *= b2
        self.exp_avg_sq += (1 - b2) * g * g
        step_size = self.lr / (1 - b1**self.steps)
        denom = np.sqrt(self.exp_avg_sq, out=self._tmp)
        denom /= math.sqrt(1 - b2**self.steps)
        denom += self.eps
        self.flat -= step_size * self.exp_avg / denom

    def state_dict(self) -> dict[str, Any]:
        return {"flat_adamw": True, "step": self.steps,
                "exp_avg": torch.from_numpy(self.exp_avg.copy()),
                "exp_avg_sq": torch.from_numpy(self.exp_avg_sq.copy())}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.steps = int(state["step"])
        self.exp_avg[:] = state["exp_avg"].numpy()
        self.exp_avg_sq[:] = state["exp_avg_sq"].numpy()


def _vae_step(vae: torch.nn.Module, beta: float) -> StepFn:
    def step(x: torch.Tensor, gen: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        x_hat, mu, std = vae(x, gen)
        total, recon, kl = vae_loss(x, x_hat, mu, std, beta)
        return total, {"loss": total.item(), "recon": recon.item(), "kl": kl.item()}
    return step


def _tdm_items(model: Buetepage, data: list[TrajTensors], partner: str) -> list[dict]:
    """Per trajectory: TDM inputs and the frozen VAE posteriors (constant during stage 2)."""
    cfg = model.cfg
    items = []
    with torch.no_grad():
        for d in data:
            item = {"u1": tdm_inputs(d.human, d.action, cfg.num_actions, d.K),
                    "q1": model.human_vae.posterior(d.x_h)}
            if partner != "none":
                vae = model.human_vae if partner == "human" else model.robot_vae
                item["u2"] = tdm_inputs(d.robot, d.action, cfg.num_actions, d.K, cfg.window)
                item["q2"] = vae.posterior(d.x_r)
            items.append(item)
    return items


def _tdm_step(model: Buetepage) -> StepFn:
    def sample_path(tdm: torch.nn.Module, u: torch.Tensor, gen: torch.Generator
                    ) -> tuple[tuple[torch.Tensor, ...], tuple[torch.Tensor, torch.Tensor]]:
        d_mu, d_std, _ = tdm.encode(u)  # (K, Z)
        s = reparameterize(d_mu, d_std, 1, gen)[0]  # training: d is a sample
        return (s, d_mu, d_std), tdm.decode(s)

    def step(item: dict, gen: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        d1, z1 = sample_path(model.tdm_1, item["u1"], gen)
        d2 = z2 = None
        if "u2" in item:
            d2, z2 = sample_path(model.tdm_2, item["u2"], gen)
        total, kl1, kl2, j = tdm_loss(z1, item["q1"], z2, item.get("q2"), d1, d2)
        return total, {"loss": total.item(), "kl_1": kl1.item(), "kl_2": kl2.item(),
                       "jsd": j.item()}
    return step


def _hri_items(model: Buetepage, data: list[TrajTensors]) -> list[dict]:
    """Per trajectory: teacher-forced HRI input and the frozen robot VAE posterior."""
    cfg = model.cfg
    items = []
    with torch.no_grad():
        for d in data:
            d_mu, _, _ = model.tdm_1.encode(tdm_inputs(d.human, d.action, cfg.num_actions, d.K))
            robot_first = d.robot[cfg.window : cfg.window + d.K]  # GT first frame of window k
            u = torch.cat([robot_first, one_hot(d.action, cfg.num_actions, d.K), d_mu], dim=1)
            items.append({"u": u, "x_r": d.x_r, "q": model.robot_vae.posterior(d.x_r)})
    return items


def _hri_step(model: Buetepage, beta: float) -> StepFn:
    def step(item: dict, gen: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        mu, std, _ = model.hri(item["u"])  # (K, Z), whole sequence in one LSTM call
        z = reparameterize(mu, std, 1, gen)[0]  # one sample
        x_hat = model.robot_vae.decode(z)  # (K, w J)
        total, recon, kl = hri_loss(item["x_r"], x_hat, mu, std, *item["q"], beta)
        return total, {"loss": total.item(), "recon": recon.item(), "kl": kl.item()}
    return step


# ----------------------------------------------------------------------------------------------
# Run directory helpers
# ----------------------------------------------------------------------------------------------
@contextlib.contextmanager
def _locked(run: Path) -> Iterator[None]:
    """Exclusive lock on the run directory (a 2nd process would corrupt the checkpoints).

    A directory it made for a run refused before its config.json was written is removed again:
    left behind, it reads as a broken run (``moveint report runs/X/*-seed0``)."""
    made = not run.exists()
    run.mkdir(parents=True, exist_ok=True)
    try:
        if fcntl is None:
            yield
            return
        with open(run / ".lock", "w") as f:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                raise CheckpointError(f"{run} is being trained by another process") from exc
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)
    finally:
        if made and not (run / ck.CONFIG).exists():
            (run / ".lock").unlink(missing_ok=True)
            with contextlib.suppress(OSError):  # not empty: keep what is there
                run.rmdir()


def _trim_history(run: Path, stages: tuple[str, ...], done: int, epoch: int) -> None:
    """Drop history rows after the checkpoint (epochs that will be re-run on resume)."""
    def before(row: dict[str, Any]) -> bool:
        i = stages.index(row["stage"]) if row.get("stage") in stages else -1
        return i < done or (i == done and row["epoch"] <= epoch)
    ck.trim_history(run, before)


def _check_same(saved: dict[str, Any], want: dict[str, Any], where: Path) -> None:
    diff = {k: (saved.get(k), want[k]) for k in RESULT_KEYS if saved.get(k) != want[k]}
    if diff:
        raise CheckpointError(f"{where} holds a run with other settings {diff} (saved, asked); "
                              "use another directory")


def default_hhi_run(run: Path, dataset: str, source: str) -> Path:
    """Where the HHI run of an HRI-Pepper run lives unless ``hhi_run`` is given: the sibling
    ``<root>/<source>/<name>`` in the reproduce layout ``<root>/<dataset>/<name>``, else
    ``<run>/hhi``."""
    if run.parent.name == dataset:
        return run.parent.parent / source / run.name
    return run / "hhi"


# ----------------------------------------------------------------------------------------------
# fit
# ----------------------------------------------------------------------------------------------
def fit(dataset: str | InteractionDataset, run_dir: str | os.PathLike, *, seed: int = 0,
        epochs: int = 400, data_dir: str | os.PathLike | None = None, resume: bool = True,
        progress: bool = True, hhi_run: str | os.PathLike | None = None, **kw: Any) -> Path:
    """Train Bütepage et al. on ``dataset``'s training split into ``run_dir``; returns it.

    ``kw``: fields of ``BuetepageTrainConfig`` (lr, batch_size, beta, human_side, ...).
    ``hhi_run`` (HRI with human_side "hhi"): the HHI run to take the human VAE and TDMs from
    (trained there first if it is missing or unfinished); default ``default_hhi_run``.
    A finished run is returned as is; an unfinished one resumes (``resume=True``).
    """
    run = Path(run_dir)
    ds = load(dataset, "train", data_dir) if isinstance(dataset, str) else dataset
    if ds.split != "train":
        raise ValueError("fit() takes the 'train' split; the test split is for evaluation only")
    tc = BuetepageTrainConfig(seed=seed, epochs=epochs, **kw)
    sc = scenario_for(ds.info, tc.human_side)
    with _locked(run):
        return _fit_locked(ds, run, tc, sc, data_dir, resume, progress, hhi_run)


def _fit_locked(ds: InteractionDataset, run: Path, tc: BuetepageTrainConfig, sc: Scenario,
                data_dir: str | os.PathLike | None, resume: bool, progress: bool,
                hhi_run: str | os.PathLike | None) -> Path:
    info = ds.info
    saved = ck.existing_run(run, METHOD, info, resume)
    if saved is not None:
        _check_same(saved["train"], tc.to_dict(), run)
        saved_sc = scenario_for(info, saved["train"].get("human_side", "auto"))
        if saved_sc != sc:  # compared resolved ("auto" = the dataset's default)
            raise CheckpointError(f"{run}: human side {saved_sc.human_side!r} was saved, "
                                  f"{sc.human_side!r} asked")
        side = saved.get("human_side", {})
        if hhi_run is not None and side.get("run") != str(Path(hhi_run)):
            raise CheckpointError(f"{run} takes its human side from {side.get('run')}, not "
                                  f"{hhi_run}")
        tc = BuetepageTrainConfig.from_dict(saved["train"])
        mcfg = BuetepageConfig.from_dict(saved["model"])
        config = saved
    else:
        require_every_action(ds, "Bütepage et al.", "take the action one-hot as an input")
        mcfg = BuetepageConfig.for_dataset(info, partner=sc.partner)
        fit_ds, val_ds = _split(ds, tc)
        human_side: dict[str, Any] = {"mode": sc.human_side, "stages": list(sc.stages)}
        if sc.source is not None:
            human_side |= {"dataset": sc.source, "run": str(
                Path(hhi_run) if hhi_run is not None else default_hhi_run(run, ds.name, sc.source))}
        config = ck.run_config(
            METHOD, info, mcfg.to_dict(), train=tc.to_dict(), human_side=human_side,
            deviation=_deviation(info, sc),
            splits={"fit": [t.index for t in fit_ds], "val": [t.index for t in val_ds]})
        ck.start_run(run, config)

    state = ck.load_state(run / ck.STATE) if (run / ck.STATE).exists() else None
    if state is not None and state.get("finished"):
        return run
    torch.set_num_threads(tc.num_threads)
    model = Buetepage(mcfg, seed=tc.seed)
    model.set_lstm_backend(tc.lstm_backend)
    done, last_epoch, opt_state = 0, -1, None
    if state is not None:
        # the state's own weights: last.safetensors may be ahead of it after a kill in between
        # (older runs' states have no "model")
        model.load_state_dict(state["model"] if "model" in state else ck.load_weights(run / ck.LAST))
        done, last_epoch, opt_state = state["done"], state["epoch"], state.get("optimizer")
        _trim_history(run, sc.stages, done, last_epoch)

    fit_ds, val_ds = _split(ds, tc)
    data = to_tensors(fit_ds)
    t_start = time.perf_counter()
    for i in range(done, len(sc.stages)):
        name = sc.stages[i]
        t0, c0 = time.perf_counter(), time.process_time()
        if name == "import_hhi":
            _import_hhi(model, run, config, tc, data_dir, progress)
        else:
            _train_stage(model, name, i, sc, tc, data, val_ds, run, progress,
                         start=last_epoch + 1, opt_state=opt_state)
        last_epoch, opt_state = -1, None
        # wall and CPU seconds of this process (an interrupted stage counts its last part only)
        for key, dt in (("stage_seconds", time.perf_counter() - t0),
                        ("stage_cpu_seconds", time.process_time() - c0)):
            times = config.setdefault(key, {})
            times[name] = times.get(name, 0.0) + dt
        ck.save_json(run / ck.CONFIG, config)
    ck.save_weights(run / ck.BEST, model.state_dict(), {"stages": ",".join(sc.stages)})
    config["train_seconds"] = sum(config.get("stage_seconds", {}).values())
    config["train_cpu_seconds"] = sum(config.get("stage_cpu_seconds", {}).values())
    ck.save_json(run / ck.CONFIG, config)
    ck.save_state(run / ck.STATE, {"done": len(sc.stages), "epoch": -1, "optimizer": {},
                                   "finished": True})
    if progress:
        print(f"{METHOD} {ds.name}: done in {time.perf_counter() - t_start:.0f} s -> {run}")
    return run


def _split(ds: InteractionDataset, tc: BuetepageTrainConfig
           ) -> tuple[InteractionDataset, InteractionDataset]:
    if tc.val_fraction <= 0:
        return ds.subset(range(len(ds)), "fit"), ds.subset([], "val")
    return split_validation(ds, tc.val_fraction, tc.val_seed)


def _import_hhi(model: Buetepage, run: Path, config: dict[str, Any], tc: BuetepageTrainConfig,
                data_dir: str | os.PathLike | None, progress: bool) -> None:
    """Train or re-use the HHI run (same seed and settings) and copy its human side."""
    side = config["human_side"]
    hhi = Path(side["run"])
    want = tc.to_dict()
    if (hhi / ck.CONFIG).exists():
        saved = ck.load_json(hhi / ck.CONFIG)
        if saved.get("method") != METHOD or saved.get("dataset") != side["dataset"]:
            raise CheckpointError(f"{hhi} is not a {METHOD} run on '{side['dataset']}'")
        _check_same(saved["train"], want, hhi)
    kw = {k: v for k, v in want.items() if k not in ("seed", "epochs", "human_side")}
    fit(side["dataset"], hhi, seed=tc.seed, epochs=tc.epochs, data_dir=data_dir, resume=True,
        progress=progress, **kw)
    weights = ck.load_weights(hhi / ck.BEST)
    part = {k: v for k, v in weights.items() if k.split(".")[0] in ("human_vae", "tdm_1", "tdm_2")}
    own = model.state_dict()
    bad = [k for k in own if k.split(".")[0] in ("human_vae", "tdm_1", "tdm_2")
           and (k not in part or part[k].shape != own[k].shape)]
    if bad:
        raise CheckpointError(f"{hhi}: its human side does not fit this model ({bad[:3]} ...)")
    model.load_state_dict(part, strict=False)
    side["weights_sha256"] = sha256_of(hhi / ck.BEST)
    side["hhi_train_seconds"] = ck.load_json(hhi / ck.CONFIG).get("train_seconds")
    ck.save_weights(run / ck.LAST, model.state_dict())
    ck.save_json(run / ck.CONFIG, config)
    stages = tuple(side["stages"])
    ck.save_state(run / ck.STATE, {"done": stages.index("import_hhi") + 1, "epoch": -1,
                                   "optimizer": {}, "finished": False, "model": model.state_dict()})


class _TorchStage:
    """A stage trained with autograd; AdamW = ``FlatAdamW`` (fast) or ``torch.optim.AdamW``."""

    def __init__(self, params: list[torch.nn.Parameter], step: StepFn,
                 tc: BuetepageTrainConfig) -> None:
        self.step_fn, self.params, self.fast = step, params, tc.fast
        if tc.fast:  # torch's AdamW costs ~2 ms per step for these ~30 small tensors
            self.opt: Any = FlatAdamW(params, tc.lr, tc.weight_decay)
        else:
            self.opt = torch.optim.AdamW(params, lr=tc.lr, weight_decay=tc.weight_decay,
                                         fused=True)

    def run(self, batch: Any, gen: torch.Generator) -> dict[str, float]:
        loss, terms = self.step_fn(batch, gen)
        if self.fast:
            for p in self.params:
                p.grad = None
            loss.backward()
            self.opt.step([p.grad.numpy() if p.grad is not None else np.zeros(p.shape)
                           for p in self.params])
        else:
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            self.opt.step()
        return terms

    def state_dict(self) -> dict[str, Any]:
        return self.opt.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if bool(state.get("flat_adamw")) != self.fast:
            raise CheckpointError("the saved optimizer state does not match the 'fast' setting")
        self.opt.load_state_dict(state)


class _NumpyVAEStage:
    """A VAE stage with the analytic gradient (``vae_loss_grads``) and ``FlatAdamW``: the same
    loss, noise and update as ``_TorchStage`` + ``_vae_step``, ~3x faster."""

    def __init__(self, vae: torch.nn.Module, n_hidden: int, tc: BuetepageTrainConfig) -> None:
        self.n_hidden, self.beta = n_hidden, tc.beta
        self.latent = vae.mean[0].out_features
        self.opt = FlatAdamW(list(vae.parameters()), tc.lr, tc.weight_decay)

    def run(self, x: torch.Tensor, gen: torch.Generator) -> dict[str, float]:
        # the draw reparameterize(mu, std, 1, gen) makes: same generator, same count
        eps = torch.randn((len(x), self.latent), generator=gen, dtype=x.dtype)
        total, recon, kl, grads = vae_loss_grads(self.opt.views, self.n_hidden, x.numpy(),
                                                 eps.numpy(), self.beta)
        self.opt.step(grads)
        return {"loss": total, "recon": recon, "kl": kl}

    def state_dict(self) -> dict[str, Any]:
        return self.opt.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if not state.get("flat_adamw"):
            raise CheckpointError("the saved optimizer state is not a FlatAdamW state")
        self.opt.load_state_dict(state)


def _stage_setup(model: Buetepage, name: str, sc: Scenario, tc: BuetepageTrainConfig,
                 data: list[TrajTensors]) -> tuple[list[torch.nn.Parameter], Any, Any]:
    """Trainable parameters, the stage's trainer and its data (windows or trajectories)."""
    if name in ("human_vae", "robot_vae"):
        vae = model.human_vae if name == "human_vae" else model.robot_vae
        if name == "human_vae":
            parts = [d.x_h for d in data]
            if sc.kind == "hhi":
                parts += [d.x_r for d in data]  # both humans pooled as independent samples (2N)
        else:
            parts = [d.x_r for d in data]
        params = list(vae.parameters())
        if tc.fast:
            trainer: Any = _NumpyVAEStage(vae, len(model.cfg.hidden), tc)
        else:
            trainer = _TorchStage(params, _vae_step(vae, tc.beta), tc)
        return params, trainer, torch.cat(parts)
    if name == "tdm":
        params = list(model.tdm_1.parameters())
        if model.tdm_2 is not None:
            params += list(model.tdm_2.parameters())
        return params, _TorchStage(params, _tdm_step(model), tc), \
            _tdm_items(model, data, sc.partner)
    if name == "hri":
        params = list(model.hri.parameters())
        return params, _TorchStage(params, _hri_step(model, tc.beta), tc), _hri_items(model, data)
    raise ValueError(f"unknown stage {name!r}")


def _train_stage(model: Buetepage, name: str, index: int, sc: Scenario,
                 tc: BuetepageTrainConfig, data: list[TrajTensors], val_ds: InteractionDataset,
                 run: Path, progress: bool, start: int = 0, opt_state: dict | None = None
                 ) -> None:
    for p in model.parameters():
        p.requires_grad_(False)
    params, trainer, items = _stage_setup(model, name, sc, tc, data)
    for p in params:
        p.requires_grad_(True)
    if opt_state:
        trainer.load_state_dict(opt_state)
    is_vae = name.endswith("_vae")
    last_stage = index == len(sc.stages) - 1
    gen = torch.Generator()
    rows: list[dict] = []
    bar = epoch_bar(progress, tc.epochs, start, f"{METHOD} {name}")
    try:
        for epoch in range(start, tc.epochs):
            t0, c0 = time.perf_counter(), time.process_time()
            rng = np.random.default_rng(stage_seed(tc.seed, name, epoch, 0))
            gen.manual_seed(stage_seed(tc.seed, name, epoch, 1))
            if is_vae:
                batch_list = _vae_batches(items, tc.batch_size, rng)
            else:
                batch_list = [items[i] for i in rng.permutation(len(items))]
            sums: dict[str, float] = {}
            for batch in batch_list:
                for k, v in trainer.run(batch, gen).items():
                    sums[k] = sums.get(k, 0.0) + v
            row: dict[str, Any] = {"stage": name, "epoch": epoch,
                                   **{k: v / len(batch_list) for k, v in sums.items()}}
            if not all(math.isfinite(v) for v in sums.values()):
                raise TrainingDivergedError(
                    f"{METHOD} {name} epoch {epoch}: non-finite loss {row}. Inputs far from "
                    "unit scale (positions in mm?) or a learning rate too high make it diverge.")
            end = epoch == tc.epochs - 1
            save = end or (epoch + 1) % max(tc.checkpoint_every, 1) == 0
            if last_stage and len(val_ds) and save:
                row["val_error"] = _val_error(model, val_ds)
            row["seconds"] = time.perf_counter() - t0
            row["cpu_seconds"] = time.process_time() - c0
            rows.append(row)
            if save:
                ck.save_weights(run / ck.LAST, model.state_dict(), {"stage": name,
                                                                   "epoch": str(epoch)})
                with open(run / ck.HISTORY, "a") as f:
                    f.writelines(json.dumps(r) + "\n" for r in rows)
                rows = []
                ck.save_state(run / ck.STATE, {
                    "done": index + 1 if end else index, "epoch": -1 if end else epoch,
                    "optimizer": {} if end else trainer.state_dict(), "finished": False,
                    "model": model.state_dict()})
            if bar is not None:
                bar.set_postfix(loss=f"{row['loss']:.4g}", refresh=False)
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    for p in model.parameters():
        p.requires_grad_(False)


# ----------------------------------------------------------------------------------------------
# load
# ----------------------------------------------------------------------------------------------
def load_model(run_dir: str | os.PathLike, weights: str = ck.BEST) -> tuple[Buetepage, dict]:
    """Rebuild the model of a Bütepage run directory from its config and final weights."""
    run = Path(run_dir)
    if weights == ck.BEST and not (run / ck.BEST).exists() and (run / ck.CONFIG).exists():
        raise CheckpointError(f"{run}: training has not finished (no {ck.BEST}); "
                              f"{ck.resume_hint(run)}")
    model, cfg = ck.load_run(run, METHOD, lambda m: Buetepage(BuetepageConfig.from_dict(m)),
                             weights)
    for p in model.parameters():
        p.requires_grad_(False)
    return model, cfg


def _load(run_dir: Path) -> BuetepagePredictor:
    return BuetepagePredictor(*load_model(run_dir))


register(Method(METHOD, "Bütepage et al. 2020: per-agent VAEs, TDM LSTMs with the action one-hot, "
                "HRI dynamics LSTM (BASELINES.md §B)", fit, _load))

__all__ = ["BuetepagePredictor", "BuetepageTrainConfig", "Scenario", "default_hhi_run", "fit",
           "load_model", "scenario_for", "stage_seed"]
