"""Result files: CSV rows written as a run goes, a status sidecar, reading.

A run's rows go to a :class:`CsvSink` as they are computed (buffered file
I/O), so a run's memory does not grow with its stop time, and a run that
fails leaves the rows up to the failure on disk.  Beside ``F.csv`` the sink
writes ``F.csv.status.json``: ``{"complete": true|false, "rows": n,
"last_time": t, "error": "..."}``, so a reader can tell a finished result
from a cut one without parsing the CSV.
"""
from __future__ import annotations

import csv
import json
import pathlib


def status_path(path) -> pathlib.Path:
    p = pathlib.Path(path)
    return p.with_name(p.name + ".status.json")


class CsvSink:
    """Write ``columns`` then rows; every ``every``-th row offered is kept
    (the first always).  Use as a context manager: leaving it by an exception
    records the failure in the sidecar (and re-raises)."""

    def __init__(self, path, columns, every: int = 1):
        if every < 1:
            raise ValueError(f"output every {every} rows: must be at least 1")
        self.path = pathlib.Path(path)
        self.every = int(every)
        self.columns = list(columns)
        self._f = open(self.path, "w", newline="", buffering=1 << 16)
        self._w = csv.writer(self._f)
        self._w.writerow(self.columns)
        self.offered = 0
        self.rows = 0
        self.last_time = None
        self._closed = False

    def row(self, values):
        k = self.offered
        self.offered += 1
        if k % self.every:
            return
        self._w.writerow([repr(float(v)) for v in values])
        self.rows += 1
        self.last_time = float(values[0])

    def close(self, error: str | None = None):
        if self._closed:
            return
        self._closed = True
        self._f.close()
        status = {"complete": error is None, "rows": self.rows, "last_time": self.last_time,
                  "columns": len(self.columns)}
        if error is not None:
            status["error"] = error
        status_path(self.path).write_text(json.dumps(status, indent=2) + "\n")

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(None if exc is None else f"{type(exc).__name__}: {exc}")
        return False


class ListSink:
    """Rows kept in memory (for callers that want them as a list)."""

    def __init__(self, every: int = 1):
        self.every = int(every)
        self.offered = 0
        self.rows_list = []

    def row(self, values):
        k = self.offered
        self.offered += 1
        if k % self.every == 0:
            self.rows_list.append(list(values))


def write_csv(path, columns, rows):
    with CsvSink(path, columns) as s:
        for r in rows:
            s.row(r)


def read_csv(path):
    """(columns, list of float rows)."""
    with open(path, newline="") as f:
        rd = csv.reader(f)
        cols = next(rd)
        rows = [[float(v) for v in r] for r in rd]
    return cols, rows
