"""The options of ``cosim plot`` (argparse only: the plotting code is imported when it runs)."""

from __future__ import annotations


def add_command(sub) -> None:
    """Register ``cosim plot`` on the cosim sub-parser set."""
    p = sub.add_parser(
        "plot",
        help="draw a run's plots again from its results (results.csv, .mat or .parquet)",
        description="Draw the standard plots of a run (time_series.png, machine.png) again from its "
        "results file: a run folder (its results.mat, results.parquet or results.csv, the first "
        "present) or one of those files. The model comes from the summary.json beside it.",
    )
    p.add_argument("source", metavar="RUN_FOLDER_OR_FILE", help="a run's output folder or results file")
    p.add_argument("-o", "--output", help="folder for the plots (default: the results file's folder)")
    p.add_argument("--model", help="the run's model file (default: the summary's 'model')")
    p.set_defaults(func=_plot)


def _plot(args, parser, argv) -> int:
    from cosim.output.replot import replot  # matplotlib and the results readers: only when plotting

    files = replot(args.source, args.output, args.model)
    print("files: " + ", ".join(str(p) for p in files.values()))
    return 0
