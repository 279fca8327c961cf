"""Read the upstream ``traj_data.npz`` files without executing code from them.

The upstream files store ragged trajectories as numpy *object* arrays, which ``np.save``
writes with pickle. ``np.load(allow_pickle=True)`` would run any callable the file names.
Here the pickle stream is read by an unpickler that can only build numpy arrays, dtypes and
plain numbers; anything else (``os.system``, ``builtins.eval``, custom classes, ...) is
rejected before it can run, with an error that names the file.
"""

from __future__ import annotations

import io
import pickle
import zipfile
import zlib
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
from numpy.lib import format as npformat

from moveint.errors import DataError, UnsafeFileError

# The only globals a pickled numpy array (object arrays of float arrays included) needs.
_ALLOWED_GLOBALS = {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("_codecs", "encode"),  # pickle protocol 2 spells bytes as encode(str, 'latin1'); pure
}
_NUMERIC_KINDS = "biuf"  # bool, int, uint, float
_PLAIN_KINDS = _NUMERIC_KINDS + "US"  # ... and fixed-width strings (joint names)


class _ArrayOnlyUnpickler(pickle.Unpickler):
    def __init__(self, file: io.BufferedIOBase, source: str) -> None:
        super().__init__(file)
        self._source = source

    def find_class(self, module: str, name: str) -> Any:  # the pickle protocol's hook
        if (module, name) in _ALLOWED_GLOBALS:
            return super().find_class(module, name)
        raise UnsafeFileError(
            f"{self._source}: refusing to load: the file asks to build '{module}.{name}', "
            "which is not a numpy array. Only numeric arrays are accepted; re-download the "
            "file with `moveint data download NAME` if it should be an upstream data file."
        )

    def persistent_load(self, pid: Any) -> NoReturn:  # the pickle protocol's hook
        raise UnsafeFileError(f"{self._source}: refusing to load a persistent pickle id")


def _check_numeric(value: object, source: str) -> np.ndarray:
    """Accept numeric/string arrays and object arrays of numeric arrays, numbers or strings."""
    if isinstance(value, np.ndarray) and value.dtype.kind in _PLAIN_KINDS:
        return value
    if isinstance(value, np.ndarray) and value.dtype.kind == "O":
        for i, item in enumerate(value.flat):
            if isinstance(item, (int, float, str, np.integer, np.floating, np.bool_, np.str_)):
                continue
            if isinstance(item, np.ndarray) and item.dtype.kind in _PLAIN_KINDS:
                continue
            raise UnsafeFileError(
                f"{source}: element {i} is a {type(item).__name__}, not a numeric array; "
                "only numeric arrays and numbers are accepted."
            )
        return value
    raise UnsafeFileError(
        f"{source}: holds a {type(value).__name__} of dtype "
        f"{getattr(value, 'dtype', '?')}; only numeric arrays are accepted."
    )


def _read_npy(fp: io.BufferedIOBase, source: str) -> np.ndarray:
    version = npformat.read_magic(fp)
    if version == (1, 0):
        shape, fortran, dtype = npformat.read_array_header_1_0(fp)
    elif version in ((2, 0), (3, 0)):
        shape, fortran, dtype = npformat.read_array_header_2_0(fp)
    else:  # pragma: no cover - numpy only writes 1.0-3.0
        raise DataError(f"{source}: unsupported .npy format version {version}")
    if dtype.hasobject:
        try:
            value = _ArrayOnlyUnpickler(fp, source).load()
        except UnsafeFileError:
            raise
        except Exception as exc:  # corrupt stream, truncated file, ...
            raise DataError(f"{source}: cannot read the pickled array ({exc})") from exc
        return _check_numeric(value, source)
    if dtype.kind not in _PLAIN_KINDS:
        raise UnsafeFileError(f"{source}: dtype {dtype} is not a numeric or string array")
    count = int(np.prod(shape)) if shape else 1
    data = fp.read(count * dtype.itemsize)
    if len(data) != count * dtype.itemsize:
        raise DataError(f"{source}: truncated array (expected {count} values of {dtype})")
    arr = np.frombuffer(data, dtype=dtype, count=count)
    return arr.reshape(shape, order="F" if fortran else "C").copy()


def load_npz(path: str | Path) -> dict[str, np.ndarray]:
    """Load every array of an ``.npz`` file safely; object arrays may hold only numeric arrays.

    Raises ``UnsafeFileError`` for any content that is not a numeric array (naming the file and
    the offending global), ``DataError`` for a corrupt archive.
    """
    path = Path(path)
    out: dict[str, np.ndarray] = {}
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise DataError(
            f"{path}: not a readable .npz archive ({exc}). A registered dataset's file: "
            "re-download it with `moveint data download NAME`; your own demonstrations: write "
            "them with `moveint data from-csv` or moveint.datasets.save_demos."
        ) from exc
    with archive:
        for member in archive.namelist():
            key = member[:-4] if member.endswith(".npy") else member
            try:
                with archive.open(member) as fp:
                    out[key] = _read_npy(fp, f"{path}[{key}]")  # type: ignore[arg-type]
            except DataError:  # also UnsafeFileError: already names the file and the array
                raise
            except (zlib.error, zipfile.BadZipFile, EOFError, ValueError, OSError) as exc:
                # a damaged member (bad CRC, broken deflate stream, bad .npy header)
                raise DataError(f"{path}[{key}]: damaged array in the archive ({exc}); "
                                "re-download or re-write the file.") from exc
    return out
