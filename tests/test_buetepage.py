"""Bütepage et al. baseline (BASELINES.md §B): losses, model, test procedures, training runs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

import moveint.datasets as mds
import moveint.training.buetepage_method as bm  # registers the "buetepage" method
from moveint.datasets import InteractionDataset, Trajectory
from moveint.datasets.download import sha256_of
from moveint.errors import CheckpointError
from moveint.evaluation.evaluate import evaluate, score
from moveint.models.blocks import kl_diag_gaussians
from moveint.models.buetepage import (
    VAE,
    Buetepage,
    BuetepageConfig,
    hri_loss,
    jsd_term,
    normal_density,
    rollout_hri,
    tdm_inputs,
    tdm_kl,
    tdm_loss,
    vae_loss,
    vae_loss_grads,
)
from moveint.training import checkpoint as ck
from moveint.training.methods import get_method, load_predictor

T_ = torch.tensor


def _phi(x: float) -> float:
    return math.exp(-0.5 * x * x) / math.sqrt(2 * math.pi)


# ----------------------------------------------------------------------------------------------
# Losses on hand-checkable inputs
# ----------------------------------------------------------------------------------------------
def test_vae_loss_is_mean_mse_plus_beta_mean_kl() -> None:
    x, x_hat = T_([[1.0, 2.0], [0.0, 0.0]]), T_([[0.0, 0.0], [0.0, 0.0]])
    mu, std = T_([[0.0, 1.0], [0.0, 0.0]]), T_([[1.0, 1.0], [1.0, 1.0]])
    total, recon, kl = vae_loss(x, x_hat, mu, std, beta=0.1)
    assert recon.item() == pytest.approx(5 / 4)  # mean over n AND d, not a sum
    assert kl.item() == pytest.approx(0.5 / 4)  # only mu = 1 costs 1/2; mean over n and j
    assert total.item() == pytest.approx(5 / 4 + 0.1 * 0.5 / 4)
    _, _, kl2 = vae_loss(x, x_hat, T_([[0.0]]), T_([[2.0]]))
    assert kl2.item() == pytest.approx(-math.log(2) + 4 / 2 - 0.5)


def test_tdm_kl_direction_is_prediction_given_posterior() -> None:
    p = (T_([[0.0]]), T_([[1.0]]))  # the TDM's prediction
    q = (T_([[0.0]]), T_([[2.0]]))  # the VAE posterior
    forward = math.log(2) + 1 / 8 - 0.5  # KL(p || q)
    reverse = -math.log(2) + 4 / 2 - 0.5  # KL(q || p)
    assert tdm_kl(*p, *q).item() == pytest.approx(forward)
    assert tdm_kl(*q, *p).item() == pytest.approx(reverse)
    assert tdm_kl(T_([[0.0, 0.0]]), T_([[1.0, 1.0]]), T_([[0.0, 0.0]]), T_([[2.0, 1.0]])).item() \
        == pytest.approx(forward / 2)  # mean over j


def test_jsd_term_density_weighted_as_written() -> None:
    # D1 = N(0, 1), D2 = N(1, 1), samples s1 = 0, s2 = 1: a = e = phi(0), b = c = phi(1)
    a, b = _phi(0), _phi(1)
    want = 0.5 * a * math.log(2 * a / (a + b)) + 0.5 * a * math.log(2 * a / (b + a))
    got = jsd_term(T_([[0.0]]), T_([[0.0]]), T_([[1.0]]), T_([[1.0]]), T_([[1.0]]), T_([[1.0]]))
    assert got.item() == pytest.approx(want, rel=1e-6)
    # identical distributions give 0 wherever the samples are; the reduction is a mean
    same = jsd_term(T_([[0.3]]), T_([[0.0]]), T_([[1.0]]), T_([[-2.0]]), T_([[0.0]]), T_([[1.0]]))
    assert same.item() == pytest.approx(0.0, abs=1e-7)
    two = jsd_term(T_([[0.0, 0.3]]), T_([[0.0, 0.0]]), T_([[1.0, 1.0]]),
                   T_([[1.0, -2.0]]), T_([[1.0, 0.0]]), T_([[1.0, 1.0]]))
    assert two.item() == pytest.approx(want / 2, rel=1e-6)
    # densities, not log-densities: a narrower D1 weighs its term up by 1/std
    assert normal_density(T_(0.0), T_(0.0), T_(0.5)).item() == pytest.approx(2 * _phi(0))


def test_hri_loss_sums_over_windows_and_dimensions() -> None:
    x_r, x_hat = torch.zeros(3, 4), torch.ones(3, 4)
    mu_p, std_p = torch.ones(3, 2), torch.ones(3, 2)
    mu_q, std_q = torch.zeros(3, 2), torch.ones(3, 2)
    total, recon, kl = hri_loss(x_r, x_hat, mu_p, std_p, mu_q, std_q, beta=0.01)
    assert recon.item() == 12.0 and kl.item() == pytest.approx(6 * 0.5)
    assert total.item() == pytest.approx(12 + 0.01 * 3)
    # KL(p_hri || q_r): a wide prediction against a narrow posterior costs more than reverse
    _, _, kl_wide = hri_loss(x_r, x_r, mu_q, 2 * std_q, mu_q, std_q)
    assert kl_wide.item() == pytest.approx(6 * (-math.log(2) + 2 - 0.5))


def test_tdm_loss_is_two_kls_plus_jsd_and_single_agent_variant() -> None:
    g = torch.Generator().manual_seed(0)
    z1, q1, z2, q2 = [(torch.randn(4, 5, generator=g), torch.rand(4, 5, generator=g) + 0.5)
                      for _ in range(4)]
    d1, d2 = [(torch.randn(4, 5, generator=g), torch.randn(4, 5, generator=g),
               torch.rand(4, 5, generator=g) + 0.5) for _ in range(2)]
    total, kl1, kl2, j = tdm_loss(z1, q1, z2, q2, d1, d2)
    assert kl1.item() == pytest.approx(kl_diag_gaussians(*z1, *q1).mean().item())
    assert j.item() == pytest.approx(jsd_term(*d1, *d2).item())
    assert total.item() == pytest.approx((kl1 + kl2 + j).item())
    single, s1, s2, sj = tdm_loss(z1, q1, None, None, d1, None)
    assert single.item() == pytest.approx(kl1.item()) and s2.item() == 0 and sj.item() == 0


@pytest.mark.parametrize("dim", [90, 35])
def test_vae_analytic_gradient_matches_autograd(dim: int) -> None:
    torch.manual_seed(dim)
    vae = VAE(dim).double()
    with torch.no_grad():
        vae.std[0].bias[:2] += 30  # some units above Softplus's threshold of 20
    x, eps = torch.randn(23, dim, dtype=torch.float64), torch.randn(23, 5, dtype=torch.float64)
    mu, std = vae.posterior(x)
    total, recon, kl = vae_loss(x, vae.decode(mu + std * eps), mu, std, 5e-4)
    total.backward()
    got = vae_loss_grads([p.detach().numpy() for p in vae.parameters()], 2, x.numpy(),
                         eps.numpy(), 5e-4)
    assert got[0] == pytest.approx(total.item(), rel=1e-12)
    assert got[1] == pytest.approx(recon.item(), rel=1e-12)
    assert got[2] == pytest.approx(kl.item(), rel=1e-12)
    for g, p in zip(got[3], vae.parameters(), strict=True):
        np.testing.assert_allclose(g, p.grad.numpy(), rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_flat_adamw_matches_torch_adamw(dtype: torch.dtype) -> None:
    torch.manual_seed(0)
    ref = [torch.nn.Parameter(torch.randn(4, 3, dtype=dtype)),
           torch.nn.Parameter(torch.randn(5, dtype=dtype))]
    mine = [torch.nn.Parameter(p.detach().clone()) for p in ref]
    opt = torch.optim.AdamW(ref, lr=5e-3, weight_decay=0.01, foreach=False)
    flat = bm.FlatAdamW(mine, lr=5e-3, weight_decay=0.01)
    for step in range(40):
        grads = [torch.randn_like(p) * (step + 1) for p in ref]
        for p, g in zip(ref, grads, strict=True):
            p.grad = g
        opt.step()
        flat.step([g.numpy() for g in grads])
        if step == 20:  # a resumed optimizer continues identically
            state = flat.state_dict()
            flat2 = bm.FlatAdamW(mine, lr=5e-3, weight_decay=0.01)
            flat2.load_state_dict(state)
            flat = flat2
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    for p, q in zip(ref, mine, strict=True):
        torch.testing.assert_close(q.detach(), p.detach(), rtol=tol, atol=tol)


# ----------------------------------------------------------------------------------------------
# Model and test procedures
# ----------------------------------------------------------------------------------------------
def _cfg(name: str, **kw) -> BuetepageConfig:
    return BuetepageConfig.for_dataset(mds.info(name), **kw)


def test_module_shapes_and_presence() -> None:
    hhi = Buetepage(_cfg("nuisi-hhi"), seed=0)
    assert hhi.robot_vae is None and hhi.hri is None
    assert hhi.tdm_1.lstm.input_size == 22 and hhi.tdm_1.lstm.hidden_size == 42
    yumi = Buetepage(_cfg("buetepage-yumi", partner="robot"), seed=0)
    assert yumi.tdm_2.lstm.input_size == 7 + 4 and yumi.hri.lstm.input_size == 7 + 4 + 5
    assert yumi.robot_vae.decoder[-1].out_features == 35
    single = Buetepage(_cfg("buetepage-yumi", partner="none"), seed=0)
    assert single.tdm_2 is None
    pepper = Buetepage(_cfg("nuisi-pepper"), seed=0)
    assert pepper.hri.lstm.input_size == 4 + 4 + 5 and pepper.hri.body[0].out_features == 40
    u = torch.randn(12, 22)
    d_mu, d_std, (h, c) = pepper.tdm_1.encode(u)
    assert d_mu.shape == d_std.shape == (12, 5) and h.shape == c.shape == (42,)
    assert (d_std >= 1e-4).all()
    z_mu, z_std = pepper.tdm_1.decode(d_mu)
    assert z_mu.shape == (12, 5) and (z_std >= 1e-4).all()
    x_hat, mu, std = pepper.robot_vae(torch.randn(7, 20))
    assert x_hat.shape == (7, 20) and mu.shape == std.shape == (7, 5)
    # the same seed gives the same initial human side whichever scenario builds it
    assert torch.equal(hhi.tdm_1.lstm.weight_ih_l0, pepper.tdm_1.lstm.weight_ih_l0)
    assert not torch.equal(hhi.tdm_1.lstm.weight_ih_l0, hhi.tdm_2.lstm.weight_ih_l0)
    with pytest.raises(ValueError):
        _cfg("nuisi-hhi", partner="robot")


def test_predict_hhi_is_cross_agent() -> None:
    """test_tdm: tdm_1's encoder (zero state, d mean) -> tdm_2's decoder -> human VAE decoder."""
    model = Buetepage(_cfg("nuisi-hhi"), seed=1).eval()
    human = torch.randn(40, 18)
    pred = model.predict_hhi(human, 2, 31)
    with torch.no_grad():
        u = torch.cat([human[:31], torch.eye(4)[2].expand(31, 4)], dim=1)
        d_mu = model.tdm_1.encode(u)[0]
        want = model.human_vae.decode(model.tdm_2.decode(d_mu)[0])
        own = model.human_vae.decode(model.tdm_1.decode(d_mu)[0])
    assert pred.shape == (31, 90)
    torch.testing.assert_close(pred, want)
    assert not torch.allclose(pred, own)


class _Stub:
    """Records what the rollout feeds it. d_t = t, z_t = 100 + t (counted through the carried
    states), window t decodes to 1000 t + [0, 1, ...]."""

    def __init__(self, window: int, J: int) -> None:
        self.w, self.J = window, J
        self.tdm_in: list[torch.Tensor] = []
        self.hri_in: list[torch.Tensor] = []

    def tdm1_step(self, u: torch.Tensor, state: int | None) -> tuple[torch.Tensor, int]:
        self.tdm_in.append(u.clone())
        n = 0 if state is None else state + 1
        return torch.full((5,), float(n)), n

    def hri_step(self, u: torch.Tensor, state: int | None) -> tuple[torch.Tensor, int]:
        self.hri_in.append(u.clone())
        n = 0 if state is None else state + 1
        return torch.full((5,), 100.0 + n), n

    def decode_robot(self, z: torch.Tensor) -> torch.Tensor:
        t = z[0].item() - 100
        return 1000.0 * t + torch.arange(self.w * self.J, dtype=torch.float32)


def test_rollout_seeds_with_ground_truth_then_lags_one_frame() -> None:
    w, J, K, action = 5, 4, 6, 3
    human = torch.randn(K + 2 * w - 1, 18)
    robot = torch.randn(K + 2 * w - 1, J)
    stub = _Stub(w, J)
    out = rollout_hri(stub, human, robot, action, 4, K, w)
    assert out.shape == (K, w * J)
    onehot = torch.eye(4)[action]
    for t in range(K):
        torch.testing.assert_close(stub.tdm_in[t], torch.cat([human[t], onehot]))
        robot_in, label, d = stub.hri_in[t][:J], stub.hri_in[t][J : J + 4], stub.hri_in[t][J + 4 :]
        torch.testing.assert_close(label, onehot)
        torch.testing.assert_close(d, torch.full((5,), float(t)))  # both states carried along
        if t == 0:  # the ground-truth first frame of target window 0 (robot frame w)
            torch.testing.assert_close(robot_in, robot[w])
        else:  # the first frame of the PREVIOUS predicted window, not the teacher-forced frame
            torch.testing.assert_close(robot_in, out[t - 1, :J])
            torch.testing.assert_close(robot_in, 1000.0 * (t - 1) + torch.arange(J, dtype=torch.float32))
            assert not torch.allclose(robot_in, robot[t + w])
        torch.testing.assert_close(out[t], 1000.0 * t + torch.arange(w * J, dtype=torch.float32))


def test_rollout_of_real_model_equals_teacher_forcing_only_at_t0() -> None:
    model = Buetepage(_cfg("nuisi-pepper"), seed=0).eval()
    K, w = 20, 5
    human, robot = torch.randn(K + 9, 18), torch.randn(K + 9, 4)
    ro = rollout_hri(model, human, robot, 1, 4, K, w)
    with torch.no_grad():
        d_mu = model.tdm_1.encode(tdm_inputs(human, 1, 4, K))[0]
        u = torch.cat([robot[w : w + K], torch.eye(4)[1].expand(K, 4), d_mu], dim=1)
        tf = model.robot_vae.decode(model.hri(u)[0])
    torch.testing.assert_close(ro[0], tf[0], rtol=1e-5, atol=1e-6)
    assert not torch.allclose(ro[1:], tf[1:], atol=1e-4)


# ----------------------------------------------------------------------------------------------
# Training runs without the real data
# ----------------------------------------------------------------------------------------------
def _fake(name: str, per_action: int = 2, T: int = 24, seed: int = 0) -> InteractionDataset:
    """Smooth random trajectories in ``name``'s layout (train split)."""
    info = mds.info(name)
    rng = np.random.default_rng(seed)
    trajs = []
    time_ = np.linspace(0, 1, T)[:, None]
    for a in range(len(info.action_names)):
        for _ in range(per_action):
            fh, fr = len(info.human_layout), len(info.robot_layout)
            human = np.sin(2 * np.pi * (time_ * rng.uniform(0.5, 1.5, fh) + a / 4)) * 0.3
            robot = np.cos(2 * np.pi * (time_ * rng.uniform(0.5, 1.5, fr) + a / 4)) * 0.5
            trajs.append(Trajectory(human, robot, a, len(trajs)))
    return InteractionDataset(info, "train", trajs)


