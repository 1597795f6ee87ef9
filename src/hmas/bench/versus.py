"""Before/after speed of ``hmas reproduce --quick``: this tree against a git revision.

Usage::

    python -m hmas.bench.versus REV [--experiments formation localization ...]
                                    [--repeats K] [--json out.json] [--new REV2]
                                    [--seed 7] [--reproduce-arg=--workers=2 ...]

``REV`` (any git revision: a hash, a tag, ``HEAD~3``) is exported with ``git archive`` into a
temporary folder (the repository is not touched: no worktree, no checkout). The "new" side is
the working tree of the repository the installed :mod:`hmas` comes from (uncommitted edits
included), or the revision given by ``--new``. Both sides run

    ``PYTHONPATH=<tree>/src python -m hmas reproduce <exp> --quick --out <tmp> --seed 7
    --no-progress``

in a fresh subprocess with the same environment and the BLAS/OpenMP thread counts pinned to 1
(``OMP_NUM_THREADS`` and friends). Each experiment is run ``K`` times on each side,
**interleaved**: in repeat ``k`` the old tree runs first when ``k`` is even and second when it
is odd, and the experiments follow one another inside a repeat. A slow drift of the machine
(other jobs, thermal state) then hits both sides alike, and the medians resist single
outliers; this is what makes a machine that drifts by +-30 % usable.

The time compared is the experiment's own wall time, ``wall_time_s`` of
``<out>/<exp>/meta.json`` (written by both old and new ``hmas reproduce``: the time spent in
the experiment, without the interpreter start, the imports of the CLI and the report build).
A second table compares the CPU time (user + system, ``RUSAGE_CHILDREN``) of the whole
``hmas reproduce`` process and its worker processes: on a machine shared with other jobs the
wall time of a run grows with the load, its CPU time much less, so this table is the sharper
one there (it also counts the imports, the report build and the pool's overhead). The
subprocess's wall time is recorded beside both. When the two sides ran a different number
of runs (``total_runs`` of ``meta.json``; the tilting quick campaign grew from 10 to 13 runs)
the comparison is **per run**: each sample is ``wall_time_s / total_runs``, and the table
says so.

Per experiment the report gives the median old and new, the ratio of the medians new/old, a
paired bootstrap confidence interval of that ratio (the ``K`` interleaved pairs resampled with
replacement; explicit seed) and the two-sided exact Mann-Whitney U p-value of "old and new
come from the same distribution". The verdict is ``slower`` or ``faster`` only when the whole
interval lies above or below 1, otherwise ``no difference shown``. With ``K = 3`` the smallest
possible Mann-Whitney p is 0.1 and the bootstrap interval is as wide as the spread of the
three pair ratios: a small ``K`` can show a large change, not a small one.

Nothing here is run by the test suite (it takes minutes); :func:`compare` is tested on
synthetic samples.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from hmas.campaign.blas import BLAS_ENV_VARS
from hmas.errors import InvalidConfigError, InvalidInputError

__all__ = ["Comparison", "compare", "export_revision", "run_versus", "format_versus", "main",
           "THREAD_VARS", "DEFAULT_EXPERIMENTS"]

#: Environment variables set to ``"1"`` in every timed subprocess (BLAS / OpenMP threads):
#: :data:`hmas.campaign.blas.BLAS_ENV_VARS`, the ones the campaign workers pin.
THREAD_VARS = BLAS_ENV_VARS

#: The four thesis experiments, in the order they are run inside a repeat.
DEFAULT_EXPERIMENTS = ("formation", "localization", "tilting", "landing")


@dataclass(frozen=True)
class Comparison:
    """Old/new timing samples of one experiment and what they show.

    Attributes
    ----------
    median_old, median_new : float
        Medians of the samples (s, or s per run when ``per_run``).
    ratio : float
        ``median_new / median_old`` (< 1: the new tree is faster).
    ci_low, ci_high : float
        Paired bootstrap interval of ``ratio`` at ``level``.
    level : float
        Confidence level of the interval, e.g. 0.95.
    p_value : float
        Two-sided exact Mann-Whitney U p-value (old vs new samples).
    n_old_slower : int
        Number of interleaved pairs in which the old sample was the larger.
    verdict : str
        ``"slower"`` (interval above 1), ``"faster"`` (below 1), ``"no difference shown"``, or
        ``"too few pairs (K < 3)"``.
    """

    median_old: float
    median_new: float
    ratio: float
    ci_low: float
    ci_high: float
    level: float
    p_value: float
    n_old_slower: int
    verdict: str


def _positive_samples(name: str, x: Sequence[float]) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.size < 1:
        raise InvalidInputError(f"{name} must be a non-empty 1-D sequence of times, got shape "
                                f"{a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise InvalidInputError(f"{name} must hold finite times > 0, got {a.tolist()}")
    return a


def compare(old: Sequence[float], new: Sequence[float], rng: np.random.Generator,
            n_boot: int = 4000, level: float = 0.95) -> Comparison:
    """Compare interleaved old/new timing samples.

    Parameters
    ----------
    old, new : sequence of float, shape (K,)
        Times (> 0) of the same work; ``old[k]`` and ``new[k]`` were measured back to back
        (one pair of the interleaved design).
    rng : numpy.random.Generator
        Source of the bootstrap resampling.
    n_boot : int
        Bootstrap resamples (>= 100).
    level : float
        Confidence level in (0, 1).

    Returns
    -------
    Comparison
        Medians, ratio of medians new/old with its paired bootstrap interval, the exact
        Mann-Whitney p-value and a verdict.

    Raises
    ------
    InvalidInputError
        Samples empty, of different lengths, non-finite or not positive; ``level`` outside
        (0, 1); ``n_boot`` < 100.
    """
    from scipy.stats import mannwhitneyu

    o = _positive_samples("old", old)
    n = _positive_samples("new", new)
    if o.size != n.size:
        raise InvalidInputError(f"old and new must be paired (same length), got {o.size} and "
                                f"{n.size} samples")
    if not 0.0 < level < 1.0:
        raise InvalidInputError(f"level must lie in (0, 1), got {level!r}")
    if isinstance(n_boot, bool) or not isinstance(n_boot, int) or n_boot < 100:
        raise InvalidInputError(f"n_boot must be an integer >= 100, got {n_boot!r}")
    ratio = float(np.median(n) / np.median(o))
    idx = rng.integers(0, o.size, size=(n_boot, o.size))
    boot = np.median(n[idx], axis=1) / np.median(o[idx], axis=1)
    alpha = (1.0 - level) / 2.0
    lo, hi = (float(v) for v in np.quantile(boot, [alpha, 1.0 - alpha]))
    if o.size > 1 or np.any(o != n):
        p = float(mannwhitneyu(n, o, alternative="two-sided", method="exact").pvalue)
    else:
        p = 1.0
    if o.size < 3:  # one or two pairs: the "interval" is the pairs themselves
        verdict = "too few pairs (K < 3)"
    else:
        verdict = "slower" if lo > 1.0 else "faster" if hi < 1.0 else "no difference shown"
    return Comparison(median_old=float(np.median(o)), median_new=float(np.median(n)),
                      ratio=ratio, ci_low=lo, ci_high=hi, level=level, p_value=p,
                      n_old_slower=int(np.sum(o > n)), verdict=verdict)


def _git(repo: Path, *args: str) -> str:
    proc = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise InvalidInputError(f"git {' '.join(args)} failed in {repo}: "
                                f"{proc.stderr.strip() or proc.stdout.strip()}")
    return proc.stdout.strip()


def _repo_root() -> Path:
    """The git repository the imported :mod:`hmas` lives in (an editable install)."""
    import hmas

    src = Path(hmas.__file__).resolve().parent
    proc = subprocess.run(["git", "-C", str(src), "rev-parse", "--show-toplevel"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise InvalidConfigError(f"hmas is imported from {src}, which is not inside a git "
                                 "repository; run from an editable install of the hmas source")
    return Path(proc.stdout.strip())


def export_revision(repo: Path, rev: str, dest: Path) -> str:
    """Write the tree of ``rev`` into ``dest`` (``git archive``); return its commit hash.

    Parameters
    ----------
    repo : Path
        A git repository.
    rev : str
        Any revision git resolves to a commit (hash, tag, ``HEAD~2``).
    dest : Path
        Existing empty folder; receives the files of the commit (``dest/src/hmas`` ...).

    Raises
    ------
    InvalidInputError
        ``rev`` is empty, starts with ``-`` or does not name a commit of ``repo``.
    """
    if not isinstance(rev, str) or not rev.strip() or rev.startswith("-"):
        raise InvalidInputError(f"a git revision is a commit hash, tag or branch name, got "
                                f"{rev!r}")
    proc = subprocess.run(["git", "-C", str(repo), "rev-parse", "--verify", "--quiet",
                           f"{rev}^{{commit}}"], capture_output=True, text=True)
    if proc.returncode != 0:
        raise InvalidInputError(f"{rev!r} is not a commit of the repository {repo} (give a "
                                "hash, tag or branch name that git rev-parse resolves)")
    sha = proc.stdout.strip()
    archive = subprocess.Popen(["git", "-C", str(repo), "archive", "--format=tar", sha],
                               stdout=subprocess.PIPE)
    untar = subprocess.run(["tar", "-x", "-C", str(dest)], stdin=archive.stdout,
                           capture_output=True)
    archive.stdout.close()
    if archive.wait() != 0 or untar.returncode != 0:
        raise InvalidConfigError(f"git archive {sha} could not be unpacked into {dest}: "
                                 f"{untar.stderr.decode(errors='replace').strip()}")
    return sha


def _env(tree: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree / "src")
    env.update({v: "1" for v in THREAD_VARS})
    env.pop("PYTHONSTARTUP", None)
    return env


def _check_import(tree: Path, cwd: Path) -> float:
    """Seconds of ``python -c 'import hmas'`` from ``tree``; checks the tree is the one used."""
    code = "import hmas, sys; sys.stdout.write(hmas.__file__)"
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], env=_env(tree), cwd=cwd,
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise InvalidConfigError(f"import hmas failed from {tree}: {proc.stderr.strip()[-400:]}")
    used = Path(proc.stdout).resolve()
    if (tree / "src").resolve() not in used.parents:
        raise InvalidConfigError(f"PYTHONPATH={tree / 'src'} imports hmas from {used}: the "
                                 "installed package shadows the tree, the comparison would "
                                 "time one tree twice")
    return wall


def _reproduce_once(tree: Path, exp: str, out: Path, seed: int, extra: Sequence[str],
                    cwd: Path) -> dict:
    cmd = [sys.executable, "-m", "hmas", "reproduce", exp, "--quick", "--out", str(out),
           "--seed", str(seed), "--no-progress", *extra]
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=_env(tree), cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    meta_file = out / exp / "meta.json"
    try:
        meta = json.loads(meta_file.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        meta = {}
    if proc.returncode != 0 or meta.get("error") or "wall_time_s" not in meta:
        raise InvalidConfigError(f"{' '.join(cmd)} (PYTHONPATH={tree / 'src'}) failed, exit "
                                 f"{proc.returncode}: {(proc.stderr or proc.stdout)[-600:]}")
    shutil.rmtree(out, ignore_errors=True)
    return {"wall_time_s": float(meta["wall_time_s"]), "process_s": wall, "cpu_s": cpu,
            "total_runs": int(meta.get("total_runs") or 0)}


def run_versus(old_rev: str, experiments: Sequence[str] = DEFAULT_EXPERIMENTS,
               repeats: int = 3, seed: int = 7, new_rev: str | None = None,
               extra_args: Sequence[str] = (), boot_seed: int = 0,
               log=print, checkpoint: Path | None = None) -> dict:
    """Time ``hmas reproduce <exp> --quick`` of the old and the new tree, interleaved.

    Parameters
    ----------
    old_rev : str
        Git revision of the "before" tree.
    experiments : sequence of str
        Registered experiment names (both trees must know them).
    repeats : int
        ``K`` >= 1 interleaved old/new pairs per experiment.
    seed : int
        ``--seed`` of every reproduce run.
    new_rev : str or None
        Git revision of the "after" tree; None: the repository's working tree.
    extra_args : sequence of str
        More arguments for every ``hmas reproduce`` call (e.g. ``--workers 1``).
    boot_seed : int
        Seed of the bootstrap generator (recorded in the result).
    log : callable
        Receives one progress line per subprocess.
    checkpoint : Path or None
        After every repeat the raw samples so far are written there (JSON, ``"partial":
        true``), so an interrupted comparison keeps its finished pairs.

    Returns
    -------
    dict
        JSON-serialisable: revisions, settings, the load averages before/after, the raw
        samples and, per experiment, the :class:`Comparison` fields plus ``per_run``.

    Raises
    ------
    InvalidInputError
        Bad revision, ``repeats`` < 1, empty or duplicated experiment list.
    InvalidConfigError
        A tree cannot be imported, the installed package shadows it, or a reproduce run fails.
    """
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise InvalidInputError(f"repeats must be an integer >= 1, got {repeats!r}")
    exps = list(experiments)
    if not exps or len(set(exps)) != len(exps) or not all(isinstance(e, str) and e
                                                          for e in exps):
        raise InvalidInputError(f"experiments must be distinct names, e.g. "
                                f"{' '.join(DEFAULT_EXPERIMENTS)}; got {exps!r}")
    repo = _repo_root()
    tmp = Path(tempfile.mkdtemp(prefix="hmas-versus-"))
    try:
        old_tree = tmp / "old"
        old_tree.mkdir()
        old_sha = export_revision(repo, old_rev, old_tree)
        if new_rev is None:
            new_tree, new_sha = repo, _git(repo, "rev-parse", "HEAD") + " + working tree"
        else:
            new_tree = tmp / "new"
            new_tree.mkdir()
            new_sha = export_revision(repo, new_rev, new_tree)
        trees = {"old": old_tree, "new": new_tree}
        work = tmp / "cwd"
        work.mkdir()
        imports = {side: _check_import(t, work) for side, t in trees.items()}
        load_before = os.getloadavg()
        samples = {e: {"old": [], "new": []} for e in exps}
        for k in range(repeats):
            order = ("old", "new") if k % 2 == 0 else ("new", "old")
            for e in exps:
                for side in order:
                    r = _reproduce_once(trees[side], e, tmp / f"out-{side}-{k}", seed,
                                        extra_args, work)
                    samples[e][side].append(r)
                    log(f"[{k + 1}/{repeats}] {e} {side}: {r['wall_time_s']:.2f} s "
                        f"({r['total_runs']} runs, process {r['process_s']:.2f} s, CPU "
                        f"{r['cpu_s']:.2f} s, load {os.getloadavg()[0]:.2f})")
            if checkpoint is not None:  # what an interrupted comparison keeps
                Path(checkpoint).write_text(json.dumps(
                    {"partial": True, "repeats_done": k + 1, "old_commit": old_sha,
                     "new_commit": new_sha, "samples": samples}, indent=1), encoding="utf-8")
        load_after = os.getloadavg()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    rng = np.random.default_rng(boot_seed)
    rows: dict = {"wall_time_s": {}, "cpu_s": {}}
    for e in exps:
        old, new = samples[e]["old"], samples[e]["new"]
        runs = [r["total_runs"] for r in old + new]
        per_run = min(runs) > 0 and len(set(runs)) > 1
        for key in rows:
            def value(r: dict, key: str = key, per_run: bool = per_run) -> float:
                return r[key] / r["total_runs"] if per_run else r[key]

            c = compare([value(r) for r in old], [value(r) for r in new], rng)
            rows[key][e] = {**asdict(c), "per_run": per_run, "runs_old": old[0]["total_runs"],
                            "runs_new": new[0]["total_runs"]}
    return {"old_rev": old_rev, "old_commit": old_sha, "new_commit": new_sha,
            "repeats": repeats, "seed": seed, "boot_seed": boot_seed,
            "extra_args": list(extra_args), "thread_vars": list(THREAD_VARS),
            "import_hmas_s": imports, "loadavg_before": list(load_before),
            "loadavg_after": list(load_after), "cpu_count": os.cpu_count(),
            "samples": samples, "experiments": rows["wall_time_s"], "cpu": rows["cpu_s"]}


def format_versus(result: dict) -> str:
    """Markdown tables of :func:`run_versus`'s result: the experiments' own wall time, then
    the CPU time (user + system) of the whole ``hmas reproduce`` process tree, when present."""
    level = int(round(100 * next(iter(result["experiments"].values()))["level"]))
    lines = [f"old {result['old_commit'][:10]} vs new {result['new_commit'][:10]}, "
             f"K = {result['repeats']} interleaved pairs, seed {result['seed']}, load "
             f"{result['loadavg_before'][0]:.2f} -> {result['loadavg_after'][0]:.2f} "
             f"({result['cpu_count']} CPUs)"]
    for key, what in (("experiments", "wall time of the experiment (meta.json wall_time_s)"),
                      ("cpu", "CPU time of the whole process tree (user + system)")):
        if key not in result:
            continue
        lines += ["", f"{what}:", "",
                  f"| experiment | unit | median old | median new | new/old | {level} % "
                  "bootstrap CI | Mann-Whitney p | pairs old slower | verdict |",
                  "|---|---|---:|---:|---:|---|---:|---:|---|"]
        for e, r in result[key].items():
            unit = (f"s/run ({r['runs_old']} vs {r['runs_new']} runs)" if r["per_run"]
                    else "s")
            lines.append(f"| {e} | {unit} | {r['median_old']:.3g} | {r['median_new']:.3g} | "
                         f"{r['ratio']:.3f} | [{r['ci_low']:.3f}, {r['ci_high']:.3f}] | "
                         f"{r['p_value']:.2f} | {r['n_old_slower']}/{result['repeats']} | "
                         f"{r['verdict']} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line of ``python -m hmas.bench.versus`` (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m hmas.bench.versus",
                                 description="interleaved before/after timing of hmas "
                                             "reproduce --quick against a git revision")
    ap.add_argument("rev", help="git revision of the 'before' tree")
    ap.add_argument("--experiments", nargs="+", default=list(DEFAULT_EXPERIMENTS))
    ap.add_argument("--repeats", type=int, default=3, help="interleaved pairs K (default 3)")
    ap.add_argument("--seed", type=int, default=7, help="reproduce --seed (default 7)")
    ap.add_argument("--new", default=None, help="git revision of the 'after' tree (default: "
                                                "the working tree)")
    ap.add_argument("--reproduce-arg", action="append", default=[], dest="extra",
                    help="extra argument for every hmas reproduce call (repeatable), e.g. "
                         "--reproduce-arg=--workers=1")
    ap.add_argument("--json", type=Path, default=None, help="write the raw samples and stats")
    args = ap.parse_args(argv)
    try:
        res = run_versus(args.rev, args.experiments, args.repeats, args.seed, args.new,
                         args.extra, log=lambda s: print(s, file=sys.stderr, flush=True),
                         checkpoint=args.json)
    except (InvalidInputError, InvalidConfigError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(format_versus(res))
    if args.json is not None:
        args.json.write_text(json.dumps(res, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
