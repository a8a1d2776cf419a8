"""goodbody in Python: the exact simulator, the optimizers and campaign results.

Every function here runs coordctl's own code in this process (the extension module
``goodbody._native``): its keyword arguments are coordctl's flags, spelt with
underscores (``max_evals=1000`` is ``--max-evals 1000``; ``True`` gives a bare flag),
so a call gives the same bits as the command line it stands for and refuses bad input
with the same message, raised as :class:`goodbody.Error`. Long calls release the GIL
and stop at Ctrl-C with ``KeyboardInterrupt``.

- :func:`design`, :func:`simulate`, :func:`train`, :func:`coopt`: the science of one
  design, one policy, one training or co-optimization run.
- :func:`open`: a campaign, from a database file (read-only) or a running coordinator,
  with its status, its tables as pandas, polars or Arrow, and a stream of new results.
- :func:`run`: a whole campaign on this machine, as ``coordctl run``, with a progress bar.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from typing import Any, Optional, Sequence, Union

from . import _native
from ._native import Error

__all__ = [
    "BUILD",
    "Campaign",
    "Error",
    "Stream",
    "coopt",
    "design",
    "open",
    "run",
    "simulate",
    "train",
]

#: The build of the extension, as results name it (``goodbody 0.1.0 COMMIT12``).
BUILD: str = _native.BUILD

#: The kinds of frame :meth:`Campaign.results` and :meth:`Campaign.stream` return.
KINDS = ("pandas", "polars", "arrow")

Position = int
Point = Union[Sequence[float], str]


def _value(v: Any) -> str:
    """A flag's value as coordctl reads it: a float by its shortest exact repr."""
    if isinstance(v, str):
        return v
    if isinstance(v, os.PathLike):
        return os.fspath(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float) or hasattr(v, "__float__"):
        return repr(float(v))
    return str(v)


def _point(name: str, p: Point) -> str:
    if isinstance(p, str):
        return p
    try:
        x, y = p
    except (TypeError, ValueError):
        raise Error(f"{name} must be a pair (x, y), got {p!r}") from None
    return f"{_value(x)},{_value(y)}"


def _body(l1: Point, l2: Point) -> list:
    """A body's two sensor offsets as coordctl's ``--l1``/``--l2`` flags."""
    return ["--l1", _point("l1", l1), "--l2", _point("l2", l2)]


def _flags(**kw: Any) -> list:
    """Keyword arguments as coordctl flags; ``None`` and ``False`` leave a flag out."""
    argv = []
    for key, v in kw.items():
        if v is None or v is False:
            continue
        flag = "--" + key.replace("_", "-")
        if v is True:
            argv.append(flag)
        elif isinstance(v, (list, tuple)) and key == "reuse":
            for item in v:
                argv += [flag, _value(item)]
        else:
            argv += [flag, _value(v)]
    return argv


def _command(argv: list, threads: Optional[int] = None) -> dict:
    return json.loads(_native.command(argv, threads))


def design(
    l1: Point,
    l2: Point,
    *,
    engine: str = "fast",
    preset: Optional[str] = None,
    isa: Optional[str] = None,
    threads: Optional[int] = None,
    **flags: Any,
) -> dict:
    """One design's sweep over the policy grid, as ``coordctl design --json``.

    Returns a dict with ``g`` (g_0..g_4), ``m_l``, ``m_ci``, ``isa``, ``steps`` (Euler
    steps per trajectory), ``steps_executed`` and the rest of the command's JSON.
    ``threads`` sizes the pool the sweep runs on (default: one thread per core); other
    keywords are the command's flags (``weights=21``, ``dt=0.1``).
    """
    argv = ["design", *_body(l1, l2)]
    argv += _flags(engine=engine, preset=preset, isa=isa, **flags)
    return _command(argv, threads)


