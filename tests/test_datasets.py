"""The data layer: counts of PROTOCOL.md §2, window offset, transforms, formats, errors."""

from __future__ import annotations

import numpy as np
import pytest

import moveint.datasets as mds
from moveint.datasets import formats, registry
from moveint.datasets.retarget import pepper_right_arm
from moveint.datasets.transforms import resample, velocity, with_velocity
from moveint.datasets.windowing import make_samples, num_windows
from moveint.errors import DataError, DataNotFoundError, UnpublishedDataWarning


def _unpublished():
    """A fake file at a registered path must be named as not the published data."""
    return pytest.warns(UnpublishedDataWarning, match="not the published data")


PROTOCOL_WINDOWS = {
    ("nuisi-pepper", "train"): [3699, 2209, 1434, 1662],
    ("nuisi-pepper", "test"): [1213, 663, 553, 552],
    ("nuisi-hhi", "train"): [3699, 2209, 1434, 1662],
    ("nuisi-hhi", "test"): [1213, 663, 553, 552],
    ("buetepage-yumi", "train"): [850, 730, 686, 726],
    ("buetepage-yumi", "test"): [257, 201, 189, 282],
}
PROTOCOL_TRAJ = {("nuisi", "train"): [9, 8, 9, 7], ("nuisi", "test"): [3, 3, 3, 2],
                 ("buetepage", "train"): [8, 8, 8, 8], ("buetepage", "test"): [2, 2, 2, 3]}


@pytest.mark.realdata
@pytest.mark.parametrize(("name", "split"), list(PROTOCOL_WINDOWS))
def test_protocol_counts(data_dir, name, split):
    ds = mds.load(name, split, data_dir)
    per = ds.per_action()
    assert [r["windows"] for r in per.values()] == PROTOCOL_WINDOWS[name, split]
    family = name.split("-")[0]
    assert [r["trajectories"] for r in per.values()] == PROTOCOL_TRAJ[family, split]
    x, y = ds.samples(0)
    assert x.shape[1] == 90
    assert y.shape[1] == {"nuisi-pepper": 20, "nuisi-hhi": 90, "buetepage-yumi": 35}[name]
    assert ds.info.sample_rate == (30.0 if family == "nuisi" else 20.0)


@pytest.mark.realdata
def test_window_offset_on_real_data(data_dir):
    ds = mds.load("nuisi-hhi", "train", data_dir)
    t = ds[0]
    x, y = ds.samples(0)
    k = 17
    # input k = human frames k..k+4; target k = partner frames k+5..k+9 (the NEXT w frames)
    np.testing.assert_array_equal(x[k].reshape(5, 18), t.human[k : k + 5])
    np.testing.assert_array_equal(y[k].reshape(5, 18), t.robot[k + 5 : k + 10])
    np.testing.assert_array_equal(t.human[:, :9], t.raw[:, :9])
    np.testing.assert_array_equal(t.robot[:, :9], t.raw[:, 9:])
    assert len(x) == t.length + 1 - 10


@pytest.mark.realdata
def test_yumi_resampling_order(data_dir):
    """Velocity at 100 Hz first, then [pos, vel] and angles resampled to floor(0.2 T) frames."""
    ds = mds.load("buetepage-yumi", "test", data_dir)
    t = ds[3]
    raw = t.raw
    n = int(np.floor(0.2 * len(raw)))
    assert t.length == n
    i = 7
    s = i * (len(raw) - 1) / (n - 1)
    lo, frac = int(np.floor(s)), s - np.floor(s)
    vel100 = velocity(raw[:, :9])
    expect_vel = (1 - frac) * vel100[lo] + frac * vel100[min(lo + 1, len(raw) - 1)]
    np.testing.assert_allclose(t.human[i, 9:], expect_vel, rtol=0, atol=1e-12)
    expect_q = (1 - frac) * raw[lo, 9:] + frac * raw[min(lo + 1, len(raw) - 1), 9:]
    np.testing.assert_allclose(t.robot[i], expect_q, rtol=0, atol=1e-12)


