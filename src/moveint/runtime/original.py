"""Convert a checkpoint of the original MoVEInt code (PROTOCOL.md §7) into a run directory.

The original file is a ``torch.save`` pickle: ``{"model": state_dict, "optimizer": ...,
"epoch": int, "args": argparse.Namespace(latent_dim, num_components, hidden_sizes, std_reg,
activation, dataset, ...)}``. It is read with ``torch.load(weights_only=True)`` allowing only
``argparse.Namespace``, numpy scalars / dtypes and paths (rebuilt as pure paths) beyond tensors
and plain containers (``ALLOWED_GLOBALS``), so nothing in the file can run code.

Its layout is our ``MoVEInt`` with ``head_activation=True`` (activation after the MDN mean /
log-std heads and after ``robot_mean``) and ``decoder_output_activation=True``; the only renamed
tensors are ``robot_std.{weight,bias}`` (a bare Linear there, ``robot_std.0`` here).
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import pickle
import re
import struct
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from moveint import activations as acts
from moveint.datasets import registry
from moveint.datasets.base import DatasetInfo
from moveint.datasets.download import sha256_of
from moveint.errors import CheckpointError, DataNotFoundError, MoveintError, MoveintWarning, warn
from moveint.models.moveint import MoVEInt, MoVEIntConfig
from moveint.runtime.conventions import LIMITS_FILE
from moveint.training import checkpoint as ck

# args.dataset of the original code (its dataset class names) -> our registry names
ORIGINAL_DATASETS = {
    "NuiSIHH": "nuisi-hhi", "NuiSIPepper": "nuisi-pepper", "BuetepageYumi": "buetepage-yumi",
    "BuetepageHH": "buetepage-hhi", "BuetepagePepper": "buetepage-pepper",
    "HandoverHH": "handover-hhi",
}
# the original code's single-type handover sets: same layout and rate as handover-hhi
SUBSET_HINTS = {"UnimanualHandover": "handover-hhi", "BimanualHandover": "handover-hhi"}
RENAMES = {"robot_std.weight": "robot_std.0.weight", "robot_std.bias": "robot_std.0.bias"}
# argparse.Namespace, plus numpy scalars and dtypes (np.int64 / np.float64 values in args, e.g.
# from a config loaded with numpy) and filesystem paths (args.results = Path(...)): rebuilding
# those runs no code from the file. The numpy < 2 pickle name is allowed too. Paths are rebuilt
# as pure paths, which any OS can construct (a WindowsPath cannot be made on Linux).
_np_scalar = np._core.multiarray.scalar if hasattr(np, "_core") else np.core.multiarray.scalar
ALLOWED_GLOBALS: list[Any] = [argparse.Namespace, np.dtype, _np_scalar,
                              (_np_scalar, "numpy.core.multiarray.scalar"),
                              *(type(np.dtype(c)) for c in "?bhilqBHILQefdgUS"),
                              *((pure, f"pathlib.{name}") for pure, name in (
                                  (pathlib.PurePosixPath, "PosixPath"),
                                  (pathlib.PurePosixPath, "PurePosixPath"),
                                  (pathlib.PureWindowsPath, "WindowsPath"),
                                  (pathlib.PureWindowsPath, "PureWindowsPath")))]
# the names the refusal lists: the classes a checkpoint may name (dtype classes aside)
ALLOWED_NAMES = ({"argparse.Namespace", "numpy.dtype", "numpy._core.multiarray.scalar"}
                 | {g[1] for g in ALLOWED_GLOBALS if isinstance(g, tuple)})


# No unsafe load is suggested: loading such a file with weights_only=False would run any code it
# holds, so only whoever wrote it (and can trust it) should re-save it.
_RESAVE = ("which torch's safe loader cannot read. Re-save it with torch.save's default protocol "
           "where it was written (from the training code's own objects), then import that file")
# torch's legacy format begins with a pickled magic number; protocol 0 writes it as text
_LEGACY_MAGIC_P0 = b"L119547037146038801333356"


def _not_a_checkpoint(path: Path) -> str | None:
    """Why ``path`` cannot be an intact ``torch.save`` file, from its bytes; None if it may be."""
    with path.open("rb") as f:
        head = f.read(32)
    is_zip = zipfile.is_zipfile(path)  # reads the end of the file: once
    if head[:4] == b"PK\x03\x04" and not is_zip:
        return "a truncated or damaged zip archive (an interrupted download?); download it again"
    if is_zip:
        try:
            with zipfile.ZipFile(path) as z:
                if not any(n.endswith("data.pkl") for n in z.namelist()):
                    return None  # an .npz or another archive: torch.load names it
                bad = _bad_crc(z)  # torch.load does not check the CRCs: flipped bytes load
        except (zipfile.BadZipFile, OSError, EOFError) as exc:
            return f"a damaged zip archive ({exc}); download or copy it again"
        return (f"damaged: member {bad!r} fails its CRC check (a broken download or copy); "
                "download or copy it again") if bad else None
    if head.startswith(_LEGACY_MAGIC_P0):
        return f"written with pickle protocol 0 or 1 (torch.save(..., pickle_protocol=0)), {_RESAVE}"
    if head and all(32 <= b < 127 or b in b"\t\r\n" for b in head[:16]):  # text, JSON, ...
        return f"not a PyTorch checkpoint (it starts with {head[:12]!r}: text)"
    if len(head) >= 9 and head[8:9] == b"{" and struct.unpack("<Q", head[:8])[0] < 100_000_000:
        run = path.parent if (path.parent / ck.CONFIG).exists() else None
        return ("a safetensors weights file (moveint writes these as model.safetensors); an "
                "original-code checkpoint is a torch.save file. For moveint's own weights, use "
                "the run directory as it is" + (f": `moveint evaluate {run}`" if run else "")
                + "; nothing to import")
    return None


def _bad_crc(z: zipfile.ZipFile) -> str | None:
    """The first member whose data does not match its CRC-32; members stored with CRC 0 are
    skipped (torch.save with serialization config compute_crc32=False writes those)."""
    for info in z.infolist():
        if info.CRC == 0:
            continue
        try:
            with z.open(info) as f:
                while f.read(1 << 20):
                    pass
        except zipfile.BadZipFile:
            return info.filename
    return None


def load_original(path: str | os.PathLike) -> dict[str, Any]:
    """``torch.load`` the file without executing anything from it (weights_only + Namespace)."""
    path = Path(path)
    if path.is_dir():
        raise CheckpointError(
            f"{path}: a directory; pass the checkpoint file itself (the original code writes "
            "e.g. models/final_399.pth)" + (f", or for a moveint run use it as it is: `moveint "
                                            f"evaluate {path}`" if (path / ck.CONFIG).is_file()
                                            else ""))
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found")
    why = _not_a_checkpoint(path)
    if why:
        raise CheckpointError(f"{path}: {why}")
    try:
        with torch.serialization.safe_globals(ALLOWED_GLOBALS), warnings.catch_warnings():
            # its protocol-4 notice precedes our own message for that case (below)
            warnings.filterwarnings("ignore", "Detected pickle protocol", UserWarning)
            obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        if "Unsupported operand" in str(exc):  # torch's safe unpickler reads protocol 2 only
            raise CheckpointError(
                f"{path}: written with a pickle protocol other than torch's default 2 "
                f"(torch.save(..., pickle_protocol=N)), {_RESAVE}") from None
        try:
            found = torch.serialization.get_unsafe_globals_in_checkpoint(str(path))
        except Exception:  # noqa: BLE001 - only used to improve the message
            found = []
        extra = sorted(set(found) - ALLOWED_NAMES)
        what = f" (it references {', '.join(extra[:6])})" if extra else ""
        raise CheckpointError(
            f"{path}: refused to load: the file needs objects other than tensors, plain "
            f"containers, numpy scalars, paths and argparse.Namespace{what}, and unpickling them "
            "could execute code from the file. An original MoVEInt checkpoint holds only "
            "{model, optimizer, epoch, args}; whoever wrote it can re-save just those entries, "
            "with plain values in args (numbers, strings, lists), from the training code's own "
            "objects, then import that file.") from exc
    except Exception as exc:  # noqa: BLE001 - torch raises KeyError / AssertionError on damage
        raise CheckpointError(f"{path}: not a readable PyTorch checkpoint "
                              f"({type(exc).__name__}: {exc})") from exc
    if not isinstance(obj, dict):
        raise CheckpointError(f"{path}: holds a {type(obj).__name__}, expected the original "
                              "checkpoint dict {model, optimizer, epoch, args}")
    return obj


# where other training scripts keep the state dict when it is not under 'model' (PROTOCOL §7)
STATE_KEYS = ("model", "model_state_dict", "state_dict")
# key prefixes of wrapped modules: nn.DataParallel / DistributedDataParallel, torch.compile
WRAPPER_PREFIXES = ("module.", "_orig_mod.")


def _unwrapped(key: str) -> str:
    while key.startswith(WRAPPER_PREFIXES):
        key = key.split(".", 1)[1]
    return key


def _state_dict(obj: dict[str, Any], path: Path) -> dict[str, torch.Tensor]:
    key = next((k for k in STATE_KEYS if isinstance(obj.get(k), dict)), None)
    bare = obj if obj and all(isinstance(v, torch.Tensor) for v in obj.values()) else None
    state = obj[key] if key is not None else bare
    if not isinstance(state, dict) or not state:
        raise CheckpointError(f"{path}: no state dict under {' / '.join(map(repr, STATE_KEYS))} "
                              f"(keys: {sorted(map(str, obj))}); the original code stores it as "
                              "'model' (PROTOCOL.md §7)")
    if any(_unwrapped(str(k)).startswith("robot_std.0.") for k in state):
        # moveint's own layout (the original code names a bare Linear 'robot_std'): importing it
        # would switch on the original activations and silently change every prediction
        run = path.parent if (path.parent / ck.CONFIG).exists() else None
        raise CheckpointError(
            f"{path}: these are weights written by moveint, not an original-code checkpoint "
            "(PROTOCOL.md §7). Use the run directory as it is"
            + (f": `moveint evaluate {run}`" if run else "") + "; nothing to import.")
    out = {}
    for k, v in state.items():
        if not isinstance(v, torch.Tensor):
            raise CheckpointError(f"{path}: state-dict entry '{k}' is a {type(v).__name__}, "
                                  "not a tensor")
        k = _unwrapped(k)
        out[RENAMES.get(k, k)] = v.detach().to(torch.float32).contiguous()
    peak = {k: float(v.abs().max()) for k, v in out.items() if v.numel()}  # NaN propagates
    bad = [k for k, p in peak.items() if not math.isfinite(p)]
    if bad:
        raise CheckpointError(f"{path}: non-finite weights (NaN or inf) in {bad[:4]}: the training "
                              "diverged or the file is damaged; every prediction would be NaN")
    big = max(peak, key=peak.__getitem__, default=None)
    if big is not None and peak[big] > 1e4:  # trained MoVEInts stay near 1
        warn(f"{path}: weights up to {peak[big]:.3g} in '{big}': the "
             "file may be damaged (the legacy torch.save format has no checksum); check "
             "the imported run's scores", MoveintWarning)
    return out


def _args(obj: dict[str, Any], path: Path) -> dict[str, Any]:
    args = obj.get("args")
    if isinstance(args, argparse.Namespace):
        args = vars(args)
    elif args is not None and not isinstance(args, dict):
        warn(f"{path}: 'args' is a {type(args).__name__}, not an argparse.Namespace or "
             "dict; it is ignored (give --dataset; sizes are read from the weights)",
             MoveintWarning)
        return {}
    args = dict(args or {})
    for k in ("latent_dim", "num_components"):  # "3" from a hand-written config: coerce
        if isinstance(args.get(k), str) and args[k].strip().isdigit():
            args[k] = int(args[k])
    if isinstance(args.get("hidden_sizes"), str):  # "40,20" or "[40, 20]"
        args["hidden_sizes"] = [int(n) for n in re.findall(r"\d+", args["hidden_sizes"])]
    return args


def _dataset_of(args: dict[str, Any]) -> str | None:
    """Our name for ``args.dataset``: the original code's class name, or already ours."""
    name = str(args.get("dataset"))
    return ORIGINAL_DATASETS.get(name) or (name if name in ORIGINAL_DATASETS.values() else None)


