"""`moveint data from-csv`: a folder of CSV recordings -> a demonstrations file that trains."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import moveint.datasets as mds
from moveint.cli import main
from moveint.datasets.csv_demos import csv_to_demos, read_csv
from moveint.errors import DataError, MoveintWarning

JOINTS = ["shoulder", "elbow", "wrist"]
ROBOT = ["j1", "j2", "j3", "j4"]


def _recording(T: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    human = np.cumsum(rng.normal(0, 0.01, (T, 9)), axis=0)
    robot = np.cumsum(rng.normal(0, 0.02, (T, 4)), axis=0)
    return human, robot


def _write(path: Path, human: np.ndarray, robot: np.ndarray, sep: str = ",", spell: str = "_",
           bom: bool = False) -> None:
    cols = ["time"] + [f"{j}{spell}{c}" for j in JOINTS for c in "xyz"] + ROBOT
    lines = [sep.join(cols)]
    for t in range(len(human)):
        values = [f"{t / 30:.4f}", *(repr(float(v)) for v in (*human[t], *robot[t]))]
        lines.append(sep.join(values))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(("\ufeff" if bom else "") + "\n".join(lines) + "\n", encoding="utf-8")


def _folder(root: Path, split_folders: bool = True) -> dict[tuple[str, str], list]:
    """wave: 3 train + 1 test files, point: 2 + 1; returns (split, action) -> recordings."""
    made: dict[tuple[str, str], list] = {}
    seed = 0
    for action, (n_train, n_test) in {"wave": (3, 1), "point": (2, 1)}.items():
        for split, n in (("train", n_train), ("test", n_test)):
            for k in range(n):
                seed += 1
                rec = _recording(40 + seed, seed)
                if split_folders:
                    path = root / split / action / f"take{k}.csv"
                else:  # one folder per action, test = the last files in name order
                    path = root / action / f"{'a' if split == 'train' else 'z'}{k}.csv"
                _write(path, *rec)
                made.setdefault((split, action), []).append(rec)
    return made


def test_cli_from_csv_then_train(tmp_path, capsys):
    made = _folder(tmp_path / "rec")
    out = tmp_path / "demos.npz"
    assert main(["data", "from-csv", str(tmp_path / "rec"), "--out", str(out), "--name", "lab",
                 "--human-joints", *JOINTS, "--robot-joints", *ROBOT, "--rate", "30"]) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out}" in printed and "[train] 5 trajectories" in printed
    train, test = mds.load(str(out), "train"), mds.load(str(out), "test")
    assert train.info.action_names == ("point", "wave")  # folder names, sorted
    assert train.info.sample_rate == 30 and train.info.input_dim == 90 and train.info.target_dim == 20
    assert [t.action for t in train] == [0, 0, 1, 1, 1] and [t.action for t in test] == [0, 1]
    # the features are built from exactly the CSV values (files of an action in name order)
    human, robot = made[("train", "wave")][2]
    traj = train[4]
    np.testing.assert_array_equal(traj.human[:, :9], human)
    np.testing.assert_allclose(traj.human[1:, 9:], np.diff(human, axis=0), atol=1e-15)
    np.testing.assert_array_equal(traj.robot, robot)
    with pytest.warns(MoveintWarning, match=r"holds out none of \['point'\]: the checkpoint is "
                                            "selected on the other actions only"):
        assert main(["train", "--dataset", str(out), "--out", str(tmp_path / "run"), "--epochs", "1"]) == 0
    assert "lab" in capsys.readouterr().out


def test_test_fraction_takes_the_last_files_and_other_spellings(tmp_path):
    made = _folder(tmp_path / "rec", split_folders=False)
    # another delimiter, a spreadsheet's byte-order mark and 'shoulder.x' spelling
    h, r = made[("test", "wave")][0]
    _write(tmp_path / "rec" / "wave" / "z0.csv", h, r, sep=";", spell=".", bom=True)
    out = csv_to_demos(tmp_path / "rec", tmp_path / "d.npz", name="lab", human_joints=JOINTS,
                       robot_joints=ROBOT, sample_rate=30, test_fraction=0.25,
                       actions=["wave", "point"])
    test = mds.load(str(out), "test")
    assert test.info.action_names == ("wave", "point")
    assert [t.action for t in test] == [0, 1] and len(mds.load(str(out), "train")) == 5
    np.testing.assert_array_equal(test[0].human[:, :9], h)


def test_bad_files_are_named_with_row_and_column(tmp_path):
    root = tmp_path / "rec"
    _folder(root)
    bad = root / "train" / "wave" / "take1.csv"
    kw = dict(name="lab", human_joints=JOINTS, robot_joints=ROBOT, sample_rate=30)
    text = bad.read_text().splitlines()
    cells = text[5].split(",")
    cells[3] = "nan"
    bad.write_text("\n".join(text[:5] + [",".join(cells)] + text[6:]))
    with pytest.raises(DataError, match=r"take1\.csv: row 6, column 'shoulder_z' is nan"):
        csv_to_demos(root, tmp_path / "d.npz", **kw)
    cells[3] = "oops"
    bad.write_text("\n".join(text[:5] + [",".join(cells)] + text[6:]))
    with pytest.raises(DataError, match=r"take1\.csv: row 6, column 'shoulder_z': 'oops' is not a number"):
        csv_to_demos(root, tmp_path / "d.npz", **kw)
    # a stray value in one row would shift every column after it (the time into shoulder_x)
    bad.write_text("\n".join(text[:30] + ["99," + text[30]] + text[31:]))
    with pytest.raises(DataError, match=r"take1\.csv: row 31 has 15 values but the header names 14"):
        csv_to_demos(root, tmp_path / "d.npz", **kw)
    # trailing delimiters (spreadsheet padding) are not values
    bad.write_text("\n".join(text[:1] + [t + ",," for t in text[1:]]))
    read_csv(bad, JOINTS, ROBOT)
    with pytest.raises(DataError, match=r"no column\(s\) hip_x, hip_y, hip_z for human joint 'hip'.*"
                       r"shoulder_x"):
        read_csv(root / "test" / "wave" / "take0.csv", ["hip"], ROBOT)
    _write(bad, *_recording(7, 1))  # 7 frames: fewer than two windows
    with pytest.raises(DataError, match=r"take1\.csv"):
        csv_to_demos(root, tmp_path / "d.npz", **kw)
    assert not (tmp_path / "d.npz").exists()
    only_train = tmp_path / "half"
    (only_train / "train" / "wave").mkdir(parents=True)
    with pytest.raises(DataError, match="no test/ folder"):
        csv_to_demos(only_train, tmp_path / "d.npz", **kw)
    with pytest.raises(DataError, match="give a test fraction"):
        csv_to_demos(root / "train", tmp_path / "d.npz", **kw)


def test_spreadsheet_quirks_and_folder_conventions(tmp_path, capsys):
    """Decimal commas, blank lines, sub-folders, hidden files, natural order, duplicate names."""
    root = tmp_path / "rec"
    recs = {k: _recording(30 + k, k) for k in range(5)}
    for k in (1, 2, 10):  # rec2 must sort before rec10
        _write(root / "wave" / f"rec{k}.csv", *recs[k % 5])
    _write(root / "wave" / "day2" / "rec11.csv", *recs[3])  # a sub-folder of the action
    (root / "wave" / "._rec1.csv").write_bytes(b"\x00\x05macOS resource fork")
    h, r = recs[4]
    _write(root / "point" / "a.csv", h, r)
    # a European export: ';' between fields, decimal commas, CRLF, blank lines
    text = (root / "point" / "a.csv").read_text().replace(",", ";").replace(".", ",")
    (root / "point" / "b.csv").write_text("\r\n".join(text.splitlines()[:20] + ["", ""]
                                                      + text.splitlines()[20:]) + "\r\n\r\n")
    (root / "push").mkdir()  # an action exported with the wrong extension
    (root / "push" / "rec1.txt").write_text("not read")
    with pytest.warns(MoveintWarning, match=r"push: no \.csv files \(found rec1\.txt ...\); "
                                            r"action 'push' is left out"):
        assert main(["data", "from-csv", str(root), "--out", str(tmp_path / "d.npz"), "--name",
                     "lab", "--human-joints", *JOINTS, "--robot-joints", *ROBOT, "--rate", "30",
                     "--test-fraction", "0.4"]) == 0
    out = capsys.readouterr().out
    # natural order of the paths under the action folder: day2/rec11, rec1, rec2, rec10
    assert "test split, wave: wave/rec2.csv, wave/rec10.csv" in out
    assert "test split, point: point/b.csv" in out
    test = mds.load(str(tmp_path / "d.npz"), "test")
    point = [t for t in test if t.action == 0]
    np.testing.assert_allclose(point[0].human[:, :9], h, rtol=1e-12)  # b.csv, read back exactly
    assert len(mds.load(str(tmp_path / "d.npz"), "train")) == 3  # day2/rec11, rec1 and a.csv
    # a duplicated (case-insensitive) column name in a used column is an error, not a guess
    cols = ["shoulder_x", "shoulder_y", "shoulder_z", "elbow_x", "elbow_y", "elbow_z", "wrist_x",
            "wrist_y", "wrist_z", *ROBOT, "Wrist_X"]
    bad = tmp_path / "dup.csv"
    bad.write_text(",".join(cols) + "\n" + ",".join(["0.1"] * len(cols)) + "\n")
    with pytest.raises(DataError, match=r"dup\.csv: the header names column 'wrist_x' 2 times "
                       r"\(columns 7, 14"):
        read_csv(bad, JOINTS, ROBOT)


@pytest.mark.parametrize("encoding", ["utf-16", "utf-16-le", "utf-16-be", "cp1252"])
def test_spreadsheet_encodings(tmp_path, encoding):
    """Excel's 'Unicode text' (UTF-16 with a mark) and older Windows exports read the same."""
    h, r = _recording(20, 3)
    _write(tmp_path / "a.csv", h, r)
    text = (tmp_path / "a.csv").read_text().replace("time", "zeit (\u00e4)", 1)
    (tmp_path / "b.csv").write_bytes(text.encode(encoding))
    got_h, got_r = read_csv(tmp_path / "b.csv", JOINTS, ROBOT)
    np.testing.assert_array_equal(got_h, h)
    np.testing.assert_array_equal(got_r, r)