def test_windows_hand_computed():
    T = 12
    human = np.arange(T)[:, None] * np.array([[1.0, 10.0]])
    robot = np.arange(T)[:, None] * np.array([[-1.0]])
    x, y = make_samples(human, robot, 5)
    assert x.shape == (3, 10) and y.shape == (3, 5)
    np.testing.assert_array_equal(x[0], [0, 0, 1, 10, 2, 20, 3, 30, 4, 40])
    np.testing.assert_array_equal(y[0], [-5, -6, -7, -8, -9])
    np.testing.assert_array_equal(y[2], [-7, -8, -9, -10, -11])
    assert num_windows(9, 5) == 0 and num_windows(10, 5) == 1


def test_velocity_and_resample():
    x = np.array([[0.0], [1.0], [3.0], [6.0]])
    np.testing.assert_array_equal(velocity(x)[:, 0], [0, 1, 2, 3])
    np.testing.assert_array_equal(with_velocity(x)[:, 1], [0, 1, 2, 3])
    x = np.arange(10.0)[:, None] ** 2  # T = 10 -> floor(0.2*10) = 2 frames at t = 0, 9
    np.testing.assert_array_equal(resample(x, 0.2)[:, 0], [0.0, 81.0])
    x = np.arange(15.0)[:, None]  # 3 frames at t = 0, 7, 14
    np.testing.assert_array_equal(resample(x, 0.2)[:, 0], [0.0, 7.0, 14.0])


def _pose(s, e, w):
    return pepper_right_arm(np.array([s], float), np.array([e], float), np.array([w], float))[0]


def test_pepper_retarget_arm_down():
    q = _pose([0, 0, 0], [0, 0, -0.3], [0, 0, -0.6])
    roll_s = np.arcsin(-0.0087 / 0.3)
    np.testing.assert_allclose(q, [np.pi / 2, roll_s, abs(roll_s + 0.0087), 0.0087], atol=1e-9)


def test_pepper_retarget_forward_elbow_up():
    q = _pose([0, 0, 0], [0.3, 0, 0], [0.3, 0, 0.25])
    np.testing.assert_allclose(q, [0.0, np.arcsin(-0.0087 / 0.3), np.pi / 2, 1.562], atol=1e-9)


def test_pepper_retarget_side_straight():
    q = _pose([0, 0, 0], [0, -0.3, 0], [0, -0.6, 0])
    # pitch = atan2(0, 0) - pi/2; roll_s = arcsin(-1) clipped; yaw = pi/2 + (roll_s + roll_e)
    np.testing.assert_allclose(q, [-np.pi / 2, -1.562, np.pi / 2 - 1.562 + 0.0087, 0.0087],
                               atol=1e-9)


def _nuisi_like_file(tmp_path, train, test, name="traj_data.npz", labels=None):
    def obj(lst):
        a = np.empty(len(lst), dtype=object)
        a[:] = lst
        return a
    arrays = {"train_data": obj(train), "test_data": obj(test)}
    arrays.update(labels or {"train_labels": np.zeros(len(train)),
                             "test_labels": np.zeros(len(test))})
    path = tmp_path / name
    np.savez_compressed(path, **arrays)
    return path


def _walk(T, D=18, seed=0):
    return np.cumsum(np.random.default_rng(seed).normal(0, 0.01, (T, D)), axis=0)


def test_nan_names_trajectory_and_frame(tmp_path):
    bad = _walk(30)
    bad[12, 4] = np.nan
    (tmp_path / "nuisi").mkdir()
    _nuisi_like_file(tmp_path / "nuisi", [_walk(30), bad], [_walk(30)])
    with pytest.raises(DataError, match=r"train_data\]\[1\].*frame 12, column 4"), _unpublished():
        mds.load("nuisi-hhi", "train", tmp_path)


