"""``hmas reproduce``: run registered experiments into one output folder, then the report.

Layout of the output folder ``DIR``::

    DIR/status.json            experiment -> "ok" | "failed: ..." | "skipped: ..." (merged)
    DIR/report.html, report.md
    DIR/<name>/config.json     the validated configuration (written before the run)
    DIR/<name>/results.json    written by the experiment, then rewritten with the names of
                               the figures its presenter drew from it (hmas.report.experiments)
    DIR/<name>/figure_error.txt  traceback, if drawing the figures raised (results kept)
    DIR/<name>/meta.json       seed, config, versions, source identity (source_sha256,
                               git_commit), wall time, figures_s, campaigns (name, runs,
                               failed, computed, wall time), failed_runs
    DIR/<name>/campaign.db     the experiment's result store (by convention)
    DIR/<name>/error.txt       traceback, if the experiment raised

Faults: ``--out`` is checked (a folder that can be written) before any experiment runs. A
previous ``results.json`` / ``meta.json`` / ``config.json`` is copied aside
(``.results.json.prev``) before an experiment runs again and put back if the new run fails, so
a failed ``--resume`` (damaged store, full disk, an exception) never loses the previous
results; every JSON file here is written to a temporary name beside it and renamed. A damaged
or unwritable store (:class:`~hmas.errors.StoreError`) or an OS error on the output
folder (full disk, read-only) stops ``hmas reproduce`` with one line and exit code 2, after
recording the experiment as failed in ``status.json``.

Figures in the background: with a process or Dask backend, an experiment's figures are drawn
from its stored ``results.json`` by one extra process (:class:`FigureLane`) while the next
experiment already runs on the pool, so the workers do not wait for the driver's drawing
(issue 18). Each experiment's ``meta.json`` and ``status.json`` entry are completed when its
figures are done; ``wall_time_s`` runs from its start to that moment (so the experiments'
wall times overlap and add up to more than the whole command), ``figures_s`` is the drawing
alone and ``figures_in_background`` says where it ran. The serial backend draws in the
driver, one experiment after the other, as before.

``--resume`` with the same ``--out DIR`` and the same configuration and seed reuses every run
stored in ``DIR/<name>/*.db``: the runner keys a campaign on the hash of (config, seed,
stream, run function), so only missing runs are computed.
"""

from __future__ import annotations

import copy
import errno
import functools
import hashlib
import json
import multiprocessing
import os
import platform
import shutil
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from hmas import __version__
from hmas.campaign.runner import CampaignOptions, record_campaigns, shared_executor
from hmas.campaign.store import (
    StoreError,
    check_writable_folder,
    describe_os_error,
    to_jsonable,
)
from hmas.errors import InvalidConfigError
from hmas.rigidity.io import read_structured_file
from hmas.scenarios.registry import (
    ExperimentContext,
    available_experiments,
    get_experiment,
    known_experiments,
    validate_config,
    write_results,
)

__all__ = ["THESIS_EXPERIMENTS", "FigureLane", "reproduce", "default_out_dir", "resolve_names",
           "load_config_file", "experiment_config", "versions", "source_sha256", "git_commit",
           "source_identity", "any_failed"]


def default_out_dir() -> Path:
    """``hmas-results/YYYYmmdd-HHMMSS`` in the current directory (a new name if it exists)."""
    base = Path("hmas-results") / datetime.now().strftime("%Y%m%d-%H%M%S")
    out, k = base, 1
    while out.exists():
        out = base.with_name(f"{base.name}-{k}")
        k += 1
    return out


def versions() -> dict[str, str | None]:
    """Versions of hmas, Python and the libraries that shape the numbers (None: not installed).

    Read from the installed distributions' metadata: importing Dask's ``distributed`` and
    CasADi only to ask their version cost about a second of every run."""
    from importlib import metadata

    v: dict[str, str | None] = {"hmas": __version__, "python": platform.python_version(),
                                "platform": platform.platform()}
    for mod in ("numpy", "scipy", "matplotlib", "casadi", "distributed"):
        try:
            v[mod] = metadata.version(mod)
        except metadata.PackageNotFoundError:
            v[mod] = None
    return v