def test_binary_file_is_named(tmp_path):
    (tmp_path / "x.csv").write_bytes(b"\x00" * 64)
    with pytest.raises(DataError, match=r"x\.csv: not a text CSV file \(it holds NUL bytes\)"):
        read_csv(tmp_path / "x.csv", JOINTS, ROBOT)


def test_delimiter_is_the_one_that_splits_the_header_most(tmp_path):
    human, robot = _recording(40, 3)
    path = tmp_path / "semi.csv"
    _write(path, human, robot, sep=";")
    text = path.read_text().replace("time;", "time, s;", 1)  # a comma inside a column name
    path.write_text(text.replace(".", ","))  # and decimal commas, as such spreadsheets write
    h, r = read_csv(path, JOINTS, ROBOT)
    np.testing.assert_allclose(h, human, rtol=1e-12)
    np.testing.assert_allclose(r, robot, rtol=1e-12)
    _write(path, human, robot, sep=" ")
    with pytest.raises(DataError, match=r"semi\.csv: the header is one column .*seems to use ' '"):
        read_csv(path, JOINTS, ROBOT)


def test_a_time_column_that_disagrees_with_the_rate_is_warned_about(tmp_path):
    """The files' time column says 30 Hz: --rate 100 is warned about (velocities and windows
    would assume 100 Hz), naming the rate to use; 30 Hz, or the column in milliseconds, is not."""
    from moveint.datasets.csv_demos import csv_to_demos
    from moveint.errors import MoveintWarning

    _folder(tmp_path / "d")
    kw = dict(name="d", human_joints=JOINTS, robot_joints=ROBOT)
    with pytest.warns(MoveintWarning, match=r"time columns of 7 of 7 file\(s\) say another frame "
                                            r"rate than --rate 100 Hz: .*take0.csv \(30 Hz\).*"
                                            r"--rate 30"):
        csv_to_demos(tmp_path / "d", tmp_path / "a.npz", sample_rate=100, **kw)
    csv_to_demos(tmp_path / "d", tmp_path / "b.npz", sample_rate=30, **kw)  # no warning
    for f in (tmp_path / "d").rglob("*.csv"):  # the same stamps in milliseconds
        lines = f.read_text().splitlines()
        f.write_text("\n".join([lines[0]] + [f"{float(ln.split(',')[0]) * 1000:.1f},"
                                             + ln.split(",", 1)[1] for ln in lines[1:]]) + "\n")
    csv_to_demos(tmp_path / "d", tmp_path / "c.npz", sample_rate=30, **kw)


