"""Resumable experiment records: one JSON object per finished run in a JSONL file, and a parallel map.

``load_records(path, key)`` reads the records already there (``{key(rec): rec}``; a line cut by an
interruption is skipped, so that run goes again); ``execute(fn, specs, jobs)`` yields ``fn(spec)``
as the runs finish, in ``jobs`` spawned processes (``jobs <= 1``: in this process, in order).
"""
from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path


def load_records(path: Path, key: Callable[[dict], tuple]) -> dict:
    done = {}
    if Path(path).is_file():
        for line in Path(path).read_text().splitlines():
            try:
                rec = json.loads(line)
                done[key(rec)] = rec
            except (json.JSONDecodeError, KeyError, TypeError):
                continue
    return done


def execute(fn: Callable[[dict], dict], specs: Iterable[dict], jobs: int) -> Iterator[dict]:
    specs = list(specs)
    if jobs <= 1:
        for s in specs:
            yield fn(s)
        return
    import concurrent.futures as cf
    import multiprocessing as mp

    with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as ex:
        for f in cf.as_completed([ex.submit(fn, s) for s in specs]):
            yield f.result()
