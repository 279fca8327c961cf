"""Latency of one reactive step: PyTorch eager vs numpy vs numba vs onnxruntime, side by side.

    python benchmarks/step_latency.py [--run RUN_DIR] [--steps 5000] [--warmup 500]

Two rows per backend: the model step alone (window + GRU state -> prediction) and a full
``ReactivePolicy.step`` (observation -> velocity, window, model, smoothing/limits, result).
All paths share the same weights and inputs and are timed round-robin in chunks in one
process (so a change of machine load hits all of them alike), with one thread each
(torch.set_num_threads(1), onnxruntime intra-op threads 1). Without ``--run`` a freshly
initialised nuisi-pepper model is used (latency does not depend on the weights). The ONNX
model is exported into a temporary directory when the run has none (needs onnxscript).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", default=None, help="run directory (default: fresh nuisi-pepper model)")
    ap.add_argument("--steps", type=int, default=5000, help="timed steps per path")
    ap.add_argument("--warmup", type=int, default=500, help="untimed steps per path first")
    ap.add_argument("--chunk", type=int, default=250, help="steps per path per round-robin turn")
    ap.add_argument("--no-onnx", action="store_true")
    args = ap.parse_args()

    import numpy as np
    import torch

    try:
        from moveint.runtime import ReactivePolicy
    except ImportError:  # running from a checkout without `pip install -e .`
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
        from moveint.runtime import ReactivePolicy
    from moveint.datasets import registry
    from moveint.models.moveint import MoVEInt, MoVEIntConfig
    from moveint.runtime import kernels
    from moveint.training import checkpoint as ck

    torch.set_num_threads(1)
    tmp = Path(tempfile.mkdtemp(prefix="moveint_bench_"))
    run = Path(args.run) if args.run else tmp / "run"
    if args.run is None:
        info = registry.info("nuisi-pepper")
        torch.manual_seed(0)
        model = MoVEInt(MoVEIntConfig.for_dataset(info))
        ck.save_weights(run / ck.BEST, model.state_dict())
        ck.save_json(run / ck.CONFIG, {"method": "moveint", "dataset": info.name,
                                       "dims": [info.input_dim, info.target_dim],
                                       "model": model.cfg.to_dict()})
    backends = ["torch", "numpy"] + (["numba"] if kernels.HAVE_NUMBA else [])
    onnx_path = None
    if not args.no_onnx:
        try:
            import onnxruntime  # noqa: F401

            from moveint.runtime.export import ONNX_FILE, export_onnx

            onnx_path = run / ONNX_FILE
            if args.run is None or not onnx_path.is_file():
                onnx_path = export_onnx(run, tmp / ONNX_FILE)
            backends.append("onnx")
        except Exception as exc:  # noqa: BLE001 - report and go on without it
            print(f"onnx skipped: {type(exc).__name__}: {exc}")

    policies = {b: ReactivePolicy.from_run(run, b, onnx_path=onnx_path) for b in backends}
    p0 = policies[backends[0]]
    rng = np.random.default_rng(0)
    n_frames = args.warmup + args.steps
    # a smooth random arm motion in the body frame (m): shoulder, elbow, wrist
    base = np.array([0.0, -0.17, 0.0, 0.0, -0.22, -0.28, 0.1, -0.24, -0.52])
    frames = base + np.cumsum(rng.normal(0, 0.002, (n_frames, p0.n_pos)), axis=0)
    x = rng.normal(0, 0.1, (n_frames, p0.info.input_dim))
    h = np.tanh(rng.normal(0, 0.5, (n_frames, p0.model.hidden_size)))

    # parity first: every backend's model step against torch on a few inputs
    ref = [policies["torch"].model(x[i], h[i]) for i in range(20)]
    parity = {}
    for b in backends:
        got = [policies[b].model(x[i], h[i]) for i in range(20)]
        parity[b] = max(float(np.abs(g - r).max()) for g, r in zip(got, ref, strict=True))

    paths = {}
    for b in backends:
        pol = policies[b]
        paths[f"{b}: model step"] = ("model", pol)
        paths[f"{b}: ReactivePolicy.step"] = ("policy", pol)
    times = {k: [] for k in paths}
    clock = time.perf_counter_ns

    def run_chunk(kind: str, pol: ReactivePolicy, lo: int, hi: int, out: list | None) -> None:
        if kind == "model":
            f = pol.model
            for i in range(lo, hi):
                t0 = clock()
                f(x[i], h[i])
                t1 = clock()
                if out is not None:
                    out.append(t1 - t0)
        else:
            for i in range(lo, hi):
                t0 = clock()
                pol.step(frames[i])
                t1 = clock()
                if out is not None:
                    out.append(t1 - t0)

    for kind, pol in paths.values():  # warm-up
        pol.reset()
        run_chunk(kind, pol, 0, args.warmup, None)
    for lo in range(args.warmup, n_frames, args.chunk):  # round-robin timed chunks
        hi = min(lo + args.chunk, n_frames)
        for name, (kind, pol) in paths.items():
            run_chunk(kind, pol, lo, hi, times[name])

    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"python {platform.python_version()}, torch {torch.__version__} (1 thread), numpy "
          f"{np.__version__}" + (f", numba {kernels.numba.__version__}" if kernels.HAVE_NUMBA else "")
          + (f", onnxruntime {sys.modules['onnxruntime'].__version__}" if "onnx" in backends else ""))
    print(f"{os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"{args.steps} timed steps per path after {args.warmup} warm-up, round-robin chunks of "
          f"{args.chunk}; model {p0.info.name} {p0.info.input_dim} -> {p0.info.target_dim}")
    ref_name = "torch: model step"
    ref_med = float(np.median(times[ref_name])) / 1e3
    ref_p99 = float(np.percentile(times[ref_name], 99)) / 1e3
    print(f"{'path':<32}{'median µs':>11}{'p99 µs':>10}{'mean µs':>10}{'x faster (median)':>19}"
          f"{'x faster (p99)':>16}{'max |Δ| vs torch':>18}")
    for name, t in times.items():
        a = np.asarray(t) / 1e3
        med, p99 = float(np.median(a)), float(np.percentile(a, 99))
        b = name.split(":")[0]
        print(f"{name:<32}{med:>11.1f}{p99:>10.1f}{a.mean():>10.1f}{ref_med / med:>19.1f}"
              f"{ref_p99 / p99:>16.1f}{parity[b]:>18.1e}")
    print("ratios: torch eager model step / path (higher = faster); max |Δ|: model outputs vs "
          "torch on 20 random (window, state) pairs")


if __name__ == "__main__":
    main()