def _shape(state: dict[str, torch.Tensor], key: str, path: Path) -> tuple[int, ...]:
    if key not in state:
        raise CheckpointError(f"{path}: tensor '{key}' missing; is this a MoVEInt checkpoint "
                              f"(PROTOCOL.md §7)? It has {sorted(state)[:6]}...")
    return tuple(state[key].shape)


def _describe(info: DatasetInfo) -> str:
    return (f"input {info.input_dim} = {info.window} x {len(info.human_layout)}, target "
            f"{info.target_dim} = {info.window} x {len(info.robot_layout)} "
            f"({', '.join(info.robot_layout[:4])}{', ...' if len(info.robot_layout) > 4 else ''})")


def _activation(state: dict[str, torch.Tensor], args: dict[str, Any], path: Path) -> str:
    """args.activation as our name; a learned activation (PReLU: 1-D weights) is refused."""
    # a parameter of an activation module: a 1-D weight at an odd Sequential index (the Linear
    # layers sit at even ones); other 1-D tensors are reported as unexpected by the layout check
    learned = sorted(k for k, v in state.items() if v.ndim < 2 and (m := re.search(
        r"\.(\d+)\.weight$", k)) and int(m.group(1)) % 2 == 1)
    if "activation" not in args and not learned:
        warn(f"{path}: args has no 'activation'; assuming LeakyReLU, the original code's "
             "default. If the model was trained with another one, predictions will be "
             "wrong: add args.activation to the file.", MoveintWarning)
    name = str(args.get("activation", "LeakyReLU"))
    try:
        if learned:
            acts.canonical("PReLU")  # raises with the reason
        return acts.canonical(name)
    except ValueError as exc:
        found = f" (the weights hold learned activation parameters: {learned[:3]})" if learned else ""
        said = f"args.activation = {name!r}" if "activation" in args else "args has no activation"
        raise CheckpointError(f"{path}: {said}{found}: {exc}") from exc