def test_short_trajectory_and_wrong_columns(tmp_path):
    (tmp_path / "nuisi").mkdir()
    _nuisi_like_file(tmp_path / "nuisi", [_walk(30), _walk(9)], [_walk(30)])
    with pytest.raises(DataError, match=r"\[1\]: 9 frames, shorter than two windows"), _unpublished():
        mds.load("nuisi-pepper", "train", tmp_path)
    _nuisi_like_file(tmp_path / "nuisi", [_walk(30, D=17)], [_walk(30)])
    with pytest.raises(DataError, match=r"shape \(30, 17\), expected \(T, 18\)"), _unpublished():
        mds.load("nuisi-pepper", "train", tmp_path)


def test_missing_file_says_where_and_how(tmp_path, monkeypatch):
    monkeypatch.delenv("MOVEINT_DATA_DIR", raising=False)
    with pytest.raises(DataNotFoundError) as err:
        mds.load("buetepage-yumi", "train", tmp_path)
    msg = str(err.value)
    assert str(tmp_path / "buetepage_hr" / "traj_data.npz") in msg
    assert "moveint data download buetepage-yumi" in msg
    deep = tmp_path / "buetepage_hr"  # --data-dir one folder too deep
    deep.mkdir()
    (deep / "traj_data.npz").write_bytes(b"")
    with pytest.raises(DataNotFoundError, match=f"pass --data-dir {tmp_path} "):
        mds.load("buetepage-yumi", "train", deep)


def test_unknown_name_suggests_closest():
    with pytest.raises(DataError, match="Did you mean 'nuisi-pepper'"):
        mds.load("nuisi_peper")
    with pytest.raises(DataError, match="unknown split"):
        mds.load("synthetic", "validation")


def test_buetepage_hhi_and_pepper_format(tmp_path):
    """Bütepage HHI: 100 Hz, positions resampled first, velocities after, Pepper from person 2."""
    ends_tr, ends_te = formats.RANGES["buetepage"]["train"], formats.RANGES["buetepage"]["test"]
    rng = np.random.default_rng(1)
    train = [_walk(int(rng.integers(60, 80)), seed=i) for i in range(ends_tr[-1])]
    test = [_walk(60, seed=1000 + i) for i in range(ends_te[-1])]
    def onehot(trajs, ends):
        out = np.empty(len(trajs), object)
        for i, t in enumerate(trajs):
            out[i] = np.eye(5)[np.full(len(t), np.searchsorted(ends, i, side="right"))]
        return out
    labels = {"train_labels": onehot(train, ends_tr), "test_labels": onehot(test, ends_te)}
    (tmp_path / "buetepage").mkdir()
    _nuisi_like_file(tmp_path / "buetepage", train, test, labels=labels)
    hhi = mds.load("buetepage-hhi", "train", tmp_path)
    assert [r["trajectories"] for r in hhi.per_action().values()] == [24, 30, 56, 39]
    t = hhi[30]
    pos = resample(train[30], 0.2)
    np.testing.assert_allclose(t.human, with_velocity(pos[:, :9]))
    np.testing.assert_allclose(t.robot, with_velocity(pos[:, 9:]))
    assert hhi.info.sample_rate == 20.0 and hhi.samples(0)[1].shape[1] == 90
    # raw keeps the 100 Hz recording: `moveint play` streams it and resamples online
    np.testing.assert_array_equal(t.raw, train[30])
    from moveint.runtime.play import recorded_frames

    frames, opts = recorded_frames(t, hhi.info)
    assert frames.shape == (len(train[30]), 9) and opts["input_rate"] == 100.0
    pep = mds.load("buetepage-pepper", "test", tmp_path)
    assert [r["trajectories"] for r in pep.per_action().values()] == [7, 8, 14, 10]
    pos = resample(test[0], 0.2)
    np.testing.assert_allclose(pep[0].robot, pepper_right_arm(pos[:, 9:12], pos[:, 12:15],
                                                              pos[:, 15:18]))
    assert pep.samples(0)[1].shape == (12 + 1 - 10, 20)