def simulate(
    l1: Point,
    l2: Point,
    w1: float,
    w2: float,
    *,
    preset: Optional[str] = None,
    **flags: Any,
) -> list:
    """One policy of one design in the four environments, as ``coordctl simulate``.

    Returns one dict per environment: NumPy arrays of every kept state, ``t``, ``x``,
    ``y``, ``heading`` and the two sensor readings ``s1`` and ``s2`` (the columns of
    ``--trace``), with the environment's ``score`` (minimum distance from the light),
    ``success`` and ``steps_executed``.
    """
    import numpy as np

    argv = [*_body(l1, l2), "--w1", _value(w1), "--w2", _value(w2)]
    argv += _flags(preset=preset, **flags)
    report, columns = _native.simulate(argv)
    report = json.loads(report)
    environments = []
    for k, cols in enumerate(columns):
        t, x, y, a, s1, s2 = (np.frombuffer(c, dtype="<f8") for c in cols)
        environments.append(
            {
                "t": t,
                "x": x,
                "y": y,
                "heading": a,
                "s1": s1,
                "s2": s2,
                "score": report["scores"][k],
                "success": report["success"][k],
                "steps_executed": report["steps_executed"][k],
            }
        )
    return environments


def train(
    l1: Point,
    l2: Point,
    method: str,
    seed: int,
    *,
    protocol: str = "reference",
    threads: Optional[int] = None,
    **flags: Any,
) -> dict:
    """One training run, as ``coordctl train --json`` prints it.

    ``method`` is ``random_search``, ``generating_set_search``, ``separable_nes`` or
    ``de_rand_2_bin`` (the command's names); other keywords are its flags
    (``max_evals=1000``, ``no_stop_at_success=True``, ``campaign_seed=1``).
    """
    argv = ["train", *_body(l1, l2)]
    argv += _flags(method=method, seed=seed, protocol=protocol, **flags)
    return _command(argv, threads)


def coopt(
    variant: str,
    seed: int,
    *,
    dtw_stride: int = 1,
    threads: Optional[int] = None,
    **flags: Any,
) -> dict:
    """One co-optimization run, as ``coordctl coopt --json`` prints it.

    ``variant`` is ``coopt``, ``baseline`` or ``coopt_homeostasis``; other keywords are
    the command's flags (``max_evals=500``, ``no_dtw=True``, ``sweep_final_body=True``).
    """
    argv = ["coopt"] + _flags(variant=variant, seed=seed, dtw_stride=dtw_stride, **flags)
    return _command(argv, threads)


