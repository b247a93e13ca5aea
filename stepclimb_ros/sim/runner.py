"""Where a study's runs execute, and what is kept of them as they finish.

Every run of a study is independent and deterministic for its arguments, so it may run anywhere
and in any order and the study's results are the same:

* in this process (``jobs`` 1), or on a local process pool (``jobs`` > 1);
* on a Dask distributed cluster (``scheduler``: ``tcp://HOST:PORT`` of a ``dask scheduler``, or a
  ``tls://`` one; ``dask worker`` processes, or dask-jobqueue on SLURM, join it). Each run is a
  task. A worker that dies has its runs redone elsewhere by the scheduler (Dask's own recovery,
  up to ``distributed.scheduler.allowed-failures`` deaths per run); each run logs an event when
  it starts, so the runs started more than once are counted (:attr:`Execution.retried`).

With a ``journal`` (a path), each run's result is appended to it as one JSON line the moment it
arrives, after a first line naming the study; an interrupted study keeps its finished runs, and
``resume`` (a journal of the same study) runs only the ones missing from it. Results come back in
the order of the arguments, wherever and whenever they ran.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import uuid
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Generic, TypeVar

from stepclimb_ros.core.errors import StepclimbError

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator, Sequence
    from pathlib import Path

ArgumentT = TypeVar("ArgumentT")
ResultT = TypeVar("ResultT")

JOURNAL_FORMAT = "stepclimb-study-journal 1"
START_EVENTS = "stepclimb-run-started"
"""The Dask event topic each run logs when it starts on a worker."""
CONNECT_TIMEOUT = "20s"


@dataclass(frozen=True)
class Journaled(Generic[ArgumentT, ResultT]):
    """How one kind of run is kept in a journal: ``key`` names a run among the study's (stable
    across processes), ``encode`` makes its result JSON, ``decode`` makes it a result again, given
    the run's argument (for what the JSON leaves out)."""

    key: Callable[[ArgumentT], str]
    encode: Callable[[ResultT], Any]
    decode: Callable[[Any, ArgumentT], ResultT]


@dataclass
class Execution:
    """Where and how a study's runs execute (module docstring)."""

    jobs: int = 1
    scheduler: str | None = None
    journal: Path | None = None
    resume: Path | None = None
    study: str = ""
    """What the runs are (settings, grid): a journal of another study is refused on resume."""
    retried: int = field(default=0, init=False)
    """Runs a Dask worker started more than once (its first worker died)."""
    resumed: int = field(default=0, init=False)
    """Runs taken from ``resume`` instead of run."""

    def summary(self) -> str:
        """One line for the study's printout."""
        where = f"Dask cluster {self.scheduler}" if self.scheduler else f"{self.jobs} local process(es)"
        parts = [f"runs on {where}"]
        if self.scheduler:
            parts.append(f"{self.retried} redone after a worker died")
        if self.resume is not None:
            parts.append(f"{self.resumed} taken from {self.resume}")
        return "; ".join(parts)


def study_fingerprint(*parts: object) -> str:
    """A short digest of what defines a study (its settings and its grid), for the journal."""
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:16]


class _Journal:
    """The JSON-lines file a study's finished runs are appended to."""

    def __init__(self, path: Path, study: str) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._file = path.open("w", encoding="utf-8")
        self._write({"format": JOURNAL_FORMAT, "study": study})

    def _write(self, line: dict[str, Any]) -> None:
        self._file.write(json.dumps(line, default=_json_number) + "\n")
        self._file.flush()  # a killed study keeps every line written

    def add(self, key: str, result: Any) -> None:
        self._write({"key": key, "result": result})

    def shutdown(self) -> None:
        self._file.close()


