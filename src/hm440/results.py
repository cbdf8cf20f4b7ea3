"""Result files: CSV (or Arrow) rows written as a run goes, a status sidecar,
reading.

A run's rows go to a :class:`CsvSink` as they are computed, so a run's
memory does not grow with its stop time and a run that stops early leaves
the rows up to that point on disk.  What the files guarantee:

* ``F.csv.status.json`` is written before the CSV is touched and says
  ``"state": "running"`` with the process id and host; it is replaced when
  the sink closes by ``"state": "complete"`` (``"complete": true``),
  ``"failed"`` (the run stopped on an error, ``"error"`` says which),
  ``"interrupted"`` (SIGINT or SIGTERM) or ``"write-error"`` (the disk
  refused a write).  A sidecar still ``running`` whose process is gone
  belongs to a run that was killed: :func:`read_status` reports it as
  ``"killed"``.  A new run rewrites the sidecar before it truncates the CSV,
  so an old sidecar never describes a new CSV.
* The CSV always ends on a whole row: rows are written in blocks of whole
  rows, and a block the disk refuses is cut off again (the file truncated
  to the last block that was written), so ``rows`` in the sidecar is the
  number of data rows in the file.
* :func:`read_csv` refuses a row with another number of fields than the
  header or a field that is not a number, naming the file and line.
"""
from __future__ import annotations

import csv
import io
import json
import os
import pathlib
import socket
import time

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from .tempdirs import pid_alive

#: the running sidecar is padded to this size, so that the final status
#: can be written over it in place when the disk has no room for a new file
_SIDECAR_RESERVE = 16384


class ResultWriteError(OSError):
    """The disk refused a write of the result (full, quota, file size limit)."""


class ResultFileError(ValueError):
    """A result CSV that is cut or malformed."""


def status_path(path) -> pathlib.Path:
    p = pathlib.Path(path)
    return p.with_name(p.name + ".status.json")


