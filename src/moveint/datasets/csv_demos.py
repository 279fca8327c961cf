"""Own demonstrations recorded as CSV files -> one ``moveint-demos/1`` file (``save_demos``).

Layout, one file per demonstration, the action given by the folder name::

    DIR/train/<action>/<any name>.csv      DIR/test/<action>/<any name>.csv

or, without ``train/`` and ``test/`` folders, ``DIR/<action>/*.csv`` with ``test_fraction``: the
last files of each action in name order go to the test split (record them in order, as the
NuiSI test split is the last 20 % of each action's recording). Files in sub-folders of an
action folder belong to that action; hidden files (``.*``, e.g. macOS ``._`` files) are
skipped; "name order" compares numbers as numbers (``rec2`` before ``rec10``).

Each CSV has a header row and one row per frame, both agents sampled together. Columns are
picked by name: a human joint ``J`` is the three columns ``J_x, J_y, J_z`` (also ``J.x``,
``J x``, ``J/x``; any case); a robot joint is one column ``J`` (angles) or three like a human
joint (``robot_kind="cartesian"``). A time column (``time``, ``t``, ``timestamp``, ``stamp``;
s, ms, µs or ns) is only checked against ``sample_rate``: a mismatch is warned about,
as the velocities and windows assume ``sample_rate``. Other columns (flags) are ignored. Blank
lines are skipped; with ``;`` or tab as the delimiter a decimal comma (``0,25``) is read as a
decimal point.
The standard library's ``csv`` reads the files: they are small, and a hand-made error naming
the file, row and column beats a numpy parser's message.
"""

from __future__ import annotations

import csv
import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from moveint.datasets.demos import ROBOT_KINDS, Demo, save_demos
from moveint.errors import DataError, MoveintWarning, warn

_SEPARATORS = ("_", ".", " ", "/", "")
TIME_COLUMNS = ("time", "t", "timestamp", "stamp", "time_s", "time [s]", "time (s)", "time_sec",
                "time_ms", "time_us", "time_ns", "timestamp_ns", "%time")  # %time: rostopic echo -p
RATE_TOLERANCE = 0.1  # a time column more than 10 % off sample_rate is warned about
STAMP_UNITS = (1.0, 1e3, 1e6, 1e9)  # stamps per second: s, ms, µs, ns (ROS)


def _norm(name: str) -> str:
    return name.strip().lower()


def _point_columns(joint: str, header: dict[str, int]) -> list[int] | None:
    """Column indices of ``joint``'s x, y, z under any of the accepted spellings."""
    for sep in _SEPARATORS:
        cols = [header.get(_norm(f"{joint}{sep}{c}")) for c in "xyz"]
        if all(c is not None for c in cols):
            return cols  # type: ignore[return-value]
    return None


def _columns(path: Path, header: dict[str, int], joints: Sequence[str], points: bool,
             agent: str) -> list[int]:
    out: list[int] = []
    for j in joints:
        cols = _point_columns(j, header) if points else (
            [header[_norm(j)]] if _norm(j) in header else None)
        if cols is None:
            want = f"{j}_x, {j}_y, {j}_z" if points else j
            raise DataError(f"{path}: no column(s) {want} for {agent} joint '{j}'; the header has "
                            f"{', '.join(header) if len(header) <= 30 else str(len(header)) + ' columns'}")
        out += cols
    return out


def _decode(raw: bytes, path: Path) -> str:
    """UTF-8 (with or without a byte-order mark), UTF-16 with its mark (Excel's "Unicode text"),
    else Windows-1252 (older spreadsheets); the numbers are ASCII in all of them."""
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        return raw.decode("utf-16")
    if b"\x00" in raw:  # UTF-16 without its mark puts a NUL next to every ASCII character
        even, odd = raw[0::2].count(0), raw[1::2].count(0)
        if max(even, odd) > 0.4 * len(raw) / 2 and min(even, odd) == 0:
            try:
                return raw.decode("utf-16-be" if even else "utf-16-le")
            except UnicodeDecodeError:
                pass
        raise DataError(f"{path}: not a text CSV file (it holds NUL bytes); export it as CSV "
                        "(UTF-8)")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("cp1252", errors="replace")