def _weights_equal(a: Path, b: Path) -> bool:
    wa, wb = ck.load_weights(a / ck.BEST), ck.load_weights(b / ck.BEST)
    return wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)


def test_scenarios_and_stage_order() -> None:
    assert bm.scenario_for(mds.info("nuisi-hhi")).stages == ("human_vae", "tdm")
    pepper = bm.scenario_for(mds.info("nuisi-pepper"))
    assert pepper.stages == ("import_hhi", "robot_vae", "hri") and pepper.source == "nuisi-hhi"
    yumi = bm.scenario_for(mds.info("buetepage-yumi"))
    assert yumi.stages == ("human_vae", "robot_vae", "tdm", "hri") and yumi.partner == "robot"
    single = bm.scenario_for(mds.info("buetepage-yumi"), "single")
    assert single.stages == ("human_vae", "tdm", "robot_vae", "hri") and single.partner == "none"
    assert bm.scenario_for(mds.info("buetepage-yumi"), "hhi").source == "buetepage-hhi"
    with pytest.raises(ValueError):
        bm.scenario_for(mds.info("nuisi-hhi"), "single")
    with pytest.raises(ValueError):
        bm.scenario_for(mds.info("nuisi-pepper"), "nonsense")
    assert bm.default_hhi_run(Path("r/nuisi-pepper/buetepage-seed3"), "nuisi-pepper",
                              "nuisi-hhi") == Path("r/nuisi-hhi/buetepage-seed3")
    assert bm.default_hhi_run(Path("elsewhere/run"), "nuisi-pepper", "nuisi-hhi") == \
        Path("elsewhere/run/hhi")


