"""Classic HMM-GMR in observation space (Calinon 2016 style; no neural networks).

One ergodic HMM with full covariances over the joint vector [human window (90); robot window
(target_dim)] of all training windows, without action labels. At test time: the online forward
variable from the human marginal and the GMR mean of the robot window (``moveint.models.gmr``).

Regularisation. The joint vector is 110-180 dimensional and rank deficient (inside a window the
velocities of frames 2..5 are differences of its positions, so a 90-D human window has rank
<= 54), with a few thousand strongly overlapping windows. Every dimension is therefore
standardised with the fitting data's mean and std (an invertible per-dimension affine map: the
model stays in observation space, GMR is equivariant to it), and each state's covariance is
shrunk towards the identity (= the global per-dimension variance) with ``shrinkage`` = n0
pseudo-observations, the MAP estimate under a conjugate inverse-Wishart-type prior:

    Sigma_k = (n0 I + sum_t gamma_tk (x_t - mu_k)(x_t - mu_k)^T) / (n0 + sum_t gamma_tk).

hmmlearn's GaussianHMM implements the same prior (covars_prior = n0 I, covars_weight = D + n0),
but its full-covariance statistics use a three-operand einsum: measured ~20 s per EM iteration
at D = 180 on this machine, against well under a second with the BLAS-based M-step below.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.cluster.vq import kmeans2

from moveint.models import gmr
from moveint.models.config import JsonConfig
from moveint.models.gmr import HMM

_REALMIN = np.finfo(np.float64).tiny


@dataclass
class HMMGMRConfig(JsonConfig):
    input_dim: int
    target_dim: int
    num_states: int = 8
    shrinkage: float = 10.0  # n0 pseudo-observations of the identity (standardised space)
    max_iter: int = 50
    min_iter: int = 3
    tol: float = 1e-2  # on the mean per-window log-likelihood gain (values are O(100))
    std_floor: float = 1e-6  # per-dimension std floor of the standardisation
    dataset: str = ""
    window: int = 5


@dataclass
class HMMGMR:
    """A fitted model: the HMM in standardised joint space and the standardisation."""

    cfg: HMMGMRConfig
    hmm: HMM
    mean: np.ndarray  # (D,)
    scale: np.ndarray  # (D,)
    log_likelihood: list[float] = dataclasses.field(default_factory=list)

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"pi": self.hmm.pi, "A": self.hmm.A, "mu": self.hmm.mu, "sigma": self.hmm.sigma,
                "mean": self.mean, "scale": self.scale,
                "log_likelihood": np.asarray(self.log_likelihood, dtype=np.float64)}

    @classmethod
    def from_arrays(cls, cfg: HMMGMRConfig, a: dict[str, np.ndarray]) -> HMMGMR:
        f = {k: np.asarray(a[k], dtype=np.float64) for k in ("pi", "A", "mu", "sigma")}
        return cls(cfg, HMM(**f), np.asarray(a["mean"], float), np.asarray(a["scale"], float),
                   [float(v) for v in a.get("log_likelihood", [])])

    def predict(self, x_h: np.ndarray) -> dict[str, np.ndarray]:
        """Online prediction of one trajectory's windows: ``x_h`` (T, input_dim) ->
        {"robot": (T, target_dim), "alpha": (T, K)} (causal: window t uses windows <= t)."""
        dh = self.cfg.input_dim
        z = (np.asarray(x_h, dtype=np.float64) - self.mean[:dh]) / self.scale[:dh]
        mean, alpha = gmr.online_gmr(self.hmm, z)
        return {"robot": mean * self.scale[dh:] + self.mean[dh:], "alpha": alpha}


def shrunk_covariances(scatter: np.ndarray, counts: np.ndarray, shrinkage: float) -> np.ndarray:
    """The MAP covariance above: (n0 I + n_k S_k) / (n0 + n_k).

    ``scatter`` (K, D, D) normalised (per-state weights summing to 1), ``counts`` (K,) = n_k.
    """
    eye = np.eye(scatter.shape[-1])
    n = counts[:, None, None]
    return (shrinkage * eye + n * scatter) / (shrinkage + n)


def init_kmeans(x: np.ndarray, lengths: list[int], k: int, shrinkage: float, seed: int) -> HMM:
    """k-means++ states (seeded); pi and A from the label sequences' counts (+1 smoothing)."""
    if k == 1:
        labels = np.zeros(len(x), dtype=int)
    else:
        with warnings.catch_warnings():  # more states than distinct windows: empty clusters,
            warnings.filterwarnings("ignore", "One of the clusters is empty")  # re-seeded below
            warnings.filterwarnings("ignore", category=RuntimeWarning, module="scipy")
            _, labels = kmeans2(x, k, minit="++", seed=np.random.default_rng(seed))
    w = np.eye(k)[labels]  # (N, K) hard responsibilities
    counts = w.sum(0)
    mu, scatter = gmr.weighted_moments(x, w / np.maximum(counts, 1.0))
    empty = counts == 0
    mu[empty] = x[np.random.default_rng(seed).choice(len(x), empty.sum())]
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(int)
    pi = np.bincount(labels[starts], minlength=k) + 1.0
    trans = np.ones((k, k))
    ends = set((np.cumsum(lengths) - 1).tolist())
    for t in range(len(x) - 1):
        if t not in ends:
            trans[labels[t], labels[t + 1]] += 1
    return HMM(pi / pi.sum(), trans / trans.sum(1, keepdims=True), mu,
               shrunk_covariances(scatter, counts, shrinkage))


