"""Forward+backward wall time of nn.GRU vs FastGRU (numba / numpy loops) on one sequence.

    python benchmarks/gru_speed.py [--T 273] [--reps 200] [--cold-jit]

All candidates share the same weights and input and are timed round-robin in one process,
with torch.set_num_threads(1). --cold-jit points numba at an empty cache dir so the printed
JIT time is a real compile rather than a cache load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--T", type=int, default=273)
    ap.add_argument("--I", type=int, default=20)
    ap.add_argument("--H", type=int, default=15)
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--cold-jit", action="store_true", help="compile numba into an empty cache")
    args = ap.parse_args()
    if args.cold_jit:
        os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="numba_cold_")

    import torch

    try:
        from moveint.models import fast_gru
    except ImportError:  # running from a checkout without `pip install -e .`
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
        from moveint.models import fast_gru

    torch.set_num_threads(1)
    torch.manual_seed(0)
    T, n_in, H = args.T, args.I, args.H
    print(f"torch {torch.__version__}, torch.set_num_threads(1) -> {torch.get_num_threads()} "
          f"thread; float32; T={T} I={n_in} H={H}; reps={args.reps} (+{args.warmup} warm-up), "
          "round-robin")

    backends = ["numba", "numpy"] if fast_gru.HAVE_NUMBA else ["numpy"]
    if fast_gru.HAVE_NUMBA:
        secs = fast_gru.compile_numba_kernels((torch.float32,))
        stats = [k.stats for k in fast_gru._LOOPS["numba"]]
        hits = sum(sum(s.cache_hits.values()) for s in stats)
        misses = sum(sum(s.cache_misses.values()) for s in stats)
        how = "compiled" if misses else "loaded from cache"
        print(f"numba {fast_gru.numba.__version__}: float32 kernels {how} in {secs:.2f} s "
              f"(cache hits {hits}, misses {misses}, dir {stats[0].cache_path})")
    else:
        print("numba not importable: numpy fallback only")

    ref = torch.nn.GRU(n_in, H)
    models: dict[str, torch.nn.Module] = {"nn.GRU": ref}
    for b in backends:
        models[f"FastGRU[{b}]"] = fast_gru.FastGRU(n_in, H, backend=b)
        models[f"FastGRU[{b}]"].load_state_dict(ref.state_dict())
    x = torch.randn(T, n_in, requires_grad=True)  # x requires grad, as when fed by an encoder
    h0 = torch.randn(H)
    w_out, w_h = torch.randn(T, H), torch.randn(H)

    def run(name: str, m: torch.nn.Module) -> tuple[float, float, torch.Tensor]:
        m.zero_grad(set_to_none=True)
        x.grad = None
        t0 = time.perf_counter()
        out, h_T = m(x, h0[None] if name == "nn.GRU" else h0)
        loss = (out * w_out).sum() + (h_T.reshape(-1) * w_h).sum()
        t1 = time.perf_counter()
        loss.backward()
        t2 = time.perf_counter()
        return t1 - t0, t2 - t0, out.detach()

    times: dict[str, list[tuple[float, float]]] = {n: [] for n in models}
    outs = {}
    for rep in range(args.warmup + args.reps):
        for name, m in models.items():
            fwd, total, outs[name] = run(name, m)
            if rep >= args.warmup:
                times[name].append((fwd, total))

    def q(v: list[float], p: float) -> float:
        return statistics.quantiles(v, n=100, method="inclusive")[int(p) - 1] * 1e3

    base = statistics.median(t for _, t in times["nn.GRU"])
    print(f"\n{'model':<16}{'fwd med ms':>11}{'fwd+bwd med ms':>16}{'fwd+bwd p90 ms':>16}"
          f"{'speed-up':>10}{'max|out-ref|':>14}")
    for name, ts in times.items():
        tot = [t for _, t in ts]
        err = (outs[name] - outs["nn.GRU"]).abs().max().item()
        print(f"{name:<16}{statistics.median(f for f, _ in ts) * 1e3:>11.3f}"
              f"{statistics.median(tot) * 1e3:>16.3f}{q(tot, 90):>16.3f}"
              f"{base / statistics.median(tot):>9.1f}x{err:>14.1e}")


if __name__ == "__main__":
    main()
