"""The `cosim study` sub-command's options (argparse only: building the parser of every command
must not import the study engine and Dask; cosim.study.engine.run_from_cli runs it)."""

from __future__ import annotations

from cosim.study.limits import DEFAULT_CASE_TIMEOUT, MAX_CASES


def add_command(sub) -> None:
    s = sub.add_parser("study", help="a parameter study from a TOML file on Dask, resumable (docs/study.md)")
    s.add_argument(
        "study_file", metavar="STUDY.toml", help="the study file: machine, factors, design, responses (docs/study.md)"
    )
    s.add_argument("-o", "--output", help="study folder (default results/study-<file name>)")
    s.add_argument("--workers", type=int, help="local Dask worker processes, one thread each (default: all cores)")
    s.add_argument(
        "--scheduler",
        metavar="tls://HOST:PORT",
        help="run on an existing Dask cluster instead "
        "(tls:// with --tls-ca-file, --tls-cert and --tls-key, or Dask's own TLS configuration; "
        "docs/study.md)",
    )
    s.add_argument(
        "--tls-ca-file",
        metavar="CA.pem",
        help="the certificate of the CA that signed the cluster's certificates (with --scheduler tls://...)",
    )
    s.add_argument("--tls-cert", metavar="CLIENT.pem", help="this client's certificate, signed by that CA")
    s.add_argument("--tls-key", metavar="CLIENT.key", help="this client's private key")
    s.add_argument(
        "--case-timeout",
        type=float,
        metavar="SECONDS",
        help=f"wall time a case may take before it is recorded as failed and its worker "
        f"restarted (default {DEFAULT_CASE_TIMEOUT:g} s)",
    )
    s.add_argument(
        "--max-cases",
        type=int,
        default=MAX_CASES,
        metavar="N",
        help=f"the most cases the study file may ask for, counted before any is built (default {MAX_CASES:,})",
    )
    s.add_argument(
        "--retry-failed",
        action="store_true",
        help="run the cases recorded as failed again (their new rows supersede the old)",
    )
    s.add_argument("--no-plots", action="store_true", help="skip the PNG plots (study_RESPONSE.png)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.set_defaults(scheme=None)  # the study file names its scheme; the CLI's dispatch reads args.scheme