def test_training_inputs_teacher_forcing_and_pooling() -> None:
    ds = _fake("buetepage-yumi")
    data = bm.to_tensors(ds)
    model = Buetepage(_cfg("buetepage-yumi", partner="robot"), seed=0)
    sc = bm.scenario_for(ds.info)
    tc = bm.BuetepageTrainConfig()
    d = data[3]
    (hri_item,) = bm._hri_items(model, [d])
    assert torch.equal(hri_item["u"][:, :7], d.robot[5 : 5 + d.K])  # GT first frame of window k
    assert torch.equal(hri_item["u"][:, 7:11], torch.eye(4)[d.action].expand(d.K, 4))
    (tdm_item,) = bm._tdm_items(model, [d], "robot")
    assert torch.equal(tdm_item["u1"][:, :18], d.human[: d.K])  # first frame of human window k
    assert torch.equal(tdm_item["u2"][:, :7], d.robot[5 : 5 + d.K])
    torch.testing.assert_close(tdm_item["q2"][0], model.robot_vae.posterior(d.x_r)[0])
    _, _, windows = bm._stage_setup(model, "human_vae", sc, tc, data)
    assert len(windows) == sum(x.K for x in data)  # HRI: one human
    hhi = bm.to_tensors(_fake("nuisi-hhi"))
    hhi_model = Buetepage(_cfg("nuisi-hhi"), seed=0)
    _, _, pooled = bm._stage_setup(hhi_model, "human_vae", bm.scenario_for(mds.info("nuisi-hhi")),
                                   tc, hhi)
    assert len(pooled) == 2 * sum(x.K for x in hhi)  # HHI: both humans, 2N samples


