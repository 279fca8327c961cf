"""HMM inference and Gaussian Mixture Regression shared by MILD and HMM-GMR (numpy, float64).

Pure functions, no state:

- ``gaussian_logpdf``: log N(x; mu_k, Sigma_k) for every state (the emission model);
- ``forward_variable``: the online (causal) forward variable from observations
  (paper, text after Eq. ``eq:gmr-conditioning``; BASELINES.md §A4 step 3);
- ``transition_only_forward`` / ``prior_states``: the forward variable with every emission = 1
  and its argmax, MILD's training-time prior state k_t (BASELINES.md §A2 "Prior state");
- ``forward_backward``: scaled Baum-Welch E-step (Calinon 2016), used by both EMs;
- ``condition`` / ``gmr``: Eq. ``eq:gmr-conditioning`` (per-state gains, conditioned means and
  covariances, mixture mean) with the mixture covariance in the moment-matching form of the
  paper's appendix; ``mixture_covariance_centered`` is the Eq. ``eq:gmr-conditioning`` form
  (kept for the test that both agree).

Shapes: K states, D = Dh + Dr joint dimensions (human first), T time steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy.linalg import solve_triangular
from scipy.special import logsumexp

_REALMIN = np.finfo(np.float64).tiny
_LOG_2PI = np.log(2 * np.pi)


def cholesky_jitter(sigma: np.ndarray, eps: float = float(np.finfo(np.float32).eps),
                    tries: int = 30) -> np.ndarray:
    """Lower Cholesky factors of ``sigma`` (..., D, D), each matrix on its own.

    The jitter schedule of MILD's prior factorisation (BASELINES.md §A2 "Prior state"): a
    matrix that fails gets ``(|lambda_min| m^2 + eps) I`` with its own smallest eigenvalue,
    m = 1..``tries``; matrices that factorise are left exactly as they are.
    """
    try:
        return np.linalg.cholesky(sigma)  # the usual case: every matrix is positive definite
    except np.linalg.LinAlgError:
        pass
    d = sigma.shape[-1]
    flat = np.asarray(sigma).reshape(-1, d, d)
    out = np.empty_like(flat, dtype=np.result_type(flat.dtype, np.float32))  # as the fast path
    eye = np.eye(d)
    for i, s in enumerate(flat):
        try:
            out[i] = np.linalg.cholesky(s)
            continue
        except np.linalg.LinAlgError:
            pass
        lam = np.abs(np.linalg.eigvalsh(s).min())
        for m in range(1, tries + 1):
            try:
                out[i] = np.linalg.cholesky(s + (lam * m * m + eps) * eye)
                break
            except np.linalg.LinAlgError:
                continue
        else:
            raise np.linalg.LinAlgError(f"covariance {i} of {len(flat)} is not positive definite "
                                        f"even with jitter (smallest eigenvalue {-lam:.3g})")
    return out.reshape(sigma.shape)


_SMALL_D = 32  # up to this dimension compiled loops beat (possibly multithreaded) BLAS calls


@numba.njit(cache=True)
def _logpdf_small(x, mu, chol):  # noqa: ANN001, ANN202 - numba kernel
    n, d = x.shape
    k = mu.shape[0]
    out = np.empty((n, k))
    y = np.empty(d)
    for s in range(k):
        logdet = 0.0
        for i in range(d):
            logdet += np.log(chol[s, i, i])
        for t in range(n):
            q = 0.0
            for i in range(d):  # forward substitution L y = x - mu
                v = x[t, i] - mu[s, i]
                for j in range(i):
                    v -= chol[s, i, j] * y[j]
                y[i] = v / chol[s, i, i]
                q += y[i] * y[i]
            out[t, s] = -0.5 * q - logdet - 0.5 * d * 1.8378770664093453
    return out


def gaussian_logpdf(x: np.ndarray, mu: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """log N(x_t; mu_k, Sigma_k): ``x`` (T, D), ``mu`` (K, D), ``sigma`` (K, D, D) -> (T, K)."""
    x = np.asarray(x, dtype=np.float64)
    mu = np.asarray(mu, dtype=np.float64)
    chol = cholesky_jitter(np.asarray(sigma, dtype=np.float64))  # (K, D, D)
    d = x.shape[-1]
    if d <= _SMALL_D:
        return _logpdf_small(np.ascontiguousarray(x), np.ascontiguousarray(mu),
                             np.ascontiguousarray(chol))
    out = np.empty((len(x), len(mu)))
    for k in range(len(mu)):
        # Solve L y = (x - mu)^T for all t at once: (D, T)
        y = solve_triangular(chol[k], (x - mu[k]).T, lower=True, check_finite=False)
        logdet = 2 * np.log(np.diag(chol[k])).sum()
        out[:, k] = -0.5 * (np.square(y).sum(0) + logdet + d * _LOG_2PI)
    return out


@numba.njit(cache=True)
def _weighted_moments_small(x, w):  # noqa: ANN001, ANN202 - numba kernel
    n, d = x.shape
    k = w.shape[1]
    mu = np.zeros((k, d))
    scatter = np.zeros((k, d, d))
    for s in range(k):
        for t in range(n):
            for i in range(d):
                mu[s, i] += w[t, s] * x[t, i]
        for t in range(n):
            for i in range(d):
                a = w[t, s] * (x[t, i] - mu[s, i])
                for j in range(d):
                    scatter[s, i, j] += a * (x[t, j] - mu[s, j])
    return mu, scatter


def weighted_moments(x: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """M-step moments: mu_k = sum_t w_tk x_t and scatter_k = sum_t w_tk (x_t - mu_k)(x_t - mu_k)^T.

    ``x`` (N, D), ``w`` (N, K) weights already normalised per state (columns sum to 1)
    -> mu (K, D), scatter (K, D, D).
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    w = np.ascontiguousarray(w, dtype=np.float64)
    if x.shape[-1] <= _SMALL_D:
        return _weighted_moments_small(x, w)
    mu = w.T @ x
    scatter = np.stack([(x - mu[k]).T @ ((x - mu[k]) * w[:, k:k + 1]) for k in range(w.shape[1])])
    return mu, scatter


