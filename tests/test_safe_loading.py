"""Reading upstream files never executes code from them."""

from __future__ import annotations

import io
import os
import pickle
import zipfile

import numpy as np
import pytest

from moveint.datasets import load
from moveint.datasets.safe_npz import load_npz
from moveint.errors import UnsafeFileError


class _RunsCommand:
    def __init__(self, cmd):
        self.cmd = cmd

    def __reduce__(self):
        return (os.system, (self.cmd,))


class _WritesFile:
    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (exec, (f"open({str(self.path)!r}, 'w').write('pwned')",))


def _npz_with_pickled(path, payload, key="train_data"):
    """An .npz whose member is an object-dtype .npy carrying ``payload`` as its pickle body."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": "|O", "fortran_order": False, "shape": (1,)})
    pickle.dump(payload, buf, protocol=2)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr(key + ".npy", buf.getvalue())
        b2 = io.BytesIO()
        np.save(b2, np.zeros(1))
        z.writestr("train_labels.npy", b2.getvalue())


@pytest.mark.parametrize("maker", ["command", "file"])
def test_malicious_pickle_is_rejected_and_nothing_runs(tmp_path, maker):
    marker = tmp_path / "marker"
    payload = (_RunsCommand(f"touch {marker}") if maker == "command" else _WritesFile(marker))
    path = tmp_path / "traj_data.npz"
    _npz_with_pickled(path, [payload])
    with pytest.raises(UnsafeFileError, match=str(path)):
        load_npz(path)
    assert not marker.exists()
    # the same file through the dataset entry point
    (tmp_path / "nuisi").mkdir()
    _npz_with_pickled(tmp_path / "nuisi" / "traj_data.npz", [payload])
    with pytest.raises(UnsafeFileError, match="traj_data.npz"):
        load("nuisi-hhi", "train", tmp_path)
    assert not marker.exists()
    # sanity: the payload really is live under a plain unpickler
    if maker == "file":
        pickle.loads(pickle.dumps(payload))
        assert marker.exists()


def test_non_array_objects_are_rejected(tmp_path):
    path = tmp_path / "dict.npz"
    _npz_with_pickled(path, np.array([{"a": 1}], dtype=object))
    with pytest.raises(UnsafeFileError, match="not a numeric array"):
        load_npz(path)


def test_plain_object_arrays_round_trip(tmp_path):
    a = np.empty(2, dtype=object)
    a[:] = [np.arange(6.0).reshape(3, 2), np.ones((4, 2))]
    np.savez_compressed(tmp_path / "ok.npz", data=a, labels=np.array([0.0, 1.0]),
                        names=np.array(["Hip", "Ab"]))
    out = load_npz(tmp_path / "ok.npz")
    np.testing.assert_array_equal(out["data"][0], a[0])
    np.testing.assert_array_equal(out["data"][1], a[1])
    assert list(out["names"]) == ["Hip", "Ab"]


def test_corrupt_archive_names_file(tmp_path):
    path = tmp_path / "broken.npz"
    path.write_bytes(b"not a zip")
    with pytest.raises(Exception, match="broken.npz"):
        load_npz(path)


@pytest.mark.parametrize("where", [0.3, 0.6])
def test_damaged_member_of_a_valid_archive_names_file_and_array(tmp_path, where):
    """Bytes zeroed inside a compressed plain array: a DataError, not a zlib/zip traceback."""
    from moveint.errors import DataError

    path = tmp_path / "demos.npz"
    np.savez_compressed(path, human=np.random.default_rng(0).normal(size=(400, 50)))
    raw = bytearray(path.read_bytes())
    at = int(len(raw) * where)
    raw[at:at + 40] = bytes(40)
    path.write_bytes(bytes(raw))
    with pytest.raises(DataError, match=r"demos\.npz\[human\]: damaged array"):
        load_npz(path)
