"""Many bags in parallel on Dask distributed: what process_bag (and identify) run per bag.

`find_bags` turns the command line's paths into bags (a bag directory or ``.mcap``/``.db3``
file as it is; any other directory contributes the bags directly inside it). `run_bags` maps a
module-level function over them on a Dask cluster (a LocalCluster of ``workers`` processes by
default, or the scheduler at ``scheduler``), with a tqdm bar over bags; a bag whose function
raises is reported by name with its one-line error, and the others go on.
"""

from __future__ import annotations

import contextlib
import logging
import os
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple


class BatchError(Exception):
    """Bad batch input (no bags, duplicate names, an unreachable scheduler)."""


class BagFailedError(Exception):
    """A bag the function cannot process: reported by its one-line message alone."""


class Outcome(NamedTuple):
    """One bag's result: its name, and either the function's value or the error text."""

    name: str
    ok: bool
    value: Any
    error: str


def is_bag(path: Path) -> bool:
    """A rosbag2 directory (with metadata.yaml) or a single ``.mcap``/``.db3`` file."""
    if path.is_dir():
        return (path / 'metadata.yaml').is_file()
    return path.suffix in ('.mcap', '.db3')


def find_bags(paths: Sequence[str | Path]) -> list[Path]:
    """The bags named on a command line, folders of bags expanded (sorted by name).

    Raises:
        BatchError: A path is neither a bag nor a folder of bags, or two bags share a name.

    """
    bags: list[Path] = []
    for given in map(Path, paths):
        if is_bag(given):
            bags.append(given)
        elif given.is_dir():
            inside = sorted(p for p in given.iterdir() if is_bag(p))
            if not inside:
                raise BatchError(f'{given}: neither a bag nor a folder of bags')
            bags.extend(inside)
        else:
            # a missing path stays in: its worker reports it by name
            bags.append(given)
    names = [bag_name(b) for b in bags]
    if dupes := sorted({n for n in names if names.count(n) > 1}):
        raise BatchError(f'bags with the same name: {", ".join(dupes)} (outputs go to '
                         'OUT/<name>)')
    return bags


def bag_name(path: Path) -> str:
    """A bag's name: its directory name, or its file name without the suffix."""
    return path.stem if path.suffix in ('.mcap', '.db3') else path.name


def _client(workers: int | None, scheduler: str | None,
            scratch: str | None = None) -> tuple[Any, Any]:
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout='10s'), None
        except (OSError, TimeoutError) as exc:
            raise BatchError(f'cannot reach the Dask scheduler at {scheduler}: {exc}') from None
    import dask

    with dask.config.set({'temporary-directory': scratch}):
        cluster = LocalCluster(n_workers=workers or 1, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.CRITICAL,
                               local_directory=scratch)
        return Client(cluster), cluster


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None,
                tasks: int = 1) -> Iterator[Any]:
    """A Dask client: of a LocalCluster of ``workers`` processes, or of the scheduler given.

    Args:
        workers: Worker processes of the LocalCluster (default: one per task, at most the
            machine's cores); ignored with ``scheduler``.
        scheduler: Address of an existing Dask scheduler (``tcp://host:8786``).
        tasks: How many tasks will run in parallel at the most (sizes the default cluster).

    Raises:
        BatchError: The scheduler cannot be reached.

    """
    if workers is None:
        workers = max(1, min(tasks, os.cpu_count() or 1))
    # the workers' scratch space in a directory of this run, removed after it (Dask's default
    # leaves /tmp/dask-scratch-space behind)
    with tempfile.TemporaryDirectory(prefix='needle-dask-') as scratch:
        client, cluster = _client(workers, scheduler, scratch)
        try:
            yield client
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def run_tasks(client: Any, function: Callable[..., Any], items: Sequence[Any],
              names: Sequence[str], *args: Any, quiet: bool = False,
              label: str = 'bags') -> list[Outcome]:
    """Run ``function(item, *args)`` for every item on the client's cluster, in parallel.

    Args:
        client: A Dask client (`dask_client`).
        function: A module-level (picklable) function of the item and ``args``.
        items: The items (bag paths, or anything picklable; Dask futures are passed as values).
        names: One name per item, for the report of a failed one.
        args: Further arguments, the same for every item.
        quiet: No progress bar.
        label: What the progress bar counts.

    Returns:
        One outcome per item, in the order of ``items``; an item whose function raised has
        ``ok`` False and its one-line error (a `BagFailedError`'s message alone; the exception
        type before any other's).

    """
    from distributed import as_completed

    from needle_common.progress import progress_bar

    outcomes: dict[int, Outcome] = {}
    futures = {client.submit(function, item, *args, pure=False, key=f'{label}-{i}-{names[i]}'
                             ): i for i, item in enumerate(items)}
    with progress_bar(len(items), label, unit=label.rstrip('s') or label, quiet=quiet) as bar:
        for future in as_completed(futures):
            i = futures[future]
            try:
                outcomes[i] = Outcome(names[i], True, future.result(), '')
            except Exception as exc:  # noqa: BLE001 - a failed item is reported, not raised
                text = ' '.join(str(exc).split()) or type(exc).__name__
                if not isinstance(exc, BagFailedError):  # a bug: say what raised
                    text = f'{type(exc).__name__}: {text}'
                outcomes[i] = Outcome(names[i], False, None, text)
            bar.update()
    return [outcomes[i] for i in range(len(items))]


def run_bags(function: Callable[..., Any], bags: Sequence[Path], *args: Any,
             workers: int | None = None, scheduler: str | None = None, quiet: bool = False,
             label: str = 'bags') -> list[Outcome]:
    """Run ``function(bag, *args)`` for every bag on a Dask cluster, in parallel.

    Args:
        function: A module-level (picklable) function of the bag path and ``args``.
        bags: The bags.
        args: Further arguments, the same for every bag.
        workers: Worker processes of the LocalCluster (default: one per bag, at most the
            machine's cores); ignored with ``scheduler``.
        scheduler: Address of an existing Dask scheduler (``tcp://host:8786``).
        quiet: No progress bar.
        label: What the progress bar counts.

    Returns:
        One outcome per bag, in the order of ``bags``.

    Raises:
        BatchError: The scheduler cannot be reached.

    """
    with dask_client(workers, scheduler, len(bags)) as client:
        return run_tasks(client, function, bags, [bag_name(b) for b in bags], *args,
                         quiet=quiet, label=label)
