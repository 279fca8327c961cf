"""One reactive step over plain arrays: a numba-jitted kernel and a numpy reference.

step(window x (I,), GRU state h (H,)) -> out (D + N D + N + H,) float64, the concatenation of
    robot (D,)       decoded combined mean  decoder(sum_i alpha_i mu_i)   (D = w * frame)
    components (N, D) decoder(mu_i) for each mixture component
    alpha (N,)       softmax(logits(h_new))
    h_new (H,)       GRU cell(encoder(x), h)
with encoder = the human MLP, mu = the MDN mean head viewed (N, Z) component-major, and the
GRU cell in nn.GRU's gate order (r, z, n). Same math as ``MoVEInt.predict`` for one window.

The numba kernel takes every weight packed into one float64 vector plus an int64 layer table,
so one call unboxes five arrays; it computes in float64 (the torch model runs in float32, so
the two agree to float32 rounding, ~1e-7 relative).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.special

from moveint import activations as acts
from moveint.runtime.weights import ACTIVATION_CODES, Dense, PolicyWeights

try:
    import numba
except ImportError:  # optional: the numpy step is the fallback
    numba = None

HAVE_NUMBA: bool = numba is not None

# meta vector fields
_N_ENC, _N_DEC, _N, _Z, _H, _WIH, _WHH, _BIH, _BHH, _D, _WIDTH = range(11)


def pack(w: PolicyWeights) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(params float64 (P,), layers int64 (L, 5) [off_w, off_b, out, in, act], meta int64)."""
    chunks: list[np.ndarray] = []
    size = 0

    def put(a: np.ndarray) -> int:
        nonlocal size
        off = size
        chunks.append(np.ascontiguousarray(a, dtype=np.float64).ravel())
        size += a.size
        return off

    rows = []
    dense: list[Dense] = [*w.encoder, w.mean, w.logits, *w.decoder]
    for d in dense:
        ow, ob = put(d.weight), put(d.bias)
        rows.append([ow, ob, d.weight.shape[0], d.weight.shape[1], ACTIVATION_CODES[d.act]])
    w_ih, w_hh, b_ih, b_hh = w.gru
    gru = [put(w_ih), put(w_hh), put(b_ih), put(b_hh)]
    width = max(max(d.weight.shape) for d in dense)
    meta = [len(w.encoder), len(w.decoder), w.num_components, w.latent_dim, w.hidden_size, *gru,
            w.target_dim, max(width, 3 * w.hidden_size)]
    return (np.concatenate(chunks), np.asarray(rows, dtype=np.int64),
            np.asarray(meta, dtype=np.int64))


# layer-table codes, written out so numba compiles them as constants (its cache does not see a
# change in another module); checked against weights.ACTIVATION_CODES right here. The acts.*
# constants it also reads are torch.nn's fixed defaults.
_CODES = {"none": 0, "leaky_relu": 1, "relu": 2, "relu6": 3, "tanh": 4, "sigmoid": 5, "elu": 6,
          "celu": 7, "selu": 8, "gelu": 9, "silu": 10, "mish": 11, "softplus": 12, "softsign": 13,
          "hardtanh": 14}
if _CODES != ACTIVATION_CODES:  # a developer error: fail at import, also under python -O
    raise RuntimeError("runtime.kernels._act is out of step with moveint.activations")


def _sigmoid(s: float) -> float:
    return 1.0 / (1.0 + math.exp(-s))


def _softplus(s: float) -> float:
    return s if s > acts.SOFTPLUS_THRESHOLD else math.log1p(math.exp(s))


def _act(s: float, code: int) -> float:
    """The activation of ``code`` (torch.nn's default constants) at one pre-activation."""
    if code == 1:
        return s if s >= 0.0 else acts.LEAKY_SLOPE * s
    if code == 2:
        return s if s >= 0.0 else 0.0
    if code == 3:
        return min(max(s, 0.0), 6.0)
    if code == 4:
        return math.tanh(s)
    if code == 5:
        return _sigmoid(s)
    if code == 6 or code == 7:  # CELU(alpha=1) == ELU(alpha=1)
        return s if s > 0.0 else acts.ELU_ALPHA * math.expm1(s)
    if code == 8:
        return acts.SELU_SCALE * (s if s > 0.0 else acts.SELU_ALPHA * math.expm1(s))
    if code == 9:  # exact (erf) GELU, torch's default
        return 0.5 * s * (1.0 + math.erf(s / math.sqrt(2.0)))
    if code == 10:
        return s * _sigmoid(s)
    if code == 11:
        return s * math.tanh(_softplus(s))
    if code == 12:
        return _softplus(s)
    if code == 13:
        return s / (1.0 + abs(s))
    if code == 14:
        return min(max(s, -1.0), 1.0)
    return s


