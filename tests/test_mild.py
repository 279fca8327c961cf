"""MILD (BASELINES.md §A): loss reductions, the transition-only prior, the pbdlib-semantics EM,
the stage wiring on real data, save/load, determinism and resume."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
import torch

import moveint.training.mild_method as mm
from moveint.datasets import load
from moveint.datasets.download import sha256_of
from moveint.errors import CheckpointError
from moveint.evaluation.evaluate import evaluate, score
from moveint.models import gmr
from moveint.models import mild as M
from moveint.training import checkpoint as ck
from moveint.training.methods import get_method, load_predictor

# ---- losses ----------------------------------------------------------------------------------


def test_reconstruction_is_a_plain_sum_over_decodes_windows_and_dims():
    x = torch.tensor([[1.0, 2.0], [0.0, -1.0]])  # (T=2, D=2)
    x_hat = torch.stack([x + 1.0, x - 2.0, x])  # (S=3, T, D): errors 1, 2, 0 per element
    assert M.reconstruction_sum(x_hat, x).item() == pytest.approx(4 * 1 + 4 * 4 + 0)


def test_mc_latents_are_draws_then_the_posterior_mean():
    mu, std = torch.zeros(4, 5), torch.ones(4, 5)
    z = M.mc_latents(mu, std, 10, torch.Generator().manual_seed(0))
    assert z.shape == (11, 4, 5)
    assert torch.equal(z[10], mu) and z[:10].abs().sum() > 0


def test_hhi_kl_is_meaned_and_hri_kl_summed_over_windows_and_absent_in_epoch_0():
    recon, kl1, kl2 = torch.tensor(10.0), torch.tensor([1.0, 3.0]), torch.tensor([2.0, 2.0, 5.0])
    assert M.hhi_loss(recon, kl1, kl2, 0.5).item() == pytest.approx(10 + 0.5 * (2.0 + 3.0))
    assert M.hhi_loss(recon, None, None, 0.5).item() == 10.0
    cond = torch.tensor(4.0)
    assert M.hri_loss(recon, cond, kl2, 0.5).item() == pytest.approx(14 + 0.5 * 9.0)
    assert M.hri_loss(recon, cond, None, 0.5).item() == 14.0


def test_kl_of_diagonal_posterior_to_full_state_block_matches_torch_distributions():
    g = torch.Generator().manual_seed(0)
    mu_q, std_q = torch.randn(3, 5, generator=g), torch.rand(3, 5, generator=g) + 0.1
    a = torch.randn(3, 5, 5, generator=g)
    sigma = a @ a.transpose(-1, -2) + 0.2 * torch.eye(5)
    mu_p, chol = torch.randn(3, 5, generator=g), torch.linalg.cholesky(sigma)
    ref = torch.distributions.kl_divergence(
        torch.distributions.MultivariateNormal(mu_q, scale_tril=torch.diag_embed(std_q)),
        torch.distributions.MultivariateNormal(mu_p, scale_tril=chol))
    torch.testing.assert_close(M.kl_diag_full(mu_q, std_q, mu_p, chol), ref)


# ---- transition-only prior state (§A2) -------------------------------------------------------


def test_transition_only_forward_is_the_state_marginal_by_path_enumeration():
    rng = np.random.default_rng(0)
    pi, A = rng.dirichlet(np.ones(3)), rng.dirichlet(np.ones(3), size=3)
    alpha = gmr.transition_only_forward(pi, A, 5)
    for t in range(5):
        ref = np.zeros(3)
        for path in itertools.product(range(3), repeat=t + 1):
            w = pi[path[0]] * np.prod([A[path[i], path[i + 1]] for i in range(t)])
            ref[path[-1]] += w
        np.testing.assert_allclose(alpha[t], ref, rtol=1e-12)


def test_prior_state_is_argmax_of_propagated_left_right_kbins_transitions():
    seqs = [np.random.default_rng(i).normal(size=(60, 2)) for i in range(2)]
    hmm = M.kbins_init(seqs, 6)
    k_t = gmr.prior_states(hmm.pi, hmm.A, 60)
    assert k_t[0] == 0  # uniform pi: ties go to the first state
    assert (np.diff(k_t) >= 0).all() and k_t[-1] > 0  # a left-right chain only moves forward
    # depends on the time index only: a shorter sequence gets the prefix
    np.testing.assert_array_equal(gmr.prior_states(hmm.pi, hmm.A, 20), k_t[:20])
    ref = (hmm.pi @ np.linalg.matrix_power(hmm.A, 30))
    assert k_t[30] == np.argmax(ref)


# ---- the HMM with pbdlib semantics (§A2 "HMM refit") -----------------------------------------


def test_cholesky_jitter_is_per_matrix_as_in_baselines():
    """Only a failing block is jittered, by its own |lambda_min| m^2 + eps (BASELINES §A2)."""
    good = np.array([[2.0, 0.3], [0.3, 1.0]])
    bad = np.array([[1.0, 0.0], [0.0, -0.5]])  # lambda_min = -0.5
    got = gmr.cholesky_jitter(np.stack([good, bad, good]))
    np.testing.assert_array_equal(got[0], np.linalg.cholesky(good))  # untouched
    np.testing.assert_array_equal(got[2], np.linalg.cholesky(good))
    eps = float(np.finfo(np.float32).eps)
    # m = 1 gives -0.5 + 0.5 + eps > 0: the first jitter that factorises
    np.testing.assert_allclose(got[1], np.linalg.cholesky(bad + (0.5 + eps) * np.eye(2)))
    # the same result for any batch shape
    batch = np.stack([good, bad, good]).reshape(3, 1, 2, 2)
    np.testing.assert_array_equal(gmr.cholesky_jitter(batch)[:, 0], got)


def test_kbins_init_by_hand():
    s1 = np.arange(6.0)[:, None]  # bins round(linspace(0, 6, 4)) = 0, 2, 4, 6
    s2 = 10 + np.arange(7.0)[:, None]  # round(linspace(0, 7, 4)) = 0, 2, 5, 7
    hmm = M.kbins_init([s1, s2], 3, reg=1e-8)
    bins = [[0, 1, 10, 11], [2, 3, 12, 13, 14], [4, 5, 15, 16]]
    np.testing.assert_allclose(hmm.mu[:, 0], [np.mean(b) for b in bins])
    np.testing.assert_allclose(hmm.sigma[:, 0, 0], [np.var(b, ddof=1) + 1e-8 for b in bins])
    t_mean = 6.5
    ref = np.full((3, 3), 0.01)
    ref[0, 0] = ref[1, 1] = 1 - 3 / t_mean
    ref[0, 1] = ref[1, 2] = 3 / t_mean
    ref[2, 2] = 1.0
    np.testing.assert_allclose(hmm.A, ref)  # rows deliberately not renormalised
    np.testing.assert_allclose(hmm.pi, np.full(3, 1 / 3))


def _toy_seqs() -> list[np.ndarray]:
    rng = np.random.default_rng(1)
    return [np.cumsum(rng.normal(size=(40, 3)), 0) * 0.1 for _ in range(3)]


def test_em_adds_reg_squared_identity_in_the_m_step():
    seqs = _toy_seqs()
    init = M.kbins_init(seqs, 4)
    a, _ = M.em(seqs, init, 0.05, max_iter=1)
    b, _ = M.em(seqs, init, 0.0, max_iter=1)
    np.testing.assert_allclose(a.sigma - b.sigma, np.broadcast_to(0.05 ** 2 * np.eye(3), a.sigma.shape),
                               atol=1e-12)
    # the M-step itself: gamma-weighted mean and covariance from one E-step with the init
    x = np.concatenate(seqs)
    gam = np.concatenate([gmr.forward_backward(gmr.gaussian_logpdf(s, init.mu, init.sigma),
                                               init.pi, init.A)[0] for s in seqs])
    w = gam / gam.sum(0)
    mu = w.T @ x
    np.testing.assert_allclose(b.mu, mu)
    d = x - mu[1]
    np.testing.assert_allclose(b.sigma[1], (d * w[:, 1:2]).T @ d, atol=1e-12)
    np.testing.assert_allclose(b.pi, np.mean([g for g in gam[[0, 40, 80]]], axis=0))
    np.testing.assert_allclose(b.A.sum(1), 1.0)


def test_em_convergence_rule_and_reg_finish_quirk():
    seqs = _toy_seqs()
    init = M.kbins_init(seqs, 4)
    hmm, info = M.em(seqs, init, 0.05, tol=1e9)  # any gain is "small": stop as early as allowed
    assert info.converged and info.iterations == 4  # checked from 0-based iteration 3 on
    plain, _ = M.em(seqs, init, 0.05, tol=1e9, reg_finish=False)
    r = 0.05 ** 2 * np.eye(3)
    for i in range(4):  # state i (0-based) ends with (K - i) R instead of R
        np.testing.assert_allclose(hmm.sigma[i] - plain.sigma[i], (4 - i - 1) * r, atol=1e-12)
    _, info = M.em(seqs, init, 0.05, max_iter=5, tol=-np.inf)
    assert not info.converged and info.iterations == 5


def test_v2_and_v3_conditional_latents():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(6, 10, 10))
    hmm = gmr.HMM(np.full(6, 1 / 6), np.full((6, 6), 1 / 6), rng.normal(size=(6, 10)),
                  a @ np.swapaxes(a, -1, -2) + np.eye(10))
    h = rng.dirichlet(np.ones(6), size=7)  # (T, K)
    z = rng.normal(size=(3, 7, 5))
    out = M.cond_latents_v2(z, h, hmm, None)
    np.testing.assert_allclose(out[1], gmr.gmr(z[1], h, hmm.mu, hmm.sigma, with_cov=False)[0])
    v3 = M.cond_latents_v3(z[0], h, hmm, None, np.zeros((10, 7, 5)))
    assert v3.shape == (11, 7, 5)
    np.testing.assert_allclose(v3, np.broadcast_to(v3[-1], v3.shape))  # eps = 0: all the mean


# ---- run directories on synthetic data: determinism, resume, refusal --------------------------


def _flat(run):  # noqa: ANN001, ANN202
    w = ck.load_weights(run / ck.BEST)
    return w, np.load(run / mm.HMM_FILE, allow_pickle=False)


def test_resumed_run_reproduces_an_uninterrupted_one_with_the_same_seed(tmp_path, monkeypatch):
    kw = dict(seed=1, epochs=3, progress=False, num_states=3)  # fewer states: cheaper EM
    a = mm.fit_mild("synthetic", tmp_path / "a", **kw)
    wa, ha = _flat(a)
    cfg = json.loads((a / ck.CONFIG).read_text())
    assert cfg["method"] == "mild" and cfg["stage"] == "hhi" and cfg["dims"] == [90, 90]
    assert cfg["train"]["seed"] == 1 and cfg["train"]["epochs"] == 3
    assert ck.load_state(a / ck.STATE)["finished"] is True
    rows = [json.loads(line) for line in (a / ck.HISTORY).read_text().splitlines()]
    assert rows[0]["kl"] == 0.0 and rows[1]["kl"] > 0  # no KL term in epoch 0

    real, calls = M.fit_hmm, {"n": 0}

    def dies_in_epoch_two(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        calls["n"] += 1
        if calls["n"] == 4 * 2 + 1:  # 4 actions per epoch: the first refit of epoch 2
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(M, "fit_hmm", dies_in_epoch_two)
    with pytest.raises(KeyboardInterrupt):
        mm.fit_mild("synthetic", tmp_path / "cut", **kw)
    monkeypatch.setattr(M, "fit_hmm", real)
    assert ck.load_state(tmp_path / "cut" / ck.STATE)["epoch"] == 1
    note = ck.unfinished_note(tmp_path / "cut")  # evaluate says the run is not the configured one
    assert note and "stopped before its last epoch" in note and "`moveint compare`" in note
    with pytest.raises(Exception, match="resume"):
        mm.fit_mild("synthetic", tmp_path / "cut", **kw, resume=False)
    mm.fit_mild("synthetic", tmp_path / "cut", **kw)  # resumed in a fresh model: same result
    wc, hc = _flat(tmp_path / "cut")
    assert all(torch.equal(wa[k], wc[k]) for k in wa)
    assert all(np.array_equal(ha[k], hc[k]) for k in ha.files)
    rows = [json.loads(line) for line in (tmp_path / "cut" / ck.HISTORY).read_text().splitlines()]
    assert [r["epoch"] for r in rows] == [0, 1, 2]
    with pytest.raises(ValueError, match="HRI stage"):
        mm.fit_mild("synthetic", tmp_path / "v", variant=3, **kw)
    assert json.loads((a / ck.CONFIG).read_text())["model"]["num_states"] == 3


# ---- real data: stage wiring, beats the mean, round trip --------------------------------------


def _constant_error(name: str, data_dir) -> float:  # noqa: ANN001
    train, test = load(name, "train", data_dir), load(name, "test", data_dir)
    mean = train.all_samples()[1].mean(0)
    preds = [np.broadcast_to(mean, test.samples(i)[1].shape) for i in range(len(test))]
    return float(np.mean([s.mean for s in score(test, preds)]))


def _test_error(run, data_dir) -> float:  # noqa: ANN001
    return float(np.mean([s.mean for s in evaluate(run, "test", data_dir=data_dir,
                                                    save=False).scores]))


EPOCHS, LR = 6, 4e-3  # a short run: a higher learning rate than the published 5e-4


def test_nuisi_hhi_stage_then_pepper_hri_stage(tmp_path, data_dir):
    hhi = mm.fit_mild("nuisi-hhi", tmp_path / "nuisi-hhi" / "mild-seed0", epochs=EPOCHS,
                      lr=LR, data_dir=data_dir, progress=False)
    assert _test_error(hhi, data_dir) < 0.5 * _constant_error("nuisi-hhi", data_dir)
    run = tmp_path / "nuisi-pepper" / "mild-seed0"
    mm.fit_mild("nuisi-pepper", run, epochs=EPOCHS, lr=LR, data_dir=data_dir, progress=False,
                hhi_run=hhi, variant=2)
    cfg = json.loads((run / ck.CONFIG).read_text())
    assert cfg["stage"] == "hri" and cfg["dims"] == [90, 20]
    assert cfg["human_model"]["run"] == str(hhi.resolve())
    assert cfg["human_model"]["model_sha256"] == sha256_of(hhi / ck.BEST)
    assert "from scratch" in cfg["deviation"]
    assert _test_error(run, data_dir) < 0.7 * _constant_error("nuisi-pepper", data_dir)
    # the human VAE and HMMs are frozen copies of the HHI stage
    hw, rw = ck.load_weights(hhi / ck.BEST), ck.load_weights(run / ck.BEST)
    assert all(torch.equal(hw[k], rw[k]) for k in hw if k.startswith("human."))
    hh, rh = (np.load(r / mm.HMM_FILE, allow_pickle=False) for r in (hhi, run))
    assert np.array_equal(hh["sigma"], rh["sigma"])
    # round trip through the common interface
    test = load("nuisi-pepper", "test", data_dir)
    assert get_method("mild").load is mm.load_mild
    p = load_predictor(run).predict_trajectory(test[0], test.info)
    assert p["robot"].shape == (len(test.samples(0)[0]), 20)
    np.testing.assert_allclose(p["alpha"].sum(-1), 1.0)
    np.testing.assert_array_equal(p["robot"], mm.load_mild(run).predict_trajectory(
        test[0], test.info)["robot"])
    # an HHI stage is re-used only with the HRI stage's own settings (epochs, and also lr)
    with pytest.raises(CheckpointError, match=rf"epochs {EPOCHS} \(run\) vs {EPOCHS + 1}"):
        mm.fit_mild("nuisi-pepper", tmp_path / "other", epochs=EPOCHS + 1, lr=LR,
                    data_dir=data_dir, progress=False, hhi_run=hhi)
    with pytest.raises(CheckpointError, match=rf"lr {LR} \(run\) vs 0.0005"):
        mm.fit_mild("nuisi-pepper", tmp_path / "other", epochs=EPOCHS, data_dir=data_dir,
                    progress=False, hhi_run=hhi)
    # and a finished run is not re-used for another variant
    with pytest.raises(CheckpointError, match="variant 2 \\(run\\) vs 3"):
        mm.fit_mild("nuisi-pepper", run, epochs=EPOCHS, lr=LR, data_dir=data_dir,
                    progress=False, hhi_run=hhi, variant=3)


def test_yumi_trains_its_first_stage_on_its_own_demonstrations(tmp_path, data_dir):
    run = tmp_path / "buetepage-yumi" / "mild-seed0"
    mm.fit_mild("buetepage-yumi", run, epochs=EPOCHS, lr=LR, data_dir=data_dir, progress=False)
    first = tmp_path / "buetepage-yumi" / "mild-hhi-seed0"  # the default sibling
    fcfg = json.loads((first / ck.CONFIG).read_text())
    assert fcfg["dataset"] == "buetepage-yumi" and fcfg["model"]["shared"] is False
    cfg = json.loads((run / ck.CONFIG).read_text())
    assert cfg["human_model"]["dataset"] == "buetepage-yumi"
    assert "buetepage-hhi" in cfg["deviation"]
    assert _test_error(run, data_dir) < 0.5 * _constant_error("buetepage-yumi", data_dir)
