"""MILD (BASELINES.md §A) behind the common method interface: HHI stage, HRI stage, wiring.

Which stage a dataset gets (``fit(dataset, run_dir, seed=s)``):

- a human-human dataset (``nuisi-hhi``, ``buetepage-hhi``, ``synthetic``): the HHI stage
  (§A2) IS the model; prediction = GMR of person 2's latent, decoded by the shared VAE.
- ``nuisi-pepper`` / ``buetepage-pepper``: the HRI stage (§A3) on top of the HHI stage of
  ``nuisi-hhi`` / ``buetepage-hhi`` with the same seed, trained (or re-used when finished) in
  ``hhi_run`` (default: the sibling ``<run_dir>/../mild-hhi-seed<s>``). Its human VAE and
  HMMs are copied into the HRI run (self-contained) and the source is named in config.json
  ``human_model``.
- ``buetepage-yumi``: published with a Bütepage-HHI human model; those data are not on these
  machines, so by default the first stage is trained on the Yumi demonstrations themselves,
  with the ROBOT as the second agent (its own stage-1 VAE, D = 35, since a shared VAE cannot
  take both layouts). ``hhi_dataset="buetepage-hhi"`` restores the published wiring when that
  file is present. The deviation is recorded in config.json ``deviation``.

Defaults: variant 2 without ``--cov-cond``. The variant behind MoVEInt's MILD column is not
determinable (§A5); variant 2 is the authors' parser default, it is the simplest variant that
trains the robot decoder on what it decodes at test time (GMR means of the human latent), and
cov-cond is off in the parser and in every published command. Measured on nuisi-pepper (seed 0):
v1 is worse than predicting the training mean, v2 and v3 match the paper, cov-cond changes
v2 by < 2 %. Training uses ALL training
trajectories and ends at the last epoch, as published (no model selection);
``val_fraction > 0`` holds out a validation split (``split_validation``) and logs its error per
epoch, for diagnostics only.

Run directory::

    config.json  model.safetensors (networks)  hmm.npz (per-action HMMs, numeric arrays)
    state.pt (resume state: epoch, optimizer, networks, HMMs, "finished")  history.jsonl
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from moveint.datasets import DatasetInfo, InteractionDataset, Trajectory, load, split_validation
from moveint.datasets.download import sha256_of
from moveint.datasets.registry import info as dataset_info
from moveint.datasets.registry import name_of as dataset_name_of
from moveint.datasets.registry import names as dataset_names
from moveint.errors import CheckpointError, ConfigError
from moveint.evaluation.measure import selection_error
from moveint.models import mild as M
from moveint.models.config import JsonConfig
from moveint.models.gmr import HMM, transition_only_forward
from moveint.training import checkpoint as ck
from moveint.training.methods import Method, check_plan, register, require_every_action
from moveint.training.trainer import epoch_bar, epoch_order, to_tensors

HMM_FILE = "hmm.npz"
# HRI dataset -> the human-human dataset of its published HHI stage (§A5)
PUBLISHED_HHI = {"nuisi-pepper": "nuisi-hhi", "buetepage-pepper": "buetepage-hhi",
                 "buetepage-yumi": "buetepage-hhi"}
# ... and where we deviate by default because that dataset is not on these machines
DEFAULT_HHI = {**PUBLISHED_HHI, "buetepage-yumi": "buetepage-yumi"}
FROM_SCRATCH = ("the published NuiSI HHI model started from a Bütepage-HHI checkpoint (VAE and "
                "AdamW state); trained from scratch here")


@dataclass
class MILDTrain(JsonConfig):
    """Optimisation settings (§A2/§A3: AdamW lr 5e-4, wd 0.01, 400 epochs, 1 trajectory/step)."""

    strict_keys: ClassVar[bool] = False

    seed: int = 0
    epochs: int = 400
    lr: float = 5e-4
    weight_decay: float = 0.01
    variant: int = 2
    cov_cond: bool = False
    val_fraction: float = 0.0  # 0: all training trajectories, as published
    val_seed: int = 0
    num_threads: int = 1

    def __post_init__(self) -> None:
        (self.seed,), self.epochs = check_plan([self.seed], self.epochs, "seed")


def stage_of(info: DatasetInfo) -> str:
    """"hhi" for human-human datasets (the partner has the human layout), "hri" otherwise."""
    if info.name in PUBLISHED_HHI:
        return "hri"
    if info.robot_is_cartesian and info.input_dim == info.target_dim:
        return "hhi"
    if info.name not in dataset_names():  # own demonstrations: wired like Yumi (itself as HHI)
        return "hri"
    raise ConfigError(f"MILD has no wiring for '{info.name}' (not an HHI dataset, and no HHI "
                      f"stage is known for it; known: {', '.join(PUBLISHED_HHI)})")


def _hmm_arrays(hmms: list[HMM], epoch: int) -> dict[str, np.ndarray]:
    return {**M.stack_hmms(hmms), "epoch": np.array(epoch)}


def _val_error(net: M.MILD, hmms: list[HMM], val: InteractionDataset,
               data: list[tuple[torch.Tensor, torch.Tensor]]) -> float:
    preds = [M.predict(net, hmms[t.action], x)["robot"] for t, (x, _) in zip(val, data, strict=True)]
    return selection_error(preds, [y.numpy() for _, y in data], val.actions, val.info)


class _Run:
    """Run-directory bookkeeping shared by both stages: config, resume, per-epoch saving."""

    def __init__(self, run: Path, resume: bool, info: DatasetInfo) -> None:
        self.run = run
        self.saved = ck.existing_run(run, "mild", info, resume)
        self.state = ck.load_state(run / ck.STATE) if (run / ck.STATE).exists() else None

    @property
    def finished(self) -> bool:
        return bool(self.state and self.state.get("finished"))

    def start(self, config: dict[str, Any]) -> None:
        if self.saved is None:
            ck.start_run(self.run, config)
        elif self.state is not None:  # drop rows of an epoch that was cut short
            ck.trim_history(self.run, lambda row: row["epoch"] <= self.state["epoch"])

    def save_epoch(self, epoch: int, finished: bool, net: M.MILD, opt: torch.optim.Optimizer,
                   hmms: list[HMM], row: dict[str, Any]) -> None:
        """Artifacts first, the resume state last (a kill in between redoes the epoch)."""
        ck.save_weights(self.run / ck.BEST, net.state_dict(), {"epoch": str(epoch)})
        ck.save_npz(self.run / HMM_FILE, _hmm_arrays(hmms, epoch))
        with open(self.run / ck.HISTORY, "a") as f:
            f.write(json.dumps(row) + "\n")
        ck.save_state(self.run / ck.STATE, {
            "epoch": epoch, "finished": finished, "optimizer": opt.state_dict(),
            "model": {k: v.detach().clone() for k, v in net.state_dict().items()},
            "hmm": {k: torch.from_numpy(v) for k, v in M.stack_hmms(hmms).items()}})


def _base_config(ds: InteractionDataset, cfg: M.MILDConfig, tr: MILDTrain,
                 fit: InteractionDataset, val: InteractionDataset) -> dict[str, Any]:
    return ck.run_config("mild", ds.info, cfg.to_dict(), stage=cfg.stage, train=tr.to_dict(),
                         splits={"fit": [t.index for t in fit], "val": [t.index for t in val]})


def _split(ds: InteractionDataset, tr: MILDTrain) -> tuple[InteractionDataset, InteractionDataset]:
    if tr.val_fraction > 0:
        return split_validation(ds, tr.val_fraction, tr.val_seed)
    return ds.subset(range(len(ds)), "fit"), ds.subset([], "val")


# ---- HHI stage (§A2) -------------------------------------------------------------------------

def train_hhi(dataset: str, run_dir: str | os.PathLike, *, seed: int = 0, epochs: int = 400,
              data_dir: str | os.PathLike | None = None, resume: bool = True,
              progress: bool = True, val_fraction: float = 0.0, num_threads: int = 1,
              lr: float = 5e-4, deviation: list[str] | None = None, **model_kw: Any) -> Path:
    """The HHI stage: shared human VAE (or, for an HRI dataset, human + second-agent VAEs) and
    one HMM per action over [z¹; z²], rebuilt after every epoch (§A2)."""
    run = Path(run_dir)
    ds = load(dataset, "train", data_dir)
    r = _Run(run, resume, ds.info)
    tr = MILDTrain(seed=seed, epochs=epochs, lr=lr, val_fraction=val_fraction,
                   num_threads=num_threads)
    if r.saved is not None:  # continue or re-use it only with its own settings
        ck.check_settings(run, r.saved["train"], tr.to_dict())
        if model_kw:
            ck.check_settings(run, r.saved["model"], model_kw, "model settings")
        cfg = M.MILDConfig.from_dict(r.saved["model"])
        tr = MILDTrain.from_dict(r.saved["train"])
    else:
        shared = ds.info.input_dim == ds.info.target_dim and ds.info.robot_is_cartesian
        cfg = M.MILDConfig(input_dim=ds.info.input_dim, target_dim=ds.info.target_dim,
                           stage="hhi", shared=shared, num_actions=len(ds.info.action_names),
                           dataset=ds.name, window=ds.info.window, **model_kw)
    if r.finished:
        return run
    require_every_action(ds, "MILD", "learns one HMM per action")
    fit, val = _split(ds, tr)
    config = _base_config(ds, cfg, tr, fit, val)
    config["deviation"] = "; ".join(deviation or [])
    r.start(config)

    torch.set_num_threads(tr.num_threads)
    torch.manual_seed(tr.seed)
    net = M.MILD(cfg)
    opt = torch.optim.AdamW(net.parameters(), lr=tr.lr, weight_decay=tr.weight_decay)
    start, hmms = 0, None
    if r.state is not None:
        net.load_state_dict(r.state["model"])
        opt.load_state_dict(r.state["optimizer"])
        hmms = M.unstack_hmms({k: v.numpy() for k, v in r.state["hmm"].items()})
        start = r.state["epoch"] + 1
    data, val_data = to_tensors(fit), to_tensors(val)
    actions = fit.actions
    z = cfg.latent_dim
    blocks = (slice(0, z), slice(z, 2 * z))
    gen = torch.Generator()
    bar = epoch_bar(progress, tr.epochs, start, f"mild hhi {ds.name}")
    try:
        for epoch in range(start, tr.epochs):
            t0 = time.perf_counter()
            order = epoch_order(tr.seed, epoch, len(fit), gen)
            priors: dict[int, list[tuple[torch.Tensor, torch.Tensor]]] = {}
            if epoch > 0 and hmms is not None:  # epoch 0 has no KL term
                for a in np.unique(actions):
                    t_max = max(len(data[i][0]) for i in np.flatnonzero(actions == a))
                    priors[int(a)] = [M.state_priors(hmms[a], t_max, b, cfg.prior_steps)
                                      for b in blocks]
            sums = np.zeros(3)
            net.train()
            for i in order:
                x1, x2 = data[i]
                t = len(x1)
                mu1, std1 = net.human.encode(x1)
                mu2, std2 = net.second.encode(x2)
                z1 = M.mc_latents(mu1, std1, cfg.mc_samples, gen)  # (11, T, Z)
                z2 = M.mc_latents(mu2, std2, cfg.mc_samples, gen)
                recon = (M.reconstruction_sum(net.human.decode(z1), x1)
                         + M.reconstruction_sum(net.second.decode(z2), x2))
                kl1 = kl2 = None
                if priors:
                    (m1, c1), (m2, c2) = priors[int(actions[i])]
                    kl1 = M.kl_diag_full(mu1, std1, m1[:t], c1[:t])
                    kl2 = M.kl_diag_full(mu2, std2, m2[:t], c2[:t])
                loss = M.hhi_loss(recon, kl1, kl2, cfg.beta)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                sums += [loss.item(), recon.item(),
                         0.0 if kl1 is None else (kl1.mean() + kl2.mean()).item()]
            # §A2 "HMM refit": after EVERY epoch, a new HMM per action on posterior means
            net.eval()
            hmms, infos = [], []
            for a in range(cfg.num_actions):
                idx = np.flatnonzero(actions == a)
                seqs = [np.hstack([M.encode_mean(net.human, data[i][0]),
                                   M.encode_mean(net.second, data[i][1])]) for i in idx]
                hmm, info = M.fit_hmm(seqs, cfg)
                hmms.append(hmm)
                infos.append(info)
            finished = epoch == tr.epochs - 1
            row = {"epoch": epoch, **dict(zip(("loss", "recon", "kl"),
                                              (sums / len(order)).tolist(), strict=True)),
                   "em_iterations": [i.iterations for i in infos],
                   "em_converged": [i.converged for i in infos],
                   "em_log_likelihood": [i.log_likelihood[-1] for i in infos]}
            if len(val):
                row["val_error"] = _val_error(net, hmms, val, val_data)
            row["seconds"] = time.perf_counter() - t0
            r.save_epoch(epoch, finished, net, opt, hmms, row)
            if bar is not None:
                bar.set_postfix(loss=f"{row['loss']:.4g}", kl=f"{row['kl']:.3g}", refresh=False)
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return run


# ---- HRI stage (§A3) -------------------------------------------------------------------------

def _human_model(hhi_run: Path, hhi_dataset: str, tr: MILDTrain
                 ) -> tuple[dict[str, Any], dict[str, torch.Tensor], list[HMM], dict[str, Any]]:
    cfg = ck.load_json(hhi_run / ck.CONFIG)
    name = dataset_name_of(hhi_dataset)
    if cfg.get("method") != "mild" or cfg.get("stage") != "hhi" or cfg["dataset"] != name:
        raise CheckpointError(f"{hhi_run} is not a MILD HHI-stage run on '{hhi_dataset}'")
    # the HHI stage shares the HRI stage's optimisation settings (variant / cov_cond are HRI's)
    shared = {k: v for k, v in tr.to_dict().items() if k not in ("variant", "cov_cond")}
    ck.check_settings(hhi_run, cfg["train"], shared, "HHI-stage settings (pass another hhi_run)")
    seed, epochs = tr.seed, tr.epochs
    if not (hhi_run / ck.STATE).exists() or not ck.load_state(hhi_run / ck.STATE).get("finished"):
        raise CheckpointError(f"{hhi_run}: the HHI stage has not finished")
    weights = ck.load_weights(hhi_run / ck.BEST)
    hmms = M.unstack_hmms(ck.load_run_npz(hhi_run / HMM_FILE))
    source = {"run": str(hhi_run.resolve()), "dataset": hhi_dataset, "seed": seed,
              "epochs": epochs, "model_sha256": sha256_of(hhi_run / ck.BEST),
              "hmm_sha256": sha256_of(hhi_run / HMM_FILE)}
    return cfg, weights, hmms, source


def train_hri(dataset: str, run_dir: str | os.PathLike, *, seed: int = 0, epochs: int = 400,
              data_dir: str | os.PathLike | None = None, resume: bool = True,
              progress: bool = True, variant: int = 2, cov_cond: bool = False,
              hhi_run: str | os.PathLike | None = None, hhi_dataset: str | None = None,
              val_fraction: float = 0.0, num_threads: int = 1, lr: float = 5e-4) -> Path:
    """The HRI stage (§A3): frozen human VAE + HMMs of an HHI-stage run, new robot VAE."""
    run = Path(run_dir)
    ds = load(dataset, "train", data_dir)
    r = _Run(run, resume, ds.info)
    tr = MILDTrain(seed=seed, epochs=epochs, lr=lr, variant=variant, cov_cond=cov_cond,
                   val_fraction=val_fraction, num_threads=num_threads)
    if r.saved is not None:  # continue or re-use it only with its own settings
        ck.check_settings(run, r.saved["train"], tr.to_dict())
        if r.finished:
            return run
        tr = MILDTrain.from_dict(r.saved["train"])
        hm = r.saved["human_model"]
        hhi_path, hhi_dataset = Path(hm["run"]), hm["dataset"]
    else:
        hhi_dataset = hhi_dataset or DEFAULT_HHI.get(ds.name, dataset)  # own data: itself
        hhi_path = Path(hhi_run) if hhi_run is not None else run.parent / f"mild-hhi-seed{seed}"
    deviation = [FROM_SCRATCH] if hhi_dataset == "nuisi-hhi" else []
    if ds.name not in PUBLISHED_HHI:
        deviation.append("no published MILD setup for this dataset: human VAE + HMMs trained on "
                         "its own trajectories with the robot as the second agent, as for Yumi")
    elif hhi_dataset != PUBLISHED_HHI[ds.name]:
        deviation.append(f"human VAE + HMMs trained on '{hhi_dataset}' (published: "
                         f"'{PUBLISHED_HHI[ds.name]}', not available here); its first stage "
                         "uses the robot as the second agent, with its own VAE")
    if r.saved is None:  # train or re-use the HHI stage (same seed and epochs)
        train_hhi(hhi_dataset, hhi_path, seed=tr.seed, epochs=tr.epochs, data_dir=data_dir,
                  resume=True, progress=progress, val_fraction=tr.val_fraction,
                  num_threads=tr.num_threads, lr=tr.lr, deviation=deviation)
    hcfg, hweights, hmms, source = _human_model(hhi_path, hhi_dataset, tr)
    if r.saved is not None and source["model_sha256"] != r.saved["human_model"]["model_sha256"]:
        raise CheckpointError(f"{hhi_path} changed since {run} started; start a new run")
    h = M.MILDConfig.from_dict(hcfg["model"])
    cfg = M.MILDConfig(input_dim=ds.info.input_dim, target_dim=ds.info.target_dim, stage="hri",
                       shared=False, hidden=h.hidden, latent_dim=h.latent_dim,
                       num_states=h.num_states, num_actions=h.num_actions, beta=h.beta,
                       mc_samples=h.mc_samples, std_floor=h.std_floor, activation=h.activation,
                       cov_reg=h.cov_reg, prior_steps=h.prior_steps, variant=tr.variant,
                       cov_cond=tr.cov_cond, dataset=ds.name, window=ds.info.window)
    if h.input_dim != cfg.input_dim:
        raise CheckpointError(f"{hhi_path}: human VAE takes {h.input_dim}, not {cfg.input_dim}")
    fit, val = _split(ds, tr)
    if (hcfg["data"]["sha256"] == ds.info.sha256
            and hcfg["splits"]["fit"] != [t.index for t in fit]):
        raise CheckpointError(f"{hhi_path} was fitted on other trajectories of the same file "
                              f"than {run} (val_fraction differs?)")
    config = _base_config(ds, cfg, tr, fit, val)
    config["human_model"] = source
    config["deviation"] = "; ".join(deviation)
    r.start(config)

    torch.set_num_threads(tr.num_threads)
    torch.manual_seed(tr.seed)
    net = M.MILD(cfg)
    net.human.load_state_dict({k[len("human."):]: v for k, v in hweights.items()
                               if k.startswith("human.")})
    net.human.requires_grad_(False)
    net.human.eval()
    assert net.robot is not None
    opt = torch.optim.AdamW(net.robot.parameters(), lr=tr.lr, weight_decay=tr.weight_decay)
    start = 0
    if r.state is not None:
        net.load_state_dict(r.state["model"])
        opt.load_state_dict(r.state["optimizer"])
        start = r.state["epoch"] + 1
    data, val_data = to_tensors(fit), to_tensors(val)
    actions = fit.actions
    z = cfg.latent_dim
    with torch.no_grad():  # the human side is frozen: its posteriors are constants
        post = [net.human.encode(x) for x, _ in data]
    post_np = [(m.double().numpy(), s.double().numpy()) for m, s in post]
    priors, alphas = {}, {}
    for a in np.unique(actions):  # k_t and alpha_t once (the HMMs are never refit, §A3)
        t_max = max(len(data[i][0]) for i in np.flatnonzero(actions == a))
        priors[int(a)] = M.state_priors(hmms[a], t_max, slice(z, 2 * z), cfg.prior_steps)
        alphas[int(a)] = transition_only_forward(hmms[a].pi, hmms[a].A,
                                                 max(t_max, cfg.prior_steps))[:t_max]
    robot = net.robot
    gen = torch.Generator()
    bar = epoch_bar(progress, tr.epochs, start, f"mild hri v{cfg.variant} {ds.name}")
    try:
        for epoch in range(start, tr.epochs):
            t0 = time.perf_counter()
            order = epoch_order(tr.seed, epoch, len(fit), gen)
            sums = np.zeros(4)
            robot.train()
            for i in order:
                x_h, x_r = data[i]
                a, t = int(actions[i]), len(x_r)
                mu_r, std_r = robot.encode(x_r)
                recon = M.reconstruction_sum(robot.decode(
                    M.mc_latents(mu_r, std_r, cfg.mc_samples, gen)), x_r)
                cond = recon.new_zeros(())
                if cfg.variant > 1:
                    mu_h, std_h = post[i]
                    obs_cov = post_np[i][1] ** 2 if cfg.cov_cond else None
                    if cfg.variant == 2:
                        zh = M.mc_latents(mu_h, std_h, cfg.mc_samples, gen).double().numpy()
                        zc = M.cond_latents_v2(zh, alphas[a][:t], hmms[a], obs_cov)
                    else:
                        eps = torch.randn((cfg.mc_samples, t, z), generator=gen).double().numpy()
                        zc = M.cond_latents_v3(post_np[i][0], alphas[a][:t], hmms[a], obs_cov,
                                               eps)
                    cond = M.reconstruction_sum(
                        robot.decode(torch.as_tensor(zc, dtype=torch.float32)), x_r)
                kl = None
                if epoch > 0:
                    m_p, c_p = priors[a]
                    kl = M.kl_diag_full(mu_r, std_r, m_p[:t], c_p[:t])
                loss = M.hri_loss(recon, cond, kl, cfg.beta)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                sums += [loss.item(), recon.item(), cond.item(),
                         0.0 if kl is None else kl.sum().item()]
            finished = epoch == tr.epochs - 1
            row = {"epoch": epoch, **dict(zip(("loss", "recon", "cond", "kl"),
                                              (sums / len(order)).tolist(), strict=True))}
            if len(val):
                net.eval()
                row["val_error"] = _val_error(net, hmms, val, val_data)
            row["seconds"] = time.perf_counter() - t0
            r.save_epoch(epoch, finished, net, opt, hmms, row)
            if bar is not None:
                bar.set_postfix(loss=f"{row['loss']:.4g}", cond=f"{row['cond']:.3g}",
                                refresh=False)
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return run


# ---- the common interface --------------------------------------------------------------------

class MILDPredictor:
    """§A4 online prediction with the HMM of the trajectory's TRUE action."""

    def __init__(self, model: M.MILD, hmms: list[HMM], config: dict[str, Any]) -> None:
        self.model, self.hmms, self.config = model, hmms, config

    def predict_trajectory(self, traj: Trajectory, info: DatasetInfo) -> dict[str, np.ndarray]:
        x, _ = traj.samples(info.window)
        return M.predict(self.model, self.hmms[traj.action],
                         torch.tensor(x, dtype=torch.float32))