def _dense(p: np.ndarray, row: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
    """y[:out] = act(W x[:in] + b) for one layer-table row."""
    ow, ob, n_out, n_in, code = row[0], row[1], row[2], row[3], row[4]
    for i in range(n_out):
        # a slice, not p[base + j]: no negative-index wraparound check, so the loop vectorises
        w = p[ow + i * n_in:ow + (i + 1) * n_in]
        s = p[ob + i]
        for j in range(n_in):
            s += w[j] * x[j]
        y[i] = _act(s, code)


def _dense_rows(p: np.ndarray, row: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
    """y[k, :out] = act(W x[k, :in] + b) for every row k (each weight row read once)."""
    ow, ob, n_out, n_in, code = row[0], row[1], row[2], row[3], row[4]
    K = x.shape[0]
    for i in range(n_out):
        w = p[ow + i * n_in:ow + (i + 1) * n_in]
        for k in range(K):
            xk = x[k]
            s = p[ob + i]
            for j in range(n_in):
                s += w[j] * xk[j]
            y[k, i] = _act(s, code)


def _step(p: np.ndarray, layers: np.ndarray, meta: np.ndarray, x: np.ndarray,
          h: np.ndarray) -> np.ndarray:
    """Kernel body; returns out = [robot (D), components (N D), alpha (N), h_new (H)]."""
    n_enc, n_dec, N, Z, H = meta[_N_ENC], meta[_N_DEC], meta[_N], meta[_Z], meta[_H]
    D, width = meta[_D], meta[_WIDTH]
    K = N + 1  # decoder inputs: the combined mean, then each component mean
    rows = max(K, 4)  # rows 1-3 of b also hold mu, gi, gh before the decoder runs
    a = np.empty((rows, width))  # ping-pong activations, one row per decoder input
    b = np.empty((rows, width))
    a[0, :x.shape[0]] = x
    for layer in range(n_enc):  # human MLP on row 0
        _dense(p, layers[layer], a[0], b[0])
        a, b = b, a
    F = layers[n_enc - 1, 2]
    feat = a[0, :F]
    mu = b[1, :N * Z]  # (N Z) component-major; row 1 of b is free until the decoder
    _dense(p, layers[n_enc], feat, mu)
    # GRU cell, gates (r, z, n)
    wih, whh, bih, bhh = meta[_WIH], meta[_WHH], meta[_BIH], meta[_BHH]
    gi = b[2, :3 * H]
    gh = b[3, :3 * H]
    for k in range(3 * H):
        w = p[wih + k * F:wih + (k + 1) * F]  # slices: no index wraparound, so it vectorises
        s = p[bih + k]
        for j in range(F):
            s += w[j] * feat[j]
        gi[k] = s
        w = p[whh + k * H:whh + (k + 1) * H]
        s = p[bhh + k]
        for j in range(H):
            s += w[j] * h[j]
        gh[k] = s
    out = np.empty(D + N * D + N + H)
    o_alpha, o_h = D + N * D, D + N * D + N
    h_new = out[o_h:]
    for j in range(H):
        r = _sigmoid(gi[j] + gh[j])
        z = _sigmoid(gi[H + j] + gh[H + j])
        n = math.tanh(gi[2 * H + j] + r * gh[2 * H + j])
        h_new[j] = (1.0 - z) * n + z * h[j]
    # mixture weights
    alpha = out[o_alpha:o_h]
    _dense(p, layers[n_enc + 1], h_new, alpha)
    m = alpha.max()
    tot = 0.0
    for i in range(N):
        alpha[i] = math.exp(alpha[i] - m)
        tot += alpha[i]
    for i in range(N):
        alpha[i] /= tot
    # decoder inputs: row 0 = sum_i alpha_i mu_i, row k = mu_{k-1}
    for j in range(Z):
        s = 0.0
        for i in range(N):
            s += alpha[i] * mu[i * Z + j]
        a[0, j] = s
    for k in range(1, K):
        for j in range(Z):
            a[k, j] = mu[(k - 1) * Z + j]
    for layer in range(n_enc + 2, n_enc + 2 + n_dec):
        _dense_rows(p, layers[layer], a[:K], b[:K])
        a, b = b, a
    for k in range(K):
        out[k * D:(k + 1) * D] = a[k, :D]
    return out


# Reassociation lets LLVM vectorise the dot products (a float add chain is otherwise one add per
# 4 cycles); no "nnan"/"ninf" flags, so exp overflow and non-finite outputs behave as in numpy.
_FASTMATH = {"reassoc", "contract"}
if numba is not None:
    _sigmoid = numba.njit(cache=True)(_sigmoid)
    _softplus = numba.njit(cache=True, fastmath=_FASTMATH)(_softplus)
    _act = numba.njit(cache=True, fastmath=_FASTMATH)(_act)  # LLVM inlines these small calls
    _dense = numba.njit(cache=True, fastmath=_FASTMATH)(_dense)
    _dense_rows = numba.njit(cache=True, fastmath=_FASTMATH)(_dense_rows)
    _step_jit = numba.njit(cache=True, fastmath=_FASTMATH)(_step)
else:  # pragma: no cover - exercised only without numba
    _step_jit = None


class NumbaStep:
    """The jitted step over packed float64 weights (first call compiles or loads the cache)."""

    name = "numba"

    def __init__(self, w: PolicyWeights) -> None:
        if _step_jit is None:
            raise RuntimeError("backend 'numba' needs the numba package (pip install numba); "
                               "use backend='numpy' instead")
        self.params, self.layers, self.meta = pack(w)
        self.hidden_size, self.n, self.d = w.hidden_size, w.num_components, w.target_dim
        self(np.zeros(w.input_dim), np.zeros(self.hidden_size))  # compile now

    def __call__(self, x: np.ndarray, h: np.ndarray) -> np.ndarray:
        """-> out (D + N D + N + H,): [robot, components, alpha, h_new] (a new array)."""
        return _step_jit(self.params, self.layers, self.meta, x, h)


def _np_elu(s: np.ndarray) -> np.ndarray:  # also CELU(alpha=1)
    return np.where(s > 0, s, acts.ELU_ALPHA * np.expm1(np.minimum(s, 0.0)))


def _np_softplus(s: np.ndarray) -> np.ndarray:
    return np.where(s > acts.SOFTPLUS_THRESHOLD, s, np.log1p(np.exp(np.minimum(s, acts.SOFTPLUS_THRESHOLD))))


_NP_ACT = {
    "none": lambda s: s,
    "leaky_relu": lambda s: np.where(s >= 0, s, acts.LEAKY_SLOPE * s),
    "relu": lambda s: np.maximum(s, 0.0),
    "relu6": lambda s: np.clip(s, 0.0, 6.0),
    "tanh": np.tanh,
    "sigmoid": scipy.special.expit,
    "elu": _np_elu,
    "celu": _np_elu,
    "selu": lambda s: acts.SELU_SCALE * np.where(s > 0, s, acts.SELU_ALPHA * np.expm1(np.minimum(s, 0.0))),
    "gelu": lambda s: 0.5 * s * (1.0 + scipy.special.erf(s / np.sqrt(2.0))),
    "silu": lambda s: s * scipy.special.expit(s),
    "mish": lambda s: s * np.tanh(_np_softplus(s)),
    "softplus": _np_softplus,
    "softsign": lambda s: s / (1.0 + np.abs(s)),
    "hardtanh": lambda s: np.clip(s, -1.0, 1.0),
}
if set(_NP_ACT) != set(ACTIVATION_CODES):
    raise RuntimeError("runtime.kernels._NP_ACT is out of step with moveint.activations")


class NumpyStep:
    """The same step with vectorised numpy (float64); the reference for the numba kernel."""

    name = "numpy"

    def __init__(self, w: PolicyWeights) -> None:
        def f64(d: Dense) -> tuple[np.ndarray, np.ndarray, object]:
            return d.weight.astype(np.float64), d.bias.astype(np.float64), _NP_ACT[d.act]

        self.enc = [f64(d) for d in w.encoder]
        self.mean, self.logits = f64(w.mean), f64(w.logits)
        self.dec = [f64(d) for d in w.decoder]
        self.w_ih, self.w_hh, self.b_ih, self.b_hh = (a.astype(np.float64) for a in w.gru)
        self.hidden_size, self.n, self.z = w.hidden_size, w.num_components, w.latent_dim

    def __call__(self, x: np.ndarray, h: np.ndarray) -> np.ndarray:
        """-> out (D + N D + N + H,): [robot, components, alpha, h_new]."""
        for W, b, act in self.enc:
            x = act(W @ x + b)  # type: ignore[operator]
        W, b, act = self.mean
        mu = act(W @ x + b).reshape(self.n, self.z)  # type: ignore[operator]
        H = self.hidden_size
        gi, gh = self.w_ih @ x + self.b_ih, self.w_hh @ h + self.b_hh  # (3H,)
        with np.errstate(over="ignore"):
            rz = 1.0 / (1.0 + np.exp(-(gi[:2 * H] + gh[:2 * H])))
        n = np.tanh(gi[2 * H:] + rz[:H] * gh[2 * H:])
        h_new = (1.0 - rz[H:]) * n + rz[H:] * h
        W, b, _ = self.logits
        logits = W @ h_new + b
        e = np.exp(logits - logits.max())
        alpha = e / e.sum()
        z = np.vstack([alpha @ mu, mu])  # (N + 1, Z): combined mean, then each component
        for W, b, act in self.dec:
            z = act(z @ W.T + b)  # type: ignore[operator]
        return np.concatenate([z.reshape(-1), alpha, h_new])  # z rows: robot, then components
