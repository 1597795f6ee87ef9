"""Command line: ``hmas rigidity | reproduce | report | bench | doctor``.

Thin by design: parses arguments, calls the library, prints where results went. Every
:class:`hmas.errors.HmasError` becomes one line on stderr and exit code 2. A closed output
pipe (``hmas rigidity F --json | head -c 10``) ends the command quietly with exit code 141
(128 + SIGPIPE, what a shell reports for a command killed by a closed pipe).

Modules: :mod:`hmas.cli.reproduce` (``hmas reproduce``), :mod:`hmas.cli.interop`
(``hmas mavlink``, ``hmas media``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from hmas import __version__
from hmas.errors import HmasError

__all__ = ["main", "build_parser", "EXIT_BROKEN_PIPE"]


def _cmd_rigidity(args: argparse.Namespace) -> int:
    from hmas.rigidity import analyze
    from hmas.rigidity.analysis import check_problem_size
    from hmas.rigidity.io import (
        command_dofs_of,
        framework_from_dict,
        read_structured_file,
        resolve_framework_path,
    )

    data = read_structured_file(resolve_framework_path(args.file))
    size = command_dofs_of(data)
    if size is not None:  # refuse a framework too large before building it
        check_problem_size(*size, method=args.method)
    fw = framework_from_dict(data)
    rep = analyze(fw, method=args.method)
    if args.json:
        print(json.dumps(rep.to_dict(with_motions=args.motions), indent=2))
    else:
        print(rep.summary())
    return 0


def _campaign_options(args: argparse.Namespace):
    from hmas.campaign import CampaignOptions

    return CampaignOptions(workers=args.workers, backend=args.backend, address=args.address,
                           resume=args.resume, progress=not args.no_progress,
                           chunk_size=args.chunk_size, retry_failed=args.retry_failed)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from hmas.cli.reproduce import any_failed, reproduce

    if args.resume and args.out is None:
        print("hmas: error: --resume needs --out DIR (the folder of the interrupted run)",
              file=sys.stderr)
        return 2
    if args.resume and args.out.strip() and not Path(args.out).exists():
        print(f"hmas: --resume: {args.out} does not exist, so there is nothing to resume; "
              "starting a new run there", file=sys.stderr)
    out, status = reproduce(
        args.experiments or ["all"], out=args.out, quick=args.quick, seed=args.seed,
        runs=args.runs, options=_campaign_options(args), config_file=args.config,
        overrides={"landing": {"plant": args.plant}} if args.plant else None,
    )
    for line in _status_lines(out, status):
        print(line)
    if args.log_mcap or args.media:
        for path in _write_media(out, mcap=args.log_mcap, animation=args.media):
            print(f"media:   {path}")
    print(f"results: {out.resolve()}")
    print(f"report:  {(out / 'report.html').resolve()}")
    return 1 if any_failed(status) else 0


def _status_lines(out: Path, status: dict) -> list[str]:
    """One line per experiment: the report's status (verdict counts, ``damaged: ...``; never a
    bare "ok" beside a failed claim) for experiments that ran, the run status otherwise."""
    from hmas.errors import HmasError
    from hmas.report.build import status_lines

    try:
        rep = dict(line.split(": ", 1) for line in status_lines(out, list(status)))
    except HmasError:
        rep = {}
    lines = []
    for name, st in status.items():
        r = rep.get(name, "")
        if st == "ok" and r and not r.startswith("no report"):
            lines.append(f"{name}: {r}")
        else:
            lines.append(f"{name}: {st}")
    return lines


def _write_media(out: Path, mcap: bool, animation: bool) -> list:
    """MCAP logs / animations of the stored time series (extra ``hmas[interop]``)."""
    from hmas.errors import BackendUnavailableError

    try:
        from hmas.interop.results_media import write_media

        return write_media(out, mcap=mcap, animation=animation)
    except ModuleNotFoundError as err:
        raise BackendUnavailableError(
            f"--log-mcap/--media need the interop extra ({err.name} is missing): "
            "pip install 'hmas[interop]'"
        ) from err


def _cmd_report(args: argparse.Namespace) -> int:
    from hmas.errors import InvalidConfigError
    from hmas.report.build import build_report, experiments_in

    if not experiments_in(Path(args.dir)):
        raise InvalidConfigError(
            f"{args.dir} holds no results of hmas reproduce (no status.json, no "
            "<experiment>/results.json); give the --out folder of hmas reproduce")
    md, html = build_report(Path(args.dir))
    print(f"report: {html.resolve()}\n        {md.resolve()}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from hmas.bench.harness import format_table, run_benchmarks, write_json
    from hmas.errors import InvalidConfigError

    partial = None
    if args.json is not None:  # checked before measuring anything
        from hmas.campaign.store import check_writable_folder

        target = Path(args.json)
        if str(args.json).strip() == "":
            raise InvalidConfigError("--json is empty; give a file path such as bench.json")
        if target.is_dir():
            raise InvalidConfigError(f"--json {target} is a directory; give a file path")
        if target.parent.exists() and not target.parent.is_dir():
            raise InvalidConfigError(
                f"--json {target}: {target.parent} is a file, not a folder; give a file path "
                "in a folder")
        if not target.parent.is_dir():
            raise InvalidConfigError(
                f"--json {target}: folder {target.parent} does not exist; create it first")
        check_writable_folder(target.parent, f"--json {target}")
        # the rows measured so far, after each row: a crash or Ctrl-C keeps what finished,
        # and the file at --json is replaced only by a complete report
        partial = target.with_name(target.name + ".partial")

    def save(rep: dict, path: Path) -> None:
        try:
            write_json(rep, path)
        except OSError as err:
            raise InvalidConfigError(f"cannot write --json {path}: {err}") from err

    rep = run_benchmarks(only=args.only, quick=args.quick, blas_threads=args.blas_threads,
                         log=lambda s: print(s, file=sys.stderr, flush=True),
                         on_row=None if partial is None else lambda r: save(r, partial))
    print(format_table(rep))
    if partial is not None:
        save(rep, Path(args.json))
        partial.unlink(missing_ok=True)
        print(f"json: {Path(args.json).resolve()}")
    return 1 if any("error" in r for r in rep["benchmarks"]) or rep["import_errors"] else 0


def _cmd_doctor(args: argparse.Namespace) -> int:
    try:
        from hmas.doctor import run_doctor
    except ModuleNotFoundError:
        print("doctor: no checks available yet (the NMPC backends are not implemented)")
        return 0
    return run_doctor(verbose=args.verbose)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``hmas``."""
    p = argparse.ArgumentParser(
        prog="hmas",
        description="Heterogeneous multi-agent systems that sense each other by bearings.",
    )
    p.add_argument("--version", action="version", version=f"hmas {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True  # a bare ``hmas`` is a usage error: usage + one line, exit 2

    r = sub.add_parser("rigidity", help="infinitesimal bearing rigidity of a framework file")
    r.add_argument("file", help="framework description (.json or .toml)")
    r.add_argument("--json", action="store_true", help="machine-readable output")
    r.add_argument("--motions", action="store_true", help="include motion bases in --json")
    r.add_argument("--method", default="auto", choices=("auto", "dense", "sparse"),
                   help="rank computation: dense SVD, sparse eigensolver, or auto (dense for "
                        "small frameworks; default)")
    r.set_defaults(func=_cmd_rigidity)

    rp = sub.add_parser("reproduce", help="reproduce thesis experiments and build the report")
    rp.add_argument("experiments", nargs="*",
                    help="experiment names (formation, localization, tilting, landing and the "
                         "beyond-the-thesis ones; an unknown name lists them all), thesis "
                         "(the four thesis chapters) or all (default: all)")
    rp.add_argument("--quick", action="store_true", help="small sizes (a few minutes in all)")
    rp.add_argument("--runs", type=int, default=None,
                    help="Monte Carlo runs per test (default: thesis size, or --quick size)")
    rp.add_argument("--seed", type=int, default=2024, help="campaign seed (default 2024)")
    rp.add_argument("--workers", type=int, default=None, help="worker processes (default: CPUs)")
    rp.add_argument("--backend", default="process", choices=("process", "serial", "dask"),
                    help="local process pool (default), serial (debugging) or Dask distributed "
                         "(a LocalCluster unless --address is given; extra hmas[cluster])")
    rp.add_argument("--address", default=None, help="Dask scheduler, e.g. tcp://HOST:8786")
    rp.add_argument("--resume", action="store_true",
                    help="continue an interrupted run in --out DIR without recomputing stored runs")
    rp.add_argument("--retry-failed", action="store_true",
                    help="with --resume, also recompute the runs that failed")
    rp.add_argument("--out", default=None, help="output folder (default: timestamped)")
    rp.add_argument("--config", type=Path, default=None,
                    help="TOML overrides, one table per experiment (unknown keys are errors)")
    rp.add_argument("--no-progress", action="store_true", help="no progress bar or lines")
    rp.add_argument("--chunk-size", type=int, default=None,
                    help="runs per executor task (default: adapted to the run time)")
    rp.add_argument("--plant", choices=("hmas", "rotorpy"), default=None,
                    help="plant of the landing simulation mission (rotorpy needs hmas[interop])")
    rp.add_argument("--log-mcap", action="store_true",
                    help="write MCAP logs (Foxglove) of the runs with time series next to their "
                         "results (extra hmas[interop]); also: hmas media DIR")
    rp.add_argument("--media", action="store_true",
                    help="write GIF (and MP4 with ffmpeg) animations next to the figures")
    rp.set_defaults(func=_cmd_reproduce)

    rr = sub.add_parser("report", help="rebuild the report of a results folder")
    rr.add_argument("dir", help="a folder written by hmas reproduce")
    rr.set_defaults(func=_cmd_report)

    b = sub.add_parser("bench", help="benchmarks of the hot paths against their baselines")
    b.add_argument("--quick", action="store_true", help="few repetitions (under a minute)")
    b.add_argument("--json", default=None, help="write the results to this JSON file")
    b.add_argument("--only", nargs="+", default=None, metavar="NAME",
                   help="run only these benchmarks (an unknown name lists the accepted ones)")
    b.add_argument("--blas-threads", type=int, default=None, metavar="N",
                   help="run every row with N BLAS threads (default: the libraries' own; 1 "
                        "gives comparable numbers on a machine busy with other jobs)")
    b.set_defaults(func=_cmd_bench)

    d = sub.add_parser("doctor", help="check optional backends (acados, CasADi plugins, ...)")
    d.add_argument("--verbose", action="store_true", help="details of every check")
    d.set_defaults(func=_cmd_doctor)

    # optional command groups contributed by other packages (e.g. ``hmas mavlink ...``)
    try:
        from hmas.cli.interop import add_subcommands
    except ModuleNotFoundError:
        pass
    else:
        add_subcommands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``hmas`` command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return code
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except HmasError as err:
        print(f"hmas: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hmas: interrupted", file=sys.stderr)
        return 130


EXIT_BROKEN_PIPE = 141
"""Exit code when the reader of stdout went away (128 + SIGPIPE)."""


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that Python's final flush does not raise again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # pragma: no cover - no real stdout
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
