"""Importing checkpoints of the original MoVEInt code (PROTOCOL.md §7), safely."""

from __future__ import annotations

import argparse
import os

import numpy as np
import pytest
import torch
from test_runtime import run_cli
from torch import nn

from moveint.datasets import load
from moveint.errors import CheckpointError
from moveint.evaluation.evaluate import evaluate
from moveint.runtime import ReactivePolicy, import_checkpoint
from moveint.training.moveint_method import load_model


class OriginalLayout(nn.Module):
    """The layout PROTOCOL.md §7 describes, written from that text (not from our model).

    Like the original code, each network holds ONE activation instance (``getattr(nn, name)()``)
    reused after every layer: the human side's and the robot side's.
    """

    def __init__(self, I: int, O: int, Z: int = 5, N: int = 3, hidden=(40, 20),  # noqa: E741
                 act: str = "LeakyReLU") -> None:
        super().__init__()
        h1, h2 = hidden
        self.N, self.Z = N, Z
        self.human_encoder = nn.Module()
        he = self.human_encoder
        he.activation = ha = getattr(nn, act)()
        self.activation = ra = getattr(nn, act)()
        he.human_encoder = nn.Sequential(nn.Linear(I, h1), ha, nn.Linear(h1, h2), ha)
        he.human_mean = nn.Sequential(nn.Linear(h2, N * Z), ha)
        he.human_logstd = nn.Sequential(nn.Linear(h2, N * Z), ha)
        he.human_rnn = nn.GRU(h2, N * Z, num_layers=1, batch_first=True)
        he.segment_logits = nn.Sequential(nn.Linear(N * Z, N), nn.Softmax(-1))
        self.robot_encoder = nn.Sequential(nn.Linear(O, h1), ra, nn.Linear(h1, h2), ra)
        self.robot_mean = nn.Sequential(nn.Linear(h2, Z), ra)
        self.robot_std = nn.Linear(h2, Z)
        self.robot_decoder = nn.Sequential(nn.Linear(Z, h2), ra, nn.Linear(h2, h1), ra,
                                           nn.Linear(h1, O), ra)

    @torch.no_grad()
    def predict(self, x: torch.Tensor) -> torch.Tensor:
        """Windows (K, I) of one trajectory -> decoded combined mean (K, O), GRU from zero."""
        he = self.human_encoder
        feat = he.human_encoder(x)
        mu = he.human_mean(feat).reshape(-1, self.N, self.Z)
        out, _ = he.human_rnn(feat[None])
        alpha = he.segment_logits(out[0])
        return self.robot_decoder((mu * alpha[..., None]).sum(1))


def write_original(path, I=90, O=20, dataset="NuiSIPepper", seed=0, Z=5, N=3, hidden=(40, 20),  # noqa: ANN001, E741
                   activation="LeakyReLU", **args_over):
    torch.manual_seed(seed)
    model = OriginalLayout(I, O, Z, N, hidden, activation)
    with torch.no_grad():  # push the decoder's output into both LeakyReLU regions
        model.robot_decoder[4].bias.add_(torch.tensor([0.3, -0.3]).repeat(O // 2))
    opt = torch.optim.AdamW(model.parameters(), lr=5e-4)
    args = argparse.Namespace(results="./logs/x", seed=1234, dataset=dataset, model="RMDVAE",
                              latent_dim=Z, num_components=N, std_reg=1e-6, hidden_sizes=list(hidden),
                              ckpt=None, activation=activation, grad_clip=None, epochs=400,
                              lr=5e-4, mce_samples=10, beta=0.001)
    for k, v in args_over.items():
        setattr(args, k, v)
    torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "epoch": 399,
                "args": args}, path)
    return model