def _frame(data: Optional[bytes], kind: str):
    """Parquet bytes from coordctl's exporter as the frame ``kind`` names."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(pa.BufferReader(data))
    if kind == "arrow":
        return table
    if kind == "polars":
        import polars as pl

        return pl.from_arrow(table)
    return table.to_pandas()


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise Error(f"kind '{kind}' is not one of: {', '.join(KINDS)}")


class Campaign:
    """A campaign: a database file read-only, or a running coordinator.

    Made by :func:`open` (or returned by :func:`run`). ``summary`` holds what the run
    printed when it came from :func:`run`, else ``None``.
    """

    def __init__(self, native: "_native.Campaign", summary: Optional[dict] = None):
        self._native = native
        self.summary = summary

    @property
    def name(self) -> str:
        """The database's path or the coordinator's URL."""
        return self._native.name

    def status(self, by: str = "phase") -> dict:
        """Job counts per group, workers, throughput, CPU time and ETA, as
        ``coordctl status --json`` (``by``: phase, method, design or reason)."""
        return json.loads(self._native.status(by))

    def results(self, table: str = "training", kind: str = "pandas", provenance: bool = True):
        """One table of results, with the columns and values of
        ``coordctl export --what TABLE --format parquet`` (``provenance=False`` as
        ``--no-provenance``), as a pandas DataFrame, a polars DataFrame
        (``kind="polars"``) or a pyarrow Table (``kind="arrow"``)."""
        _check_kind(kind)
        data, _rows = self._native.table(table, provenance)
        return _frame(data, kind)

    def stream(
        self,
        table: str = "training",
        since: Optional[Position] = None,
        *,
        kind: str = "pandas",
        poll: float = 1.0,
        until_done: bool = True,
        timeout: Optional[float] = None,
        provenance: bool = True,
    ) -> "Stream":
        """The table's new results as they are stored, one frame per arrival.

        Iterating yields frames of the rows stored after ``since`` (``None``: from the
        start), in the order stored; a result stored again after a resubmission comes
        again. When nothing new is there, a read waits up to ``poll`` seconds for the
        next result: a coordinator answers as soon as one is stored (a long poll), a
        database file is read again every 0.1 s. The stream's ``position`` after a frame
        resumes it: ``campaign.stream(table, since=s.position)``. It ends once every
        job is finished and everything is read (``until_done``), or after ``timeout``
        seconds; else it follows the campaign for ever.
        """
        _check_kind(kind)
        if not (isinstance(poll, (int, float)) and math.isfinite(poll) and poll > 0):
            raise Error(f"poll must be a positive number of seconds (got {poll!r})")
        return Stream(self, table, since, kind, poll, until_done, timeout, provenance)

    def close(self) -> None:
        """Closes the database or the connection."""
        self._native.close()

    def __enter__(self) -> "Campaign":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"goodbody.Campaign({self.name!r})"


class Stream:
    """An iterator over a campaign's new results (see :meth:`Campaign.stream`)."""

    def __init__(self, campaign, table, since, kind, poll, until_done, timeout, provenance):
        self._campaign = campaign
        self._table = table
        self._kind = kind
        # A coordinator waits at most 10 s per read.
        self._poll = min(float(poll), 10.0)
        self._until_done = until_done
        self._deadline = None if timeout is None else time.monotonic() + timeout
        self._provenance = provenance
        #: Where the stream is: the place of the last result read in the order results
        #: were stored (0 before the first).
        self.position: Position = int(since) if since is not None else 0
        #: Rows yielded so far.
        self.rows = 0
        self._asked = float("-inf")
        self._everything_stored = False

    def __iter__(self) -> "Stream":
        return self

    def _finished(self) -> bool:
        jobs = self._campaign.status()["jobs"]
        return jobs["pending"] + jobs["leased"] == 0

    def _read(self, wait: float):
        data, rows, self.position, full = self._campaign._native.since(
            self._table, self.position, 5000, self._provenance, int(wait * 1000)
        )
        return data, rows, full

    def __next__(self):
        wait = 0.0
        while True:
            data, rows, full = self._read(wait)
            if data is not None:
                self.rows += rows
                return _frame(data, self._kind)
            if full:
                wait = 0.0
                continue  # a full read of other tables' results: more are waiting
            if self._everything_stored:
                raise StopIteration
            # Nothing new: whether the campaign is done is asked at most once a second
            # (a status walks the jobs' index; results flowing never ask it). Once it
            # says done, every result is stored, so reading on until a read finds
            # nothing gets the rest.
            now = time.monotonic()
            if self._until_done and now - self._asked >= 1.0:
                self._asked = now
                if self._finished():
                    self._everything_stored = True
                    wait = 0.0
                    continue
            if self._deadline is not None and now >= self._deadline:
                raise StopIteration
            # The next read waits for a result, up to the poll and the deadline.
            wait = self._poll
            if self._deadline is not None:
                wait = min(wait, max(self._deadline - now, 0.0))