def config_from_checkpoint(state: dict[str, torch.Tensor], args: dict[str, Any],
                           info: DatasetInfo, path: Path) -> MoVEIntConfig:
    """Architecture from ``args`` (or the shapes), checked against the weights and the dataset."""
    act = _activation(state, args, path)
    in_dim = _shape(state, "human_encoder.human_encoder.0.weight", path)[1]
    # Linear layers of the human MLP (Sequential indices 0, 2, 4, ...; activations in between)
    n_hidden = len([k for k in state if k.startswith("human_encoder.human_encoder.")
                    and k.endswith(".weight") and state[k].ndim == 2])
    hidden = tuple(_shape(state, f"human_encoder.human_encoder.{2 * i}.weight", path)[0]
                   for i in range(n_hidden))
    out_dim = _shape(state, f"robot_decoder.{2 * n_hidden}.weight", path)[0]
    latent = _shape(state, "robot_mean.0.weight", path)[0]
    n_comp = _shape(state, "human_encoder.segment_logits.0.weight", path)[0]
    if (in_dim, out_dim) != (info.input_dim, info.target_dim):
        trained = args.get("dataset")
        ours = _dataset_of(args)
        hint = (f" (args.dataset = '{trained}'{f', our {ours}' if ours else ''})" if trained
                else "")
        raise CheckpointError(
            f"{path}: the checkpoint maps input {in_dim} -> target {out_dim}{hint}, but dataset "
            f"'{info.name}' has {_describe(info)}. Pass the dataset it was trained on "
            f"(--dataset; known: {', '.join(registry.names())}).")
    sizes = args.get("hidden_sizes")  # None or absent: not declared, taken from the weights
    declared = {"hidden_sizes": tuple(sizes) if sizes is not None else None,
                "latent_dim": args.get("latent_dim"), "num_components": args.get("num_components")}
    found = {"hidden_sizes": hidden, "latent_dim": latent, "num_components": n_comp}
    for k, v in declared.items():
        if v is not None and v != found[k]:
            raise CheckpointError(f"{path}: args.{k} = {v!r} but the weights have {found[k]!r}; "
                                  "the file is inconsistent")
    kw: dict[str, Any] = dict(input_dim=in_dim, target_dim=out_dim, hidden=hidden,
                              latent_dim=latent, num_components=n_comp,
                              activation=act,
                              head_activation=True, decoder_output_activation=True,
                              temporal_reduction="original",  # how the original code trained it
                              dataset=info.name, window=info.window)
    if args.get("std_reg") is not None:
        kw["std_floor"] = float(args["std_reg"])
    if args.get("beta") is not None:
        kw["beta"] = float(args["beta"])
    if args.get("mce_samples") is not None:
        kw["mc_samples"] = int(args["mce_samples"])
    return MoVEIntConfig(**kw)


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.generic) or (isinstance(v, torch.Tensor) and v.numel() == 1):
        v = v.item()  # a numpy scalar or a 0-d tensor (an epoch saved as a tensor): its value
    if isinstance(v, pathlib.PurePath):
        return str(v)
    if isinstance(v, str | int | float | bool) or v is None:
        return v
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    return repr(v)


