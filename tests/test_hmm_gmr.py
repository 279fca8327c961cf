"""The shared HMM / GMR functions (moveint.models.gmr) against brute-force references, and the
observation-space HMM-GMR baseline (fit, selection on validation, save/load, determinism)."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import moveint.training.hmm_gmr_method as hgm
from moveint.datasets import load
from moveint.errors import CheckpointError
from moveint.evaluation.evaluate import evaluate, score
from moveint.models import gmr
from moveint.models import hmm_gmr as H
from moveint.training import checkpoint as ck
from moveint.training.methods import get_method, load_predictor


def _spd(rng: np.random.Generator, k: int, d: int) -> np.ndarray:
    a = rng.normal(size=(k, d, d))
    return a @ np.swapaxes(a, -1, -2) + 0.5 * np.eye(d)


def _tiny_hmm(rng: np.random.Generator, k: int = 3) -> tuple[np.ndarray, np.ndarray]:
    pi = rng.dirichlet(np.ones(k))
    A = rng.dirichlet(np.ones(k), size=k)
    return pi, A


# ---- forward variable / forward-backward vs enumerating every state path ---------------------

def _path_weights(pi, A, b):  # noqa: ANN001, ANN202 - test helper
    """Joint weight of every state path s_1..s_T: pi_s1 b_1(s1) prod_t A b_t."""
    t_len, k = b.shape
    out = {}
    for path in itertools.product(range(k), repeat=t_len):
        w = pi[path[0]] * b[0, path[0]]
        for t in range(1, t_len):
            w *= A[path[t - 1], path[t]] * b[t, path[t]]
        out[path] = w
    return out


def test_forward_variable_equals_filtering_by_path_enumeration():
    rng = np.random.default_rng(0)
    pi, A = _tiny_hmm(rng)
    b = rng.uniform(0.05, 1.0, size=(4, 3))
    alpha = gmr.forward_variable(np.log(b), pi, A)
    for t in range(4):  # p(s_t = k | x_1..t): enumerate paths of length t + 1
        w = _path_weights(pi, A, b[:t + 1])
        ref = np.zeros(3)
        for path, v in w.items():
            ref[path[-1]] += v
        np.testing.assert_allclose(alpha[t], ref / ref.sum(), rtol=1e-12)


def test_forward_variable_is_causal_and_survives_underflow():
    rng = np.random.default_rng(1)
    pi, A = _tiny_hmm(rng)
    log_b = rng.normal(size=(6, 3)) * 1000.0  # exp() underflows: must work in the log domain
    full = gmr.forward_variable(log_b, pi, A)
    assert np.isfinite(full).all()
    np.testing.assert_allclose(full.sum(-1), 1.0)
    np.testing.assert_allclose(gmr.forward_variable(log_b[:3], pi, A), full[:3])


def test_forward_backward_posteriors_and_likelihood_by_enumeration():
    rng = np.random.default_rng(2)
    pi, A = _tiny_hmm(rng)
    A = A * np.array([[1.04], [1.04], [1.05]])  # MILD's k-bins A is not row-stochastic
    b = rng.uniform(0.05, 1.0, size=(5, 3))
    gamma, xi, ll = gmr.forward_backward(np.log(b), pi, A)
    w = _path_weights(pi, A, b)
    total = sum(w.values())
    g_ref = np.zeros((5, 3))
    xi_ref = np.zeros((3, 3))
    for path, v in w.items():
        for t in range(5):
            g_ref[t, path[t]] += v / total
        for t in range(4):
            xi_ref[path[t], path[t + 1]] += v / total
    np.testing.assert_allclose(gamma, g_ref, rtol=1e-10)
    np.testing.assert_allclose(xi, xi_ref, rtol=1e-10)
    assert ll == pytest.approx(np.log(total), rel=1e-12)
    # several sequences at once = one at a time
    b2 = rng.uniform(0.05, 1.0, size=(3, 3))
    g2, xi2, ll2 = gmr.forward_backward(np.log(b2), pi, A)
    gm, xim, den, llm = gmr.forward_backward_many(np.log(np.vstack([b, b2])), [5, 3], pi, A)
    np.testing.assert_allclose(gm, np.vstack([gamma, g2]))
    np.testing.assert_allclose(xim, xi + xi2)
    np.testing.assert_allclose(den, gamma[:-1].sum(0) + g2[:-1].sum(0))
    np.testing.assert_allclose(llm, [ll, ll2])


def test_gaussian_logpdf_matches_scipy_in_both_code_paths():
    from scipy.stats import multivariate_normal

    rng = np.random.default_rng(3)
    for d in (3, 40):  # compiled small-D kernel and the BLAS path
        mu = rng.normal(size=(2, d))
        sigma = _spd(rng, 2, d)
        x = rng.normal(size=(7, d))
        ref = np.stack([multivariate_normal(mu[k], sigma[k]).logpdf(x) for k in range(2)], -1)
        np.testing.assert_allclose(gmr.gaussian_logpdf(x, mu, sigma), ref, rtol=1e-10)


# ---- GMR vs conditioning the joint Gaussian directly -----------------------------------------

def test_single_state_gmr_is_the_gaussian_conditional_via_the_precision_matrix():
    rng = np.random.default_rng(4)
    dh, dr = 3, 2
    mu = rng.normal(size=(1, dh + dr))
    sigma = _spd(rng, 1, dh + dr)
    z = rng.normal(size=(4, dh))
    mean, cov = gmr.gmr(z, np.ones((4, 1)), mu, sigma)
    lam = np.linalg.inv(sigma[0])  # Λ_rr^-1 is the conditional covariance
    cov_ref = np.linalg.inv(lam[dh:, dh:])
    mean_ref = mu[0, dh:] - (cov_ref @ lam[dh:, :dh] @ (z - mu[0, :dh]).T).T
    np.testing.assert_allclose(mean, mean_ref, rtol=1e-10)
    np.testing.assert_allclose(cov, np.broadcast_to(cov_ref, (4, dr, dr)), rtol=1e-10)


def test_gmr_with_responsibilities_is_the_exact_gmm_conditional_on_a_grid():
    """p(z_r | z_h) of a GMM, integrated numerically, has GMR's mean and covariance when h are
    the marginal responsibilities."""
    rng = np.random.default_rng(5)
    k, dh = 3, 2
    w = rng.dirichlet(np.ones(k))
    mu = rng.normal(size=(k, dh + 1)) * 2
    sigma = _spd(rng, k, dh + 1) * 0.3
    z_h = np.array([0.3, -0.2])
    grid = np.linspace(-25, 25, 200001)
    joint = np.column_stack([np.broadcast_to(z_h, (len(grid), dh)), grid])
    dens = (np.exp(gmr.gaussian_logpdf(joint, mu, sigma)) * w).sum(-1)
    dens /= np.trapezoid(dens, grid)
    m_ref = np.trapezoid(grid * dens, grid)
    v_ref = np.trapezoid((grid - m_ref) ** 2 * dens, grid)
    resp = w * np.exp(gmr.gaussian_logpdf(z_h[None], mu[:, :dh], sigma[:, :dh, :dh]))[0]
    mean, cov = gmr.gmr(z_h, resp / resp.sum(), mu, sigma)
    assert mean[0] == pytest.approx(m_ref, rel=1e-7, abs=1e-9)
    assert cov[0, 0] == pytest.approx(v_ref, rel=1e-6)


def test_mixture_covariance_appendix_form_equals_the_centered_form():
    rng = np.random.default_rng(6)
    h = rng.dirichlet(np.ones(4), size=(5,))
    means = rng.normal(size=(5, 4, 3))
    covs = np.broadcast_to(_spd(rng, 4, 3), (5, 4, 3, 3))
    np.testing.assert_allclose(gmr.mixture_covariance(h, means, covs),
                               gmr.mixture_covariance_centered(h, means, covs), atol=1e-12)
    # and in observation-space size (Dr = 90), where cancellation is larger
    h = rng.dirichlet(np.ones(6), size=(2,))
    means = rng.normal(size=(2, 6, 90)) * 10
    covs = np.broadcast_to(_spd(rng, 6, 90), (2, 6, 90, 90))
    a = gmr.mixture_covariance(h, means, covs)
    b = gmr.mixture_covariance_centered(h, means, covs)
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * np.abs(b).max())


def test_cov_cond_gain_uses_the_inflated_human_block():
    rng = np.random.default_rng(7)
    mu = rng.normal(size=(2, 4))
    sigma = _spd(rng, 2, 4)
    q = np.array([[0.1, 0.3]])
    gain, cov = gmr.condition(mu, sigma, 2, q)
    s_hh = sigma[1, :2, :2] + np.diag(q[0])
    ref = sigma[1, 2:, :2] @ np.linalg.inv(s_hh)
    np.testing.assert_allclose(gain[0, 1], ref, rtol=1e-10)
    np.testing.assert_allclose(cov[0, 1], sigma[1, 2:, 2:] - ref @ sigma[1, :2, 2:], rtol=1e-10)


# ---- the observation-space model -------------------------------------------------------------

def test_shrunk_covariance_is_the_map_formula():
    s = np.array([[[2.0, 0.5], [0.5, 1.0]]])
    out = H.shrunk_covariances(s, np.array([30.0]), 10.0)
    np.testing.assert_allclose(out[0], (10 * np.eye(2) + 30 * s[0]) / 40)


def test_em_increases_likelihood_and_recovers_two_regimes():
    rng = np.random.default_rng(8)
    seqs = []
    for _ in range(4):  # two successive regimes with different linear human -> robot maps
        first = np.arange(60)[:, None] < 30
        h = rng.normal(size=(60, 2)) + np.where(first, 3.0, -3.0)
        r = np.where(first, h @ [[1.0], [2.0]] + 5, -h[:, :1] - 5)
        seqs.append(np.hstack([h, r + 0.01 * rng.normal(size=r.shape)]))
    model = H.fit(seqs, H.HMMGMRConfig(2, 1, num_states=2, shrinkage=0.1, tol=1e-6), seed=0)
    ll = np.array(model.log_likelihood)
    assert (np.diff(ll) > -1e-6).all()
    pred = model.predict(seqs[0][:, :2])["robot"]
    assert np.mean((pred - seqs[0][:, 2:]) ** 2) < 0.05 * seqs[0][:, 2:].var()


def test_real_data_fit_beats_the_mean_and_round_trips(tmp_path, data_dir):
    # A small grid keeps the test short; selection still runs on the validation split only.
    run = hgm.fit_hmm_gmr("nuisi-pepper", tmp_path / "r", seed=0, data_dir=data_dir,
                          progress=False, states=(1, 2), shrinkage=(10.0,))
    cfg = json.loads((run / ck.CONFIG).read_text())
    assert cfg["method"] == "hmm-gmr" and cfg["dims"] == [90, 20]
    assert cfg["model"]["num_states"] in (1, 2)
    rows = [json.loads(line) for line in (run / hgm.SELECTION).read_text().splitlines()]
    assert {r["num_states"] for r in rows} == {1, 2}
    best = min(rows, key=lambda r: r["val_error"])
    assert cfg["model"]["num_states"] == best["num_states"]
    assert ck.load_state(run / ck.STATE)["finished"] is True
    assert get_method("hmm-gmr").fit is hgm.fit_hmm_gmr
    result = evaluate(run, "test", data_dir=data_dir, save=False)
    train, test = load("nuisi-pepper", "train", data_dir), load("nuisi-pepper", "test", data_dir)
    mean = train.all_samples()[1].mean(0)
    const = score(test, [np.broadcast_to(mean, test.samples(i)[1].shape) for i in range(len(test))])
    ours, base = np.mean([s.mean for s in result.scores]), np.mean([s.mean for s in const])
    assert ours < 0.5 * base
    # save/load round trip: predictions of the saved model equal a fresh load's
    p1 = load_predictor(run).predict_trajectory(test[0], test.info)
    p2 = hgm.load_hmm_gmr(run).predict_trajectory(test[0], test.info)
    np.testing.assert_array_equal(p1["robot"], p2["robot"])
    assert p1["robot"].shape == (len(test.samples(0)[0]), 20)
    np.testing.assert_allclose(p1["alpha"].sum(-1), 1.0)
    # deterministic: the same seed gives identical parameters (on a few trajectories)
    seqs = hgm._joint(train.subset(range(0, len(train), 6)))
    cfg3 = H.HMMGMRConfig(90, 20, num_states=3)
    a, b = (H.fit(seqs, cfg3, seed=0).to_arrays() for _ in range(2))
    assert all(np.array_equal(a[k], b[k]) for k in a)
    # a finished run is returned as is, for its own settings only
    assert hgm.fit_hmm_gmr("nuisi-pepper", run, data_dir=data_dir, progress=False,
                           states=(1, 2), shrinkage=(10.0,)) == run
    with pytest.raises(CheckpointError, match=r"states \[1, 2\] \(run\) vs \[1, 2, 4, 8, 16\]"):
        hgm.fit_hmm_gmr("nuisi-pepper", run, data_dir=data_dir, progress=False)
    # the report: EM has no epochs, so it says where the selection grid is, not "not found"
    import html

    from moveint import viz

    page = html.unescape(viz.write_report([run], tmp_path / "r.html", data_dir=data_dir,
                                          figures=False).read_text())
    assert "fitted by EM, without epochs" in page and "not found" not in page


def test_em_stops_at_the_last_finite_model_when_zero_transitions_strand_a_window():
    """A = I, pi = e_0: a sequence that moves to state 1's region has no admissible path, the
    scaled forward variable vanishes and the E-step posteriors are NaN; EM keeps the input."""
    x = np.concatenate([np.zeros((10, 2)), np.full((10, 2), 60.0)])
    hmm = gmr.HMM(np.array([1.0, 0.0]), np.eye(2), np.array([[0.0, 0.0], [60.0, 60.0]]),
                  np.stack([np.eye(2), np.eye(2)]))
    log_b = gmr.gaussian_logpdf(x, hmm.mu, hmm.sigma)
    gam = gmr.forward_backward_many(log_b, [20], hmm.pi, hmm.A)[0]
    assert not np.isfinite(gam).all()  # the situation this guards against
    out, history = H.em(x, [20], hmm, shrinkage=1.0)
    assert history == []
    for field in ("pi", "A", "mu", "sigma"):
        np.testing.assert_array_equal(getattr(out, field), getattr(hmm, field))


def test_an_empty_validation_split_is_named_before_the_grid_is_fitted(tmp_path):
    """2 trajectories per action: every grid point used to be fitted (seconds each) and then
    blamed ('try fewer states or more shrinkage')."""
    from test_demos import _save

    from moveint.errors import ConfigError
    from moveint.training.hmm_gmr_method import fit_hmm_gmr

    path = str(_save(tmp_path / "few.npz", n_train=4))
    with pytest.raises(ConfigError, match=r"holds out no trajectory .*fit one grid point from "
                                          r"Python: .*fit_hmm_gmr"):
        fit_hmm_gmr(path, tmp_path / "r", progress=False)
    assert not (tmp_path / "r").exists()
    run = fit_hmm_gmr(path, tmp_path / "one", states=[2], shrinkage=[1.0], progress=False)
    assert ck.load_json(run / ck.CONFIG)["selected"]["num_states"] == 2


def test_a_finished_run_is_reused_whatever_epochs_says(tmp_path):
    """EM runs to convergence: `compare --epochs 2` used to leave a 400-'epoch' run out."""
    from test_demos import _save

    from moveint.evaluation.reproduce import check_reusable, train_seeds
    from moveint.training.hmm_gmr_method import fit_hmm_gmr

    path = str(_save(tmp_path / "few.npz", n_train=4))
    run = fit_hmm_gmr(path, tmp_path / "runs" / "my-demos" / "hmm-gmr-seed0", states=[2],
                      shrinkage=[1.0], progress=False)
    assert "epochs" not in ck.load_json(run / ck.CONFIG)["train"]
    check_reusable(run, 0, 2, {"states": [2], "shrinkage": [1.0]}, "hmm-gmr")
    before = (run / ck.CONFIG).stat().st_mtime_ns
    assert train_seeds(path, [0], tmp_path / "runs", epochs=2, method="hmm-gmr", log=lambda _: None,
                       states=[2], shrinkage=[1.0]) == [run]
    assert (run / ck.CONFIG).stat().st_mtime_ns == before
    with pytest.raises(ck.CheckpointError, match="seed 0 \\(run\\) vs 1"):
        check_reusable(run, 1, 400, {}, "hmm-gmr")


def test_a_damaged_or_missing_model_file_says_what_to_do(tmp_path):
    from test_demos import _save

    from moveint.training.hmm_gmr_method import HMM_FILE, fit_hmm_gmr

    path = str(_save(tmp_path / "few.npz", n_train=4))
    run = fit_hmm_gmr(path, tmp_path / "r", states=[2], shrinkage=[1.0], progress=False)
    data = (run / HMM_FILE).read_bytes()
    (run / HMM_FILE).write_bytes(data[: len(data) // 2])  # an incomplete copy
    with pytest.raises(CheckpointError, match=r"hmm.npz: damaged, it cannot be read .*Copy the run "
                                              r"directory again, or train the run again"):
        evaluate(run, save=False)
    (run / HMM_FILE).unlink()
    with pytest.raises(CheckpointError, match=r"hmm.npz: not found.*re-run the `moveint compare`"):
        evaluate(run, save=False)


def test_more_states_than_distinct_windows_starts_cleanly():
    """Short own trajectories: k-means leaves clusters empty; they are re-seeded, silently."""
    import warnings

    x = np.repeat(np.random.default_rng(0).normal(size=(3, 4)), 10, axis=0)  # 3 distinct windows
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        hmm = H.init_kmeans(x, [10, 10, 10], 16, 1.0, 0)
    assert np.isfinite(hmm.mu).all() and hmm.mu.shape == (16, 4)