def read_status(path) -> dict | None:
    """The sidecar of result ``path`` as a dict, None when there is none.
    A sidecar that says ``running`` for a process of this host that no
    longer exists is returned with ``"state": "killed"``."""
    p = status_path(path)
    try:
        st = json.loads(p.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as e:
        raise ResultFileError(f"{p}: not a readable status file ({e})") from None
    if (st.get("state") == "running" and st.get("host") == socket.gethostname()
            and isinstance(st.get("pid"), int) and not pid_alive(st["pid"])):
        st["state"] = "killed"
        st["error"] = (f"process {st['pid']} ended without closing the result "
                       "(killed, or the machine stopped)")
    return st


def _columns(A: np.ndarray) -> list:
    """The columns of a block of rows (one column per row of ``A``) as Arrow
    arrays over the block's memory."""
    return [pa.array(col) for col in A]


def _is_arrow(path) -> bool:
    """A result file named ``*.arrow`` is an Arrow IPC stream; any other, CSV."""
    return pathlib.Path(path).suffix == ".arrow"


class CsvSink:
    """Write ``columns`` then rows; every ``every``-th row offered is kept
    (the first always).  Use as a context manager: leaving it by an
    exception records the failure in the sidecar (and re-raises).

    Opening the sink writes the ``running`` sidecar, then truncates the CSV
    and writes its header: open it only once everything that can be checked
    before a run has been."""

    #: rows formatted and written at a time (about 400 kB of text at 95
    #: columns): the file grows as the run goes, the formatting is in bulk
    BLOCK_ROWS = 256

    def __init__(self, path, columns, every: int = 1):
        if every < 1:
            raise ValueError(f"output every {every} rows: must be at least 1")
        self.path = pathlib.Path(path)
        self.status_file = status_path(self.path)
        self.every = int(every)
        self.columns = list(columns)
        from .fmu.interfaces import column_units

        #: {column: unit} of the Real columns with a unit (the sidecar's "units")
        self.units = column_units(self.columns)
        self.offered = 0
        self.rows = 0  # data rows in the file (written and kept)
        self.last_time = None
        self.state = "running"
        #: why the final sidecar could not be written (None: it was)
        self.status_error = None
        self._closed = False
        self._pending: list[bytes] = []  # bytes to write (the header)
        #: rows not yet formatted: the first _n rows of the block, stored by
        #: column (the block's row j is column j)
        self._block = np.empty((len(self.columns), self.BLOCK_ROWS))
        self._n = 0
        self._pending_rows = 0
        self._pending_last = None
        self._started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        self._write_status({"state": "running", "complete": False, "pid": os.getpid(),
                            "host": socket.gethostname(), "started": self._started,
                            "rows": 0, "last_time": None, "columns": len(self.columns),
                            "units": self.units},
                           reserve=True)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        self._size = 0  # bytes of whole rows in the file
        self._pending.append(self._header())
        self._flush()

    def _header(self) -> bytes:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(self.columns)
        return buf.getvalue().encode()

    def _trailer(self) -> bytes:
        return b""

    # -- rows ---------------------------------------------------------------
    def row(self, values):
        if self.offered % self.every:
            self.took(1, 0)
            return
        if len(values) != len(self.columns):
            raise ValueError(f"a row of {len(values)} values for {len(self.columns)} columns")
        self._block[:, self._n] = values  # (a copy: the caller may reuse its row)
        self.took(1, 1)

    def free(self):
        """(block, offered, every): the block's free rows to be written in
        place (a float64 array, one row per column), the rows offered so far
        and the keep rule (the offered row k is kept when k % every is 0);
        :meth:`took` then says how many were."""
        return self._block[:, self._n:], self.offered, self.every

    def took(self, offered, rows):
        """``offered`` more rows offered, of which the first ``rows`` rows of
        :meth:`free`'s block were written (the kept ones)."""
        self.offered += offered
        if rows:
            self._n += rows
            self._pending_rows += rows
            self._pending_last = self._block[0, self._n - 1]
            if self._n >= self.BLOCK_ROWS:
                self._flush()

    def _taken(self) -> np.ndarray:
        """The pending rows, one row per column (the block is free again)."""
        A, self._n = self._block[:, :self._n], 0
        return A

    def _format(self) -> bytes:
        """The pending rows as CSV text, formatted in bulk (pyarrow's CSV
        writer: each number as the shortest text that reads back as the same
        double, like Python's repr)."""
        A = self._taken()
        table = pa.Table.from_arrays(_columns(A), names=[f"c{j}" for j in range(len(A))])
        buf = pa.BufferOutputStream()
        pacsv.write_csv(table, buf, pacsv.WriteOptions(include_header=False,
                                                       quoting_style="none"))
        return buf.getvalue()

    def _flush(self, final=False):
        """Hand the pending whole rows (``final``: and the format's trailer)
        to the file; on a refused write the file is cut back to the rows
        before them and ResultWriteError says why (the sink is then closed
        with state ``write-error``)."""
        if self._n:
            self._pending.append(self._format())
        if final:
            self._pending.append(self._trailer())
        if not self._pending:
            return
        pieces, self._pending = self._pending, []
        rows, last = self._pending_rows, self._pending_last
        self._pending_rows, self._pending_last = 0, None
        size = 0
        try:
            for piece in pieces:  # (bytes or an Arrow buffer: written as they are)
                view = memoryview(piece)
                size += len(view)
                while view:
                    n = os.write(self._fd, view)
                    view = view[n:]
        except OSError as e:
            try:
                os.ftruncate(self._fd, self._size)
                os.lseek(self._fd, self._size, os.SEEK_SET)
            except OSError:
                pass
            err = ResultWriteError(e.errno, f"writing {self.path} failed: {e.strerror}")
            self._finish("write-error", str(err))
            raise err from None
        self._size += size
        self.rows += rows
        if last is not None:
            self.last_time = float(last)

    # -- closing ------------------------------------------------------------
    def close(self, error: str | None = None, state: str | None = None):
        """Flush and close; the sidecar then says ``complete`` (no error),
        ``failed`` or ``state`` (e.g. ``interrupted``) with ``error``."""
        if self._closed:
            return
        try:
            self._flush(final=True)
        except ResultWriteError:
            return  # closed by _flush, the sidecar says why
        self._finish(state or ("complete" if error is None else "failed"), error)

    def _finish(self, state, error):
        if self._closed:
            return
        self._closed = True
        self.state = state
        try:
            os.close(self._fd)
        except OSError:
            pass
        status = {"state": state, "complete": state == "complete", "rows": self.rows,
                  "last_time": self.last_time, "columns": len(self.columns),
                  "units": self.units, "pid": os.getpid(), "host": socket.gethostname(), "started": self._started,
                  "ended": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        if error is not None:
            status["error"] = error
        try:
            self._write_status(status)
        except OSError as e:
            self.status_error = f"the status file {self.status_file} could not be written: {e}"

    def _write_status(self, status: dict, reserve: bool = False):
        """A new sidecar by rename (a reader sees the old or the new one);
        when the disk has no room for it, written over the reserved running
        one in place."""
        text = json.dumps(status, indent=2) + "\n"
        if reserve:  # room for the final status, whatever the disk then says
            text = text.rstrip("\n") + " " * max(_SIDECAR_RESERVE - len(text) - 1, 0) + "\n"
        tmp = self.status_file.with_name(self.status_file.name + f".{os.getpid()}.tmp")
        try:
            tmp.write_text(text)
            os.replace(tmp, self.status_file)
            return
        except OSError:
            tmp.unlink(missing_ok=True)
            if reserve or not self.status_file.exists():
                raise
        data = text.encode()
        if len(data) > _SIDECAR_RESERVE:  # the error message cut to fit
            status = dict(status, error=status.get("error", "")[:_SIDECAR_RESERVE // 2])
            data = (json.dumps(status, indent=2) + "\n").encode()
        fd = os.open(self.status_file, os.O_WRONLY)
        try:
            os.pwrite(fd, data.ljust(_SIDECAR_RESERVE - 1) + b"\n", 0)
        finally:
            os.close(fd)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(None if exc is None else f"{type(exc).__name__}: {exc}")
        return False


class ArrowSink(CsvSink):
    """The rows as an Arrow IPC stream (``F.arrow``) instead of CSV text:
    the same columns (every one float64), values, blocks of whole rows and
    sidecar, each value as its 8 bytes (nothing to format: a block is one
    record batch, written from the block's memory).  pyarrow, pandas and
    polars read it; :func:`read_result` too."""

    #: larger blocks than CSV's (about 1.5 MB at 95 columns): a block costs
    #: a fixed amount of Python, so per row it is negligible
    BLOCK_ROWS = 2048

    def _header(self):
        self._schema = pa.schema([(c, pa.float64()) for c in self.columns])
        return self._schema.serialize()

    def _format(self):
        return pa.record_batch(_columns(self._taken()), schema=self._schema).serialize()

    def _trailer(self) -> bytes:
        return b"\xff\xff\xff\xff\x00\x00\x00\x00"  # the end-of-stream mark


def result_sink(path, columns, every: int = 1) -> CsvSink:
    """The sink of result file ``path``: Arrow for ``.arrow``, CSV otherwise."""
    cls = ArrowSink if _is_arrow(path) else CsvSink
    return cls(path, columns, every)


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


def read_result(path):
    """(columns, list of float rows) of a result file, CSV or Arrow."""
    return read_arrow(path) if _is_arrow(path) else read_csv(path)


def read_arrow(path):
    """(columns, list of float rows) of an :class:`ArrowSink` file;
    ResultFileError for a stream that is cut inside a block of rows."""
    try:
        with pa.OSFile(str(path)) as f:
            table = pa.ipc.open_stream(f).read_all()
    except (pa.ArrowInvalid, OSError) as e:
        raise ResultFileError(f"{path}: not a whole Arrow stream of rows ({e}): cut, or not "
                              "a result of this run") from None
    cols = table.column_names
    A = np.column_stack([c.to_numpy() for c in table.columns]) if cols else np.empty((0, 0))
    return cols, A.tolist()


def read_csv(path):
    """(columns, list of float rows).  ResultFileError, naming the file and
    line, for a row whose number of fields differs from the header's, a
    field that is not a number, or a last line without its end of line (a
    file cut in the middle of a row)."""
    path = pathlib.Path(path)
    with open(path, "rb") as f:  # our rows end with a newline: a cut one does not
        f.seek(0, os.SEEK_END)
        end = f.tell()
        f.seek(max(end - 1, 0))
        cut = end > 0 and f.read(1) != b"\n"
    with open(path, newline="") as f:
        rd = csv.reader(f)
        try:
            cols = next(rd)
        except StopIteration:
            raise ResultFileError(f"{path}: empty file (no header)") from None
        n = len(cols)
        rows = []
        for r in rd:
            if len(r) != n:
                raise ResultFileError(
                    f"{path}, line {rd.line_num}: {len(r)} fields where the header has {n} "
                    "(the file is cut or not a result of this run)")
            try:
                rows.append([float(v) for v in r])
            except ValueError as e:
                raise ResultFileError(f"{path}, line {rd.line_num}: {e}") from None
    if cut:
        raise ResultFileError(f"{path}, line {rd.line_num}: the last line is cut (no end of "
                              "line): the run that wrote it did not finish writing")
    return cols, rows