def load_mild(run_dir: str | os.PathLike) -> MILDPredictor:
    """The predictor of a MILD run directory (either stage)."""
    run = Path(run_dir)
    model, cfg = ck.load_run(run, "mild", lambda m: M.MILD(M.MILDConfig.from_dict(m)))
    return MILDPredictor(model, M.unstack_hmms(ck.load_run_npz(run / HMM_FILE)), cfg)


def fit_mild(dataset: str, run_dir: str | os.PathLike, *, seed: int = 0, epochs: int = 400,
             data_dir: str | os.PathLike | None = None, resume: bool = True,
             progress: bool = True, **kw: Any) -> Path:
    """Train MILD for ``dataset`` (HHI stage, or HRI stage on top of one; see the module doc).

    Keywords: ``variant`` (1/2/3, default 2), ``cov_cond`` (False), ``hhi_run`` (path of the
    HHI-stage run to train or re-use; default ``<run_dir>/../mild-hhi-seed<seed>``),
    ``hhi_dataset`` (Yumi: "buetepage-yumi" by default, "buetepage-hhi" as published),
    ``val_fraction`` (0.0), ``num_threads`` (1), ``lr`` (5e-4; both stages). HHI datasets also
    take MILDConfig overrides (e.g. ``num_states``).
    """
    info = dataset_info(dataset)
    if stage_of(info) == "hhi":
        hri_only = {k: kw.pop(k) for k in ("variant", "cov_cond", "hhi_run", "hhi_dataset")
                    if k in kw}
        if any(v not in (None, False, 2) for v in hri_only.values()):
            raise ConfigError(f"{sorted(hri_only)} apply to MILD's HRI stage, not to '{dataset}' "
                             "(its HHI stage has no variant)")
        return train_hhi(dataset, run_dir, seed=seed, epochs=epochs, data_dir=data_dir,
                         resume=resume, progress=progress, deviation=[FROM_SCRATCH]
                         if dataset == "nuisi-hhi" else [], **kw)
    return train_hri(dataset, run_dir, seed=seed, epochs=epochs, data_dir=data_dir,
                     resume=resume, progress=progress, **kw)


register(Method("mild", "MILD (Prasad et al. 2023): VAE + one HMM per action over the joint "
                "latent, GMR with the online forward variable", fit_mild, load_mild))

__all__ = ["MILDPredictor", "MILDTrain", "fit_mild", "load_mild", "train_hhi", "train_hri"]
