"""Datasets by name: one registry, one entry point (``load``), data-directory resolution."""

from __future__ import annotations

import difflib
import functools
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import platformdirs

from moveint.datasets import demos, formats
from moveint.datasets.base import DatasetInfo, InteractionDataset, Trajectory
from moveint.datasets.download import sha256_of
from moveint.datasets.retarget import PEPPER_JOINTS
from moveint.datasets.safe_npz import load_npz
from moveint.errors import (
    CheckpointError,
    DataChangedWarning,
    DataError,
    DataNotFoundError,
    UnpublishedDataWarning,
    warn,
)

UPSTREAM = "https://raw.githubusercontent.com/souljaboy764/phd_utils/b6a72a3/data_preproc"
SPLITS = ("train", "test")
FOUR_ACTIONS = ("wave", "handshake", "rocket", "parachute")


def _arm(prefix: str, joints: tuple[str, ...]) -> tuple[str, ...]:
    pos = [f"{prefix}.{j}.{c}" for j in joints for c in "xyz"]
    return tuple(pos + [f"{prefix}.{j}.v{c}" for j in joints for c in "xyz"])


ARM = ("shoulder", "elbow", "wrist")
HUMAN = _arm("human", ARM)
PARTNER = _arm("partner", ARM)
YUMI = tuple(f"yumi.joint_{i}_r" for i in range(1, 8))


# (file, arrays, split, published=...): published is False only for a file known not to be the
# published one (its sha256 differs from the registry's); see formats._actions
Reader = Callable[..., list[Trajectory]]


@dataclass(frozen=True)
class DatasetSpec:
    info: DatasetInfo
    reader: Reader
    generated: bool = False  # True: made in memory (synthetic), no file


def _cartesian(**kw: Any) -> dict:
    return dict(robot_units="m (pos), m/frame (vel)", error_groups=6, error_coords=3,
                error_scale=100.0, error_unit="x100 (paper's 'cm')", robot_is_cartesian=True,
                **kw)


def _joints(n: int, **kw: Any) -> dict:
    return dict(robot_units="rad", error_groups=n, error_coords=1, error_scale=1.0,
                error_unit="rad^2", **kw)


_COMMON = dict(human_units="m (pos), m/frame (vel)")
_NUISI = dict(file="nuisi/traj_data.npz", url=f"{UPSTREAM}/nuisi/traj_data.npz",
              sha256="ffc98d4b7006a02fc65791573d8a684cf0e80fa95032bfdd525dfdbf26a3a19b",
              source="NuiSI (AGPL-3.0), preprocessed by souljaboy764/phd_utils@b6a72a3 (GPL-3.0)",
              action_names=FOUR_ACTIONS, sample_rate=30.0, source_rate=30.0, human_layout=HUMAN)
_BP = dict(file="buetepage/traj_data.npz", url=f"{UPSTREAM}/buetepage/traj_data.npz",
           source="Bütepage et al. 2020 HHI, preprocessed by souljaboy764/phd_utils@b6a72a3",
           action_names=FOUR_ACTIONS, sample_rate=20.0, source_rate=100.0, human_layout=HUMAN)


def _nuisi_reader(robot: Callable[[np.ndarray], np.ndarray], factor: float | None = None,
                  ranges: dict[str, tuple[int, ...]] | None = None) -> Reader:
    def read(path: Path, arrays: dict[str, np.ndarray], split: str,
             published: bool = False) -> list[Trajectory]:
        r = None if ranges is None else ranges[split]
        return formats.nuisi_like(path, arrays, split, robot, factor, r, published=published)
    return read


def _synthetic_reader(path: Path, arrays: dict[str, np.ndarray], split: str,
                      published: bool = False) -> list[Trajectory]:
    return formats.nuisi_like(path, arrays, split, formats.partner_cartesian)