def test_fit_is_deterministic_and_seed_dependent(tmp_path) -> None:
    ds = _fake("buetepage-yumi")
    a = bm.fit(ds, tmp_path / "a", seed=3, epochs=2, progress=False, checkpoint_every=1)
    b = bm.fit(ds, tmp_path / "b", seed=3, epochs=2, progress=False)
    c = bm.fit(ds, tmp_path / "c", seed=4, epochs=2, progress=False)
    assert _weights_equal(a, b)
    assert not _weights_equal(a, c)
    cfg = json.loads((a / ck.CONFIG).read_text())
    assert cfg["method"] == "buetepage" and cfg["dataset"] == "buetepage-yumi"
    assert cfg["dims"] == [90, 35] and cfg["train"]["seed"] == 3 and cfg["train"]["epochs"] == 2
    assert cfg["human_side"]["mode"] == "robot-partner" and "robot" in cfg["deviation"]
    rows = [json.loads(line) for line in (a / ck.HISTORY).read_text().splitlines()]
    assert [(r["stage"], r["epoch"]) for r in rows] == [
        (s, e) for s in ("human_vae", "robot_vae", "tdm", "hri") for e in range(2)]
    assert ck.load_state(a / ck.STATE)["finished"] is True


def test_fast_path_matches_reference_path(tmp_path) -> None:
    """Analytic VAE gradients + FlatAdamW train the same model as autograd + torch AdamW."""
    ds = _fake("buetepage-yumi", per_action=1)
    a = bm.fit(ds, tmp_path / "fast", seed=0, epochs=2, progress=False, human_side="single")
    b = bm.fit(ds, tmp_path / "ref", seed=0, epochs=2, progress=False, human_side="single",
               fast=False, lstm_backend="torch")
    wa, wb = ck.load_weights(a / ck.BEST), ck.load_weights(b / ck.BEST)
    assert wa.keys() == wb.keys()
    for k in wa:
        torch.testing.assert_close(wa[k], wb[k], rtol=1e-3, atol=1e-5)


