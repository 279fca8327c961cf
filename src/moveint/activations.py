"""Names and constants of the element-wise activations every layer of the package understands.

Torch-free on purpose: the models (``models.blocks``) map a name to a ``torch.nn`` module, the
streaming runtime (``runtime.kernels``) evaluates the same function in numba / numpy without
PyTorch. The original MoVEInt code takes ``getattr(torch.nn, args.activation)()``, so a
checkpoint names its activation by the ``torch.nn`` class name ("LeakyReLU", "Tanh", ...);
:func:`canonical` accepts that spelling as well as ours ("leaky_relu"). The constants are
``torch.nn``'s defaults, which are what such a checkpoint was trained with.
"""

from __future__ import annotations

# our name -> torch.nn class name; all parameter-free (PReLU learns its slope: not supported)
TORCH_NAMES = {
    "leaky_relu": "LeakyReLU", "relu": "ReLU", "relu6": "ReLU6", "tanh": "Tanh",
    "sigmoid": "Sigmoid", "elu": "ELU", "celu": "CELU", "selu": "SELU", "gelu": "GELU",
    "silu": "SiLU", "mish": "Mish", "softplus": "Softplus", "softsign": "Softsign",
    "hardtanh": "Hardtanh",
}
NAMES = tuple(TORCH_NAMES)

LEAKY_SLOPE = 0.01  # nn.LeakyReLU(negative_slope=0.01)
ELU_ALPHA = 1.0  # nn.ELU(alpha=1.0); nn.CELU(alpha=1.0) is then the same function
SELU_ALPHA = 1.6732632423543772848170429916717  # nn.SELU's fixed constants
SELU_SCALE = 1.0507009873554804934193349852946
SOFTPLUS_THRESHOLD = 20.0  # nn.Softplus(beta=1, threshold=20): linear above it

_LOOKUP = {k.replace("_", ""): k for k in TORCH_NAMES}


def canonical(name: str) -> str:
    """``"LeakyReLU"`` / ``"leaky_relu"`` / ``"leakyrelu"`` -> ``"leaky_relu"``; ValueError if unknown."""
    key = str(name).strip().lower().replace("_", "")
    if key in _LOOKUP:
        return _LOOKUP[key]
    if key == "prelu":
        raise ValueError("activation 'PReLU' learns its negative slope, which moveint's models and "
                         "runtime do not carry; retrain with 'LeakyReLU' (its fixed-slope form)")
    raise ValueError(f"unknown activation '{name}'; choose one of "
                     f"{', '.join(f'{k} ({v})' for k, v in TORCH_NAMES.items())}")