def open(
    source: Union[str, "os.PathLike[str]"],
    *,
    token: Optional[str] = None,
    token_file: Optional[Union[str, "os.PathLike[str]"]] = None,
    tls_ca: Optional[Union[str, "os.PathLike[str]"]] = None,
) -> Campaign:
    """A campaign: a database file (opened read-only) or a coordinator's URL
    (``http://`` or ``https://``), with its token (given, from ``token_file``, else
    from ``GOODBODY_TOKEN_FILE``/``GOODBODY_TOKEN`` as coordctl reads them) and, over
    TLS, the CA certificate to trust."""
    s = os.fspath(source)
    if s.startswith(("http://", "https://")):
        return Campaign(
            _native.Campaign.connect(
                s,
                token=token,
                token_file=None if token_file is None else os.fspath(token_file),
                tls_ca=None if tls_ca is None else os.fspath(tls_ca),
            )
        )
    if token is not None or token_file is not None or tls_ca is not None:
        raise Error("token, token_file and tls_ca are for a coordinator's URL, not a database")
    return Campaign(_native.Campaign.open_database(s))


class _Progress:
    """A progress bar over a run's jobs: tqdm's (its notebook bar in Jupyter) when tqdm
    is installed, else a line on standard error."""

    def __init__(self, enabled: bool):
        self._bar = None
        self._enabled = enabled
        self._last = None
        if enabled:
            try:
                from tqdm.auto import tqdm

                self._bar = tqdm(total=0, unit="job", desc="campaign")
            except ImportError:
                self._bar = None

    def update(self, status: dict) -> None:
        if not self._enabled:
            return
        jobs = status["jobs"]
        total = jobs["pending"] + jobs["leased"] + jobs["done"] + jobs["failed"]
        finished = jobs["done"] + jobs["failed"]
        if self._bar is not None:
            self._bar.total = total
            self._bar.n = finished
            self._bar.set_postfix(running=jobs["leased"], failed=jobs["failed"], refresh=False)
            self._bar.refresh()
        elif (finished, total) != self._last:
            sys.stderr.write(f"\rcampaign: {finished}/{total} jobs finished")
            sys.stderr.flush()
        self._last = (finished, total)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        elif self._enabled and self._last is not None:
            sys.stderr.write("\n")


def run(
    campaign_file: Union[str, "os.PathLike[str]"],
    *,
    out: Optional[Union[str, "os.PathLike[str]"]] = None,
    workers: Optional[int] = None,
    db: Optional[Union[str, "os.PathLike[str]"]] = None,
    reuse: Optional[Sequence[Union[str, "os.PathLike[str]"]]] = None,
    progress: bool = True,
    **flags: Any,
) -> Campaign:
    """Runs a whole campaign on this machine, as ``coordctl run`` does: a coordinator and
    ``workers`` local workers in this process, one database (``OUT/campaign.db``), and
    the report written to ``out`` (default ``out/NAME``) once every job is finished.

    Running it again resumes; Ctrl-C stops it as it stops the command (jobs go back to
    pending) and raises ``KeyboardInterrupt``. Returns the campaign, opened read-only,
    with the run's summary in ``summary``.
    """
    argv = [os.fspath(campaign_file), "--quiet"]
    argv += _flags(out=out, workers=workers, db=db, reuse=list(reuse or []), **flags)
    handle = _native.Run.start(argv)
    bar = _Progress(progress)
    watcher = None
    try:
        while True:
            answer = handle.wait(0.5)
            if watcher is None and os.path.exists(handle.db):
                try:
                    watcher = open(handle.db)
                except Error:
                    watcher = None  # still being created: the next tick
            if watcher is not None:
                try:
                    bar.update(watcher.status())
                except Error:
                    pass
            if answer is not None:
                break
    except KeyboardInterrupt:
        # The run was told to stop when Ctrl-C came; its workers hand their jobs back
        # before it ends. A second Ctrl-C leaves it to finish that on its own.
        try:
            handle.wait()
        except (KeyboardInterrupt, Error):
            pass
        raise
    finally:
        bar.close()
        if watcher is not None:
            watcher.close()
    return Campaign(_native.Campaign.open_database(os.fspath(handle.db)), json.loads(answer))