def _delimiter(header: str) -> str:
    """The one of ',', ';', tab that splits the header into the most fields (ties: ','), so a
    ';' file whose column names hold a comma ("time, s") is still read as ';'."""
    counts = {d: len(next(csv.reader([header], delimiter=d))) for d in (",", ";", "\t")}
    return max(counts, key=lambda d: (counts[d], d == ","))


def _filled(cells: Sequence[str]) -> int:
    """Fields up to the last non-empty one (spreadsheets pad rows with trailing delimiters)."""
    n = len(cells)
    while n and not cells[n - 1].strip():
        n -= 1
    return n


def read_csv(path: str | os.PathLike, human_joints: Sequence[str], robot_joints: Sequence[str],
             robot_kind: str = "joints", *, with_time: bool = False
             ) -> tuple[np.ndarray, np.ndarray] | tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """One demonstration file -> human (T, 3 Jh) and robot (T, Jr or 3 Jr) float64 arrays;
    ``with_time``: also its time column (T,) as written (None without a numeric one)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise DataError(f"{path}: cannot read it ({exc})") from exc
    text = _decode(raw, path)
    lines = [ln for ln in text.splitlines() if ln.strip()]  # blank lines carry no frame
    if len(lines) < 2:
        raise DataError(f"{path}: needs a header row and at least one frame, has {len(lines)} line(s)")
    delimiter = _delimiter(lines[0])
    # with ';' or tab between fields, a ',' in a value is a decimal comma (European spreadsheets)
    decimal_comma = delimiter != ","
    rows = [r for r in csv.reader(lines, delimiter=delimiter) if any(c.strip() for c in r)]
    names = rows[0]
    if len(names) == 1 and (other := next((d for d in (" ", "|", ":") if d in names[0].strip()), None)):
        raise DataError(f"{path}: the header is one column ({names[0][:60]!r}); fields must be "
                        f"separated by ',', ';' or a tab, and this file seems to use {other!r}. "
                        "Re-export it as CSV")
    header: dict[str, int] = {}
    dupes: dict[str, list[int]] = {}
    for i, h in enumerate(names):
        if _norm(h) in header:
            dupes.setdefault(_norm(h), [header[_norm(h)]]).append(i)
        header.setdefault(_norm(h), i)
    h_cols = _columns(path, header, human_joints, True, "human")
    r_cols = _columns(path, header, robot_joints, robot_kind == "cartesian", "robot")
    used = h_cols + r_cols
    for key, where in dupes.items():
        if header[key] in used:
            raise DataError(f"{path}: the header names column '{names[where[0]]}' {len(where)} times "
                            f"(columns {', '.join(str(i + 1) for i in where)}; names are compared "
                            "without case); rename them so each used column is unique")
    width = _filled(names)
    data = np.empty((len(rows) - 1, len(used)))
    for t, row in enumerate(rows[1:]):
        if _filled(row) > width:  # a stray value shifts every column after it: refuse
            raise DataError(f"{path}: row {t + 2} has {_filled(row)} values but the header names "
                            f"{width} columns; a value was added or a delimiter slipped in, so "
                            "the columns after it would be read shifted. Fix that row")
        for k, c in enumerate(used):
            value = row[c].strip() if c < len(row) else "(missing)"
            try:
                data[t, k] = _number(value, decimal_comma)
            except ValueError:
                raise DataError(f"{path}: row {t + 2}, column '{names[c]}': {value!r} is not a "
                                "number; every frame needs a value in every used column") from None
    bad = ~np.isfinite(data)
    if bad.any():
        t, k = np.argwhere(bad)[0]
        raise DataError(f"{path}: row {t + 2}, column '{names[used[k]]}' is "
                        f"{data[t, k]} ({int(bad.any(axis=1).sum())} frame(s) affected); fill or "
                        "cut the gaps (e.g. interpolate tracking drop-outs) before importing")
    human, robot = data[:, :len(h_cols)], data[:, len(h_cols):]
    if not with_time:
        return human, robot
    col = next((header[c] for c in TIME_COLUMNS if c in header), None)
    try:  # a time column is optional: one that does not parse is not checked
        stamps = None if col is None else np.array(
            [_number(r[col], decimal_comma) for r in rows[1:]])
    except (ValueError, IndexError):
        stamps = None
    return human, robot, stamps


def _number(cell: str, decimal_comma: bool) -> float:
    """One CSV cell as a float; with ``decimal_comma`` a ',' is the decimal point."""
    return float(cell.replace(",", ".") if decimal_comma else cell)


def stamp_rate(stamps: np.ndarray) -> float | None:
    """1 / the median interval of a time column (Hz if it is in seconds); None if it cannot
    tell (fewer than 3 frames, non-finite stamps); NaN for stamps that repeat or go back."""
    dt = np.diff(stamps)
    if len(dt) < 2 or not np.isfinite(dt).all():
        return None
    if (dt <= 0).any():
        return float("nan")
    return 1.0 / float(np.median(dt))


def _check_rates(stamped: dict[str, float], sample_rate: float) -> None:
    """Warn when the files' time columns say another rate than ``sample_rate``."""
    try:
        want = float(sample_rate)
    except (TypeError, ValueError):
        return  # save_demos names a bad sample_rate
    if not (np.isfinite(want) and want > 0):
        return
    unordered = [p for p, rate in stamped.items() if np.isnan(rate)]
    if unordered:
        warn(f"the time column of {', '.join(unordered[:3])}{', ...' if len(unordered) > 3 else ''}"
             " repeats or goes back (rows duplicated, reversed or from two recordings?); their "
             "rate was not checked against --rate. Look at those files", MoveintWarning)
    off = {}
    for p, rate in stamped.items():
        if np.isnan(rate):
            continue
        # the stamps' unit (s, ms, µs, ns) is the one whose rate lies nearest sample_rate
        best = min((rate * u for u in STAMP_UNITS), key=lambda r: abs(np.log(r / want)))
        if abs(best / want - 1) > RATE_TOLERANCE:
            # what the file says: read in seconds unless that is no camera's rate
            off[p] = rate if 0.5 <= rate <= 10_000 else best
    if off:
        shown = ", ".join(f"{p} ({r:.3g} Hz)" for p, r in list(off.items())[:3])
        median = sorted(off.values())[len(off) // 2]
        warn(f"the time columns of {len(off)} of {len(stamped)} file(s) say another frame rate "
             f"than --rate {want:g} Hz: {shown}{', ...' if len(off) > 3 else ''}. The "
             "velocities and windows assume --rate; if the files are right, import again with "
             f"--rate {median:.3g} (sample_rate={median:.3g} in Python)", MoveintWarning)


def _natural(path: Path, root: Path) -> list[object]:
    """Sort key: 'rec2' before 'rec10' (numbers compared as numbers), by path under ``root``."""
    parts = re.split(r"(\d+)", path.relative_to(root).as_posix().lower())
    return [(0, int(x)) if x.isdigit() else (1, x) for x in parts]


def _demo_files(folder: Path) -> dict[str, list[Path]]:
    """action folder name -> its CSV files (sub-folders included, hidden files skipped), in
    natural name order."""
    out = {}
    for d in sorted(folder.iterdir()):
        if not d.is_dir() or d.name.startswith("."):
            continue
        files = [p for p in d.rglob("*") if p.is_file() and p.suffix.lower() == ".csv"
                 and not any(part.startswith(".") for part in p.relative_to(d).parts)]
        if files:
            out[d.name] = sorted(files, key=lambda p, d=d: _natural(p, d))
        else:  # a typo'd extension (.txt, .CSV.bak) would drop an action without a word
            other = sorted(p.name for p in d.rglob("*") if p.is_file())[:3]
            warn(f"{d}: no .csv files" + (f" (found {', '.join(other)} ...)" if other else "")
                 + f"; action '{d.name}' is left out of this split", MoveintWarning)
    return out


def collect(directory: str | os.PathLike, test_fraction: float | None = None
            ) -> dict[str, dict[str, list[Path]]]:
    """The files of each split and action that :func:`csv_to_demos` reads (layout checked)."""
    root = Path(directory)
    if not root.is_dir():
        raise DataError(f"{root}: not a directory of demonstrations")
    split_dirs = (root / "train").is_dir(), (root / "test").is_dir()
    if any(split_dirs):
        if not all(split_dirs):
            raise DataError(f"{root}: has a {'train' if split_dirs[0] else 'test'}/ folder but no "
                            f"{'test' if split_dirs[0] else 'train'}/ folder; give both, or put the "
                            "action folders directly in it and pass a test fraction")
        if test_fraction is not None:
            raise DataError(f"{root}: has train/ and test/ folders; a test fraction would ignore "
                            "them. Drop the test fraction.")
        return {"train": _demo_files(root / "train"), "test": _demo_files(root / "test")}
    if test_fraction is None or not 0 < test_fraction < 1:
        raise DataError(f"{root}: no train/ and test/ folders, so give a test fraction in (0, 1) "
                        "(e.g. 0.2: the last 20 % of each action's files in name order)")
    files: dict[str, dict[str, list[Path]]] = {"train": {}, "test": {}}
    for action, paths in _demo_files(root).items():
        n_test = max(1, int(round(test_fraction * len(paths))))
        if len(paths) - n_test < 1:
            raise DataError(f"{root / action}: {len(paths)} file(s) cannot be split into train "
                            f"and test; record more demonstrations of '{action}'")
        files["train"][action], files["test"][action] = paths[:-n_test], paths[-n_test:]
    return files


def csv_to_demos(directory: str | os.PathLike, out: str | os.PathLike, *, name: str,
                 human_joints: Sequence[str], robot_joints: Sequence[str], sample_rate: float,
                 robot_kind: str = "joints", test_fraction: float | None = None,
                 actions: Sequence[str] | None = None, **save_kw: object) -> Path:
    """Read ``directory`` (layout in the module docstring) and write ``out`` with ``save_demos``.

    ``actions`` fixes the action order (ids 0, 1, ...); default: the folder names sorted.
    ``save_kw`` go to ``save_demos`` (units, description, window). Returns ``out``.
    """
    root = Path(directory)
    if robot_kind not in ROBOT_KINDS:
        raise DataError(f"robot_kind '{robot_kind}': use one of {ROBOT_KINDS}")
    files = collect(root, test_fraction)
    found = sorted(set(files["train"]) | set(files["test"]))
    if not found:
        raise DataError(f"{root}: no <action>/*.csv files found (layout: "
                        f"{root}/train/<action>/*.csv and {root}/test/<action>/*.csv)")
    names = list(actions) if actions is not None else found
    unknown = sorted(set(found) - set(names))
    if unknown:
        raise DataError(f"{root}: action folder(s) {unknown} are not in the given actions {names}")
    missing = [a for a in names if a not in files["train"]]
    if missing:
        raise DataError(f"{root}: no training demonstrations for action(s) {missing}")
    demos: dict[str, list[Demo]] = {}
    sources: dict[str, list[str]] = {}
    stamped: dict[str, float] = {}  # file -> the rate its time column says
    for split in ("train", "test"):
        demos[split], sources[split] = [], []
        for action in names:
            for p in files[split].get(action, []):
                human, robot, stamps = read_csv(p, human_joints, robot_joints, robot_kind,
                                                with_time=True)
                demos[split].append((human, robot, action))
                sources[split].append(str(p))
                rate = None if stamps is None else stamp_rate(stamps)
                if rate is not None:
                    stamped[str(p)] = rate
    _check_rates(stamped, sample_rate)
    return save_demos(out, name, demos["train"], demos["test"], action_names=names,
                      human_joints=human_joints, robot_joints=robot_joints,
                      sample_rate=sample_rate, robot_kind=robot_kind, sources=sources,
                      **save_kw)  # type: ignore[arg-type]