def test_handover_format(tmp_path):
    def split(n, seed):
        data = np.empty((4, n), dtype=object)
        for i in range(n):
            T = 48 + 4 * (i % 3)
            data[0, i] = _walk(T, 39, seed + i).reshape(T, 13, 3)
            data[1, i] = _walk(T, 39, seed + 500 + i).reshape(T, 13, 3)
            data[2, i] = _walk(T, 3, seed + 900 + i)
            data[3, i] = np.zeros(T)
        return data
    train, test = split(168, 0), split(24, 10_000)
    (tmp_path / "alap").mkdir()
    np.savez_compressed(tmp_path / "alap" / "traj_data.npz", train_data=train, test_data=test,
                        joints=np.array(formats.HANDOVER_JOINTS))
    ds = mds.load("handover-hhi", "train", tmp_path)
    assert [r["trajectories"] for r in ds.per_action().values()] == [105, 63]
    assert ds.info.action_names == ("bimanual", "unimanual")
    x, y = ds.samples(0)
    assert x.shape == (12 + 1 - 10, 180) and y.shape == x.shape
    cols = [formats.HANDOVER_JOINTS.index(j) for j in formats.HANDOVER_USED]
    giver = train[0, 0][::4, cols].reshape(-1, 18)
    np.testing.assert_allclose(ds[0].robot, with_velocity(giver))
    np.testing.assert_allclose(ds[0].human[:, :18], train[1, 0][::4, cols].reshape(-1, 18))
    assert mds.load("handover-hhi", "test", tmp_path).per_action()[1]["trajectories"] == 12
    # a subset (e.g. bimanual handovers only) loads when it says which handover is which
    np.savez_compressed(tmp_path / "alap" / "traj_data.npz", train_data=train[:, :20],
                        test_data=test[:, :3], train_labels=np.zeros(20), test_labels=np.zeros(3),
                        joints=np.array(formats.HANDOVER_JOINTS))
    assert list(mds.load("handover-hhi", "test", tmp_path).actions) == [0, 0, 0]


def test_synthetic_is_embedded():
    tr, te = mds.load("synthetic", "train"), mds.load("synthetic", "test")
    assert len(tr) > len(te) > 0 and tr.info.input_dim == 90 and tr.info.target_dim == 90
    assert registry.is_present("synthetic")


def test_validation_split_is_stratified_and_fixed():
    ds = mds.load("synthetic", "train")
    fit, val = mds.split_validation(ds, 0.15)
    assert len(fit) + len(val) == len(ds)
    assert set(val.actions) == set(ds.actions)  # every action validated
    assert not {t.index for t in fit} & {t.index for t in val}
    again = mds.split_validation(ds, 0.15)[1]
    assert [t.index for t in again] == [t.index for t in val]
    with pytest.raises(ValueError):
        mds.split_validation(mds.load("synthetic", "test"))


@pytest.mark.realdata
def test_cli_data_info_shows_protocol_counts(data_dir, capsys):
    from moveint.cli import main

    assert main(["data", "info", "nuisi-pepper", "--data-dir", str(data_dir)]) == 0
    out = capsys.readouterr().out
    assert "[train] 33 trajectories, 9004 windows" in out
    assert "[test] 11 trajectories, 2981 windows" in out
    for n in (3699, 2209, 1434, 1662, 1213, 663, 553, 552):
        assert f" {n} " in out
    assert "RShoulderPitch" in out and "30 Hz" in out and "rad^2" in out
    assert main(["data", "info", "buetepage-yumi", "--data-dir", str(data_dir)]) == 0
    out = capsys.readouterr().out
    assert "[train] 32 trajectories, 2992 windows" in out
    assert "[test] 9 trajectories, 929 windows" in out


