"""Run many seeded episodes in parallel: a local process pool, or a Dask distributed cluster.

The runner is generic: it calls an injected ``episode_fn(scenario, seed) -> dict`` (a picklable,
module-level function) once per seed, in worker processes, and hands each finished episode document
to ``on_result`` in the parent, which is the only process that writes results. Episodes are keyed by
seed alone, so which worker runs a seed, and in which order, cannot change its result.

Each worker is one process with one thread of work, so it holds at most one pybullet client at a
time (the rule for pybullet workers); numeric libraries inside it are held to one thread, so that K
workers use K cores and do not fight over them.
"""

from __future__ import annotations

import functools
import logging
import multiprocessing
import os
import signal
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Literal

from workcell.core.errors import InputError
from workcell.core.native import discard_native_stdout_for_good, native_stderr_discarded

log = logging.getLogger(__name__)

EpisodeFn = Callable[[str, int], dict[str, Any]]
Backend = Literal["process", "dask"]
BACKENDS: tuple[str, ...] = ("process", "dask")

# Thread pools of numeric libraries, held to one per worker (read when each library initialises).
_ONE_THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS")
# How often a crashed process pool is rebuilt for the remaining seeds before the run gives up.
_MAX_POOL_RESTARTS = 2


@dataclass(frozen=True)
class RunnerConfig:
    """Where episodes run."""

    backend: Backend = "process"
    """``process``: a local pool of worker processes; ``dask``: tasks on a Dask cluster."""
    workers: int = 1
    """Worker processes (for ``dask`` without a scheduler: the LocalCluster's workers)."""
    scheduler: str | None = None
    """Address of a running Dask scheduler (``tcp://127.0.0.1:8786``); None starts a LocalCluster."""
    connect_timeout_s: float = 20.0
    """How long to try reaching the Dask scheduler before giving up."""

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise InputError("--backend", None, f"{self.backend!r} is not one of {', '.join(BACKENDS)}")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1:
            raise InputError("--workers", None, f"{self.workers!r} must be a whole number >= 1")
        if self.scheduler is not None and self.backend != "dask":
            raise InputError("--scheduler", None, "a scheduler address needs --backend dask")


@dataclass(frozen=True)
class EpisodeFailure:
    """A seed whose episode raised instead of returning a result (a bug, not a fruit outcome)."""

    seed: int
    error: str


@dataclass(frozen=True)
class RunnerStats:
    """What the runner did: the workers it really had and the failures it saw."""

    workers: int
    completed: int
    failures: tuple[EpisodeFailure, ...]


class _Tally:
    """Each episode's result as it arrives, from either backend: stored through ``on_result``, or logged
    and kept as a failure."""

    def __init__(self, on_result: ResultFn) -> None:
        self.on_result = on_result
        self.completed = 0
        self.failures: list[EpisodeFailure] = []

    def add(self, seed: int, ok: bool, payload: Any) -> None:
        if ok:
            self.completed += 1
            self.on_result(payload)
        else:
            log.error("episode with seed %d failed:\n%s", seed, payload)
            self.failures.append(EpisodeFailure(seed, payload))


def seed_schedule(first_seed: int, episodes: int) -> list[int]:
    """The seeds of a bench: ``first_seed, first_seed + 1, ...``, ``episodes`` of them."""
    if first_seed < 0 or episodes < 1:
        raise InputError("--seed/--episodes", None, f"need seed >= 0 and episodes >= 1, got {first_seed}, {episodes}")
    return list(range(first_seed, first_seed + episodes))


# --- inside a worker ---------------------------------------------------------------------------


@functools.cache
def prepare_worker_process(die_with_parent: bool = False) -> None:
    """Once per worker process: one thread per numeric library, stdout to stderr; die with the parent.

    ``die_with_parent`` asks Linux to SIGKILL this worker when the process that started it dies, so
    a killed bench leaves no orphan burning a core on an episode nobody will record.
    """
    for name in _ONE_THREAD_ENV:
        os.environ[name] = "1"
    import sys

    # Standard output belongs to the parent's JSON document (``--json -``); native libraries in a
    # worker (pybullet's EGL plugin, for one) print banners there, and on stderr (pybullet's build
    # time). Workers report through the pool, never by printing: send the worker's fd 1 to /dev/null.
    discard_native_stdout_for_good()
    with native_stderr_discarded():  # pybullet's build-time banner, once per worker
        import pybullet  # noqa: F401

    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    if die_with_parent and sys.platform.startswith("linux"):
        try:
            import ctypes

            pr_set_pdeathsig = 1
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGKILL))
        except OSError:  # not glibc: the worker merely outlives a killed parent until its episode ends
            log.debug("prctl(PR_SET_PDEATHSIG) unavailable")


def _pool_initializer() -> None:
    prepare_worker_process(die_with_parent=True)