def source_sha256(package_dir: Path | str | None = None) -> str:
    """SHA-256 (hex) over the ``.py`` files of the hmas package (default: the imported one):
    each file's path relative to the package folder (POSIX form, UTF-8) and its bytes, in
    sorted path order, each field followed by a NUL byte. The same tree gives the same hash
    whether it sits in a git checkout, an archive or a wheel."""
    root = Path(package_dir) if package_dir is not None else Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for rel in sorted(p.relative_to(root).as_posix() for p in root.rglob("*.py")):
        h.update(rel.encode() + b"\0")
        h.update((root / rel).read_bytes() + b"\0")
    return h.hexdigest()


def git_commit(package_dir: Path | str | None = None, timeout: float = 2.0) -> str | None:
    """``git rev-parse HEAD`` of the checkout the hmas package (default: the imported one) is
    tracked in; None when it is not in one (a wheel, an archive), git is missing or slow.
    Never raises. The commit alone does not say whether the files were changed: see
    :func:`source_sha256`."""
    root = Path(package_dir) if package_dir is not None else Path(__file__).resolve().parents[1]
    try:
        tracked = subprocess.run(["git", "-C", str(root), "ls-files", "--error-unmatch",
                                  "__init__.py"], capture_output=True, timeout=timeout)
        if tracked.returncode != 0:
            return None  # not in a checkout, or in someone else's (an untracked venv)
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"],
                              capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.SubprocessError):
        return None
    sha = head.stdout.strip()
    return sha if head.returncode == 0 and len(sha) in (40, 64) else None


@functools.lru_cache(maxsize=1)
def source_identity() -> dict[str, str | None]:
    """``{"source_sha256": ..., "git_commit": ...}`` of the imported hmas package, computed
    once per process (:func:`reproduce` asks before its first experiment)."""
    try:
        digest: str | None = source_sha256()
    except OSError:
        digest = None
    return {"source_sha256": digest, "git_commit": git_commit()}


THESIS_EXPERIMENTS = ("formation", "localization", "tilting", "landing")
"""The experiments of the four thesis chapters (2-5), the name ``thesis`` expands to."""


def resolve_names(names: list[str] | None) -> list[str]:
    """Expand ``all`` (or nothing) and ``thesis`` (:data:`THESIS_EXPERIMENTS`) and check the
    names; keep order, drop duplicates."""
    known = known_experiments()
    names = list(names or ["all"])
    out: list[str] = []
    for n in names:
        todo = known if n == "all" else list(THESIS_EXPERIMENTS) if n == "thesis" else [n]
        for m in todo:
            if m not in known:
                raise InvalidConfigError(
                    f"unknown experiment {m!r}; accepted: {', '.join(known)}, thesis, all")
            if m not in out:
                out.append(m)
    return out


def load_config_file(path: Path | str | None) -> dict[str, dict]:
    """Read a ``--config`` TOML/JSON file: one table per experiment, checked strictly.

    Unknown tables, non-table values and, for every available experiment, unknown keys and
    wrong types raise :class:`InvalidConfigError` naming the offending key.
    """
    if path is None:
        return {}
    user = read_structured_file(Path(path))
    known = known_experiments()
    avail = available_experiments(list(user))
    for name, table in user.items():
        if name not in known:
            raise InvalidConfigError(
                f"{path}: unknown table [{name}]; accepted: {', '.join(known)}")
        if not isinstance(table, Mapping):
            raise InvalidConfigError(
                f"{path}: [{name}] must be a table of settings, got {type(table).__name__}")
        if avail.get(name) == "ok":
            exp = get_experiment(name)
            validate_config(experiment_config(exp, quick=False), table, f"{path}: [{name}]")
    return dict(user)


def experiment_config(exp: Any, quick: bool, runs: int | None = None,
                      user: Mapping[str, Any] | None = None, where: str = "") -> dict:
    """Defaults, then ``--quick`` overrides, then ``--runs``, then the user's table."""
    cfg = copy.deepcopy(dict(exp.defaults))  # never hand out the registry's own objects
    if quick:
        cfg = copy.deepcopy(validate_config(exp.defaults, exp.quick,
                                            f"{exp.name} (quick overrides)"))
    if runs is not None:
        if "runs" not in exp.defaults:
            raise InvalidConfigError(f"experiment {exp.name!r} has no 'runs' setting")
        if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
            raise InvalidConfigError(f"--runs must be an integer >= 1, got {runs!r}")
        cfg["runs"] = int(runs)  # its bounds (e.g. >= 2, <= MAX_RUNS): the check below
    if user:
        cfg = validate_config(cfg, user, where or f"[{exp.name}]")
    check = getattr(exp, "check", None)
    if check is not None:
        check(cfg)
    return cfg


