"""Training speed of MoVEInt on nuisi-pepper: seconds per epoch, time to a validation error, run time.

Measured side by side in one run on this machine:
  * ``torch``  - the original design: ``nn.GRU`` ops, autograd unrolls the recurrence;
  * ``fast``   - moveint's default: the GRU recurrence in compiled numba loops (FastGRU).
Both use one whole trajectory per optimizer step (the paper's schedule), AdamW, 1 CPU thread,
and one training phase, as the default does (``refit=False``; the optional ``--refit`` adds a
second phase on all training trajectories of at most the same length).

    python benchmarks/train_speed.py [--data-dir DIR] [--epochs 400] [--probe-epochs 3]
        [--target 0.05]

Seconds per epoch are medians over ``--probe-epochs`` epochs of each backend; the full run
(``--epochs``) uses the fast backend only and reports when its validation error first reached
``--target`` (rad^2, mean over actions of the validation split) and the whole-run time.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from moveint.training import TrainConfig, train
from moveint.training import checkpoint as ck


def timed_run(dataset: str, out: Path, cfg: TrainConfig, data_dir: str | None
              ) -> tuple[float, list[dict]]:
    t0 = time.perf_counter()
    train(dataset, out, config=cfg, data_dir=data_dir, progress=False, tensorboard=False)
    total = time.perf_counter() - t0
    rows = [json.loads(line) for line in (out / ck.HISTORY).read_text().splitlines()]
    return total, rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", default="nuisi-pepper")
    # as the tests: --data-dir, else $MOVEINT_DATA_DIR, else ../shared/data next to the repository
    shared = Path(__file__).resolve().parents[2] / "shared" / "data"
    p.add_argument("--data-dir", default=None if os.environ.get("MOVEINT_DATA_DIR") or
                   not shared.is_dir() else str(shared))
    p.add_argument("--epochs", type=int, default=400)
    p.add_argument("--probe-epochs", type=int, default=3)
    p.add_argument("--target", type=float, default=0.05)
    args = p.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="moveint-bench-"))
    per_epoch = {}
    for backend in ("torch", "auto"):
        cfg = TrainConfig(epochs=args.probe_epochs, gru_backend=backend, refit=False)
        _, rows = timed_run(args.dataset, tmp / f"probe-{backend}", cfg, args.data_dir)
        per_epoch[backend] = statistics.median(r["seconds"] for r in rows[1:] or rows)
    total, rows = timed_run(args.dataset, tmp / "full", TrainConfig(epochs=args.epochs, refit=False),
                            args.data_dir)
    reached = next((r for r in rows if r["val_error"] <= args.target), None)
    elapsed = 0.0
    t_target = None
    for r in rows:
        elapsed += r["seconds"]
        if r is reached:
            t_target = elapsed
            break
    best = min(rows, key=lambda r: r["val_error"])
    steps = len(json.loads((tmp / "full" / ck.CONFIG).read_text())["splits"]["fit"])
    print(f"dataset {args.dataset}: one trajectory per optimizer step, {steps} steps per epoch, "
          "torch.set_num_threads(1)")
    print(f"{'path':<34}{'s / epoch':>10}{'ms / step':>11}{'400-epoch est. s':>18}{'ratio':>8}")
    for name, key in (("nn.GRU (original design)", "torch"), ("FastGRU (numba, default)", "auto")):
        s = per_epoch[key]
        print(f"{name:<34}{s:>10.3f}{1e3 * s / steps:>11.2f}{400 * s:>18.1f}"
              f"{per_epoch['torch'] / s:>8.1f}x")
    print(f"full run, fast path: {args.epochs} epochs in {total:.1f} s "
          f"(median {statistics.median(r['seconds'] for r in rows):.3f} s / epoch)")
    if reached is not None:
        print(f"validation error <= {args.target}: epoch {reached['epoch']} after {t_target:.1f} s")
    else:
        print(f"validation error never reached {args.target}")
    print(f"best validation error {best['val_error']:.4f} at epoch {best['epoch']}")


if __name__ == "__main__":
    main()
