"""Bütepage et al. (2020) as published (BASELINES.md §B): per-agent VAEs, temporal dynamics
models (TDM) and the HRI dynamics LSTM, their losses, and the two test procedures.

Shapes: K = windows of a trajectory, w = 5 frames per window, F = per-frame features of one
agent (18 human [pos 9, vel 9]; 18 HHI partner, 4 Pepper / 7 YuMi angles), A = actions (4),
Z = latent size (5), H = LSTM size (42).

* ``VAE``: one window (w F) -> diagonal posterior (softplus std, no epsilon) -> window.
* ``TDM``: LSTM over [first frame of the agent's window, action one-hot] (K, F + A), tanh, the
  d-distribution, a 5-5-5 decoder and the z-distribution (a prediction of the VAE latent).
* ``HRIDynamics``: LSTM over [robot frame, one-hot, tdm_1's d-mean] -> robot latent.
* ``Buetepage``: all of them; ``predict_hhi`` (test_tdm, §B3) and ``rollout_hri`` (test_hri, §B3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import torch
from torch import Tensor, nn

from moveint.models.blocks import head, kl_diag_gaussians, mlp, reparameterize
from moveint.models.config import JsonConfig
from moveint.models.fast_lstm import FastLSTM

State = tuple[Tensor, Tensor]  # LSTM (h, c), each (H,)


# ----------------------------------------------------------------------------------------------
# Configuration
# ----------------------------------------------------------------------------------------------
@dataclass
class BuetepageConfig(JsonConfig):
    """Sizes of every module (BASELINES.md §B1 / §B4 defaults)."""

    input_dim: int  # w * human_frame (90)
    target_dim: int  # w * robot_frame: 90 (HHI), 20 (Pepper), 35 (YuMi)
    human_frame: int = 18
    robot_frame: int = 18  # the generated agent's per-frame features
    num_actions: int = 4
    kind: str = "hhi"  # "hhi": predict the 2nd human (test_tdm); "hri": robot (test_hri)
    # Who tdm_2 models: "human" (the 2nd human, as published), "robot" (HRI-Yumi without HHI
    # data: the robot stands in for the partner) or "none" (single-agent tdm_1, no tdm_2).
    partner: str = "human"
    hidden: tuple[int, ...] = (40, 20)  # VAE encoder; the decoder mirrors it
    latent_dim: int = 5
    lstm_hidden: int = 42
    hri_hidden: int = 40
    std_floor: float = 1e-4  # TDM / HRI: softplus + 1e-4 (the VAEs have none)
    window: int = 5
    dataset: str = ""

    def __post_init__(self) -> None:
        if self.kind not in ("hhi", "hri"):
            raise ValueError(f"kind must be 'hhi' or 'hri', not {self.kind!r}")
        if self.partner not in ("human", "robot", "none"):
            raise ValueError(f"partner must be 'human', 'robot' or 'none', not {self.partner!r}")
        if self.kind == "hhi" and self.partner != "human":
            raise ValueError("HHI prediction (test_tdm) needs tdm_2 of the 2nd human")
        if self.input_dim != self.window * self.human_frame:
            raise ValueError(f"input_dim {self.input_dim} != window {self.window} x human_frame "
                             f"{self.human_frame}")
        if self.target_dim != self.window * self.robot_frame:
            raise ValueError(f"target_dim {self.target_dim} != window {self.window} x "
                             f"robot_frame {self.robot_frame}")

    @property
    def partner_frame(self) -> int:
        """Per-frame input size of tdm_2's agent."""
        return self.human_frame if self.partner == "human" else self.robot_frame

    @classmethod
    def for_dataset(cls, info: Any, **overrides: Any) -> BuetepageConfig:
        """HHI scenario when the generated agent is Cartesian, else HRI."""
        kw: dict[str, Any] = dict(
            input_dim=info.input_dim, target_dim=info.target_dim,
            human_frame=len(info.human_layout), robot_frame=len(info.robot_layout),
            num_actions=len(info.action_names), window=info.window, dataset=info.name,
            kind="hhi" if info.robot_is_cartesian else "hri")
        kw.update(overrides)
        return cls(**kw)