def any_failed(status: Mapping[str, str]) -> bool:
    """True if any experiment status says ``failed``."""
    return any(str(s).startswith("failed") for s in status.values())


_OUTPUT_ERRNOS = {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.ENOTDIR,
                  errno.EDQUOT, errno.EISDIR}
_KEPT = ("results.json", "meta.json", "config.json")


def _output_error(err: BaseException) -> bool:
    """True for errors of the output folder itself (stop, do not go on to other experiments)."""
    return isinstance(err, StoreError) or (isinstance(err, OSError)
                                           and err.errno in _OUTPUT_ERRNOS)


def _write_json(path: Path, data: Any, indent: int = 2) -> None:
    """Write JSON beside ``path`` and rename it over (no partial file; temp removed on error;
    :func:`hmas.scenarios.registry.write_results`).

    Raises
    ------
    InvalidConfigError
        On an OS error (full disk, read-only folder), naming the file and the reason.
    """
    try:
        write_results(path.parent, data, indent, path.name)  # TypeError: not serialisable
    except OSError as err:
        raise InvalidConfigError(f"cannot write {path} ({describe_os_error(err)}); free "
                                 "space or give a writable --out folder") from err


def check_out_dir(out: Path) -> None:
    """Make sure ``out`` is (or can be made) a folder we can write, before any work.

    Raises
    ------
    InvalidConfigError
        If ``out`` is a file, lies under a file, or is read-only / on a full disk.
    """
    if out.exists() and not out.is_dir():
        raise InvalidConfigError(f"--out {out} is a file; give a folder (new or of a previous run)")
    check_writable_folder(out, f"--out {out}")


def _backup_previous(sub: Path) -> None:
    """Copy the previous run's kept files aside (a leftover copy from a killed run first
    restores a missing or damaged file, else is dropped)."""
    for f in _KEPT:
        cur, bak = sub / f, sub / f".{f}.prev"
        if bak.is_file():
            try:
                json.loads(cur.read_text())
                bak.unlink()
            except (OSError, ValueError):  # missing or half written: the copy is the result
                os.replace(bak, cur)
    for f in _KEPT:
        cur, bak = sub / f, sub / f".{f}.prev"
        if cur.is_file():
            tmp = bak.with_name(bak.name + ".tmp")
            try:
                shutil.copy2(cur, tmp)
                os.replace(tmp, bak)
            except OSError as err:
                tmp.unlink(missing_ok=True)
                raise InvalidConfigError(
                    f"cannot keep a copy of the previous {cur} ({describe_os_error(err)}); "
                    "nothing was run, the previous results are untouched") from err


def _restore_previous(sub: Path) -> list[str]:
    """Put the previous run's files back (after a failed run); returns their names."""
    back = []
    for f in _KEPT:
        bak = sub / f".{f}.prev"
        if bak.is_file():
            os.replace(bak, sub / f)
            back.append(f)
    return back


def _drop_previous(sub: Path) -> None:
    for f in _KEPT:
        (sub / f".{f}.prev").unlink(missing_ok=True)


def _merge_status(out: Path, update: Mapping[str, str]) -> None:
    f = out / "status.json"
    st: dict[str, str] = {}
    if f.is_file():
        try:
            st = dict(json.loads(f.read_text()))
        except (OSError, ValueError):
            st = {}
    st.update(update)
    _write_json(f, st)


def _say(msg: str) -> None:
    print(f"hmas: {msg}", file=sys.stderr, flush=True)