def read_journal(path: Path, study: str) -> dict[str, Any]:
    """Finished runs by key from a journal of ``study``; a :class:`StepclimbError` naming the file
    for anything else (another study's, a finished study's JSON document, an unreadable file).
    A last line cut short by a kill is dropped."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise StepclimbError(f"--resume {path}: cannot be read ({exc.strerror or exc})") from None
    try:
        header = json.loads(lines[0]) if lines else None
    except json.JSONDecodeError:
        header = None
    if not isinstance(header, dict) or header.get("format") != JOURNAL_FORMAT:
        raise StepclimbError(
            f"--resume {path}: not a study journal (the --json file of an unfinished study starts with "
            f'{{"format": "{JOURNAL_FORMAT}", ...}}; a finished study\'s JSON has nothing to resume)'
        )
    if header.get("study") != study:
        raise StepclimbError(
            f"--resume {path}: a journal of another study ({header.get('study')}; this one is {study}): run it "
            "with the same settings, grid and repeats"
        )
    finished: dict[str, Any] = {}
    for number, line in enumerate(lines[1:], start=2):
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:
            if number == len(lines):
                break  # the line being written when the study was killed
            raise StepclimbError(f"--resume {path}: line {number} is not JSON") from None
        finished[entry["key"]] = entry["result"]
    return finished


def _json_number(value: Any) -> Any:
    """numpy scalars in a result."""
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"not JSON serialisable: {value!r}")


def run_all(
    function: Callable[[ArgumentT], ResultT],
    arguments: Sequence[ArgumentT],
    execution: Execution,
    progress: Callable[[], None] | None = None,
    journaled: Journaled[ArgumentT, ResultT] | None = None,
) -> list[ResultT]:
    """``function`` over ``arguments``; the results in the arguments' order (module docstring)."""
    if (execution.journal is not None or execution.resume is not None) and journaled is None:
        raise StepclimbError("this study keeps no journal: --resume and a streamed --json are for sweep and max-step")
    keys = [journaled.key(a) for a in arguments] if journaled is not None else []
    results: dict[int, ResultT] = {}
    if execution.resume is not None and journaled is not None:
        finished = read_journal(execution.resume, execution.study)
        for index, key in enumerate(keys):
            if key in finished:
                results[index] = journaled.decode(finished[key], arguments[index])
        execution.resumed = len(results)
    journal = _Journal(execution.journal, execution.study) if execution.journal is not None else None
    try:
        if journal is not None and journaled is not None:
            for index in sorted(results):  # the new journal holds the whole study
                journal.add(keys[index], journaled.encode(results[index]))
        for _ in results:
            if progress:
                progress()
        missing = [i for i in range(len(arguments)) if i not in results]
        for index, result in _execute(function, arguments, missing, execution):
            results[index] = result
            if journal is not None and journaled is not None:
                journal.add(keys[index], journaled.encode(result))
            if progress:
                progress()
    finally:
        if journal is not None:
            journal.shutdown()
    return [results[i] for i in range(len(arguments))]


def _execute(
    function: Callable[[ArgumentT], ResultT],
    arguments: Sequence[ArgumentT],
    indices: Sequence[int],
    execution: Execution,
) -> Iterator[tuple[int, ResultT]]:
    """(index, result) of each of ``indices`` as it finishes."""
    if not indices:
        return
    if execution.scheduler is not None:
        yield from _on_dask(function, arguments, indices, execution)
    elif execution.jobs > 1 and len(indices) > 1:
        pool = ProcessPoolExecutor(max_workers=min(execution.jobs, len(indices)))
        try:
            futures = {pool.submit(function, arguments[i]): i for i in indices}
            for future in as_completed(futures):
                yield futures[future], future.result()
        except BaseException:
            # ^C reaches the workers too and breaks the pool; waiting for it, as `with` would, hangs.
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()
    else:
        for index in indices:
            yield index, function(arguments[index])


def _started(function: Callable[[ArgumentT], ResultT], argument: ArgumentT) -> ResultT:
    """A run on a Dask worker: an event for its start (so a run redone elsewhere is counted), then the run."""
    from distributed import get_worker

    worker = get_worker()
    worker.log_event(START_EVENTS, {"key": worker.get_current_task()})
    return function(argument)


async def _probe(address: str) -> None:
    """Open and close one connection to the scheduler, as a client would (its TLS configuration included)."""
    from distributed.comm import connect
    from distributed.security import Security

    comm = await connect(address, timeout=CONNECT_TIMEOUT, **Security().get_connection_args("client"))
    await comm.close()


def _on_dask(
    function: Callable[[ArgumentT], ResultT],
    arguments: Sequence[ArgumentT],
    indices: Sequence[int],
    execution: Execution,
) -> Iterator[tuple[int, ResultT]]:
    import distributed

    study = uuid.uuid4().hex[:8]  # this submission's tasks, apart from any other client's
    try:
        # A connection first, with the client's TLS settings: a Client whose start fails is left
        # to its __del__, which then spends 40 s closing it at exit, with a traceback.
        asyncio.run(_probe(str(execution.scheduler)))
    except (OSError, TimeoutError, ValueError, TypeError) as exc:  # TypeError: tls:// without a TLS configuration
        raise StepclimbError(
            f"--scheduler {execution.scheduler}: cannot connect ({type(exc).__name__}: {exc})"
        ) from None
    with distributed.Client(execution.scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False) as client:
        task_keys = {f"stepclimb-{study}-{index}": index for index in indices}
        futures = client.map(
            _started, [function] * len(indices), [arguments[i] for i in indices], key=list(task_keys), pure=False
        )
        try:
            for future, result in distributed.as_completed(futures, with_results=True, loop=client.loop):
                yield task_keys[future.key], result
                future.release()  # its result is here: nothing to recompute if its worker dies now
        except BaseException:  # an error, ^C: the cluster stops this study's runs
            client.cancel(futures)
            raise
        starts: dict[str, int] = {}
        for _, event in client.get_events(START_EVENTS):
            if event["key"] in task_keys:
                starts[event["key"]] = starts.get(event["key"], 0) + 1
        execution.retried = sum(1 for count in starts.values() if count > 1)