# ----------------------------------------------------------------------------------------------
# Losses (pure functions)
# ----------------------------------------------------------------------------------------------
def vae_loss(x: Tensor, x_hat: Tensor, mu: Tensor, std: Tensor, beta: float = 5e-4
             ) -> tuple[Tensor, Tensor, Tensor]:
    """BASELINES.md §B2 stages 1 and 3: ``mean_{n,d}(x - x_hat)^2 + beta mean_{n,j} KL(q || N(0,1))``.

    x, x_hat (N, D) one decoded sample per window; mu, std (N, Z) posterior.
    Returns (total, reconstruction, KL), each a scalar.
    """
    recon = (x - x_hat).square().mean()
    kl = kl_diag_gaussians(mu, std, torch.zeros_like(mu), torch.ones_like(std)).mean()
    return recon + beta * kl, recon, kl


def tdm_kl(mu_p: Tensor, std_p: Tensor, mu_q: Tensor, std_q: Tensor) -> Tensor:
    """BASELINES.md §B2 stage 2: ``mean_{t,j} KL(p_t || q_t)``, prediction || posterior.

    p = the TDM's z-distribution, q = the frozen VAE posterior; all (K, Z) -> scalar.
    """
    return kl_diag_gaussians(mu_p, std_p, mu_q, std_q).mean()


def normal_density(x: Tensor, mu: Tensor, std: Tensor) -> Tensor:
    """Elementwise N(x; mu, std^2) (a density, not a log-density)."""
    return torch.exp(-0.5 * ((x - mu) / std).square()) / (std * math.sqrt(2 * math.pi))


def jsd_term(s1: Tensor, mu1: Tensor, std1: Tensor, s2: Tensor, mu2: Tensor, std2: Tensor
             ) -> Tensor:
    """BASELINES.md §B2 stage 2, the density-weighted "JSD" between D_1 and D_2, as written.

    s1 ~ D_1 = N(mu1, std1^2), s2 ~ D_2 = N(mu2, std2^2): one sample each, all (K, Z).
    a = D_1(s1), b = D_2(s1), c = D_1(s2), e = D_2(s2) (densities, per dimension);
    J = 1/2 mean_{t,j}[a log(2a / (a + b))] + 1/2 mean_{t,j}[e log(2e / (c + e))]. Not an
    unbiased JSD estimator (the density weights a, e are not in the true expectation).
    """
    a, b = normal_density(s1, mu1, std1), normal_density(s1, mu2, std2)
    c, e = normal_density(s2, mu1, std1), normal_density(s2, mu2, std2)
    return 0.5 * (a * torch.log(2 * a / (a + b))).mean() + 0.5 * (e * torch.log(2 * e / (c + e))).mean()


def tdm_loss(z1: tuple[Tensor, Tensor], q1: tuple[Tensor, Tensor], z2: tuple[Tensor, Tensor] | None,
             q2: tuple[Tensor, Tensor] | None, d1: tuple[Tensor, Tensor, Tensor],
             d2: tuple[Tensor, Tensor, Tensor] | None) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """BASELINES.md §B2 stage 2: ``KL(p_1 || q_1) + KL(p_2 || q_2) + J``, one trajectory.

    z_i = (mean, std) of tdm_i's z-distribution, q_i = (mean, std) of agent i's VAE posterior,
    d_i = (sample, mean, std) of tdm_i's d-distribution; all (K, Z). Without a 2nd agent
    (z2 = q2 = d2 = None: the single-agent variant for HRI-Yumi) only KL(p_1 || q_1) remains.
    Returns (total, KL_1, KL_2, J).
    """
    kl1 = tdm_kl(*z1, *q1)
    if z2 is None or q2 is None or d2 is None:
        zero = kl1.new_zeros(())
        return kl1, kl1, zero, zero
    kl2 = tdm_kl(*z2, *q2)
    j = jsd_term(*d1, *d2)
    return kl1 + kl2 + j, kl1, kl2, j