def call_episode(episode_fn: EpisodeFn, scenario: str, seed: int) -> tuple[bool, Any]:
    """Run one episode in a worker; return ``(True, document)`` or ``(False, traceback text)``.

    Exceptions are turned into data here so that one broken seed never takes down the pool or the
    other seeds; the parent records it as an :class:`EpisodeFailure`.
    """
    prepare_worker_process()
    try:
        document = episode_fn(scenario, seed)
    except Exception:  # noqa: BLE001 - reported to the parent with its traceback, never swallowed
        return False, traceback.format_exc(limit=8)
    if not isinstance(document, dict) or int(document.get("seed", -1)) != seed:
        return False, f"episode_fn returned {type(document).__name__} without seed {seed}"
    return True, document


# --- backends ----------------------------------------------------------------------------------


ResultFn = Callable[[dict[str, Any]], None]


def run_seeds(
    episode_fn: EpisodeFn,
    scenario: str,
    seeds: Sequence[int],
    config: RunnerConfig,
    on_result: ResultFn,
) -> RunnerStats:
    """Run ``episode_fn(scenario, seed)`` for every seed; call ``on_result(document)`` as each ends.

    ``on_result`` runs in the calling process, in completion order, one call at a time: the place to
    commit to the results database. Seeds whose episode raised are returned as failures.
    """
    seeds = list(dict.fromkeys(int(s) for s in seeds))  # each seed once, order kept
    if not seeds:
        return RunnerStats(workers=0, completed=0, failures=())
    if config.backend == "dask":
        return _run_dask(episode_fn, scenario, seeds, config, on_result)
    return _run_process_pool(episode_fn, scenario, seeds, config.workers, on_result)


def _run_process_pool(
    episode_fn: EpisodeFn, scenario: str, seeds: list[int], workers: int, on_result: ResultFn
) -> RunnerStats:
    # spawn, not fork: the parent may hold threads (tqdm, logging) and imported native libraries.
    context = multiprocessing.get_context("spawn")
    workers = min(workers, len(seeds))
    remaining = list(seeds)
    tally = _Tally(on_result)
    for attempt in range(_MAX_POOL_RESTARTS + 1):
        with ProcessPoolExecutor(workers, mp_context=context, initializer=_pool_initializer) as pool:
            pending: dict[Future, int] = {
                pool.submit(call_episode, episode_fn, scenario, seed): seed for seed in remaining
            }
            broken = False
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    seed = pending.pop(future)
                    try:
                        ok, payload = future.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    remaining.remove(seed)
                    tally.add(seed, ok, payload)
        if not broken:
            break
        log.error("a worker process died (attempt %d); restarting the pool for %d seeds", attempt + 1, len(remaining))
    else:
        tally.failures.extend(EpisodeFailure(s, "worker process died repeatedly") for s in remaining)
    return RunnerStats(workers=workers, completed=tally.completed, failures=tuple(tally.failures))


def _run_dask(
    episode_fn: EpisodeFn, scenario: str, seeds: list[int], config: RunnerConfig, on_result: ResultFn
) -> RunnerStats:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise InputError(
            "--backend", None, "dask needs the optional 'scale' extra: pip install 'fruit-workcell[scale]'"
        ) from None

    cluster = None
    if config.scheduler is None:
        # One thread per worker process: one pybullet client per process. Loopback only, no dashboard.
        cluster = LocalCluster(
            n_workers=min(config.workers, len(seeds)),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.WARNING,
        )
    try:
        try:
            client = Client(cluster if cluster is not None else config.scheduler, timeout=f"{config.connect_timeout_s}s")
        except (OSError, TimeoutError) as exc:
            raise InputError("--scheduler", None, f"cannot reach Dask scheduler {config.scheduler}: {exc}") from None
        with client:
            workers = len(client.scheduler_info().get("workers", {}))
            futures = [client.submit(call_episode, episode_fn, scenario, seed, pure=False) for seed in seeds]
            by_key = {future.key: seed for future, seed in zip(futures, seeds, strict=True)}
            tally = _Tally(on_result)
            for future in as_completed(futures):
                seed = by_key[future.key]
                try:
                    ok, payload = future.result()
                except Exception as exc:  # noqa: BLE001 - a worker lost for good: record, go on
                    ok, payload = False, f"dask task failed: {exc!r}"
                tally.add(seed, ok, payload)
                future.release()
    finally:
        if cluster is not None:
            cluster.close()
    return RunnerStats(workers=workers, completed=tally.completed, failures=tuple(tally.failures))


# --- the default episode function --------------------------------------------------------------


@functools.lru_cache(maxsize=4)
def _load_scenario_cached(scenario: str) -> Any:
    from workcell.core.scenario import load_scenario

    return load_scenario(scenario)


def scenario_episode(scenario: str, seed: int, world_model: str | None = None) -> dict[str, Any]:
    """One real pick-and-place episode of ``scenario`` (a shipped name or a TOML path) as a document."""
    from workcell.episode import run_episode

    result = run_episode(_load_scenario_cached(scenario), seed, world_model=world_model)
    return result.to_json()


__all__ = [
    "BACKENDS",
    "EpisodeFailure",
    "EpisodeFn",
    "RunnerConfig",
    "RunnerStats",
    "call_episode",
    "prepare_worker_process",
    "run_seeds",
    "scenario_episode",
    "seed_schedule",
]