def _stats(dataset: str, data_dir: str | os.PathLike | None) -> dict[str, Any]:
    """The training positions' stats for the runtime's convention check, if the data is here."""
    try:
        return {"observation_stats": registry.load(dataset, "train", data_dir).position_stats()}
    except DataNotFoundError:  # data not here: the run works, without that check
        return {}
    except MoveintError as exc:  # found but refused: say why, the run still works without it
        warn(f"the convention check stays off for this import: its training file was found but "
             f"not read: {exc}", MoveintWarning)
        return {}


def import_checkpoint(path: str | os.PathLike, dataset: str | None, out: str | os.PathLike,
                      force: bool = False, data_dir: str | os.PathLike | None = None) -> Path:
    """Write ``out`` (config.json + model.safetensors) from an original checkpoint; returns it.

    ``dataset`` defaults to the one named in ``args.dataset``; when both are given they must
    agree. Existing runs are not overwritten unless ``force``. When the dataset's training file
    is found (``data_dir``, else the usual places), its position stats are stored for the
    runtime's convention check.
    """
    path, run = Path(path), Path(out)
    obj = load_original(path)
    args = _args(obj, path)
    if str(args.get("model", "RMDVAE")) == "RMDN":
        raise CheckpointError(f"{path}: args.model = 'RMDN', the original code's ablation without "
                              "the robot VAE (the MDN predicts robot frames directly); only "
                              "MoVEInt (RMDVAE) checkpoints can be imported")
    trained = _dataset_of(args)
    if dataset is None:
        if trained is None:
            hint = SUBSET_HINTS.get(str(args.get("dataset")))
            said = (f"args.dataset = {args['dataset']!r} is not one we know" if "dataset" in args
                    else "the file names no dataset (args.dataset)")
            raise CheckpointError(f"{path}: {said}; pass --dataset (one of "
                                  f"{', '.join(registry.names())})"
                                  + (f"; its layout and rate are those of {hint}" if hint else ""))
        dataset = trained
    info = registry.info(dataset)
    state = _state_dict(obj, path)
    cfg = config_from_checkpoint(state, args, info, path)  # shapes vs the dataset first
    if trained is not None and trained != dataset:
        raise CheckpointError(f"{path}: trained on '{args.get('dataset')}' ({trained}), but "
                              f"--dataset is '{dataset}'; their rates and layouts differ, so "
                              f"the policy would get the wrong inputs. Use --dataset {trained}.")
    model = MoVEInt(cfg)
    missing, unexpected = [], []
    ours = model.state_dict()
    for k, v in ours.items():
        if k not in state:
            missing.append(k)
        elif tuple(state[k].shape) != tuple(v.shape):
            raise CheckpointError(f"{path}: '{k}' has shape {tuple(state[k].shape)}, expected "
                                  f"{tuple(v.shape)} for {cfg.hidden} / latent {cfg.latent_dim} "
                                  f"/ {cfg.num_components} components")
    unexpected = sorted(set(state) - set(ours))
    if missing or unexpected:
        raise CheckpointError(f"{path}: layout differs from PROTOCOL.md §7: missing "
                              f"{missing[:6]}, unexpected {unexpected[:6]}")
    model.load_state_dict(state)
    if (run / ck.CONFIG).exists() and not force:
        raise CheckpointError(f"{run}: already a run directory; choose a new --out or pass "
                              "--force to overwrite it")
    config = ck.run_config("moveint", info, cfg.to_dict(), **_stats(dataset, data_dir),
                           imported={"file": str(path.resolve()), "sha256": sha256_of(path),
                                     "epoch": _jsonable(obj.get("epoch")),
                                     "args": {k: _jsonable(v) for k, v in args.items()}})
    # the new weights are written before anything of an old run goes: a failure here keeps it
    fresh = run / f".{ck.BEST}.import"
    ck.save_weights(fresh, model.state_dict(), {"source": "moveint import-checkpoint"})
    try:
        if (run / ck.CONFIG).exists():  # --force over a run: nothing of the old one may outlive it
            removed, kept = ck.clear_run(run)
            kept = [k for k in kept if k != fresh.name]
            said = [f"removed with it: its joint limits ({LIMITS_FILE}; store them again with "
                    "moveint.runtime.save_limits if they hold for this model)"
                    ] if LIMITS_FILE in removed else []
            if kept:
                said.append(f"files it did not write are left in place: {', '.join(kept[:8])}")
            if said:
                warn(f"{run}: --force replaced the run; " + "; ".join(said), MoveintWarning)
        os.replace(fresh, run / ck.BEST)
        ck.start_run(run, config)
    finally:
        fresh.unlink(missing_ok=True)
    return run