def hri_loss(x_r: Tensor, x_hat: Tensor, mu_p: Tensor, std_p: Tensor, mu_q: Tensor,
             std_q: Tensor, beta: float = 5e-4) -> tuple[Tensor, Tensor, Tensor]:
    """BASELINES.md §B2 stage 4: ``sum_{t,d}(x_r - dec_r(z~))^2 + beta sum_{t,j} KL(p_hri || q_r)``.

    x_r, x_hat (K, w J) target windows and the decoded single sample z~ ~ p_hri; mu_p, std_p
    (K, Z) the HRI dynamics' prediction; mu_q, std_q (K, Z) the frozen robot VAE's posterior.
    SUMS over windows and dimensions (unlike the VAE stages). Returns (total, recon, KL).
    """
    recon = (x_r - x_hat).square().sum()
    kl = kl_diag_gaussians(mu_p, std_p, mu_q, std_q).sum()
    return recon + beta * kl, recon, kl


def vae_loss_grads(params: list[np.ndarray], n_hidden: int, x: np.ndarray, eps: np.ndarray,
                   beta: float = 5e-4, slope: float = 0.01
                   ) -> tuple[float, float, float, list[np.ndarray]]:
    """``vae_loss`` of ``VAE`` and its exact analytic gradient, in numpy (BASELINES.md §B2
    stages 1 and 3). The same math as autograd through ``VAE.forward`` + ``vae_loss``, without
    its per-op overhead (~3x faster per batch of 100; tests compare both in float64).

    params: ``list(VAE.parameters())`` as arrays (encoder Linear pairs, mean, std, decoder
    Linear pairs; weights (out, in)); n_hidden = number of encoder layers; x (N, D); eps (N, Z)
    the reparameterisation noise of the one sample. Returns (total, recon, KL, grads like params).
    """
    n = n_hidden
    enc, mean, std_l, dec = params[: 2 * n], params[2 * n : 2 * n + 2], \
        params[2 * n + 2 : 2 * n + 4], params[2 * n + 4 :]

    def lrelu(a: np.ndarray) -> np.ndarray:
        return np.where(a > 0, a, a * slope)

    def lrelu_back(g: np.ndarray, a: np.ndarray) -> np.ndarray:
        return np.where(a > 0, g, g * slope)

    # forward: keep every layer's input h and pre-activation a
    h, enc_cache = x, []
    for i in range(n):
        a = h @ enc[2 * i].T + enc[2 * i + 1]
        enc_cache.append((h, a))
        h = lrelu(a)
    mu = h @ mean[0].T + mean[1]  # (N, Z)
    s_pre = h @ std_l[0].T + std_l[1]
    big = s_pre > 20  # torch Softplus(threshold=20) is the identity above it
    std = np.where(big, s_pre, np.log1p(np.exp(np.minimum(s_pre, 20))))
    z = mu + std * eps
    dec_cache, g_in = [], z
    n_dec = len(dec) // 2
    for i in range(n_dec):
        a = g_in @ dec[2 * i].T + dec[2 * i + 1]
        dec_cache.append((g_in, a))
        g_in = lrelu(a) if i < n_dec - 1 else a
    diff = g_in - x  # x_hat - x
    N, D = x.shape
    Z = mu.shape[1]
    recon = float(np.mean(diff * diff))
    kl = float(np.mean(0.5 * (std * std + mu * mu - 1) - np.log(std)))  # KL(q || N(0, 1))
    # backward
    grads: list[np.ndarray] = [np.empty(0)] * len(params)
    g = diff * (2.0 / (N * D))
    for i in range(n_dec - 1, -1, -1):
        h_in, a = dec_cache[i]
        if i < n_dec - 1:
            g = lrelu_back(g, a)
        grads[2 * n + 4 + 2 * i], grads[2 * n + 5 + 2 * i] = g.T @ h_in, g.sum(0)
        g = g @ dec[2 * i]
    c = beta / (N * Z)
    g_mu = g + c * mu
    g_std = g * eps + c * (std - 1 / std)
    g_spre = np.where(big, g_std, g_std / (1 + np.exp(-np.minimum(s_pre, 20))))  # sigmoid
    grads[2 * n], grads[2 * n + 1] = g_mu.T @ h, g_mu.sum(0)
    grads[2 * n + 2], grads[2 * n + 3] = g_spre.T @ h, g_spre.sum(0)
    g = g_mu @ mean[0] + g_spre @ std_l[0]
    for i in range(n - 1, -1, -1):
        h_in, a = enc_cache[i]
        g = lrelu_back(g, a)
        grads[2 * i], grads[2 * i + 1] = g.T @ h_in, g.sum(0)
        if i > 0:
            g = g @ enc[2 * i]
    return recon + beta * kl, recon, kl, grads