_SPECS: list[DatasetSpec] = [
    DatasetSpec(DatasetInfo(name="nuisi-hhi", description="NuiSI human-human, 30 Hz; generate "
                            "person 2's arm (Cartesian)", robot_layout=PARTNER,
                            **_COMMON, **_NUISI, **_cartesian()),
                _nuisi_reader(formats.partner_cartesian)),
    DatasetSpec(DatasetInfo(name="nuisi-pepper", description="NuiSI HRI-Pepper: person 2 "
                            "retargeted to Pepper's right arm (4 angles), 30 Hz",
                            robot_layout=PEPPER_JOINTS, **_COMMON, **_NUISI, **_joints(4)),
                _nuisi_reader(formats.partner_pepper)),
    DatasetSpec(DatasetInfo(name="buetepage-yumi", description="Bütepage et al. HRI with an ABB "
                            "YuMi (7 right-arm angles), 100 -> 20 Hz",
                            action_names=FOUR_ACTIONS, sample_rate=20.0, source_rate=100.0,
                            human_layout=HUMAN, robot_layout=YUMI,
                            file="buetepage_hr/traj_data.npz",
                            url=f"{UPSTREAM}/buetepage_hr/traj_data.npz",
                            sha256="08adeecdcae6ea83b141f4c1bd2c00bf980457d0688581e67611e70839fe2c80",
                            source="Bütepage et al. 2020 HRI-Yumi, preprocessed by "
                            "souljaboy764/phd_utils@b6a72a3 (GPL-3.0)", velocity_before_resampling=True,
                            **_COMMON, **_joints(7)),
                formats.buetepage_yumi),
    DatasetSpec(DatasetInfo(name="buetepage-hhi", description="Bütepage et al. human-human, "
                            "100 -> 20 Hz; generate person 2's arm (Cartesian)",
                            robot_layout=PARTNER, **_COMMON, **_BP, **_cartesian()),
                _nuisi_reader(formats.partner_cartesian, 0.2, formats.RANGES["buetepage"])),
    DatasetSpec(DatasetInfo(name="buetepage-pepper", description="Bütepage et al. HRI-Pepper: "
                            "person 2 retargeted to Pepper (4 angles), 100 -> 20 Hz",
                            robot_layout=PEPPER_JOINTS, **_COMMON, **_BP, **_joints(4)),
                _nuisi_reader(formats.partner_pepper, 0.2, formats.RANGES["buetepage"])),
    DatasetSpec(DatasetInfo(name="handover-hhi", description="Kshirsagar et al. human-human "
                            "handovers (bimanual + unimanual), giver = robot, 120 -> 30 Hz",
                            action_names=("bimanual", "unimanual"), sample_rate=30.0,
                            source_rate=120.0,
                            human_layout=_arm("receiver", formats.HANDOVER_USED),
                            robot_layout=_arm("giver", formats.HANDOVER_USED),
                            file="alap/traj_data.npz", url=f"{UPSTREAM}/alap/traj_data.npz",
                            source="Kshirsagar et al. 2023 handovers, preprocessed by "
                            "souljaboy764/phd_utils@b6a72a3",
                            **_COMMON, **{**_cartesian(), "error_groups": 12}),
                formats.handovers),
]


def _synthetic_info() -> DatasetInfo:
    from moveint.datasets import synthetic

    return DatasetInfo(name="synthetic", description="generated two-arm interactions in the "
                       "NuiSI layout (embedded, no download); person 1 leads, person 2 reacts",
                       action_names=tuple(synthetic.ACTION_NAMES),
                       sample_rate=synthetic.SAMPLE_RATE, source_rate=synthetic.SAMPLE_RATE,
                       human_layout=HUMAN, robot_layout=PARTNER, source="moveint.datasets."
                       "synthetic.generate(seed=0)", **_COMMON,
                       **{**_cartesian(), "error_unit": "x100 (m)^2"})  # the paper has no 'cm' here


REGISTRY: dict[str, DatasetSpec] = {s.info.name: s for s in _SPECS}


def names() -> list[str]:
    """All registered dataset names."""
    return [*REGISTRY, "synthetic"]


def get_spec(name: str) -> DatasetSpec:
    if name == "synthetic":
        return DatasetSpec(_synthetic_info(), _synthetic_reader, generated=True)
    if name not in REGISTRY:
        close = difflib.get_close_matches(name, names(), n=1, cutoff=0.3)
        hint = f" Did you mean '{close[0]}'?" if close else ""
        given = Path(name)
        if given.suffix.lower() in (".csv", ".tsv", ".txt") or given.is_dir():
            hint = (" Recordings in CSV files become a dataset with `moveint data from-csv "
                    "DIR --out FILE.npz ...`; then pass FILE.npz.")
        elif Path(f"{name}.npz").is_file():
            hint = f" Your own demonstrations are given by their file: did you mean '{name}.npz'?"
        raise DataError(f"unknown dataset '{name}'.{hint} Known: {', '.join(names())}")
    return REGISTRY[name]


