"""How the pool backends cut a map's items into chunks, and what a chunk sends back per item."""

from __future__ import annotations

import math
from collections.abc import Callable

from rem2d_mj.parallel.base import R, T, _raised

CHUNK_SHARE = 2  # each chunk takes 1 / (CHUNK_SHARE * workers) of the items still to send (at
# least one): big chunks first keep the per-item overhead well under a 5 ms evaluation, small
# ones last let the workers finish together however uneven the evaluation times


# What a chunk sends back per item: (index, True, value) or (index, False, (reason, traceback)).
_ChunkResults = list[tuple[int, bool, R | tuple[str, str]]]


def _evaluate(fn: Callable[[T], R], index: int, item: T) -> tuple[int, bool, R | tuple[str, str]]:
    """``(index, True, fn(item))``, or ``(index, False, (reason, traceback))`` if it raised."""
    try:
        return index, True, fn(item)
    except Exception as exc:  # noqa: BLE001  # reported per item: one failure must not sink its chunk
        return index, False, _raised(exc)


def _chunked(indices: list[int], workers: int, smallest: int = 1) -> list[list[int]]:
    """Split ``indices`` into chunks of decreasing size, in order (guided self-scheduling).

    Each chunk takes ``1 / (CHUNK_SHARE * workers)`` of the items left: 100 items on 2 workers
    go in 14 chunks, 25, 19, 14, 11, 8, 6, 5, 3, 3, 2, 1, 1, 1, 1.
    """
    share = CHUNK_SHARE * max(1, workers)
    chunks = []
    start = 0
    while start < len(indices):
        size = max(smallest, math.ceil((len(indices) - start) / share))
        chunks.append(indices[start : start + size])
        start += size
    return chunks