def test_resume_after_kill_matches_uninterrupted(tmp_path, monkeypatch) -> None:
    ds = _fake("buetepage-yumi")
    kw = dict(seed=1, epochs=3, progress=False, checkpoint_every=2)
    full = bm.fit(ds, tmp_path / "full", **kw)
    real = bm._TorchStage.run
    calls = {"n": 0}

    def dies(self: bm._TorchStage, *a: object, **k: object) -> dict[str, float]:
        calls["n"] += 1
        if calls["n"] == 8 * 2 + 5:  # in the 3rd epoch of the tdm stage (8 trajectories)
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(bm._TorchStage, "run", dies)
    with pytest.raises(KeyboardInterrupt):
        bm.fit(ds, tmp_path / "cut", **kw)
    state = ck.load_state(tmp_path / "cut" / ck.STATE)
    assert (state["done"], state["epoch"]) == (2, 1)  # human_vae, robot_vae done; tdm epoch 1
    monkeypatch.setattr(bm._TorchStage, "run", real)
    with pytest.raises(CheckpointError):
        bm.fit(ds, tmp_path / "cut", resume=False, **kw)
    with pytest.raises(CheckpointError, match="other settings"):
        bm.fit(ds, tmp_path / "cut", **{**kw, "epochs": 4})
    with pytest.raises(CheckpointError, match="not finished"):
        bm.load_model(tmp_path / "cut")
    bm.fit(ds, tmp_path / "cut", **kw)
    assert _weights_equal(full, tmp_path / "cut")
    rows = [json.loads(line) for line in (tmp_path / "cut" / ck.HISTORY).read_text().splitlines()]
    assert [(r["stage"], r["epoch"]) for r in rows] == [
        (s, e) for s in ("human_vae", "robot_vae", "tdm", "hri") for e in range(3)]