def reproduce(
    names: list[str],
    out: str | Path | None = None,
    quick: bool = False,
    seed: int = 2024,
    runs: int | None = None,
    options: CampaignOptions | None = None,
    config_file: Path | None = None,
    build: bool = True,
    overrides: dict[str, dict] | None = None,
) -> tuple[Path, dict]:
    """Run the experiments ``names`` (or ``["all"]``) into ``out`` and build the report.

    Parameters
    ----------
    names : list of str
        Experiment names or ``"all"``.
    out : Path, optional
        Output folder (default :func:`default_out_dir`). Reusing it with
        ``options.resume`` continues interrupted campaigns.
    quick : bool
        Apply each experiment's ``quick`` overrides (small sizes).
    seed : int
        Campaign seed handed to every experiment.
    runs : int, optional
        Override the ``runs`` setting (of every experiment that has one when running all).
    options : CampaignOptions
        Executor settings passed through ``ctx.campaign``.
    config_file : Path, optional
        TOML/JSON with one table per experiment (validated strictly).
    build : bool
        Build ``report.html`` / ``report.md`` at the end.
    overrides : dict, optional
        Per-experiment settings applied over the config file (e.g. from CLI flags:
        ``{"landing": {"plant": "rotorpy"}}``), validated like the file's tables.

    Returns
    -------
    (Path, dict)
        The output folder and the status of each experiment run here: ``"ok"``,
        ``"failed: ..."`` (the experiment raised, or some of its runs failed) or
        ``"skipped: ..."`` (not implemented, missing optional dependency).
    """
    options = options or CampaignOptions()
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InvalidConfigError(f"--seed must be an integer >= 0, got {seed!r}")
    explicit = [n for n in (names or []) if n not in ("all", "thesis")]
    names = resolve_names(names)
    user_cfg = load_config_file(config_file)
    for n, table in (overrides or {}).items():
        user_cfg[n] = {**user_cfg.get(n, {}), **table}
    avail = available_experiments(names)
    # validate everything before running anything
    plan: list[tuple[str, Any, dict]] = []
    for n in names:
        if avail[n] != "ok":
            plan.append((n, None, {}))
            continue
        exp = get_experiment(n)
        r = runs
        if r is not None and "runs" not in exp.defaults and n not in explicit:
            r = None  # --runs with "all": only for the experiments that have runs
        cfg = experiment_config(exp, quick, r, user_cfg.get(n), f"[{n}]")
        plan.append((n, exp, cfg))
    if isinstance(out, str) and not out.strip():  # Path("") would be the current folder
        raise InvalidConfigError("--out is empty; give a folder (new or of a previous run), "
                                 "or leave --out out for a timestamped one")
    out = (Path(out) if out is not None else default_out_dir()).resolve()
    if out.exists() and not out.is_dir():  # before connecting to anything
        raise InvalidConfigError(f"--out {out} is a file; give a folder (new or of a previous run)")
    source_identity()  # the tree as it is now, before anything runs (cached for meta.json)
    status: dict[str, str] = {}
    # figures in the background where a pool does the runs (the driver is then idle) and
    # another experiment follows (the last one's figures are waited for anyway)
    lane = FigureLane() if options.backend != "serial" and \
        sum(exp is not None for _, exp, _ in plan) > 1 else None
    if lane is not None:
        lane.start()

    def collect(wait: bool) -> None:
        for name, st, fault in (lane.collect(wait) if lane is not None else []):
            if fault is not None:
                try:
                    _merge_status(out, {name: f"failed: {fault}"})
                except InvalidConfigError:
                    pass  # the disk is full: the one line below says it all
                raise InvalidConfigError(f"{name}: {fault}")
            status[name] = st
            _merge_status(out, {name: st})

    try:
        with shared_executor(options):  # one pool / Dask cluster for all campaigns
            check_out_dir(out)  # before any work: under a file, read-only, full
            for n, exp, cfg in plan:
                if exp is None:
                    status[n] = f"skipped: {avail[n]}"
                    _say(f"{n}: {status[n]}")
                    _merge_status(out, {n: status[n]})
                    continue
                try:
                    st = _run_one(n, exp, cfg, out, quick, seed, options, lane)
                except KeyboardInterrupt:
                    _merge_status(out, {n: "failed: interrupted (continue with --resume --out "
                                           f"{out})"})
                    raise
                except _OutputFault as fault:
                    try:
                        _merge_status(out, {n: f"failed: {fault}"})
                    except InvalidConfigError:
                        pass  # the disk is full: the one line below says it all
                    raise InvalidConfigError(f"{n}: {fault}") from fault.__cause__
                if st is not None:
                    status[n] = st
                    _merge_status(out, {n: st})
                collect(wait=False)
            collect(wait=True)
    except KeyboardInterrupt:
        if lane is not None and lane.pending:
            _merge_status(out, {n: "failed: interrupted while drawing the figures (continue "
                                   f"with --resume --out {out})" for n in lane.pending})
        raise
    finally:
        if lane is not None:
            lane.close()
    status = {n: status[n] for n, _, _ in plan if n in status}  # in the order asked
    if build:
        from hmas.report.build import build_report

        try:
            build_report(out)
        except OSError as err:
            raise InvalidConfigError(
                f"cannot write the report in {out} ({describe_os_error(err)}); the results "
                f"are complete: free space and run hmas report {out}") from err
    return out, status