def _onehot_labels(trajs, actions):
    out = np.empty(len(trajs), object)
    for i, (t, a) in enumerate(zip(trajs, actions, strict=True)):
        lab = np.eye(5)[np.full(len(t), a)]
        lab[:3] = np.eye(5)[4]  # a few "not active" frames, as upstream
        out[i] = lab
    return out


def test_buetepage_actions_from_labels_or_ranges(tmp_path):
    """Published size, no published checksum (Bütepage HHI): the index ranges, disagreeing
    labels flagged; other sizes: the file's own labels."""
    ends_tr, ends_te = formats.RANGES["buetepage"]["train"], formats.RANGES["buetepage"]["test"]
    ranged = np.searchsorted(ends_te, np.arange(ends_te[-1]), side="right")
    train = [_walk(60, seed=i) for i in range(ends_tr[-1])]
    test = [_walk(60, seed=500 + i) for i in range(ends_te[-1])]
    tr_lab = _onehot_labels(train, np.searchsorted(ends_tr, np.arange(len(train)), side="right"))
    (tmp_path / "buetepage").mkdir()
    _nuisi_like_file(tmp_path / "buetepage", train, test,
                     labels={"train_labels": tr_lab,
                             "test_labels": _onehot_labels(test, ranged[::-1])})
    with pytest.warns(UserWarning, match=r"labels of \d+ of 39 trajectories disagree"):
        ds = mds.load("buetepage-hhi", "test", tmp_path)
    np.testing.assert_array_equal(ds.actions, ranged)
    # a file known not to be the published one takes its labels (below: a reordered YuMi
    # file); without usable labels, the ranges
    labels = _onehot_labels(test, ranged[::-1])
    with pytest.warns(UserWarning, match="its labels are used"):
        np.testing.assert_array_equal(formats._actions(ends_te, 39, "f", labels), ranged[::-1])
    np.testing.assert_array_equal(formats._actions(ends_te, 39, "f", None), ranged)
    # a subset (not the published size) takes the file's labels: one-hot per frame or one id
    # per trajectory
    for labels in (_onehot_labels(test[:6], [3, 0, 0, 2, 1, 3]), np.array([3., 0, 0, 2, 1, 3])):
        _nuisi_like_file(tmp_path / "buetepage", train, test[:6],
                         labels={"train_labels": tr_lab, "test_labels": labels})
        np.testing.assert_array_equal(mds.load("buetepage-hhi", "test", tmp_path).actions,
                                      [3, 0, 0, 2, 1, 3])
    _nuisi_like_file(tmp_path / "buetepage", train, test[:6],
                     labels={"train_labels": tr_lab, "test_labels": np.array([0.5] * 6)})
    with pytest.raises(DataError, match=r"found 6, and no usable labels .* add its labels to the "
                                        r"file \(train_labels / test_labels: one id 0\.\.3 per"):
        mds.load("buetepage-hhi", "test", tmp_path)


def test_equal_length_trajectories_saved_as_one_object_array(tmp_path):
    """np.array(list_of_equal_arrays, dtype=object) gives an (N, T, D) object array upstream."""
    train = [_walk(30, seed=i) for i in range(3)]
    test = [_walk(30, seed=9)]
    (tmp_path / "nuisi").mkdir()
    np.savez_compressed(tmp_path / "nuisi" / "traj_data.npz",
                        train_data=np.array(train, dtype=object), train_labels=np.zeros(3),
                        test_data=np.array(test, dtype=object), test_labels=np.zeros(1))
    with _unpublished():
        ds = mds.load("nuisi-hhi", "train", tmp_path)
    assert len(ds) == 3
    np.testing.assert_allclose(ds[2].human[:, :9], train[2][:, :9])