def forward_variable(log_b: np.ndarray, pi: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Online forward variable, normalised at each step (BASELINES.md §A4 step 3).

    alpha_1 ∝ pi ⊙ b_1, alpha_t ∝ (alpha_{t-1}^T A) ⊙ b_t, with b_t(k) = exp(``log_b``[t, k]).
    Computed in the log domain (b can underflow in high dimension). alpha_t depends on
    observations 1..t only (causal). ``log_b`` (T, K), ``pi`` (K,), ``A`` (K, K) -> (T, K).
    """
    log_a = np.log(np.maximum(A, 0.0) + _REALMIN)  # (K, K)
    out = np.empty_like(log_b, dtype=np.float64)
    prev = np.log(np.maximum(pi, 0.0) + _REALMIN) + log_b[0]
    out[0] = prev - logsumexp(prev)
    for t in range(1, len(log_b)):
        prev = logsumexp(out[t - 1][:, None] + log_a, axis=0) + log_b[t]  # (K,)
        out[t] = prev - logsumexp(prev)
    return np.exp(out)


def transition_only_forward(pi: np.ndarray, A: np.ndarray, steps: int) -> np.ndarray:
    """The forward variable with all emissions = 1: alpha_1 = pi, alpha_t ∝ alpha_{t-1}^T A.

    BASELINES.md §A2 "Prior state" (and the soft weights h = alpha_t of MILD v2/v3 training,
    §A3). Depends on the time index only. -> (steps, K).
    """
    out = np.empty((steps, len(pi)))
    out[0] = pi / pi.sum()
    for t in range(1, steps):
        a = out[t - 1] @ A
        out[t] = a / (a.sum() + _REALMIN)
    return out


def prior_states(pi: np.ndarray, A: np.ndarray, length: int, steps: int = 1000) -> np.ndarray:
    """MILD's prior state k_t = argmax_k of the transition-only forward variable, t < ``length``.

    BASELINES.md §A2: propagated for ``steps`` (1000) steps; a longer sequence extends it.
    -> (length,) int.
    """
    return transition_only_forward(pi, A, max(steps, length))[:length].argmax(-1)


@numba.njit(cache=True)
def _scaled_forward_backward(b, pi, A):  # noqa: ANN001, ANN202 - numba kernel
    n, k = b.shape
    alpha = np.empty((n, k))
    c = np.empty(n)
    a = pi * b[0]
    s = a.sum() + 2.2250738585072014e-308
    c[0] = s
    alpha[0] = a / s
    for t in range(1, n):
        for j in range(k):
            acc = 0.0
            for i in range(k):
                acc += alpha[t - 1, i] * A[i, j]
            a[j] = acc * b[t, j]
        s = a.sum() + 2.2250738585072014e-308
        c[t] = s
        alpha[t] = a / s
    beta = np.empty((n, k))
    beta[n - 1] = 1.0
    xi = np.zeros((k, k))
    for t in range(n - 2, -1, -1):
        for i in range(k):
            acc = 0.0
            for j in range(k):
                w = A[i, j] * b[t + 1, j] * beta[t + 1, j] / c[t + 1]
                acc += w
                xi[i, j] += alpha[t, i] * w
            beta[t, i] = acc
    gamma = alpha * beta
    for t in range(n):
        gamma[t] /= gamma[t].sum() + 2.2250738585072014e-308
    return gamma, xi, np.log(c).sum()


def forward_backward(log_b: np.ndarray, pi: np.ndarray, A: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, float]:
    """Scaled forward-backward (Baum-Welch E-step, Calinon 2016) of one sequence.

    Returns the state posteriors gamma (T, K), the transition posteriors summed over time
    sum_t xi_t (K, K), and the log-likelihood log p(x_1..T) (emissions are rescaled per step by
    their maximum; the scale is added back). ``A`` need not be row-stochastic (MILD's k-bins
    initialisation is not).
    """
    m = log_b.max(-1, keepdims=True)  # (T, 1)
    b = np.exp(log_b - m)
    gamma, xi, ll = _scaled_forward_backward(np.ascontiguousarray(b), np.asarray(pi, float),
                                             np.ascontiguousarray(A, dtype=np.float64))
    return gamma, xi, float(ll + m.sum())


@numba.njit(cache=True)
def _fb_many(b, starts, pi, A):  # noqa: ANN001, ANN202 - numba kernel
    n, k = b.shape
    gamma = np.empty((n, k))
    xi = np.zeros((k, k))
    den = np.zeros(k)
    ll = np.empty(len(starts) - 1)
    for q in range(len(starts) - 1):
        lo, hi = starts[q], starts[q + 1]
        g, x, s = _scaled_forward_backward(b[lo:hi], pi, A)
        gamma[lo:hi] = g
        xi += x
        for t in range(hi - lo - 1):
            den += g[t]
        ll[q] = s
    return gamma, xi, den, ll


def forward_backward_many(log_b: np.ndarray, lengths: list[int] | np.ndarray, pi: np.ndarray,
                          A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``forward_backward`` of several concatenated sequences at once (one EM E-step).

    ``log_b`` (N, K) for sequences of ``lengths`` -> gamma (N, K), sum of xi (K, K), sum of
    gamma over the non-final steps (K,) (the transition denominators) and each sequence's
    log-likelihood (n_seq,).
    """
    m = log_b.max(-1, keepdims=True)
    b = np.exp(log_b - m)
    starts = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    gamma, xi, den, ll = _fb_many(np.ascontiguousarray(b), starts, np.asarray(pi, float),
                                  np.ascontiguousarray(A, dtype=np.float64))
    ll = ll + np.add.reduceat(m[:, 0], starts[:-1])
    return gamma, xi, den, ll


def condition(mu: np.ndarray, sigma: np.ndarray, dh: int, obs_cov: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """Per-state gains and conditioned covariances of Eq. ``eq:gmr-conditioning``.

    K_k = Sigma^{rh}_k (Sigma^{hh}_k [+ diag(obs_cov)])^-1, Sigma_hat_k = Sigma^{rr}_k - K_k Sigma^{hr}_k.
    ``obs_cov`` (..., Dh) is the diagonal covariance of the observed human latent (MILD's
    ``--cov-cond``, BASELINES.md §A3); it makes the gains per time step.
    Returns gains (..., K, Dr, Dh) and covariances (..., K, Dr, Dr).
    """
    s_hh = sigma[:, :dh, :dh]  # (K, Dh, Dh)
    s_hr = sigma[:, :dh, dh:]  # (K, Dh, Dr)
    s_rr = sigma[:, dh:, dh:]  # (K, Dr, Dr)
    if obs_cov is not None:
        s_hh = s_hh + np.eye(dh) * np.asarray(obs_cov)[..., None, None, :]  # (..., K, Dh, Dh)
    gain = np.swapaxes(np.linalg.solve(s_hh, np.broadcast_to(s_hr, (*s_hh.shape[:-1],
                                                                     s_hr.shape[-1]))), -1, -2)
    cov = s_rr - gain @ s_hr  # (..., K, Dr, Dr)
    return gain, cov


def conditioned_means(z_h: np.ndarray, mu: np.ndarray, gain: np.ndarray, dh: int) -> np.ndarray:
    """mu_hat_k = mu^r_k + K_k (z^h - mu^h_k) (Eq. ``eq:gmr-conditioning``): (..., Dh) -> (..., K, Dr)."""
    diff = z_h[..., None, :] - mu[:, :dh]  # (..., K, Dh)
    return mu[:, dh:] + (gain @ diff[..., None])[..., 0]


def mixture_mean(h: np.ndarray, means: np.ndarray) -> np.ndarray:
    """mu_hat_t = sum_k h_k mu_hat_k (Eq. ``eq:gmr-conditioning``): (..., K), (..., K, Dr) -> (..., Dr)."""
    return (h[..., None] * means).sum(-2)


def mixture_covariance(h: np.ndarray, means: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """Moment matching, the paper's appendix (final line; Calinon 2016):

    Sigma_hat_t = sum_k h_k (Sigma_hat_k + mu_hat_k mu_hat_k^T) - mu_hat_t mu_hat_t^T.
    ``h`` (..., K), ``means`` (..., K, Dr), ``covs`` (..., K, Dr, Dr) -> (..., Dr, Dr).
    """
    m = mixture_mean(h, means)
    second = covs + means[..., :, None] * means[..., None, :]
    return (h[..., None, None] * second).sum(-3) - m[..., :, None] * m[..., None, :]


def mixture_covariance_centered(h: np.ndarray, means: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """Eq. ``eq:gmr-conditioning`` form: sum_k h_k (Sigma_hat_k + (mu_hat_k - mu_hat_t)(...)^T)."""
    d = means - mixture_mean(h, means)[..., None, :]  # (..., K, Dr)
    return (h[..., None, None] * (covs + d[..., :, None] * d[..., None, :])).sum(-3)


def gmr(z_h: np.ndarray, h: np.ndarray, mu: np.ndarray, sigma: np.ndarray,
        obs_cov: np.ndarray | None = None, with_cov: bool = True
        ) -> tuple[np.ndarray, np.ndarray | None]:
    """Gaussian Mixture Regression, Eq. ``eq:gmr-conditioning``, with given weights ``h``.

    ``z_h`` (..., Dh) observed human part, ``h`` (..., K) weights (e.g. the forward variable),
    ``mu`` (K, D), ``sigma`` (K, D, D) joint states (human first), ``obs_cov`` (..., Dh) or
    None. Returns the mixture mean (..., Dr) and, with ``with_cov``, its moment-matched
    covariance (..., Dr, Dr).
    """
    dh = z_h.shape[-1]
    gain, covs = condition(mu, sigma, dh, obs_cov)
    means = conditioned_means(z_h, mu, gain, dh)  # (..., K, Dr)
    mean = mixture_mean(h, means)
    if not with_cov:
        return mean, None
    covs = np.broadcast_to(covs, (*means.shape, means.shape[-1]))
    return mean, mixture_covariance(h, means, covs)


@dataclass(frozen=True)
class HMM:
    """A Gaussian HMM over a joint [human; robot] vector (human dimensions first)."""

    pi: np.ndarray  # (K,) initial distribution
    A: np.ndarray  # (K, K) transitions, row i -> column j
    mu: np.ndarray  # (K, D)
    sigma: np.ndarray  # (K, D, D) full covariances

    @property
    def num_states(self) -> int:
        return len(self.pi)


def online_gmr(hmm: HMM, z_h: np.ndarray, obs_cov: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Test-time HMM-GMR (BASELINES.md §A4 steps 3-4): forward variable from the human marginal,
    then the GMR mean with h = alpha_t. ``z_h`` (T, Dh) -> (mean (T, Dr), alpha (T, K)).

    ``obs_cov`` (T, Dh) enters the gains only (MILD ``--cov-cond``), not the emissions.
    """
    dh = z_h.shape[-1]
    log_b = gaussian_logpdf(z_h, hmm.mu[:, :dh], hmm.sigma[:, :dh, :dh])  # (T, K)
    alpha = forward_variable(log_b, hmm.pi, hmm.A)
    mean, _ = gmr(z_h, alpha, hmm.mu, hmm.sigma, obs_cov, with_cov=False)
    return mean, alpha


__all__ = ["HMM", "cholesky_jitter", "condition", "conditioned_means", "forward_backward",
           "forward_backward_many",
           "forward_variable", "gaussian_logpdf", "gmr", "mixture_covariance",
           "mixture_covariance_centered", "mixture_mean", "online_gmr", "prior_states",
           "transition_only_forward", "weighted_moments"]