class _OutputFault(Exception):
    """An experiment stopped on an error of its output folder or store (raised past the
    experiment loop, becomes one :class:`InvalidConfigError` line)."""


def _signature(path: Path) -> tuple | None:
    """``(inode, size, mtime_ns)`` of a file, None if missing: tells a rewritten file."""
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_ino, st.st_size, st.st_mtime_ns)


def _save_traceback(path: Path) -> None:
    """Write the traceback of the exception being handled to ``path``; best effort (an OS
    error is ignored: the failure is reported on the console and in ``status.json``)."""
    try:
        path.write_text(traceback.format_exc())
    except OSError:
        pass


def _figures_outcome(n: str, sub: Path, indent: int) -> tuple[str, str | None]:
    """Draw the figures of ``n`` from its stored results (:func:`hmas.report.experiments.
    draw_figures`, which rewrites ``results.json`` with their names). Returns ``("ok", None)``,
    ``("error", text)`` when they raised (traceback in ``figure_error.txt``; ``results.json``
    is kept as ``run`` wrote it) or ``("fault", text)`` on an error of the output folder
    (full disk, read-only), which stops ``hmas reproduce`` as for ``run``. Never raises (it
    also runs in the :class:`FigureLane` process)."""
    from hmas.report.experiments import draw_figures

    try:
        draw_figures(n, sub, indent)
    except Exception as err:  # noqa: BLE001 - the results are stored; the others still run
        if _output_error(err):
            return "fault", (f"{describe_os_error(err)} (while drawing the figures; "
                             "results.json is complete)")
        msg = f"figures: {type(err).__name__}: {err} (results.json kept)"
        _save_traceback(sub / "figure_error.txt")
        _say(f"{n}: FAILED: {msg} (traceback in {sub / 'figure_error.txt'})")
        return "error", msg
    try:
        (sub / "figure_error.txt").unlink(missing_ok=True)
    except OSError as err:
        return "fault", f"{describe_os_error(err)} (while drawing the figures)"
    return "ok", None


def _figures_job(n: str, sub: str, indent: int) -> tuple[str, str | None, float, float]:
    """The :class:`FigureLane` task: :func:`_figures_outcome` and its duration [s] and end
    (``time.time()``, comparable across processes)."""
    t0 = time.perf_counter()
    # No backend is selected here (the library never does, tests/test_import_layers.py): the
    # lane draws with the same backend as the serial path, the figures only save files.
    kind, msg = _figures_outcome(n, Path(sub), indent)
    return kind, msg, time.perf_counter() - t0, time.time()


_Finish = Callable[[str | None, float, float | None, bool], str]
"""``finish(figure_error, figures_s, end_epoch, background) -> status``: completes an
experiment once its figures are drawn (meta.json, console line)."""


LANE_TIMEOUT_S = 600.0
"""Longest wait for one experiment's figures from the :class:`FigureLane` [s] once the
driver waits for them; past it the lane is given up (its process killed) and the driver
draws the figures itself. A thesis-size experiment's figures take seconds."""