def info(name: str) -> DatasetInfo:
    """The ``DatasetInfo`` of a registered dataset, or of an own-demonstrations ``.npz`` path."""
    if demos.is_demos_path(name):
        return _demos_info(*_demos_file(name))
    return get_spec(name).info


def name_of(source: str) -> str:
    """The dataset name behind ``source``: a registered name, or the name inside a demos file."""
    return info(source).name if demos.is_demos_path(source) else source


def data_record(info_: DatasetInfo) -> dict:
    """What a run stores about its data (``config.json`` ``data``): the file and its hash, and
    for own demonstrations the whole ``DatasetInfo``, so that the run can be evaluated and
    deployed by name without the registry knowing the dataset.

    For the ``info`` of a loaded dataset, ``file`` and ``sha256`` are those of the file actually
    read (``load``); ``published_sha256`` is the registry's (None where nothing is published).
    """
    rec: dict = {"file": info_.file, "sha256": info_.sha256}
    if info_.name in REGISTRY:
        rec["published_sha256"] = published_sha256(info_.name)
    if info_.name not in names():
        rec["info"] = demos.info_to_dict(info_)
    return rec


def info_for_run(config: dict) -> DatasetInfo:
    """The ``DatasetInfo`` a run was trained on (registered, or stored with the run)."""
    stored = (config.get("data") or {}).get("info")
    if stored is not None:
        return demos.info_from_dict(stored)
    return info(config["dataset"])


def dataset_source(config: dict) -> str:
    """What ``load`` takes to re-read a run's data: the registered name, or for own
    demonstrations the file the run was trained from."""
    data = config.get("data") or {}
    if data.get("info") is not None and data.get("file"):
        return str(data["file"])
    return config["dataset"]


def load_for_run(config: dict, split: str, data_dir: str | os.PathLike | None = None,
                 dataset: str | None = None, run: str | os.PathLike = "the run"
                 ) -> InteractionDataset:
    """Load ``split`` of the data a run was trained on; ``dataset`` overrides where it is read
    from (a registered name or an own-demonstrations path) but must be the same dataset."""
    trained = config["dataset"]
    source = dataset or dataset_source(config)
    if not demos.is_demos_path(source):
        if source != trained:  # refuse before reading any file
            raise _other_dataset(run, trained, source)
        data_dir = resolve_data_dir(config, data_dir)  # where the run found it, if still there
    elif not Path(source).is_file():
        raise DataError(f"{run} was trained on your own demonstrations '{trained}' from "
                        f"{source}; that file is not there. Pass --dataset PATH.npz (the same "
                        "demonstrations file, moved).")
    ds = load(str(source), split, data_dir)
    if ds.name != trained:
        raise _other_dataset(run, trained, ds.name, source)
    _check_same_data(config, ds.info, run)
    return ds


# what a run's predictions and scores depend on, besides the file's bytes
_DATA_FIELDS = ("action_names", "sample_rate", "source_rate", "window", "human_layout",
                "robot_layout", "human_units", "robot_units", "error_groups", "error_coords",
                "error_scale", "velocity_before_resampling")


def _check_same_data(config: dict, info_: DatasetInfo, run: str | os.PathLike) -> None:
    """Refuse own demonstrations whose description differs from the run's (scores would be
    printed under other action names, or the model fed other units); warn when only the file's
    bytes differ (e.g. trajectories added or re-recorded)."""
    data = config.get("data") or {}
    if data.get("info") is not None:
        was = info_for_run(config)
        diff = [f"{f} {getattr(was, f)!r} (run) vs {getattr(info_, f)!r} (file)"
                for f in _DATA_FIELDS if getattr(was, f) != getattr(info_, f)]
        if diff:
            raise CheckpointError(
                f"{run} was trained on '{was.name}' data described differently from "
                f"{info_.file}: {'; '.join(diff)}. Its scores would be wrong or mislabelled; "
                "pass the demonstrations file the run was trained on (--dataset PATH.npz).")
    changed = data_change(config, info_)
    if changed:
        warn(f"{run} {changed}: it changed since, so these results are for other data "
             "than the run was trained on.", DataChangedWarning)


