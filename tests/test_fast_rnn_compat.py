"""FastGRU and FastLSTM are drop-in replacements for nn.GRU / nn.LSTM (one layer)."""

import pytest
import torch

from moveint.models.fast_gru import FastGRU
from moveint.models.fast_lstm import FastLSTM

PAIRS = [(FastGRU, torch.nn.GRU), (FastLSTM, torch.nn.LSTM)]


@pytest.mark.parametrize(("fast_cls", "ref_cls"), PAIRS)
def test_same_init(fast_cls, ref_cls) -> None:
    torch.manual_seed(123)
    ref = ref_cls(22, 42)
    torch.manual_seed(123)
    fast = fast_cls(22, 42)
    assert list(fast.state_dict()) == list(ref.state_dict())
    for k, v in ref.state_dict().items():
        assert torch.equal(fast.state_dict()[k], v), k


@pytest.mark.parametrize(("fast_cls", "ref_cls"), PAIRS)
def test_state_dict_round_trip(fast_cls, ref_cls) -> None:
    for src, dst in [(ref_cls(7, 5), fast_cls(7, 5)), (fast_cls(7, 5), ref_cls(7, 5))]:
        dst.load_state_dict(src.state_dict())  # strict: same keys and shapes
        for k, v in src.state_dict().items():
            assert torch.equal(dst.state_dict()[k], v), k