def test_short_recording_at_100hz_names_the_frames_it_needs(tmp_path):
    """40 frames at 100 Hz are 8 at 20 Hz: the advice counts recorded frames (50), not 10."""
    ends_tr, ends_te = formats.RANGES["buetepage"]["train"], formats.RANGES["buetepage"]["test"]
    train = [_walk(60, seed=i) for i in range(ends_tr[-1])]
    train[5] = _walk(40)
    test = [_walk(60, seed=500 + i) for i in range(ends_te[-1])]
    labels = {"train_labels": _onehot_labels(train, np.searchsorted(ends_tr, np.arange(149), "right")),
              "test_labels": _onehot_labels(test, np.searchsorted(ends_te, np.arange(39), "right"))}
    (tmp_path / "buetepage").mkdir()
    _nuisi_like_file(tmp_path / "buetepage", train, test, labels=labels)
    with pytest.raises(DataError, match=r"\[5\]: 40 frames \(8 after resampling\), shorter than "
                                        r"two windows .* record at least 50 frames"):
        mds.load("buetepage-hhi", "train", tmp_path)
    assert formats.min_frames(5, 0.2) == 50 and formats.min_frames(5) == 10


# -- the file actually read: its sha256, checked against the published one and recorded -------

PUBLISHED_SHA = {"nuisi-hhi": "ffc98d4b7006a02fc65791573d8a684cf0e80fa95032bfdd525dfdbf26a3a19b",
                 "nuisi-pepper": "ffc98d4b7006a02fc65791573d8a684cf0e80fa95032bfdd525dfdbf26a3a19b",
                 "buetepage-yumi": "08adeecdcae6ea83b141f4c1bd2c00bf980457d0688581e67611e70839fe2c80"}


@pytest.mark.realdata
def test_shipped_files_load_without_warning_and_record_their_sha256(data_dir):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the published files must not trip any check
        for name, sha in PUBLISHED_SHA.items():
            for split in registry.SPLITS:
                ds = mds.load(name, split, data_dir)
                assert ds.info.sha256 == sha
                assert mds.data_record(ds.info) == {"file": ds.info.file, "sha256": sha,
                                                    "published_sha256": sha}


def test_changed_file_warns_and_runs_record_the_file_read(tmp_path, monkeypatch):
    """A file at a registered path that is not the published one loads, with a warning naming
    it, both hashes, the consequence and the fix; the hash is computed once per cached read."""
    import hashlib

    from moveint.datasets.download import sha256_of as real

    calls = []
    monkeypatch.setattr(registry, "sha256_of", lambda p: calls.append(p) or real(p), raising=False)
    (tmp_path / "nuisi").mkdir()
    path = _nuisi_like_file(tmp_path / "nuisi", [_walk(30), _walk(30, seed=1)], [_walk(30, seed=2)])
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    for name in ("nuisi-pepper", "nuisi-hhi"):
        for split in registry.SPLITS:
            with pytest.warns(UserWarning) as rec:
                ds = mds.load(name, split, tmp_path)
            msg = str(rec[0].message)
            assert str(path) in msg and sha in msg and PUBLISHED_SHA[name] in msg
            assert "not comparable with the paper" in msg and f"moveint data download {name}" in msg
            assert ds.info.sha256 == sha and ds.info.file == str(path)
            assert mds.data_record(ds.info) == {"file": str(path), "sha256": sha,
                                                "published_sha256": PUBLISHED_SHA[name]}
    assert len(calls) == 1  # four loads, one read of the unchanged file