def data_change(config: dict, info_: DatasetInfo) -> str:
    """How the data file read now (``info_``) differs from the one a run (``config``) was
    trained on, by sha256, for a message ("" when the same, or either is not known)."""
    data = config.get("data") or {}
    was, now = data.get("sha256"), info_.sha256
    if not (was and now and was != now):
        return ""
    return (f"was trained on {data.get('file')} with sha256 {was[:12]}…, but the data file read "
            f"now ({info_.file}) has sha256 {now[:12]}…")


def resolve_data_dir(config: dict, data_dir: str | os.PathLike | None
                     ) -> str | os.PathLike | None:
    """``data_dir`` if given; else the data directory the run was trained from, when it still exists.

    The run's ``config.json["data"]["file"]`` records the file it read; when the usual search
    (``$MOVEINT_DATA_DIR``, the cache) does not find the dataset, its directory is used.
    """
    if data_dir is not None:
        return data_dir
    name = config.get("dataset")
    try:
        spec = get_spec(name)
    except DataError:
        return None
    if spec.generated or find_file(name) is not None or spec.info.file is None:
        return None
    recorded = (config.get("data") or {}).get("file")
    if recorded and Path(recorded).is_file():
        rel = Path(spec.info.file)
        path = Path(recorded)
        if path.parts[-len(rel.parts):] == rel.parts:
            return path.parents[len(rel.parts) - 1]
    return None


def _other_dataset(run: str | os.PathLike, trained: str, given: str,
                   source: str | os.PathLike | None = None) -> CheckpointError:
    where = f" (from {source})" if source is not None else ""
    return CheckpointError(f"{run} was trained on '{trained}', not '{given}'{where}: its inputs and "
                           "targets mean different things; use its own dataset or train a "
                           "model for this one")


def search_dirs(data_dir: str | os.PathLike | None = None) -> list[Path]:
    """Where data files are looked for, in order: ``data_dir``, ``$MOVEINT_DATA_DIR``, cache."""
    dirs = []
    if data_dir is not None:
        dirs.append(Path(data_dir))
    if os.environ.get("MOVEINT_DATA_DIR"):
        dirs.append(Path(os.environ["MOVEINT_DATA_DIR"]))
    dirs.append(Path(platformdirs.user_cache_dir("moveint")) / "data")
    return dirs


def download_dir(data_dir: str | os.PathLike | None = None) -> Path:
    """Where ``moveint data download`` stores files: the first of ``search_dirs``."""
    return search_dirs(data_dir)[0]


def find_file(name: str, data_dir: str | os.PathLike | None = None) -> Path | None:
    spec = get_spec(name)
    if spec.generated or spec.info.file is None:
        return None
    for d in search_dirs(data_dir):
        if (d / spec.info.file).is_file():
            return d / spec.info.file
    return None


def is_present(name: str, data_dir: str | os.PathLike | None = None) -> bool:
    return get_spec(name).generated or find_file(name, data_dir) is not None


def _missing(name: str, data_dir: str | os.PathLike | None) -> DataNotFoundError:
    spec = get_spec(name)
    dirs = search_dirs(data_dir)
    looked = "\n".join(f"  {d / spec.info.file}" for d in dirs)
    # --data-dir DATA/nuisi instead of DATA: the file is there, one folder too deep
    rel = Path(spec.info.file)
    deep = next((d for d in dirs if (d / rel.name).is_file() and d.name == rel.parent.name), None)
    if deep is not None:
        return DataNotFoundError(
            f"dataset '{name}': {deep / rel.name} is there, but the data directory is the folder "
            f"that holds '{rel.parent}/': pass --data-dir {deep.parent} (or set "
            f"MOVEINT_DATA_DIR={deep.parent}).")
    return DataNotFoundError(
        f"dataset '{name}': file '{spec.info.file}' not found. Looked in:\n{looked}\n"
        f"Fix: `moveint data download {name}` (stores it in {download_dir(data_dir)}), or "
        "pass --data-dir / set MOVEINT_DATA_DIR to a directory that holds it.")


class _Read(NamedTuple):
    arrays: dict[str, np.ndarray]
    sha256: str  # of the file's bytes: compared with the published one, stored with runs


@functools.lru_cache(maxsize=16)
def _read_cached(path: str, stamp: tuple[int, int]) -> _Read:
    # Hashed here, once per cached read (not per load): a changed file has a new stamp.
    return _Read(load_npz(path), sha256_of(Path(path)))