def test_import_matches_the_original_forward(tmp_path):
    ref = write_original(tmp_path / "final_399.pth")
    run = import_checkpoint(tmp_path / "final_399.pth", "nuisi-pepper", tmp_path / "run")
    model, cfg = load_model(run)
    assert cfg["model"]["head_activation"] and cfg["model"]["decoder_output_activation"]
    assert cfg["model"]["temporal_reduction"] == "original"  # how the original code trained it
    assert cfg["imported"]["epoch"] == 399 and cfg["imported"]["args"]["dataset"] == "NuiSIPepper"
    x = torch.randn(40, 90) * 0.3
    want = ref.predict(x)
    assert (want < 0).any() and (want > 0).any()
    torch.testing.assert_close(model.predict(x)["robot"], want, atol=1e-5, rtol=1e-5)
    # the streaming runtime runs it too (its own kernels, from the safetensors weights); the
    # random frames are no body-frame arm, which the convention check would rightly report
    pol = ReactivePolicy.from_run(run, "numpy", limits=None, check_convention=False)
    frames = np.random.default_rng(0).normal(0, 0.1, (30, 9))
    got = [r.window.reshape(-1) for r in pol.run(frames) if r.updated]
    feats = np.concatenate([frames, np.diff(frames, axis=0, prepend=frames[:1])], 1)
    windows = np.stack([feats[k:k + 5].reshape(-1) for k in range(26)])
    np.testing.assert_allclose(np.stack(got), ref.predict(torch.as_tensor(
        windows, dtype=torch.float32)).numpy(), atol=1e-5)