@pytest.mark.realdata
@pytest.mark.parametrize("name", ["buetepage-hhi", "buetepage-pepper", "handover-hhi"])
def test_nuisi_file_at_another_datasets_path_is_refused(data_dir, tmp_path, name):
    """No checksum is published for these; NuiSI's file (same 18 columns, one label per
    trajectory) would load as a 'subset', but its 33 / 11 trajectories are NuiSI's signature."""
    import shutil

    rel = registry.get_spec(name).info.file
    (tmp_path / rel).parent.mkdir(parents=True)
    shutil.copy(data_dir / "nuisi" / "traj_data.npz", tmp_path / rel)
    with pytest.raises(DataError) as err:
        mds.load(name, "test", tmp_path)
    msg = str(err.value)
    assert str(tmp_path / rel) in msg and "33 train / 11 test" in msg and "nuisi/traj_data.npz" in msg
    want = formats.RANGES[rel.split("/")[0]]
    assert f"not the {want['train'][-1]} / {want['test'][-1]}" in msg
    assert "byte for byte the published 'nuisi-hhi' file" in msg
    assert f"moveint data download {name}" in msg


def test_other_datasets_file_is_refused_but_subsets_load(data_dir, tmp_path):
    """YuMi's file (16 columns, per-frame labels, 32 / 9) at the NuiSI path is another dataset's;
    a NuiSI-layout subset loads, also one that happens to hold 32 / 9 trajectories."""
    import shutil

    (tmp_path / "nuisi").mkdir()
    shutil.copy(data_dir / "buetepage_hr" / "traj_data.npz", tmp_path / "nuisi" / "traj_data.npz")
    with pytest.raises(DataError, match=r"32 train / 9 test trajectories, the published counts of "
                                        r"buetepage_hr/traj_data.npz \(buetepage-yumi; byte for byte"):
        mds.load("nuisi-hhi", "train", tmp_path)
    # the same refusal without the real file: 16 columns and per-frame one-hot labels, 32 / 9
    yumi = {"train_data": np.array([np.zeros((12, 16)) for _ in range(32)] + [None], object)[:-1],
            "train_labels": np.array([np.eye(5)[np.zeros(12, int)] for _ in range(32)] + [None],
                                     object)[:-1],
            "test_data": np.array([np.zeros((12, 16)) for _ in range(9)] + [None], object)[:-1],
            "test_labels": np.array([np.eye(5)[np.zeros(12, int)] for _ in range(9)] + [None],
                                    object)[:-1]}
    np.savez_compressed(tmp_path / "nuisi" / "traj_data.npz", **yumi)
    with pytest.raises(DataError, match=r"32 train / 9 test trajectories, the published counts of "
                                        r"buetepage_hr/traj_data.npz \(buetepage-yumi\)"):
        mds.load("nuisi-hhi", "train", tmp_path)
    for n_train in (32, 31):
        labels = {"train_labels": np.arange(n_train) % 4, "test_labels": np.arange(9) % 4}
        _nuisi_like_file(tmp_path / "nuisi", [_walk(12, seed=i) for i in range(n_train)],
                         [_walk(12, seed=50 + i) for i in range(9)], labels=labels)
        with _unpublished():
            ds = mds.load("nuisi-hhi", "train", tmp_path)
        assert len(ds) == n_train
        np.testing.assert_array_equal(ds.actions, np.arange(n_train) % 4)


def test_per_frame_labels_at_the_nuisi_path_name_the_file(tmp_path):
    """A Bütepage subset (per-frame one-hot labels) read as NuiSI: an error naming the labels."""
    train = [_walk(60, seed=i) for i in range(5)]
    (tmp_path / "nuisi").mkdir()
    _nuisi_like_file(tmp_path / "nuisi", train, train[:2],
                     labels={"train_labels": _onehot_labels(train, [0, 1, 2, 3, 0]),
                             "test_labels": _onehot_labels(train[:2], [0, 1])})
    with pytest.warns(UserWarning), pytest.raises(
            DataError, match=r"nuisi/traj_data.npz\[train_labels\]: expected one action id per "
                             r"trajectory \(NuiSI layout\), found 5 per-frame"):
        mds.load("nuisi-hhi", "train", tmp_path)