def _read_file(path: Path) -> _Read:
    """The file's arrays and sha256, read once while it is unchanged (same mtime and size)."""
    st = path.stat()
    return _read_cached(str(path), (st.st_mtime_ns, st.st_size))


def _demos_file(path: str | os.PathLike) -> tuple[_Read, Path]:
    """A demos file's arrays and sha256, through the same cache as the upstream files."""
    path = Path(path).absolute()  # runs store this path: valid from any working directory
    if not path.is_file():
        raise DataError(f"{path}: no such file (own demonstrations are written with "
                        "moveint.datasets.save_demos)")
    return _read_file(path), path


def _demos_info(read: _Read, path: Path) -> DatasetInfo:
    """A demos file's ``DatasetInfo``, with the sha256 of its bytes (as for upstream files)."""
    return replace(demos.parse_info(read.arrays, path), sha256=read.sha256)


def _folder(info_: DatasetInfo) -> str:
    """The upstream folder of a registered file (``nuisi``, ``buetepage``, ...): its key in
    ``formats.RANGES``."""
    return Path(info_.file or "").parent.name


def published_counts(name: str, split: str) -> dict[str, int] | None:
    """Trajectories per action of ``split`` in the published file of ``name`` (PROTOCOL.md §1
    index ranges, ``formats.RANGES``), or None for a dataset without one. Table II was measured
    on these test splits, so its values only compare with a run scored on the same ones."""
    if name not in REGISTRY:
        return None
    info_ = REGISTRY[name].info
    ends = formats.RANGES.get(_folder(info_), {}).get(split)
    if ends is None:
        return None
    return dict(zip(info_.action_names, np.diff((0, *ends)).tolist(), strict=True))


def published_sha256(name: str) -> str | None:
    """sha256 of the published file of ``name`` (PROTOCOL.md §1), or None if none is known."""
    return REGISTRY[name].info.sha256 if name in REGISTRY else None


def _published_sizes() -> dict[str, tuple[int, int]]:
    """Published (train, test) trajectory counts per upstream folder (PROTOCOL.md §1)."""
    return {f: (r["train"][-1], r["test"][-1]) for f, r in formats.RANGES.items()}


def _file_sizes(spec: DatasetSpec, arrays: dict[str, np.ndarray]) -> tuple[int, int] | None:
    """(train, test) trajectory counts of a file read as ``spec``'s format; None if incomplete
    (the reader then names what is missing)."""
    sizes = []
    for split in SPLITS:
        data = arrays.get(f"{split}_data")
        if data is None or data.ndim == 0:
            return None
        handover = spec.reader is formats.handovers and data.ndim == 2  # (4, N): N handovers
        sizes.append(data.shape[1] if handover else len(data))
    return sizes[0], sizes[1]


def _layout(arrays: dict[str, np.ndarray]) -> tuple[int | None, str | None] | str:
    """What the training arrays look like, in ``formats.LAYOUTS`` terms: "handovers", or
    (columns per frame, "per frame" / "per trajectory" labels), None where it cannot be told."""
    data, labels = arrays.get("train_data"), arrays.get("train_labels")
    cols: int | None = None
    form: str | None = None
    try:
        if data.ndim == 2 and data.dtype == object and data.shape[0] == 4:
            return "handovers"
        first = np.asarray(data[0])
        cols = int(first.shape[1]) if first.ndim == 2 else None
        if labels is not None and len(labels) > 0:
            form = "per frame" if np.asarray(labels[0]).ndim == 2 else "per trajectory"
    except (AttributeError, IndexError, TypeError, ValueError):
        pass
    return cols, form


def _laid_out_as(layout: tuple[int | None, str | None] | str, want: object) -> bool:
    """Whether ``layout`` may be ``want`` (a ``formats.LAYOUTS`` entry): every part it tells
    agrees (a part it cannot tell does not count against it)."""
    if isinstance(layout, str) or isinstance(want, str):
        return layout == want
    return all(got is None or got == w for got, w in zip(layout, want, strict=True))