class FigureLane:
    """One background process drawing experiments' figures while ``hmas reproduce`` goes on
    with the next experiment (issue 18: the pool's workers would otherwise wait for the
    driver's drawing, several seconds per experiment).

    Jobs complete in submission order (:meth:`collect`). A lane whose process cannot be
    started, dies or hangs (no answer within ``timeout`` s of waiting for a job) draws the
    remaining figures in this process instead (same files, same outcome); the figures are
    always drawn from the stored ``results.json`` only. :meth:`close` never waits for a hung
    process: it is terminated (so neither Ctrl-C nor the interpreter's exit hangs on it).

    Parameters
    ----------
    timeout : float, optional
        [s]; default :data:`LANE_TIMEOUT_S`.
    """

    def __init__(self, timeout: float | None = None) -> None:
        self.timeout = float(LANE_TIMEOUT_S if timeout is None else timeout)
        self._ex: ProcessPoolExecutor | None = None
        self._broken = False
        self._jobs: list[tuple[str, Path, int, Future | None, _Finish]] = []

    @property
    def pending(self) -> list[str]:
        """Names of the experiments whose figures are not collected yet, in order."""
        return [j[0] for j in self._jobs]

    def start(self) -> None:
        """Start the lane's process now (forked on Linux: it then knows every experiment and
        presenter registered in this process; spawned elsewhere). :func:`reproduce` calls this
        before the pool exists, while this process runs no other thread."""
        self._executor()

    def _executor(self) -> ProcessPoolExecutor | None:
        if self._ex is None and not self._broken:
            ctx = None  # elsewhere the platform's default (spawn: a fresh interpreter)
            if sys.platform.startswith("linux"):
                ctx = multiprocessing.get_context("fork")  # what the pool's workers use here
            try:
                self._ex = ProcessPoolExecutor(max_workers=1, mp_context=ctx)
                self._ex.submit(int).result()  # the process exists from here on
            except Exception:  # noqa: BLE001 - no lane: the driver draws
                self._broken, self._ex = True, None
        return self._ex

    def submit(self, n: str, sub: Path, indent: int, finish: _Finish) -> None:
        """Queue the figures of ``n`` (folder ``sub``, JSON indent ``indent``)."""
        ex, fut = self._executor(), None
        if ex is not None:
            try:
                fut = ex.submit(_figures_job, n, str(sub), indent)
            except Exception:  # noqa: BLE001 - a broken lane: drawn here at collection
                self._broken, fut = True, None
        self._jobs.append((n, sub, indent, fut, finish))

    def collect(self, wait: bool) -> Iterator[tuple[str, str, str | None]]:
        """Complete the finished jobs in order (all of them with ``wait``), yielding
        ``(name, status, fault)`` for each as it completes; ``fault`` is the text of an
        output-folder error (the caller stops ``hmas reproduce``), else None. A job stays in
        :attr:`pending` until the caller has taken its entry (an interrupt while waiting for
        it, drawing it or recording its status leaves it pending)."""
        while self._jobs:
            n, sub, indent, fut, finish = self._jobs[0]
            if fut is not None and not wait and not fut.done():
                return
            res = None
            if fut is not None:
                try:
                    res = fut.result(timeout=self.timeout)
                except FutureTimeout:  # the lane hangs: give it up, draw here instead
                    self._broken = True
                    self._stop(grace=0.0)
                except Exception:  # noqa: BLE001 - the lane died: draw here instead
                    self._broken = True
            background = res is not None
            if res is None:
                t0 = time.perf_counter()
                kind, msg = _figures_outcome(n, sub, indent)
                res = (kind, msg, time.perf_counter() - t0, None)
            kind, msg, secs, end = res
            if kind == "fault":
                self._jobs.pop(0)
                yield n, "", msg
                return
            yield n, finish(msg, secs, end, background), None
            self._jobs.pop(0)

    def close(self) -> None:
        """Stop the lane's process (pending jobs are dropped): it is given 5 s to exit, then
        terminated."""
        self._stop(grace=5.0)

    def _stop(self, grace: float) -> None:
        """Shut the executor down without waiting for its process; terminate the process if
        it is still alive after ``grace`` [s]."""
        ex, self._ex = self._ex, None
        if ex is None:
            return
        # the executor keeps its processes in a private mapping (CPython 3.8-3.13); without
        # it nothing can be terminated, and shutdown still does not wait
        procs = list((getattr(ex, "_processes", None) or {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.join(grace)
            if proc.is_alive():
                proc.terminate()
                proc.join(2.0)
            if proc.is_alive():
                proc.kill()
                proc.join(2.0)


def _run_one(n: str, exp: Any, cfg: dict, out: Path, quick: bool, seed: int,
             options: CampaignOptions, lane: FigureLane | None = None) -> str | None:
    """Run experiment ``n``; its status, or None when its figures were queued on ``lane``
    (the status then comes from :meth:`FigureLane.collect`)."""
    sub = out / n
    sub.mkdir(parents=True, exist_ok=True)
    cfg_file = sub / "config.json"
    stored = {"config": to_jsonable(cfg), "seed": int(seed), "quick": quick}
    if options.resume and cfg_file.is_file():
        try:
            prev = json.loads(cfg_file.read_text())
        except ValueError:
            prev = None
        if prev != stored:
            _say(f"{n}: warning: --resume with a configuration or seed different from the one "
                 f"stored in {cfg_file}; campaigns with a changed config are recomputed")
    _backup_previous(sub)  # restored if this run fails: a failed resume loses nothing
    _write_json(cfg_file, stored)
    results_before = _signature(sub / "results.json")
    ctx = ExperimentContext(out=sub, config=cfg, seed=int(seed), quick=quick, campaign=options)
    started = datetime.now(timezone.utc)
    t0_epoch, t0 = time.time(), time.perf_counter()
    _say(f"running {n} ({exp.title}) ...")
    error = None
    kept: list[str] = []
    results: Any = None
    with record_campaigns() as log:
        try:
            results = exp.run(ctx)
        except Exception as err:  # noqa: BLE001 - recorded; the other experiments still run
            kept = _restore_previous(sub)
            keep = f" (previous {', '.join(kept)} kept)" if kept else ""
            if _output_error(err):
                reason = str(err) if isinstance(err, StoreError) else describe_os_error(err)
                raise _OutputFault(f"{reason}{keep}") from err
            error = f"{type(err).__name__}: {err}"
            _save_traceback(sub / "error.txt")
            _say(f"{n}: FAILED: {error}{keep} (traceback in {sub / 'error.txt'})")
    failed_runs = sum(int(c.get("failed", 0)) for c in log)
    total_runs = sum(int(c.get("runs", 0)) for c in log)
    if isinstance(results, Mapping):
        fr = results.get("failed_runs")
        if isinstance(fr, int) and not isinstance(fr, bool):
            failed_runs = max(failed_runs, fr)
        if _signature(sub / "results.json") in (None, results_before):
            try:
                _write_json(sub / "results.json", results, exp.results_indent)
            except (TypeError, ValueError) as err:
                error = error or f"the results are not JSON-serialisable: {err}"
    elif error is None:
        error = (f"run() returned {type(results).__name__}, expected the results dict "
                 "(see hmas.scenarios.registry)")

    def write_meta(end: float | None = None, **extra: Any) -> float:
        # end: time.time() of the end (figures drawn in the lane's process); None: now
        wall = time.perf_counter() - t0 if end is None else end - t0_epoch
        finished = datetime.now(timezone.utc) if end is None else \
            datetime.fromtimestamp(end, timezone.utc)
        _write_json(sub / "meta.json", {
            "experiment": n, "title": exp.title, "chapter": exp.chapter, "seed": int(seed),
            "quick": quick, "config": cfg,
            "campaign_options": {"backend": options.backend, "workers": options.workers,
                                 "address": options.address, "resume": options.resume},
            "wall_time_s": wall, "started": started.isoformat(),
            "finished": finished.isoformat(),
            "hmas_version": __version__, "python": platform.python_version(),
            "versions": versions(), **source_identity(), "campaigns": log,
            "failed_runs": failed_runs, "total_runs": total_runs, "error": error, **extra})
        return wall

    if error is not None:  # the run did not produce results: keep the previous ones
        kept = kept or _restore_previous(sub)
        if kept:
            return f"failed: {error} (previous {', '.join(kept)} kept)"
        write_meta()
        return f"failed: {error}"
    # the new results with their meta before any figure is drawn: an output fault while
    # drawing (which stops hmas reproduce) leaves results.json beside its own meta.json
    write_meta()
    _drop_previous(sub)
    (sub / "error.txt").unlink(missing_ok=True)

    def finish(figure_error: str | None, figures_s: float, end: float | None,
               background: bool) -> str:
        wall = write_meta(end, figures_s=figures_s, figures_in_background=background,
                          **({} if figure_error is None else {"figure_error": figure_error}))
        if failed_runs:
            _say(f"{n}: {failed_runs} of {total_runs} runs failed (errors stored in "
                 f"{sub}/*.db)")
            return f"failed: {failed_runs} of {total_runs} runs failed"
        if figure_error is not None:
            return f"failed: {figure_error}"
        _say(f"{n} done in {wall:.1f} s" + (" (figures drawn in the background)"
                                            if background else ""))
        return "ok"

    if lane is not None:
        lane.submit(n, sub, exp.results_indent, finish)
        return None
    tf = time.perf_counter()
    kind, msg = _figures_outcome(n, sub, exp.results_indent)
    if kind == "fault":
        raise _OutputFault(msg)
    return finish(msg, time.perf_counter() - tf, None, False)