@pytest.mark.parametrize(("Z", "N", "hidden"), [(5, 8, (40, 20)), (7, 1, (60, 30))])
def test_import_other_sizes(tmp_path, Z, N, hidden):  # noqa: N803
    """The original code's argparse default is 8 components; users also change Z and sizes."""
    ref = write_original(tmp_path / "c.pth", Z=Z, N=N, hidden=hidden)
    model, cfg = load_model(import_checkpoint(tmp_path / "c.pth", None, tmp_path / "run"))
    assert (cfg["model"]["latent_dim"], cfg["model"]["num_components"]) == (Z, N)
    assert tuple(cfg["model"]["hidden"]) == hidden
    x = torch.randn(25, 90) * 0.3
    torch.testing.assert_close(model.predict(x)["robot"], ref.predict(x), atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("act", ["Tanh", "GELU", "SiLU", "Softplus", "ELU"])
def test_import_other_activations(tmp_path, act):
    """args.activation is any torch.nn class name in the original code; the runtime runs it too."""
    ref = write_original(tmp_path / "a.pth", activation=act)
    run = import_checkpoint(tmp_path / "a.pth", None, tmp_path / "run")
    model, cfg = load_model(run)
    x = torch.randn(30, 90) * 0.3
    torch.testing.assert_close(model.predict(x)["robot"], ref.predict(x), atol=1e-5, rtol=1e-5)
    pol = ReactivePolicy.from_run(run, "numpy", limits=None)
    frames = np.random.default_rng(0).normal(0, 0.1, (12, 9))
    got = [r.window.reshape(-1) for r in pol.run(frames) if r.updated]
    feats = np.concatenate([frames, np.diff(frames, axis=0, prepend=frames[:1])], 1)
    windows = torch.as_tensor(np.stack([feats[k:k + 5].reshape(-1) for k in range(8)]),
                              dtype=torch.float32)
    np.testing.assert_allclose(np.stack(got), ref.predict(windows).numpy(), atol=1e-5)


def test_prelu_checkpoint_is_refused_by_name_not_misparsed(tmp_path):
    """PReLU's learned slopes (1-D '.weight' tensors) used to be counted as hidden layers."""
    write_original(tmp_path / "p.pth", activation="PReLU")
    with pytest.raises(CheckpointError, match=r"p\.pth: args.activation = 'PReLU'.*learned "
                       r"activation parameters.*learns its negative slope"):
        import_checkpoint(tmp_path / "p.pth", None, tmp_path / "run")
    # the same weights with args.activation missing: still recognised from the tensors
    write_original(tmp_path / "q.pth", activation="PReLU", dataset="NuiSIPepper")
    obj = torch.load(tmp_path / "q.pth", weights_only=False)
    del obj["args"].activation
    torch.save(obj, tmp_path / "q.pth")
    with pytest.raises(CheckpointError, match="learned activation parameters"):
        import_checkpoint(tmp_path / "q.pth", None, tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_numpy_scalars_in_args_are_read(tmp_path):
    """np.int64 / np.float64 values in args (a config read with numpy) load safely."""
    ref = write_original(tmp_path / "n.pth", latent_dim=np.int64(5), num_components=np.int64(3),
                         std_reg=np.float64(1e-6), hidden_sizes=[np.int64(40), np.int32(20)],
                         epochs=np.int64(7), activation=np.str_("Tanh"))
    run = import_checkpoint(tmp_path / "n.pth", None, tmp_path / "run")
    model, cfg = load_model(run)
    assert cfg["imported"]["args"]["epochs"] == 7 and cfg["imported"]["args"]["hidden_sizes"] == [40, 20]
    assert cfg["model"]["activation"] == "tanh" and cfg["imported"]["args"]["activation"] == "Tanh"
    x = torch.randn(10, 90) * 0.3
    torch.testing.assert_close(model.predict(x)["robot"], ref.predict(x), atol=1e-5, rtol=1e-5)


def test_single_type_handover_names_its_dataset(tmp_path):
    write_original(tmp_path / "u.pth", I=180, O=180, dataset="UnimanualHandover")
    with pytest.raises(CheckpointError, match="'UnimanualHandover' is not one we know.*those of "
                       "handover-hhi"):
        import_checkpoint(tmp_path / "u.pth", None, tmp_path / "run")


def test_import_cli_then_evaluate_and_play(tmp_path, data_dir, capsys, monkeypatch):
    write_original(tmp_path / "orig.pth")
    assert run_cli(["import-checkpoint", str(tmp_path / "orig.pth"), "--out",
                    str(tmp_path / "run"), "--data-dir", str(data_dir)]) == 0  # dataset from args
    out = capsys.readouterr().out
    assert "nuisi-pepper: 90 -> 20" in out and "training position stats stored" in out
    from moveint.training import checkpoint as ck

    stats = ck.load_json(tmp_path / "run" / ck.CONFIG)["observation_stats"]
    assert stats == load("nuisi-pepper", "train", data_dir).position_stats()
    import moveint.runtime.original as orig
    from moveint.errors import DataError, DataNotFoundError, MoveintWarning

    def absent(*_a, **_k):  # noqa: ANN002, ANN003, ANN202 - the data file is not on this machine
        raise DataNotFoundError("not found")

    def refused(*_a, **_k):  # noqa: ANN002, ANN003, ANN202 - found, but not a file it can read
        raise DataError("data/nuisi/traj_data.npz: 32 train / 9 test trajectories ...")

    monkeypatch.setattr(orig.registry, "load", absent)
    assert run_cli(["import-checkpoint", str(tmp_path / "orig.pth"), "--out",
                    str(tmp_path / "run2")]) == 0
    assert "convention check: off for this run" in capsys.readouterr().out
    assert "observation_stats" not in ck.load_json(tmp_path / "run2" / ck.CONFIG)
    monkeypatch.setattr(orig.registry, "load", refused)  # the reason is said, not "not found"
    with pytest.warns(MoveintWarning, match=r"found but not read: data/nuisi/traj_data.npz: 32 train"):
        import_checkpoint(tmp_path / "orig.pth", None, tmp_path / "run3")
    monkeypatch.undo()
    result = evaluate(tmp_path / "run", "test", data_dir, save=False)
    assert len(result.scores) == 4 and all(np.isfinite(s.mean) for s in result.scores)
    assert run_cli(["play", str(tmp_path / "run"), "--trajectory", "0", "--data-dir",
                    str(data_dir)]) == 0
    assert float(capsys.readouterr().out.split("batch| = ")[1].split()[0]) < 1e-5
    # an existing run is not overwritten
    assert run_cli(["import-checkpoint", str(tmp_path / "orig.pth"), "--out",
                    str(tmp_path / "run")]) == 2
    assert "--force" in capsys.readouterr().err


def test_checkpoint_of_another_dataset_names_both(tmp_path):
    write_original(tmp_path / "hhi.pth", O=90, dataset="NuiSIHH")
    with pytest.raises(CheckpointError) as exc:
        import_checkpoint(tmp_path / "hhi.pth", "nuisi-pepper", tmp_path / "run")
    msg = str(exc.value)
    assert "target 90" in msg and "target 20" in msg and "nuisi-pepper" in msg
    assert "NuiSIHH" in msg and "hhi.pth" in msg
    assert not (tmp_path / "run").exists()
    # same shapes, other dataset (30 Hz NuiSI vs 20 Hz Bütepage): refused as well
    write_original(tmp_path / "bp.pth", dataset="BuetepagePepper")
    with pytest.raises(CheckpointError, match="BuetepagePepper.*buetepage-pepper.*nuisi-pepper"):
        import_checkpoint(tmp_path / "bp.pth", "nuisi-pepper", tmp_path / "run")


def test_inconsistent_or_foreign_files_are_refused(tmp_path):
    write_original(tmp_path / "bad.pth", latent_dim=7)
    with pytest.raises(CheckpointError, match="args.latent_dim = 7 but the weights have 5"):
        import_checkpoint(tmp_path / "bad.pth", None, tmp_path / "r1")
    torch.save({"weights": [1, 2]}, tmp_path / "other.pth")
    with pytest.raises(CheckpointError, match="no state dict under 'model'"):
        import_checkpoint(tmp_path / "other.pth", "nuisi-pepper", tmp_path / "r2")
    (tmp_path / "junk.pth").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="junk.pth"):
        import_checkpoint(tmp_path / "junk.pth", "nuisi-pepper", tmp_path / "r3")


class _WritesFile:
    def __init__(self, path):  # noqa: ANN001
        self.path = path

    def __reduce__(self):  # noqa: ANN204
        return (exec, (f"open({str(self.path)!r}, 'w').write('pwned')",))


class _RunsCommand:
    def __init__(self, cmd):  # noqa: ANN001
        self.cmd = cmd

    def __reduce__(self):  # noqa: ANN204
        return (os.system, (self.cmd,))


@pytest.mark.parametrize("kind", ["file", "command"])
def test_malicious_checkpoint_is_rejected_and_nothing_runs(tmp_path, kind, capsys):
    marker = tmp_path / "marker"
    payload = _WritesFile(marker) if kind == "file" else _RunsCommand(f"touch {marker}")
    model = OriginalLayout(90, 20)
    torch.save({"model": model.state_dict(), "epoch": 1, "args": payload}, tmp_path / "evil.pth")
    with pytest.raises(CheckpointError, match=r"evil\.pth: refused to load") as exc:
        import_checkpoint(tmp_path / "evil.pth", "nuisi-pepper", tmp_path / "run")
    assert ("builtins.exec" if kind == "file" else "system") in str(exc.value)
    assert run_cli(["import-checkpoint", str(tmp_path / "evil.pth"), "--dataset", "nuisi-pepper",
                    "--out", str(tmp_path / "run")]) == 2
    assert "refused to load" in capsys.readouterr().err
    assert not marker.exists() and not (tmp_path / "run").exists()


def test_real_data_stream_of_imported_model_matches_batch(tmp_path, data_dir):
    write_original(tmp_path / "o.pth", seed=2)
    run = import_checkpoint(tmp_path / "o.pth", "nuisi-pepper", tmp_path / "run")
    model, _ = load_model(run)
    traj = load("nuisi-pepper", "test", data_dir)[5]
    x, _ = traj.samples()
    ref = model.predict(torch.as_tensor(x, dtype=torch.float32))["robot"].numpy()
    pol = ReactivePolicy.from_run(run, "auto")
    got = np.stack([r.window.reshape(-1) for r in pol.run(traj.human[:, :9]) if r.updated])
    np.testing.assert_allclose(got[: len(ref)], ref, atol=1e-5, rtol=0)


def test_undeclared_hidden_sizes_and_moveint_weights(tmp_path):
    """args.hidden_sizes = None means "not declared"; a moveint run's own weights are refused."""
    ref = write_original(tmp_path / "c.pth", hidden_sizes=None)
    run = import_checkpoint(tmp_path / "c.pth", None, tmp_path / "run")
    model, _ = load_model(run)
    x = torch.randn(20, 90) * 0.3
    torch.testing.assert_close(model.predict(x)["robot"], ref.predict(x), atol=1e-5, rtol=1e-5)
    # importing it again from the run's safetensors would turn the original activations on a
    # model that may not have them: refused, pointing at the run
    from moveint.training import checkpoint as ck

    torch.save({"model": ck.load_weights(run / ck.BEST)}, tmp_path / "ours.pth")
    with pytest.raises(CheckpointError, match="weights written by moveint"):
        import_checkpoint(tmp_path / "ours.pth", "nuisi-pepper", tmp_path / "again")
    with pytest.raises(CheckpointError, match=rf"moveint evaluate {tmp_path / 'run'}"):
        import_checkpoint(run / ck.BEST, "nuisi-pepper", tmp_path / "again")
    assert not (tmp_path / "again").exists()


def test_import_for_own_demonstrations_runs_without_the_file(tmp_path):
    """The imported run stores the demonstrations' description, as a trained run does."""
    from test_demos import _save

    demos = _save(tmp_path / "d.npz", n_train=4)  # 2 actions, 4 robot angles: 90 -> 20
    write_original(tmp_path / "c.pth", dataset="Mine")
    run = import_checkpoint(tmp_path / "c.pth", str(demos), tmp_path / "run")
    demos.unlink()
    pol = ReactivePolicy.from_run(run, "numpy", limits=None)
    res = list(pol.run(np.random.default_rng(0).normal(0, 0.1, (12, 9))))
    assert sum(r.updated for r in res) == 8


def test_missing_activation_is_assumed_leaky_relu_with_a_warning(tmp_path):
    ref = write_original(tmp_path / "m.pth")
    obj = torch.load(tmp_path / "m.pth", weights_only=False)
    del obj["args"].activation
    torch.save(obj, tmp_path / "m.pth")
    with pytest.warns(UserWarning, match=r"m\.pth: args has no 'activation'; assuming LeakyReLU"):
        run = import_checkpoint(tmp_path / "m.pth", None, tmp_path / "run")
    x = torch.randn(10, 90) * 0.3
    torch.testing.assert_close(load_model(run)[0].predict(x)["robot"], ref.predict(x), atol=1e-5,
                               rtol=1e-5)


def test_rmdn_ablation_checkpoint_is_named(tmp_path):
    write_original(tmp_path / "r.pth", model="RMDN")
    with pytest.raises(CheckpointError, match=r"r\.pth: args.model = 'RMDN'.*only MoVEInt"):
        import_checkpoint(tmp_path / "r.pth", None, tmp_path / "run")


def _flip(data: bytes, where: int) -> bytes:
    b = bytearray(data)
    b[where] ^= 0x40
    return bytes(b)


def test_damaged_files_are_refused_not_imported_as_garbage(tmp_path):
    import zipfile

    from moveint.errors import MoveintWarning

    write_original(tmp_path / "ok.pth")
    raw = (tmp_path / "ok.pth").read_bytes()
    with zipfile.ZipFile(tmp_path / "ok.pth") as z:  # a byte inside a stored weight tensor
        info = next(i for i in z.infolist() if "/data/" in i.filename and i.file_size > 1000)
        start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    (tmp_path / "flipped.pth").write_bytes(_flip(raw, start + info.file_size // 2))
    with pytest.raises(CheckpointError, match="fails its CRC check"):
        import_checkpoint(tmp_path / "flipped.pth", "nuisi-pepper", tmp_path / "r1")
    assert not (tmp_path / "r1").exists()
    # the legacy format has no checksum: non-finite weights are refused, huge ones warned about
    for value, expect in ((float("nan"), "non-finite"), (3.9e35, None)):
        model = OriginalLayout(90, 20)
        with torch.no_grad():
            model.robot_decoder[4].weight[0, 0] = value
        torch.save({"model": model.state_dict(), "args": argparse.Namespace(dataset="NuiSIPepper")},
                   tmp_path / "legacy.pth", _use_new_zipfile_serialization=False)
        if expect:
            with pytest.raises(CheckpointError, match=r"non-finite .*robot_decoder\.4\.weight"):
                import_checkpoint(tmp_path / "legacy.pth", None, tmp_path / "r2")
        else:
            with pytest.warns(MoveintWarning) as caught:
                import_checkpoint(tmp_path / "legacy.pth", None, tmp_path / "r3")
            assert any("may be damaged" in str(w.message) and "robot_decoder.4.weight"
                       in str(w.message) for w in caught)


def test_checkpoints_saved_without_crcs_still_import(tmp_path):
    """torch >= 2.6 can skip the CRCs (serialization config compute_crc32=False): stored as 0."""
    from torch.utils.serialization import config

    config.save.compute_crc32 = False
    try:
        write_original(tmp_path / "nocrc.pth")
    finally:
        config.save.compute_crc32 = True
    run = import_checkpoint(tmp_path / "nocrc.pth", None, tmp_path / "run")
    assert (run / "model.safetensors").is_file()


def test_files_that_are_not_checkpoints_get_the_right_diagnosis(tmp_path):
    from safetensors.torch import save_file

    (tmp_path / "text.pth").write_text("hello world not a checkpoint")
    (tmp_path / "config.pth").write_text('{"model": {}}')
    save_file({"robot_std.0.weight": torch.zeros(5, 20)}, tmp_path / "model.safetensors")
    model = OriginalLayout(90, 20)
    ck = {"model": model.state_dict(), "args": argparse.Namespace(dataset="NuiSIPepper")}
    torch.save(ck, tmp_path / "p4.pth", pickle_protocol=4)
    torch.save(ck, tmp_path / "p0.pth", pickle_protocol=0, _use_new_zipfile_serialization=False)
    torch.save(ck, tmp_path / "zip.pth")
    whole = (tmp_path / "zip.pth").read_bytes()
    (tmp_path / "zip_cut.pth").write_bytes(whole[: len(whole) // 2])  # an interrupted download
    torch.save(ck, tmp_path / "legacy_cut.pth", _use_new_zipfile_serialization=False)
    data = (tmp_path / "legacy_cut.pth").read_bytes()
    (tmp_path / "legacy_cut.pth").write_bytes(data[: len(data) // 3])
    for name, pattern in (("text.pth", r"not a PyTorch checkpoint \(it starts with b'hello"),
                          ("config.pth", "not a PyTorch checkpoint"),
                          ("model.safetensors", "a safetensors weights file"),
                          ("p4.pth", "pickle protocol other than torch's default 2"),
                          ("p0.pth", "pickle protocol 0"),
                          ("zip_cut.pth", "a truncated or damaged zip archive"),
                          ("legacy_cut.pth", "not a readable PyTorch checkpoint")):
        with pytest.raises(CheckpointError, match=pattern) as exc:
            import_checkpoint(tmp_path / name, "nuisi-pepper", tmp_path / "r")
        assert "could execute code" not in str(exc.value), name


def test_force_replaces_a_trained_run_entirely(tmp_path):
    """--force over a run: nothing of the old run (weights, state, history, evaluations, ONNX,
    TensorBoard) survives to be read as the import's; files moveint did not write stay, named."""
    from moveint.errors import MoveintWarning
    from moveint.training import checkpoint as ck
    from moveint.training import train

    run = train("synthetic", tmp_path / "run", config=__import__("moveint").TrainConfig(epochs=1),
                progress=False)
    evaluate(run, "test")
    (run / "model.onnx").write_bytes(b"old graph")
    (run / "limits.json").write_text("null")  # the old robot's limits
    (run / "notes.txt").write_text("mine")
    assert {"last.safetensors", "state.pt", "history.jsonl", "tb", "eval_test.json"} <= {
        p.name for p in run.iterdir()}
    write_original(tmp_path / "o.pth", I=90, O=90, dataset="synthetic")
    with pytest.raises(CheckpointError, match="--force"):
        import_checkpoint(tmp_path / "o.pth", "synthetic", run)
    with pytest.warns(MoveintWarning, match=r"removed with it: its joint limits \(limits.json.*"
                                            r"files it did not write are left in place: notes.txt"):
        import_checkpoint(tmp_path / "o.pth", "synthetic", run, force=True)
    assert sorted(p.name for p in run.iterdir()) == [ck.CONFIG, ck.BEST, "notes.txt"]
    assert "imported" in ck.load_json(run / ck.CONFIG)
    # a directory that is no run keeps its folders under --force; files a new run would take for
    # its own (a history, limits set for another model) are removed, and named
    other = tmp_path / "project"
    (other / "tb").mkdir(parents=True)
    (other / "history.jsonl").write_text("mine\n")
    (other / "limits.json").write_text('{"RShoulderPitch": [-0.1, 0.1]}')
    with pytest.warns(MoveintWarning, match=r"history.jsonl, limits.json without a run's "
                                            r"config.json .* removed"):
        import_checkpoint(tmp_path / "o.pth", "synthetic", other, force=True)
    assert (other / "tb").is_dir() and not (other / "history.jsonl").exists()
    assert not (other / "limits.json").exists()
    # a failure while the new run is written keeps the old one whole
    before = sorted(p.name for p in run.iterdir())
    import moveint.runtime.original as orig

    def full_disk(*_a, **_k):  # noqa: ANN002, ANN003, ANN202
        raise OSError(28, "No space left on device")

    real = orig.ck.save_weights
    orig.ck.save_weights = full_disk
    try:
        with pytest.raises(OSError, match="No space"):
            import_checkpoint(tmp_path / "o.pth", "synthetic", run, force=True)
    finally:
        orig.ck.save_weights = real
    assert sorted(p.name for p in run.iterdir()) == before
    # every file name a run may hold is in the list --force clears (names defined elsewhere)
    from moveint.runtime.conventions import LIMITS_FILE
    from moveint.runtime.export import ONNX_FILE
    from moveint.training import hmm_gmr_method, mild_method

    assert {LIMITS_FILE, ONNX_FILE, mild_method.HMM_FILE, hmm_gmr_method.HMM_FILE,
            hmm_gmr_method.SELECTION} <= set(ck.RUN_ARTEFACTS)


def test_wrapped_or_renamed_state_dicts_import_and_a_directory_is_named(tmp_path):
    """torch.compile's '_orig_mod.' and DataParallel's 'module.' prefixes, the state dict under
    'model_state_dict', a 0-d tensor epoch; a run directory given as the file."""
    model = write_original(tmp_path / "o.pth")
    state = {f"module._orig_mod.{k}": v for k, v in model.state_dict().items()}
    args = argparse.Namespace(dataset="NuiSIPepper", activation="LeakyReLU")
    torch.save({"model_state_dict": state, "epoch": torch.tensor(399), "args": args},
               tmp_path / "w.pth")
    ref = load_model(import_checkpoint(tmp_path / "o.pth", None, tmp_path / "r0"))[0]
    run = import_checkpoint(tmp_path / "w.pth", None, tmp_path / "r1")
    got = load_model(run)[0]
    assert all(torch.equal(a, b) for a, b in zip(ref.state_dict().values(),
                                                 got.state_dict().values(), strict=True))
    from moveint.training import checkpoint as ck

    assert ck.load_json(run / ck.CONFIG)["imported"]["epoch"] == 399
    with pytest.raises(CheckpointError, match=r"a directory; pass the checkpoint file itself.*"
                                              r"moveint evaluate"):
        import_checkpoint(run, None, tmp_path / "r2")
    torch.save({"weights": state}, tmp_path / "n.pth")
    with pytest.raises(CheckpointError, match=r"no state dict under 'model' / 'model_state_dict'"):
        import_checkpoint(tmp_path / "n.pth", "nuisi-pepper", tmp_path / "r3")


def test_args_written_by_hand_are_read_or_named(tmp_path):
    from moveint.errors import MoveintWarning

    write_original(tmp_path / "s.pth", num_components="3", hidden_sizes="40,20",
                   dataset="nuisi-pepper")  # strings, and moveint's own dataset name
    run = import_checkpoint(tmp_path / "s.pth", None, tmp_path / "r1")
    assert load_model(run)[0].cfg.num_components == 3
    write_original(tmp_path / "w.pth", latent_dim="4")
    with pytest.raises(CheckpointError, match=r"args.latent_dim = 4 but the weights have 5"):
        import_checkpoint(tmp_path / "w.pth", None, tmp_path / "r2")
    model = OriginalLayout(90, 20)
    state = {**model.state_dict(), "extra.weight": torch.zeros(3)}  # 1-D, but no activation
    torch.save({"model": state, "args": "nuisi pepper run 3"}, tmp_path / "x.pth")
    for dataset, error in (("nuisi-pepper", r"unexpected \['extra.weight'\]"),
                           (None, "names no dataset")):
        with pytest.warns(MoveintWarning) as caught, pytest.raises(CheckpointError, match=error):
            import_checkpoint(tmp_path / "x.pth", dataset, tmp_path / "r3")
        assert "'args' is a str" in str(caught[0].message)


def test_fine_tuning_an_import_keeps_its_network_and_resume_names_init_from(tmp_path, data_dir):
    from moveint.training import TrainConfig, train

    write_original(tmp_path / "tanh.pth", activation="Tanh")
    imported = import_checkpoint(tmp_path / "tanh.pth", None, tmp_path / "imported", data_dir=data_dir)
    with pytest.raises(CheckpointError, match=r"imported checkpoint has no training state.*"
                                              r"--init-from"):
        train("nuisi-pepper", imported, resume=True, data_dir=data_dir, progress=False)
    # lr ~ 0: the fine-tuned run starts as the imported function, not as a LeakyReLU network
    run = train("nuisi-pepper", tmp_path / "tuned", data_dir=data_dir, progress=False,
                tensorboard=False, config=TrainConfig(epochs=1, lr=1e-12, val_fraction=0.0,
                                                      init_from=str(imported)))
    a, b = load_model(imported)[0], load_model(run)[0]
    for k in ("activation", "head_activation", "decoder_output_activation"):
        assert getattr(b.cfg, k) == getattr(a.cfg, k), k
    assert b.cfg.activation == "tanh" and b.cfg.head_activation
    x = torch.tensor(load("nuisi-pepper", "test", data_dir).samples(0)[0], dtype=torch.float32)
    torch.testing.assert_close(b.predict(x)["robot"], a.predict(x)["robot"], atol=1e-5, rtol=1e-5)
    from moveint.training import checkpoint as ck

    taken = ck.load_json(run / ck.CONFIG)["initialised_from"]["architecture_taken"]
    assert set(taken) == {"activation", "head_activation", "decoder_output_activation"}


def test_paths_inside_args_are_read_without_unpickling_code(tmp_path):
    """args.results = Path(...) (as a training script writes it, on Linux or Windows) imports:
    paths are rebuilt as pure paths, which runs no code from the file, and recorded as text.
    Anything else outside the allowed objects is still refused, with no unsafe load advised."""
    import pathlib

    from moveint.training import checkpoint as ck

    model = write_original(tmp_path / "o.pth")
    args = argparse.Namespace(dataset="NuiSIPepper", activation="LeakyReLU",
                              results=pathlib.PosixPath("logs/x"),
                              ckpt=pathlib.PureWindowsPath("C:/runs/a.pth"))
    f = tmp_path / "p.pth"
    torch.save({"model": model.state_dict(), "epoch": 399, "args": args}, f)
    run = import_checkpoint(f, None, tmp_path / "r")
    assert load_model(run)[0].cfg.dataset == "nuisi-pepper"
    saved = ck.load_json(run / ck.CONFIG)["imported"]["args"]
    assert saved["results"] == "logs/x" and saved["ckpt"] == "C:\\runs\\a.pth"
    torch.save({"model": model.state_dict(), "args": argparse.Namespace(
        dataset="NuiSIPepper", sched=torch.optim.lr_scheduler.StepLR)}, tmp_path / "s.pth")
    with pytest.raises(CheckpointError, match="could execute code") as exc:
        import_checkpoint(tmp_path / "s.pth", None, tmp_path / "r2")
    assert "weights_only=False" not in str(exc.value) and "StepLR" in str(exc.value)
