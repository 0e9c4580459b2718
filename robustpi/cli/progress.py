"""Progress display for long command-line runs: tqdm if installed, else plain lines."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TextIO, TypeVar

__all__ = ["progress"]

T = TypeVar("T")


def progress(
    items: Iterable[T],
    *,
    total: int | None = None,
    desc: str = "",
    enabled: bool = True,
    stream: TextIO | None = None,
) -> Iterator[T]:
    """Iterate over ``items`` while showing progress on ``stream`` (stderr).

    With tqdm installed a progress bar is drawn; otherwise one line
    ``desc: i/total (elapsed s)`` is printed per item, so a log of a CI run
    still shows how far a long run got.
    """
    stream = stream or sys.stderr
    if total is None:
        try:
            total = len(items)  # type: ignore[arg-type]
        except TypeError:
            total = None
    if not enabled:
        yield from items
        return
    try:
        from tqdm import tqdm
    except ImportError:
        tqdm = None
    if tqdm is not None:
        yield from tqdm(items, total=total, desc=desc, file=stream, leave=False,
                        dynamic_ncols=True)
        return
    start = time.perf_counter()
    for i, item in enumerate(items, 1):
        yield item
        of = f"/{total}" if total else ""
        print(f"{desc}: {i}{of} ({time.perf_counter() - start:.1f} s)", file=stream, flush=True)
