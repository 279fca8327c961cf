"""``moveint plot`` and ``moveint report``: argparse subcommands over ``moveint.viz``.

Wire into ``moveint.cli.build_parser`` with ``add_commands(sub, data_dir)``. Importing this
module is cheap: matplotlib is imported only when a command runs (with the Agg backend).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def _use_agg() -> None:
    # Command-line use only: no display. The library itself never changes the backend.
    import matplotlib

    matplotlib.use("Agg")


def _default_out(run: str, split: str, trajectory: int, suffix: str) -> Path:
    from moveint.training import checkpoint as ck

    dataset = ck.load_json(Path(run) / ck.CONFIG).get("dataset", "run")
    return Path(f"{dataset}-{Path(run).resolve().name}-{split}{trajectory}{suffix}")


def _plot(args: argparse.Namespace) -> None:
    _use_agg()
    from moveint.viz.animation import animate_trajectory
    from moveint.viz.figures import plot_trajectory, save_figure

    ds = None
    if args.dataset is not None:  # read the run's data from elsewhere (e.g. a moved .npz)
        from moveint.training import checkpoint as ck
        from moveint.viz.data import load_split

        ds = load_split(ck.load_json(Path(args.run_dir) / ck.CONFIG), args.split, args.data_dir,
                        args.dataset)
    suffix = ".gif" if args.animate else ".png"
    out = Path(args.out) if args.out else _default_out(args.run_dir, args.split, args.trajectory, suffix)
    if args.animate:
        if out.suffix.lower() != ".gif":
            raise SystemExit(f"moveint plot --animate: --out must end in .gif, not '{out.suffix}'")
        animate_trajectory(args.run_dir, args.trajectory, args.split, args.data_dir, out,
                           partner_distance=args.partner_distance, max_frames=args.max_frames,
                           fps=args.fps, dpi=args.dpi or 72, dataset=ds)
    else:
        fig = plot_trajectory(args.run_dir, args.trajectory, args.split, args.data_dir,
                              partner_distance=args.partner_distance, n_poses=args.poses,
                              dpi=args.dpi or 100, dataset=ds)
        save_figure(fig, out)
    print(f"wrote {out}")


def _report(args: argparse.Namespace) -> None:
    _use_agg()
    from moveint.viz.report import write_report

    out = write_report(args.run_dirs, args.out, args.data_dir, args.split,
                       figures=not args.no_figures, dpi=args.dpi,
                       partner_distance=args.partner_distance, source=args.dataset)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB, self-contained)")


def add_commands(sub: argparse._SubParsersAction, data_dir_parent: argparse.ArgumentParser) -> None:
    """Add the ``plot`` and ``report`` subcommands to ``sub`` (``--data-dir`` from the parent)."""
    pl = sub.add_parser(
        "plot", parents=[data_dir_parent],
        help="the paper's Fig. 4 for one trajectory of a run (PNG), or an animation (GIF)",
        description="Draw one trajectory the way the paper's Fig. 4 does: human red, generated "
                    "robot blue, ground truth black, mixture components green/magenta/orange, "
                    "and the mixture weights over time.")
    pl.add_argument("run_dir")
    pl.add_argument("--trajectory", "-k", type=int, default=0, metavar="K",
                    help="index of the trajectory in the split (default 0)")
    pl.add_argument("--split", default="test", choices=["train", "test"])
    pl.add_argument("--dataset", default=None, metavar="NAME|PATH.npz",
                    help="read the run's data from here (e.g. its demonstrations file, moved)")
    pl.add_argument("--out", "-o", default=None,
                    help="output file (.png, .pdf, .svg; .gif with --animate); default "
                         "DATASET-RUN-SPLITK.png in the current directory")
    pl.add_argument("--animate", action="store_true", help="write an animated GIF instead")
    pl.add_argument("--partner-distance", type=float, default=None, metavar="M",
                    help="metres between the two people's body frames in the 3D scene "
                         "(default 1.0; the partner is turned 180° about z to face the human)")
    pl.add_argument("--poses", type=int, default=3, help="arm poses drawn in the 3D view")
    pl.add_argument("--max-frames", type=int, default=40, help="animation frames (subsampled)")
    pl.add_argument("--fps", type=float, default=None, help="animation speed (default: real time)")
    pl.add_argument("--dpi", type=float, default=None, help="default 100 (PNG), 72 (GIF)")
    pl.set_defaults(func=_plot)

    rp = sub.add_parser(
        "report", parents=[data_dir_parent],
        help="one self-contained HTML page: Table II vs the paper, training curves, figures",
        description="Write one HTML file (images embedded) with the Table II measure per action "
                    "of each run beside the paper's value, a summary across the seeds of one "
                    "setting (runs of other settings or of the same seed are not pooled), "
                    "the training curves and one Fig. 4 figure per action.")
    rp.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    rp.add_argument("--out", "-o", default="report.html")
    rp.add_argument("--split", default="test", choices=["train", "test"])
    rp.add_argument("--dataset", default=None, metavar="NAME|PATH.npz",
                    help="read every run's data from here (e.g. their demonstrations file, moved)")
    rp.add_argument("--no-figures", action="store_true", help="tables and curves only")
    rp.add_argument("--dpi", type=float, default=80, help="resolution of the embedded figures")
    rp.add_argument("--partner-distance", type=float, default=None, metavar="M")
    rp.set_defaults(func=_report)
