"""Put the policy on a robot: streaming runtime, original checkpoints, ONNX export.

``ReactivePolicy.from_run(run_dir, backend=...)`` turns a run directory into a per-frame
controller (see ``docs/runtime.md``). ``import_checkpoint`` converts a checkpoint of the original
MoVEInt code into a run directory; ``export_onnx`` writes a one-step ONNX model.
"""

from moveint.runtime.conventions import (
    PEPPER_RIGHT_ARM_LIMITS,
    ObservationError,
    RateConvention,
    offline_resample_step,
    rate_convention,
    save_limits,
)
from moveint.runtime.plausibility import ConventionWarning
from moveint.runtime.policy import BACKENDS, PolicyOptions, ReactivePolicy, StepResult, TimingWarning
from moveint.runtime.skeleton import JOINTS as SKELETON_JOINTS
from moveint.runtime.skeleton import BodyFrame


def export_onnx(*args, **kwargs):  # noqa: ANN002, ANN003, ANN201 - lazy: needs torch + onnx
    """See ``moveint.runtime.export.export_onnx``."""
    from moveint.runtime.export import export_onnx as _export

    return _export(*args, **kwargs)


def import_checkpoint(*args, **kwargs):  # noqa: ANN002, ANN003, ANN201 - lazy: needs torch
    """See ``moveint.runtime.original.import_checkpoint``."""
    from moveint.runtime.original import import_checkpoint as _import

    return _import(*args, **kwargs)


__all__ = ["BACKENDS", "PEPPER_RIGHT_ARM_LIMITS", "SKELETON_JOINTS", "BodyFrame",
           "ConventionWarning", "ObservationError", "PolicyOptions", "RateConvention",
           "ReactivePolicy", "StepResult", "TimingWarning",
           "export_onnx", "import_checkpoint", "offline_resample_step", "rate_convention",
           "save_limits"]