# ----------------------------------------------------------------------------------------------
# Modules
# ----------------------------------------------------------------------------------------------
def _softplus_head(n_in: int, n_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(n_in, n_out), nn.Softplus())


class VAE(nn.Module):
    """§B1: D -> 40 -> 20 (LReLU), mean linear 20 -> 5, std Softplus(linear 20 -> 5); decoder
    5 -> 20 -> 40 (LReLU) -> linear D. Prior N(0, I)."""

    def __init__(self, dim: int, hidden: tuple[int, ...] = (40, 20), latent: int = 5) -> None:
        super().__init__()
        self.encoder = mlp([dim, *hidden], "leaky_relu", last_activation=True)
        self.mean = head(hidden[-1], latent, None)
        self.std = _softplus_head(hidden[-1], latent)  # no epsilon (as published)
        self.decoder = mlp([latent, *reversed(hidden), dim], "leaky_relu", last_activation=False)

    def posterior(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """x (..., D) -> mean, std (..., Z)."""
        h = self.encoder(x)
        return self.mean(h), self.std(h)

    def decode(self, z: Tensor) -> Tensor:
        """z (..., Z) -> (..., D)."""
        return self.decoder(z)

    def forward(self, x: Tensor, generator: torch.Generator | None = None
                ) -> tuple[Tensor, Tensor, Tensor]:
        """One reparameterised sample: x (N, D) -> x_hat (N, D), mean, std (N, Z)."""
        mu, std = self.posterior(x)
        z = reparameterize(mu, std, 1, generator)[0]
        return self.decode(z), mu, std


class TDM(nn.Module):
    """§B1 temporal dynamics model of one agent.

    [first frame (F), one-hot (A)] -> LSTM(F + A -> 42) -> tanh -> d-distribution (mean linear
    42 -> 5, std Softplus(linear 42 -> 5) + 1e-4) -> decoder (linear 5 -> 5, Tanh, linear
    5 -> 5, Tanh) -> z-distribution (mean linear 5 -> 5, std Softplus(linear 5 -> 5) + 1e-4).
    """

    def __init__(self, frame_dim: int, num_actions: int, hidden: int = 42, latent: int = 5,
                 std_floor: float = 1e-4) -> None:
        super().__init__()
        self.std_floor = std_floor
        self.lstm = FastLSTM(frame_dim + num_actions, hidden)
        self.d_mean = nn.Linear(hidden, latent)
        self.d_std = _softplus_head(hidden, latent)
        self.decoder = nn.Sequential(nn.Linear(latent, latent), nn.Tanh(),
                                     nn.Linear(latent, latent), nn.Tanh())
        self.z_mean = nn.Linear(latent, latent)
        self.z_std = _softplus_head(latent, latent)

    def _d(self, out: Tensor) -> tuple[Tensor, Tensor]:
        feat = torch.tanh(out)  # the second squashing after the LSTM's own output tanh
        return self.d_mean(feat), self.d_std(feat) + self.std_floor

    def encode(self, u: Tensor, state: State | None = None) -> tuple[Tensor, Tensor, State]:
        """u (K, F + A) from a zero (or given) state -> d mean, d std (K, Z), final state."""
        out, state = self.lstm(u, state)
        return (*self._d(out), state)

    def decode(self, d: Tensor) -> tuple[Tensor, Tensor]:
        """d (..., Z) -> z mean, z std (..., Z)."""
        h = self.decoder(d)
        return self.z_mean(h), self.z_std(h) + self.std_floor

    def step(self, u_t: Tensor, state: State) -> tuple[Tensor, State]:
        """Online step without autograd: u_t (F + A,) -> d mean (Z,), new state."""
        state = self.lstm.step(u_t, state)
        with torch.no_grad():
            return self._d(state[0])[0], state


class HRIDynamics(nn.Module):
    """§B1 HRI dynamics: [robot frame (J), one-hot (A), tdm_1 d-mean (Z)] -> LSTM(-> 42) ->
    linear 42 -> 40, Tanh, linear 40 -> 40, Tanh -> mean linear 40 -> 5, std Softplus(linear
    40 -> 5) + 1e-4 (a prediction of the robot VAE latent)."""

    def __init__(self, robot_frame: int, num_actions: int, latent: int = 5, hidden: int = 42,
                 linear: int = 40, std_floor: float = 1e-4) -> None:
        super().__init__()
        self.std_floor = std_floor
        self.lstm = FastLSTM(robot_frame + num_actions + latent, hidden)
        self.body = nn.Sequential(nn.Linear(hidden, linear), nn.Tanh(),
                                  nn.Linear(linear, linear), nn.Tanh())
        self.z_mean = nn.Linear(linear, latent)
        self.z_std = _softplus_head(linear, latent)

    def _z(self, out: Tensor) -> tuple[Tensor, Tensor]:
        h = self.body(out)
        return self.z_mean(h), self.z_std(h) + self.std_floor

    def forward(self, u: Tensor, state: State | None = None) -> tuple[Tensor, Tensor, State]:
        """u (K, J + A + Z) teacher-forced, whole sequence -> z mean, z std (K, Z), state."""
        out, state = self.lstm(u, state)
        return (*self._z(out), state)

    def step(self, u_t: Tensor, state: State) -> tuple[Tensor, State]:
        """Online step without autograd: u_t (J + A + Z,) -> z mean (Z,), new state."""
        state = self.lstm.step(u_t, state)
        with torch.no_grad():
            return self._z(state[0])[0], state


# ----------------------------------------------------------------------------------------------
# Inputs
# ----------------------------------------------------------------------------------------------
def one_hot(action: int, num_actions: int, n: int, dtype: torch.dtype = torch.float32) -> Tensor:
    """(n, A) rows of the action's one-hot."""
    out = torch.zeros(n, num_actions, dtype=dtype)
    out[:, action] = 1.0
    return out


def first_frames(frames: Tensor, count: int, start: int = 0) -> Tensor:
    """The first frame of each of ``count`` consecutive windows starting at frame ``start``.

    frames (T, F) per-frame features -> (count, F) = frames[start : start + count]. Human window
    k starts at frame k (start 0); the partner's / robot's target window k at k + w (start w).
    """
    if start + count > len(frames):
        raise ValueError(f"{count} windows from frame {start} need {start + count} frames, "
                         f"got {len(frames)}")
    return frames[start : start + count]


def tdm_inputs(frames: Tensor, action: int, num_actions: int, count: int, start: int = 0
               ) -> Tensor:
    """TDM input (count, F + A) = [first frame of window k, one-hot] (§B1)."""
    f = first_frames(frames, count, start)
    return torch.cat([f, one_hot(action, num_actions, count, f.dtype)], dim=1)


# ----------------------------------------------------------------------------------------------
# The model
# ----------------------------------------------------------------------------------------------
def _init_seed(seed: int, name: str) -> int:
    """A per-module init seed, so a module's initial weights do not depend on which others exist."""
    code = [ord(ch) for ch in name]
    return int(np.random.SeedSequence([seed, 7, *code]).generate_state(1, np.uint64)[0] >> 1)


class Buetepage(nn.Module):
    """Human VAE, tdm_1, tdm_2 and, for HRI, the robot VAE and the HRI dynamics (§B1)."""

    MODULES = ("human_vae", "tdm_1", "tdm_2", "robot_vae", "hri")

    def __init__(self, cfg: BuetepageConfig, seed: int | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        c = cfg
        builders = {
            "human_vae": lambda: VAE(c.input_dim, c.hidden, c.latent_dim),
            "tdm_1": lambda: TDM(c.human_frame, c.num_actions, c.lstm_hidden, c.latent_dim,
                                 c.std_floor),
            "tdm_2": lambda: TDM(c.partner_frame, c.num_actions, c.lstm_hidden, c.latent_dim,
                                 c.std_floor),
            "robot_vae": lambda: VAE(c.target_dim, c.hidden, c.latent_dim),
            "hri": lambda: HRIDynamics(c.robot_frame, c.num_actions, c.latent_dim,
                                       c.lstm_hidden, c.hri_hidden, c.std_floor),
        }
        wanted = ["human_vae", "tdm_1"]
        if c.partner != "none":
            wanted.append("tdm_2")
        if c.kind == "hri":
            wanted += ["robot_vae", "hri"]
        for name in self.MODULES:
            module = None
            if name in wanted:
                if seed is None:
                    module = builders[name]()
                else:
                    with torch.random.fork_rng(devices=[]):
                        torch.manual_seed(_init_seed(seed, name))
                        module = builders[name]()
            setattr(self, name, module)

    def set_lstm_backend(self, backend: str) -> None:
        for m in self.modules():
            if isinstance(m, FastLSTM):
                m.backend = backend  # type: ignore[assignment]

    # -- online-step interface used by rollout_hri (a stub can provide the same three) --------
    def tdm1_step(self, u_t: Tensor, state: State | None) -> tuple[Tensor, State]:
        """u_t (F + A,) human first frame + one-hot -> tdm_1's d-mean (Z,), state."""
        return self.tdm_1.step(u_t, state if state is not None else self.tdm_1.lstm.zero_state())

    def hri_step(self, u_t: Tensor, state: State | None) -> tuple[Tensor, State]:
        """u_t (J + A + Z,) -> the HRI dynamics' z mean (Z,), state."""
        assert self.hri is not None
        return self.hri.step(u_t, state if state is not None else self.hri.lstm.zero_state())

    def decode_robot(self, z: Tensor) -> Tensor:
        """z (Z,) -> robot window (w J,)."""
        assert self.robot_vae is not None
        with torch.no_grad():
            return self.robot_vae.decode(z)

    # -- test procedures ------------------------------------------------------------------------
    @torch.no_grad()
    def predict_hhi(self, human: Tensor, action: int, count: int) -> Tensor:
        """test_tdm (§B3): tdm_1's LSTM from a zero state over agent 1's first frames + label,
        d_t = mean; z2_t = tdm_2's decoder mean of d_t (cross-agent); x2_t = human VAE decoder.

        human (T, F) per-frame features of agent 1 -> (count, w F) predicted windows of agent 2.
        """
        u = tdm_inputs(human, action, self.cfg.num_actions, count)
        d_mu, _, _ = self.tdm_1.encode(u)
        z_mu, _ = self.tdm_2.decode(d_mu)
        return self.human_vae.decode(z_mu)


class StepModel(Protocol):
    """What ``rollout_hri`` needs (``Buetepage`` or a test stub)."""

    def tdm1_step(self, u_t: Tensor, state: Any) -> tuple[Tensor, Any]: ...

    def hri_step(self, u_t: Tensor, state: Any) -> tuple[Tensor, Any]: ...

    def decode_robot(self, z: Tensor) -> Tensor: ...


@torch.no_grad()
def rollout_hri(model: StepModel, human: Tensor, robot: Tensor, action: int, num_actions: int,
                count: int, window: int = 5) -> Tensor:
    """test_hri (§B3): step through the windows carrying both LSTM states (zero at the start).

    human (T, F), robot (T, J) per-frame features. At window t: d_t = tdm_1's d-mean of
    [human frame t, one-hot]; the robot frame fed to the HRI dynamics is the GROUND-TRUTH first
    frame of target window 0 (robot frame w) at t = 0 and afterwards the first frame of the
    PREVIOUS predicted window (one frame behind what teacher forcing feeds in training);
    z_t = its mean, decoded by the robot VAE. Returns (count, w J).
    """
    J = robot.shape[1]
    u_h = tdm_inputs(human, action, num_actions, count)  # (count, F + A)
    label = one_hot(action, num_actions, 1, robot.dtype)[0]  # (A,)
    prev = first_frames(robot, 1, window)[0] if count > 0 else robot.new_zeros(J)  # (J,)
    st_tdm = st_hri = None
    out = []
    for t in range(count):
        d_t, st_tdm = model.tdm1_step(u_h[t], st_tdm)  # (Z,)
        z_t, st_hri = model.hri_step(torch.cat([prev, label, d_t]), st_hri)  # (Z,)
        x_t = model.decode_robot(z_t)  # (w J,)
        out.append(x_t)
        prev = x_t[:J]  # frame t + w as predicted; next step's robot input
    return torch.stack(out) if out else robot.new_zeros(0, window * J)


__all__ = ["TDM", "VAE", "Buetepage", "BuetepageConfig", "HRIDynamics", "hri_loss",
           "jsd_term", "normal_density", "one_hot", "rollout_hri", "tdm_inputs", "tdm_kl",
           "tdm_loss", "vae_loss", "vae_loss_grads"]