def test_short_handover_names_the_frames_it_needs():
    """Handovers keep every 4th 120 Hz frame: 36 recorded frames give 9, one short of 2w."""
    short = _walk(36, 39).reshape(36, 13, 3)
    with pytest.raises(DataError, match=r"36 frames \(9 after resampling\).* record at least 37"):
        formats.check_trajectory(short, "h", (13, 3), stride=4)
    assert len(formats.check_trajectory(_walk(37, 39).reshape(37, 13, 3), "h", (13, 3),
                                        stride=4)) == 37


def test_empty_trajectory_millimetres_and_fractional_labels_are_named(tmp_path):
    (tmp_path / "nuisi").mkdir()
    _nuisi_like_file(tmp_path / "nuisi", [_walk(30), np.zeros((0, 18))], [_walk(30)])
    with pytest.raises(DataError, match=r"\[1\]: 0 frames, shorter than two windows"), _unpublished():
        mds.load("nuisi-pepper", "train", tmp_path)
    _nuisi_like_file(tmp_path / "nuisi", [_walk(30), 1000 * (_walk(30) + 1)], [_walk(30)])
    with pytest.raises(DataError, match=r"train_data\]\[1\]: a position is \d{4} from the "
                       r"origin.*millimetres"), _unpublished():
        mds.load("nuisi-hhi", "train", tmp_path)
    _nuisi_like_file(tmp_path / "nuisi", [_walk(30), _walk(30)], [_walk(30)],
                     labels={"train_labels": np.array([0.0, 0.4]), "test_labels": np.zeros(1)})
    with pytest.raises(DataError, match=r"train_labels\]\[1\] = 0.4: an action id must be a whole"), \
            _unpublished():
        mds.load("nuisi-hhi", "train", tmp_path)


def test_a_reordered_yumi_file_is_grouped_by_its_own_labels(data_dir, tmp_path):
    """Not the published file (another sha256), the published counts, its test trajectories
    shuffled with their correct one-hot labels: every trajectory keeps its action, so every
    action keeps its windows (the ranges would have mixed the actions)."""
    from moveint.datasets.safe_npz import load_npz
    from moveint.errors import UnpublishedDataWarning

    arrays = load_npz(data_dir / "buetepage_hr" / "traj_data.npz")
    order = np.random.default_rng(0).permutation(len(arrays["test_data"]))
    out = dict(arrays, test_data=arrays["test_data"][order], test_labels=arrays["test_labels"][order])
    (tmp_path / "buetepage_hr").mkdir()
    np.savez_compressed(tmp_path / "buetepage_hr" / "traj_data.npz", **out)
    ref = mds.load("buetepage-yumi", "test", data_dir)
    with pytest.warns(UnpublishedDataWarning), pytest.warns(
            UserWarning, match=r"labels put \d+ of 9 trajectories under other actions than the "
                               r"published order .* its labels are used"):
        ds = mds.load("buetepage-yumi", "test", tmp_path)
    np.testing.assert_array_equal(ds.actions, ref.actions[order])
    for a in range(4):
        assert (sum(len(t.human) for t in ds if t.action == a)
                == sum(len(t.human) for t in ref if t.action == a))


def test_a_file_without_labels_is_told_apart_by_its_columns(tmp_path):
    """18 columns, no labels, 32 / 9 trajectories at the NuiSI path: not YuMi's file (16 columns),
    so the counts do not refuse it; what it lacks is named instead."""
    (tmp_path / "nuisi").mkdir()
    trajs = lambda n: np.array([np.zeros((12, 18)) for _ in range(n)] + [None], object)[:-1]  # noqa: E731
    np.savez_compressed(tmp_path / "nuisi" / "traj_data.npz", train_data=trajs(32),
                        test_data=trajs(9))
    with _unpublished(), pytest.raises(DataError) as exc:
        mds.load("nuisi-hhi", "train", tmp_path)
    assert "buetepage" not in str(exc.value) and "train_labels" in str(exc.value)