def test_millisecond_stamps_at_another_rate_name_the_rate_the_files_have(tmp_path):
    """Stamps in ms at 100 Hz, --rate 30: the warning says 100 Hz (not 0.1 Hz) and --rate 100."""
    from moveint.datasets.csv_demos import _check_rates, stamp_rate

    rate = stamp_rate(np.arange(50) * 10.0)  # ms stamps, 10 ms apart
    with pytest.warns(MoveintWarning, match=r"a.csv \(100 Hz\).*--rate 100 "):
        _check_rates({"a.csv": rate}, 30)
    with pytest.warns(MoveintWarning, match=r"b.csv \(100 Hz\)"):  # ROS nanoseconds
        _check_rates({"b.csv": stamp_rate(np.arange(50) * 1e7)}, 30)
    _check_rates({"a.csv": rate}, 100)  # the right rate, in ms: silent
    with pytest.warns(MoveintWarning, match=r"c.csv \(30 Hz\).*--rate 30 "):  # s, far off
        _check_rates({"c.csv": stamp_rate(np.arange(50) / 30)}, 1000)
    with pytest.warns(MoveintWarning, match=r"time column of d.csv repeats or goes back"):
        _check_rates({"d.csv": stamp_rate(np.repeat(np.arange(20) / 100, 3))}, 30)
    with pytest.warns(MoveintWarning, match=r"time column of e.csv repeats or goes back"):
        _check_rates({"e.csv": stamp_rate(np.arange(50)[::-1] / 100)}, 30)
    _check_rates({"a.csv": rate}, "thirty")  # save_demos names a bad rate, not this check