def test_a_kill_between_the_weights_and_the_resume_state_resumes_to_the_same_weights(
        tmp_path, monkeypatch) -> None:
    ds = _fake("buetepage-yumi", per_action=1)
    kw = dict(seed=1, epochs=3, progress=False, checkpoint_every=2)
    full = bm.fit(ds, tmp_path / "full", **kw)
    real, calls = ck.save_state, {"n": 0}

    def dies(*a: object, **k: object) -> None:
        calls["n"] += 1
        if calls["n"] == 6:  # 2 per stage; the 6th: tdm's end, after its weights were saved
            raise KeyboardInterrupt
        real(*a, **k)

    monkeypatch.setattr(ck, "save_state", dies)
    with pytest.raises(KeyboardInterrupt):
        bm.fit(ds, tmp_path / "cut", **kw)
    monkeypatch.setattr(ck, "save_state", real)
    bm.fit(ds, tmp_path / "cut", **kw)
    assert _weights_equal(full, tmp_path / "cut")
    rows = [json.loads(line) for line in (tmp_path / "cut" / ck.HISTORY).read_text().splitlines()]
    assert [(r["stage"], r["epoch"]) for r in rows] == [
        (s, e) for s in ("human_vae", "robot_vae", "tdm", "hri") for e in range(3)]


def test_a_run_being_trained_is_locked(tmp_path) -> None:
    ds = _fake("buetepage-yumi", per_action=1)
    with bm._locked(tmp_path / "r"), pytest.raises(CheckpointError, match="another process"):
        bm.fit(ds, tmp_path / "r", epochs=1, progress=False)


