"""Exceptions with messages meant for users: each names the file or value and the fix."""

from __future__ import annotations

import os
import sys
import warnings

_PACKAGE = os.path.dirname(os.path.abspath(__file__)) + os.sep


class MoveintError(Exception):
    """Base class of every error moveint raises on purpose."""


class DataError(MoveintError, ValueError):
    """A data file or array is missing, malformed, or unsafe."""


class DataNotFoundError(DataError, FileNotFoundError):
    """A dataset file is not present in any of the searched directories."""


class UnsafeFileError(DataError):
    """A file would need to execute code (or build non-array objects) to be loaded."""


class DownloadError(MoveintError, OSError):
    """A download failed or its checksum did not match."""


class CheckpointError(MoveintError, ValueError):
    """A checkpoint or run directory is missing, malformed, or belongs to another dataset."""


class TrainingDivergedError(MoveintError, FloatingPointError):
    """A training loss became NaN or infinite; the run keeps its last finite epoch."""


class ConfigError(MoveintError, ValueError):
    """A setting does not fit the dataset or the method (e.g. a wiring only the paper's data has)."""


class MoveintWarning(UserWarning):
    """Base class of every warning moveint issues on purpose (filter them with this class)."""


class UnpublishedDataWarning(MoveintWarning):
    """A file at a registered dataset's path is not byte for byte the published one."""


class DataChangedWarning(MoveintWarning):
    """The data file read is not byte for byte the one a run was trained on."""


def damaged_run_file(path: object, exc: BaseException) -> CheckpointError:
    """The error for a run's weights or arrays file that exists but cannot be read."""
    return CheckpointError(f"{path}: damaged, it cannot be read ({exc}); an incomplete copy or a "
                           "full disk leaves this. Copy the run directory again, or train the run "
                           "again into a new --out")


def warn(message: str, category: type[Warning]) -> None:
    """``warnings.warn`` pointed at the first frame outside moveint: the user's own call,
    whichever path inside the package led here (a fixed ``stacklevel`` is right for one path only)."""
    frame, level = sys._getframe(1), 2  # level 2: the caller of this function
    while frame is not None and frame.f_code.co_filename.startswith(_PACKAGE):
        frame, level = frame.f_back, level + 1
    warnings.warn(message, category, stacklevel=level)