def em(x: np.ndarray, lengths: list[int], hmm: HMM, shrinkage: float, max_iter: int = 50,
       min_iter: int = 3, tol: float = 1e-2) -> tuple[HMM, list[float]]:
    """Baum-Welch (scaled forward-backward) with the shrunk M-step; returns the HMM and the
    mean per-window log-likelihood of each E-step. A state with no responsibility keeps its
    previous Gaussian. When learnt zero transitions leave a window with no admissible state
    (the scaled forward variable vanishes: NaN posteriors), EM stops at the last finite model
    instead of returning NaN parameters."""
    history: list[float] = []
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(int)
    for it in range(max_iter):
        log_b = gmr.gaussian_logpdf(x, hmm.mu, hmm.sigma)  # (N, K)
        gam, xi, den, ll = gmr.forward_backward_many(log_b, lengths, hmm.pi, hmm.A)
        if not (np.isfinite(gam).all() and np.isfinite(xi).all()):
            break
        counts = gam.sum(0)
        mu, scatter = gmr.weighted_moments(x, gam / (counts + _REALMIN))
        sigma = shrunk_covariances(scatter, counts, shrinkage)
        dead = counts < 1e-6
        mu[dead], sigma[dead] = hmm.mu[dead], hmm.sigma[dead]
        A = xi / (den[:, None] + _REALMIN)
        A[den < 1e-12] = hmm.A[den < 1e-12]
        hmm = HMM(gam[starts].mean(0), A, mu, sigma)
        history.append(float(ll.sum() / len(x)))
        if it >= min_iter and history[-1] - history[-2] < tol:
            break
    return hmm, history


def fit(seqs: list[np.ndarray], cfg: HMMGMRConfig, seed: int = 0) -> HMMGMR:
    """Fit HMM-GMR on joint sequences ``seqs`` [(T_n, input_dim + target_dim)]."""
    raw = np.concatenate(seqs)
    mean = raw.mean(0)
    scale = np.maximum(raw.std(0), cfg.std_floor)
    x = (raw - mean) / scale
    lengths = [len(s) for s in seqs]
    init = init_kmeans(x, lengths, cfg.num_states, cfg.shrinkage, seed)
    hmm, history = em(x, lengths, init, cfg.shrinkage, cfg.max_iter, cfg.min_iter, cfg.tol)
    return HMMGMR(cfg, hmm, mean, scale, history)


__all__ = ["HMMGMR", "HMMGMRConfig", "em", "fit", "init_kmeans", "shrunk_covariances"]