def test_save_load_round_trip_and_common_interface(tmp_path) -> None:
    """Synthetic (HHI scenario, embedded data): fit via the registry, load, predict, evaluate."""
    run = get_method("buetepage").fit("synthetic", tmp_path / "syn", seed=0, epochs=1,
                                      progress=False)
    model, cfg = bm.load_model(run)
    saved = ck.load_weights(run / ck.BEST)
    assert all(torch.equal(model.state_dict()[k], v) for k, v in saved.items())
    assert model.robot_vae is None and cfg["model"]["kind"] == "hhi"
    pred = load_predictor(run)
    test = mds.load("synthetic", "test")
    out = pred.predict_trajectory(test[0], test.info)["robot"]
    assert out.shape == (test.samples(0)[1].shape[0], 90) and np.isfinite(out).all()
    np.testing.assert_array_equal(out, load_predictor(run).predict_trajectory(test[0], test.info)["robot"])
    result = evaluate(run, "test")
    assert result.method == "buetepage" and len(result.scores) == len(test.info.action_names)
    assert (run / "eval_test.json").exists()
    assert bm.fit("synthetic", run, seed=0, epochs=1, progress=False) == run  # finished: as is


# ----------------------------------------------------------------------------------------------
# Short real-data runs
# ----------------------------------------------------------------------------------------------
def _constant_baseline(name: str, data_dir: Path) -> list[float]:
    train, test = mds.load(name, "train", data_dir), mds.load(name, "test", data_dir)
    mean = train.all_samples()[1].mean(0)
    preds = [np.tile(mean, (len(test.samples(i)[1]), 1)) for i in range(len(test))]
    return [s.mean for s in score(test, preds)]


def _beats_constant(run: Path, name: str, data_dir: Path) -> list[float]:
    ours = [s.mean for s in evaluate(run, "test", data_dir, save=False).scores]
    const = _constant_baseline(name, data_dir)
    assert all(o < c for o, c in zip(ours, const, strict=True)), (ours, const)
    assert np.mean(ours) < 0.7 * np.mean(const), (ours, const)
    return ours


@pytest.mark.realdata
def test_short_real_runs_beat_a_constant_prediction(tmp_path, data_dir) -> None:
    short = dict(seed=0, epochs=6, data_dir=data_dir, progress=False, lr=2e-3)
    # NuiSI-Pepper: the sibling NuiSI-HHI run is trained first (reproduce layout)
    pepper = bm.fit("nuisi-pepper", tmp_path / "nuisi-pepper" / "bp", **short)
    hhi = tmp_path / "nuisi-hhi" / "bp"
    cfg = json.loads((pepper / ck.CONFIG).read_text())
    assert cfg["human_side"]["run"] == str(hhi) and cfg["human_side"]["dataset"] == "nuisi-hhi"
    assert cfg["human_side"]["weights_sha256"] == sha256_of(hhi / ck.BEST)
    hw, pw = ck.load_weights(hhi / ck.BEST), ck.load_weights(pepper / ck.BEST)
    assert all(torch.equal(pw[k], v) for k, v in hw.items())  # human VAE, tdm_1, tdm_2
    assert json.loads((hhi / ck.CONFIG).read_text())["train"]["seed"] == 0
    _beats_constant(pepper, "nuisi-pepper", data_dir)
    # a 2nd Pepper run re-uses the finished HHI run (not retrained) and is identical
    stamp = (hhi / ck.BEST).stat().st_mtime_ns
    again = bm.fit("nuisi-pepper", tmp_path / "other", hhi_run=hhi, **short)
    assert (hhi / ck.BEST).stat().st_mtime_ns == stamp and _weights_equal(pepper, again)
    with pytest.raises(CheckpointError, match="other settings"):
        bm.fit("nuisi-pepper", tmp_path / "third", hhi_run=hhi, **{**short, "seed": 1})
    # HRI-Yumi: human side from its own human windows, the robot as tdm_2's partner
    yumi = bm.fit("buetepage-yumi", tmp_path / "yumi", **short)
    _beats_constant(yumi, "buetepage-yumi", data_dir)
