"""MoVEInt module: shapes for every dataset config, determinism, weights round trip."""

from __future__ import annotations

import pytest
import torch

from moveint.datasets import registry
from moveint.models import MoVEInt, MoVEIntConfig
from moveint.training import checkpoint as ck


@pytest.mark.parametrize("name", registry.names())
def test_shapes_for_every_dataset(name):
    info = registry.info(name)
    cfg = MoVEIntConfig.for_dataset(info)
    assert (cfg.input_dim, cfg.target_dim) == (info.input_dim, info.target_dim)
    if name == "handover-hhi":
        assert cfg.hidden == (80, 40) and cfg.latent_dim == 10
    else:
        assert cfg.hidden == (40, 20) and cfg.latent_dim == 5
    model = MoVEInt(cfg)
    K = 13
    x, y = torch.randn(K, info.input_dim), torch.randn(K, info.target_dim)
    terms = model.loss(x, y)
    assert terms.total.shape == () and torch.isfinite(terms.total)
    out = model.predict(x, components=True)
    n, z = cfg.num_components, cfg.latent_dim
    assert out["robot"].shape == (K, info.target_dim)
    assert out["alpha"].shape == (K, n)
    torch.testing.assert_close(out["alpha"].sum(-1), torch.ones(K))
    assert out["components"].shape == (K, n, info.target_dim)
    assert out["h"].shape == (n * z,)


def test_state_dict_keys_follow_original_layout():
    keys = set(MoVEInt(MoVEIntConfig(90, 20)).state_dict())
    for k in ["human_encoder.human_encoder.0.weight", "human_encoder.human_encoder.2.weight",
              "human_encoder.human_mean.0.weight", "human_encoder.human_logstd.0.weight",
              "human_encoder.human_rnn.weight_ih_l0", "human_encoder.human_rnn.bias_hh_l0",
              "human_encoder.segment_logits.0.weight", "robot_encoder.0.weight",
              "robot_encoder.2.weight", "robot_mean.0.weight", "robot_std.0.weight",
              "robot_decoder.0.weight", "robot_decoder.2.weight", "robot_decoder.4.weight"]:
        assert k in keys


def test_online_prediction_carries_state():
    """Predicting windows in two chunks with the carried GRU state equals one pass."""
    torch.manual_seed(0)
    model = MoVEInt(MoVEIntConfig(90, 20))
    x = torch.randn(30, 90)
    full = model.predict(x)
    a = model.predict(x[:11])
    b = model.predict(x[11:], h0=a["h"])
    torch.testing.assert_close(torch.cat([a["robot"], b["robot"]]), full["robot"])


def test_same_seed_same_loss_and_weights():
    def run(seed):
        torch.manual_seed(seed)
        model = MoVEInt(MoVEIntConfig(90, 20))
        opt = torch.optim.AdamW(model.parameters(), lr=5e-4)
        x, y = torch.randn(40, 90, generator=torch.Generator().manual_seed(1)), torch.randn(
            40, 20, generator=torch.Generator().manual_seed(2))
        g = torch.Generator().manual_seed(seed)
        for _ in range(3):
            loss = model.loss(x, y, g).total
            opt.zero_grad()
            loss.backward()
            opt.step()
        return loss.item(), model.state_dict()
    l1, s1 = run(0)
    l2, s2 = run(0)
    l3, _ = run(1)
    assert l1 == l2 and l1 != l3
    assert all(torch.equal(s1[k], s2[k]) for k in s1)


def test_temporal_reduction_setting_reaches_the_loss():
    from dataclasses import replace

    from moveint.errors import ConfigError
    from moveint.models import losses

    torch.manual_seed(0)
    paper = MoVEInt(MoVEIntConfig(90, 20))
    orig = MoVEInt(replace(paper.cfg, temporal_reduction="original"))
    orig.load_state_dict(paper.state_dict())
    x = torch.randn(30, 90, generator=torch.Generator().manual_seed(1))
    y = torch.randn(30, 20, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        a = paper.loss(x, y, torch.Generator().manual_seed(3))
        b = orig.loss(x, y, torch.Generator().manual_seed(3))
    assert a.recon_vae == b.recon_vae and a.kl == b.kl  # same weights and noise: only L_sep moves
    with torch.no_grad():
        mdn = orig.human_encoder(x)
        want = losses.separation_loss(mdn.mu, mdn.alpha, "original").mean()
    torch.testing.assert_close(b.sep, want)
    assert abs((a.sep - b.sep).item()) > 1e-4
    with pytest.raises(ConfigError, match="temporal_reduction"):
        MoVEIntConfig(90, 20, temporal_reduction="sum")


def test_safetensors_round_trip_bitwise(tmp_path):
    torch.manual_seed(0)
    model = MoVEInt(MoVEIntConfig(90, 35)).eval()
    x = torch.randn(25, 90)
    before = model.predict(x, components=True)
    ck.save_weights(tmp_path / "w.safetensors", model.state_dict())
    again = MoVEInt(MoVEIntConfig(90, 35)).eval()
    again.load_state_dict(ck.load_weights(tmp_path / "w.safetensors"))
    after = again.predict(x, components=True)
    for k in before:
        assert torch.equal(before[k], after[k]), k
    cfg = MoVEIntConfig.from_dict(MoVEIntConfig(90, 35).to_dict())
    assert cfg == MoVEIntConfig(90, 35)
    with pytest.raises(ValueError, match="unknown"):
        MoVEIntConfig.from_dict({**cfg.to_dict(), "bogus": 1})