def _check_file(name: str, spec: DatasetSpec, path: Path, read: _Read) -> bool:
    """Refuse a file that is clearly another dataset's; warn when it is not the published file.
    Returns whether it is or may be the published file (no checksum is published for Bütepage
    HHI and Handovers), whose action order the protocol's ranges describe.

    A file whose sha256 is the published one is right by definition. Otherwise, trajectory
    counts that differ from this dataset's published ones but equal another upstream file's on
    both splits, in arrays laid out as that file's (``formats.LAYOUTS``; or whose layout cannot
    be told), are that file's signature (e.g. NuiSI's 33 / 11 at the Bütepage path: 18 columns
    too, but one label per trajectory). A subset of the right data with those counts, laid out
    as this dataset's, loads: subsets are legitimate.
    """
    info_ = spec.info
    if info_.sha256 is not None and read.sha256 == info_.sha256:
        return True
    published, folder = _published_sizes(), _folder(info_)
    sizes = _file_sizes(spec, read.arrays)
    layout = _layout(read.arrays)
    others = [f for f, n in published.items() if f != folder and n == sizes
              and _laid_out_as(layout, formats.LAYOUTS[f])]
    if sizes is not None and published.get(folder) not in (None, sizes) and others:
        other = others[0]
        users = [n for n, s in REGISTRY.items() if _folder(s.info) == other]
        same = [n for n in users if REGISTRY[n].info.sha256 == read.sha256]
        exact = f"; byte for byte the published '{same[0]}' file" if same else ""
        want = published[folder]
        raise DataError(
            f"{path}: {sizes[0]} train / {sizes[1]} test trajectories, the published counts of "
            f"{other}/traj_data.npz ({', '.join(users)}{exact}), not the {want[0]} / {want[1]} "
            f"that '{name}' expects in {info_.file} (PROTOCOL.md §1): this is the wrong file. "
            f"Fix: put the {name} file there (`moveint data download {name}`); this one "
            f"belongs at {other}/traj_data.npz in the data directory.")
    if info_.sha256 is not None:
        # A warning, not an error: a user may re-preprocess or fix the data on purpose and must
        # still be able to train and evaluate on it. What must not happen is a silent mix-up
        # with the paper: runs record this sha256 (data_record) and evaluation omits the
        # paper's columns for it (evaluation.paper.paper_note), so the warning is the reminder.
        warn(
            f"{path}: sha256 {read.sha256}, but the published '{name}' file ({info_.file}) has "
            f"sha256 {info_.sha256}: this is not the published data, so results on it are not "
            f"comparable with the paper's Table II. Fix: `moveint data download {name}` "
            "restores the published file (ignore this if you changed the data on purpose).",
            UnpublishedDataWarning)
        return False
    return True


@functools.lru_cache(maxsize=4)
def _synthetic_arrays(seed: int) -> dict[str, np.ndarray]:
    from moveint.datasets import synthetic

    return synthetic.generate(seed=seed)


def load(name: str, split: str = "train", data_dir: str | os.PathLike | None = None
         ) -> InteractionDataset:
    """Load one split (``"train"`` or ``"test"``) of a registered dataset.

    >>> ds = load("nuisi-pepper", "train")            # doctest: +SKIP
    >>> x, y = ds.samples(0)  # (K, 90) human windows, (K, 20) next robot windows

    ``name`` may also be the path of an own-demonstrations ``.npz`` (``save_demos``).
    """
    if demos.is_demos_path(name):
        read, path = _demos_file(name)
        info_ = _demos_info(read, path)
        return InteractionDataset(info_, split, demos.trajectories(read.arrays, info_, split, path))
    spec = get_spec(name)
    if split not in SPLITS:
        raise DataError(f"unknown split '{split}' for '{name}'; use one of {SPLITS} (the "
                        "validation split is carved from 'train' by split_validation)")
    published = False
    if spec.generated:
        path, arrays, sha = Path("<synthetic seed=0>"), _synthetic_arrays(0), None
    else:
        found = find_file(name, data_dir)
        if found is None:
            raise _missing(name, data_dir)
        read = _read_file(found)
        published = _check_file(name, spec, found, read)
        path, arrays, sha = found, read.arrays, read.sha256
    trajectories = spec.reader(path, arrays, split, published=published)
    if not trajectories:
        raise DataError(f"{path}: split '{split}' holds no trajectory")
    n_actions = len(spec.info.action_names)
    bad = [t.index for t in trajectories if not 0 <= t.action < n_actions]
    if bad:
        raise DataError(f"{path}: trajectories {bad[:5]} have action ids outside 0..{n_actions-1}")
    # file and sha256 of what was read (not the registry's), so runs record the data they used
    info_ = replace(spec.info, file=str(path), sha256=sha) if not spec.generated else spec.info
    return InteractionDataset(info_, split, trajectories)
