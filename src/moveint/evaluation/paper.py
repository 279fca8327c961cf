"""Published Table II of the MoVEInt paper (mean, std per action), keyed by our dataset names.

Units follow PROTOCOL.md §3: Cartesian rows are the measure x100 (the paper's "cm"), joint-angle
rows are rad^2 (the paper's "rad").
"""

from __future__ import annotations

from collections.abc import Mapping

# the published files' facts live with the data (PROTOCOL.md §1); re-exported for callers here
from moveint.datasets.registry import published_counts, published_sha256

# the methods of Table II that `compare` runs, and their names as the paper prints them (kept
# here, without torch, so the CLI's parser does not import the training code)
DEFAULT_METHODS = ("moveint", "mild", "buetepage", "hmm-gmr")
PAPER_NAMES = {"moveint": "MoVEInt", "mild": "MILD", "buetepage": "Bütepage et al.",
               "hmm-gmr": "HMM-GMR"}

METHODS = ("mild", "buetepage", "moveint")

_W, _H, _R, _P = "wave", "handshake", "rocket", "parachute"

# dataset -> action -> (MILD, Bütepage et al., MoVEInt), each (mean, std)
TABLE2: dict[str, dict[str, tuple[tuple[float, float], ...]]] = {
    "buetepage-hhi": {
        _W: ((0.788, 1.226), (4.121, 2.252), (0.448, 0.630)),
        _H: ((1.654, 1.549), (1.181, 0.859), (0.196, 0.153)),
        _R: ((0.370, 0.682), (0.544, 1.249), (0.123, 0.175)),
        _P: ((0.537, 0.579), (0.977, 1.141), (0.314, 0.348)),
    },
    "buetepage-pepper": {
        _W: ((0.103, 0.103), (0.664, 0.277), (0.087, 0.089)),
        _H: ((0.056, 0.041), (0.184, 0.141), (0.015, 0.014)),
        _R: ((0.018, 0.035), (0.033, 0.045), (0.007, 0.015)),
        _P: ((0.088, 0.148), (0.189, 0.196), (0.048, 0.112)),
    },
    "buetepage-yumi": {
        _W: ((1.033, 1.204), (0.225, 0.302), (0.147, 0.072)),
        _H: ((0.068, 0.052), (0.133, 0.214), (0.057, 0.044)),
        _R: ((0.128, 0.071), (0.147, 0.119), (0.093, 0.045)),
        _P: ((0.028, 0.034), (0.181, 0.155), (0.081, 0.082)),
    },
    "nuisi-hhi": {
        _W: ((0.408, 0.538), (3.168, 3.392), (0.298, 0.274)),
        _H: ((0.311, 0.259), (1.489, 3.327), (0.149, 0.120)),
        _R: ((1.142, 1.375), (3.576, 3.082), (0.673, 0.679)),
        _P: ((0.453, 0.578), (2.008, 2.024), (0.291, 0.199)),
    },
    "nuisi-pepper": {
        _W: ((0.046, 0.059), (0.057, 0.093), (0.044, 0.048)),
        _H: ((0.020, 0.014), (0.083, 0.075), (0.011, 0.008)),
        _R: ((0.077, 0.067), (0.101, 0.086), (0.045, 0.045)),
        _P: ((0.022, 0.027), (0.049, 0.040), (0.017, 0.014)),
    },
    "handover-hhi": {
        "unimanual": ((0.441, 0.280), (1.133, 0.721), (0.441, 0.221)),
        "bimanual": ((0.869, 0.964), (0.990, 0.764), (0.685, 0.643)),
    },
}


def paper_value(dataset: str, action: str, method: str = "moveint") -> tuple[float, float] | None:
    """(mean, std) published for ``method`` on ``dataset``/``action``, or None if not in the paper."""
    row = TABLE2.get(dataset, {}).get(action)
    if row is None or method not in METHODS:
        return None
    return row[METHODS.index(method)]


# The original MoVEInt code retrained from scratch on this machine (mean of seeds 0 and 1), from
# the project's issue tracker: the floor our from-scratch training must reach.
ORIGINAL_FROM_SCRATCH: dict[str, dict[str, float]] = {
    "nuisi-pepper": {_W: 0.045, _H: 0.017, _R: 0.050, _P: 0.026},
    "nuisi-hhi": {_W: 0.504, _H: 0.205, _R: 1.124, _P: 0.716},
    "buetepage-yumi": {_W: 0.343, _H: 0.099, _R: 0.206, _P: 0.186},
}


def paper_note(dataset: str, split: str, counts: Mapping[str, int], sha256: str | None = None) -> str:
    """Why the paper's values (Table II, original code) do not compare with a result, or "".

    ``counts``: trajectories per action of the evaluated split; ``sha256``: of the evaluated
    file, when known (a file with the published counts may still hold other data). "" also
    when the paper has no value for ``dataset`` (nothing is shown, so nothing needs explaining).
    """
    if dataset not in TABLE2:
        return ""
    if split != "test":
        return (f"paper values omitted: Table II is measured on the test split, this is the "
                f"'{split}' split")
    published = published_counts(dataset, "test")
    if published is not None and dict(counts) != published:
        got = ", ".join(f"{a} {counts.get(a, 0)}" for a in published)
        want = ", ".join(f"{a} {n}" for a, n in published.items())
        return (f"paper values omitted: the evaluated test split has {got} trajectories per action, "
                f"the published file {want} (PROTOCOL.md §1); it is not the published data")
    published_sha = published_sha256(dataset)
    if sha256 and published_sha and sha256 != published_sha:
        return (f"paper values omitted: the evaluated file's sha256 {sha256[:12]}… differs from the "
                f"published file's {published_sha[:12]}… (PROTOCOL.md §1); it is not the published data")
    return ""
