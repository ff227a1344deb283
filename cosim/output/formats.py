"""Results in the binary formats besides results.csv, written in blocks while the run goes,
and ``read_results`` for all three.

- ``results.mat``: the Modelica/Dymola result format (MAT version 4, "binTrans"), as Dymola
  and OpenModelica write it and scipy.io.loadmat, DyMat and the Modelica tools' plotters read
  it: the matrices ``Aclass`` (the format's name), ``name`` and ``description`` (one column
  per variable, blank-padded), ``dataInfo`` (per variable: data matrix, column, interpolation,
  extrapolation), ``data_1`` (start and end time) and ``data_2`` (one column of every
  variable per recorded time, float64). Each block is appended to ``data_2`` and its column
  count in the header rewritten, so the file on disk is complete after every block.
- ``results.parquet``: one float64 column per variable, each block a row group; the unit and
  description of each column in its field metadata (``unit``, ``description``). The footer
  is written by ``close``, which every ending of a run calls (done, diverged, Ctrl-C, an FMU
  that crashed); a process killed outright leaves no readable Parquet file, so keep csv or
  mat beside it for runs that may be killed.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path
from typing import Any

import numpy as np

from cosim.errors import CosimError
from cosim.output.room import NoRoomError, is_no_room, no_room_error

FORMATS = ("csv", "mat", "parquet")
FILE_NAMES = {"csv": "results.csv", "mat": "results.mat", "parquet": "results.parquet"}
PARQUET_EXTRA = "pip install 'hydrocosim[parquet]'"
Info = dict[str, tuple[str, str]]  # column → (unit, description)


def parse_formats(spec: Any) -> tuple[str, ...]:
    """The formats of ``spec`` ("csv", "csv,mat" or a sequence of names), checked: a known
    name each, Parquet only with pyarrow installed (CosimError otherwise, exit 2)."""
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    out: list[str] = []
    for item in items:
        name = str(item).strip().lower()
        if not name:
            continue
        if name not in FORMATS:
            raise CosimError(
                f"--format {str(item).strip()!r}: unknown result format; allowed: {', '.join(FORMATS)} "
                f"(comma-separated for several, e.g. --format csv,mat)"
            )
        if name not in out:
            out.append(name)
    if not out:
        raise CosimError(f"--format: no result format given; allowed: {', '.join(FORMATS)}")
    if "parquet" in out:
        _pyarrow()
    return tuple(out)


def _pyarrow() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise CosimError(
            f"--format parquet needs pyarrow, which is not installed: {PARQUET_EXTRA} (or choose --format csv or mat)"
        ) from None
    return pa, pq


# --------------------------------------------------------------------------- MAT v4
_MAT_TEXT, _MAT_INT32, _MAT_DOUBLE = 51, 20, 0  # MOPT: uint8 text, int32 numeric, float64 numeric


def _mat_header(name: str, mopt: int, mrows: int, ncols: int) -> bytes:
    raw = name.encode("ascii") + b"\0"
    return struct.pack("<5i", mopt, mrows, ncols, 0, len(raw)) + raw


def _mat_text(name: str, strings: list[str], transposed: bool) -> bytes:
    """A text matrix: one string per row, or with ``transposed`` one per column (binTrans)."""
    width = max([len(s.encode("latin-1", "replace")) for s in strings] + [1])
    chars = np.array([list(s.encode("latin-1", "replace").ljust(width)) for s in strings], dtype=np.uint8)
    if transposed:  # mrows = width, ncols = strings; column-major: each string contiguous
        return _mat_header(name, _MAT_TEXT, width, len(strings)) + chars.tobytes()
    return _mat_header(name, _MAT_TEXT, len(strings), width) + chars.T.tobytes()


def mat_description(unit: str, description: str) -> str:
    """The description text of a variable with its unit as the Modelica tools write it: "text [unit]"."""
    text = description.strip()
    return f"{text} [{unit}]".strip() if unit else text


class MatWriter:
    """results.mat in the Dymola result format (module text), written block by block."""

    def __init__(self, path: str | Path, columns: list[str], info: Info | None = None) -> None:
        self.path = Path(path)
        self.columns = list(columns)
        self.rows_written = 0
        self._refused: NoRoomError | None = None
        info = info or {}
        n = len(self.columns)
        descriptions = [mat_description(*info.get(c, ("", ""))) for c in self.columns]
        data_info = np.zeros((n, 4), dtype="<i4")  # per variable: block, ±column, interpolation, extrapolation
        data_info[:, 0] = 2
        data_info[:, 1] = np.arange(1, n + 1)
        data_info[:, 3] = -1
        data_info[0] = (0, 1, 0, -1)  # the time: the abscissa of every block
        head = (
            _mat_text("Aclass", ["Atrajectory", "1.1", "", "binTrans"], transposed=False)
            + _mat_text("name", self.columns, transposed=True)
            + _mat_text("description", descriptions, transposed=True)
            + _mat_header("dataInfo", _MAT_INT32, 4, n)
            + data_info.tobytes()
            + _mat_header("data_1", _MAT_DOUBLE, 1, 2)
        )
        self._times_at = len(head)  # data_1: the start and end time, rewritten with every block
        head += np.zeros(2).tobytes()
        data_2 = _mat_header("data_2", _MAT_DOUBLE, n, 0)
        self._ncols_at = len(head) + 8  # data_2's column count: the rows on disk
        self._data_at = len(head) + len(data_2)
        self._row_bytes = 8 * n
        self._t0: float | None = None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd: int | None = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        self._guard(lambda fd: _write_all(fd, head + data_2))

    def _guard(self, action: Any) -> None:
        try:
            action(self._fd)
        except OSError as e:
            self.close()
            if is_no_room(e):
                self._refused = no_room_error(e, self.path)
                raise self._refused from None
            raise

    def write_block(self, block: np.ndarray) -> None:
        if block.size == 0:
            return
        if block.ndim != 2 or block.shape[1] != len(self.columns):
            raise ValueError(f"block has shape {block.shape}, expected (n, {len(self.columns)})")
        if self._refused is not None:
            raise NoRoomError(str(self._refused))
        if self._fd is None:
            raise ValueError(f"{self.path}: the writer is closed")
        data = np.ascontiguousarray(block, dtype="<f8")
        if self._t0 is None:
            self._t0 = float(data[0, 0])
        # the values first, then the header that counts them: the file always reads whole
        self._guard(lambda fd: _write_all(fd, data.tobytes()))
        self.rows_written += data.shape[0]
        self._guard(lambda fd: self._patch(fd, self.rows_written, float(data[-1, 0])))

    def _patch(self, fd: int, rows: int, t_end: float) -> None:
        os.pwrite(fd, struct.pack("<i", rows), self._ncols_at)
        os.pwrite(fd, struct.pack("<2d", self._t0 if self._t0 is not None else 0.0, t_end), self._times_at)

    def close(self) -> None:
        """Settle the header on the rows that are whole on disk (an interrupted write may
        leave part of one) and close."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            size = os.fstat(fd).st_size
            rows = max(0, (size - self._data_at) // self._row_bytes) if self._row_bytes else 0
            if rows != self.rows_written or size != self._data_at + rows * self._row_bytes:
                os.ftruncate(fd, self._data_at + rows * self._row_bytes)
                last = self._data_at + (rows - 1) * self._row_bytes
                t_end = struct.unpack("<d", os.pread(fd, 8, last))[0] if rows else 0.0
                self.rows_written = rows
                self._patch(fd, rows, t_end)
        except OSError:
            pass  # the header counts what the last complete block left
        finally:
            os.close(fd)

    def __enter__(self) -> MatWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:  # os.write may take part of it (a limit reached mid-block)
        view = view[os.write(fd, view) :]


def _mat_matrices(path: Path) -> dict[str, np.ndarray]:
    """The matrices of a MAT v4 file (little-endian, real), each as (mrows, ncols); a last
    matrix cut short (a process killed mid-block) keeps its whole columns."""
    raw = path.read_bytes()
    out: dict[str, np.ndarray] = {}
    pos = 0
    types = {0: "<f8", 1: "<f4", 2: "<i4", 3: "<i2", 4: "<u2", 5: "<u1"}
    while pos + 20 <= len(raw):
        mopt, mrows, ncols, imagf, namlen = struct.unpack_from("<5i", raw, pos)
        if mopt // 1000 != 0 or imagf:
            raise CosimError(f"{path}: a MAT v4 matrix that is not little-endian and real (type {mopt})")
        name = raw[pos + 20 : pos + 20 + namlen].rstrip(b"\0").decode("latin-1")
        pos += 20 + namlen
        dtype = np.dtype(types[(mopt // 10) % 10])
        whole = min(ncols, (len(raw) - pos) // max(1, mrows * dtype.itemsize)) if mrows else ncols
        values = np.frombuffer(raw, dtype, mrows * whole, pos).reshape((whole, mrows)).T
        out[name] = values.astype(np.uint8) if mopt % 10 == 1 else values
        pos += mrows * ncols * dtype.itemsize
    return out


def _mat_strings(chars: np.ndarray, transposed: bool) -> list[str]:
    m = chars if transposed else chars.T
    return [bytes(m[:, j].astype(np.uint8)).decode("latin-1").rstrip(" \0") for j in range(m.shape[1])]


def read_mat(path: str | Path) -> Results:
    """A Dymola-format results.mat: every variable of data_2 (and data_1) by name, with the
    unit taken from its description's trailing "[unit]"."""
    path = Path(path)
    m = _mat_matrices(path)
    try:
        aclass = _mat_strings(m["Aclass"], transposed=False)
        trans = len(aclass) > 3 and aclass[3] == "binTrans"
        names = _mat_strings(m["name"], trans)
        descriptions = _mat_strings(m["description"], trans) if "description" in m else [""] * len(names)
        info = m["dataInfo"] if trans else m["dataInfo"].T
    except KeyError as e:
        raise CosimError(f"{path}: not a Dymola result file (no matrix {e})") from None
    blocks = {k: (m[f"data_{k}"] if trans else m[f"data_{k}"].T) for k in (1, 2) if f"data_{k}" in m}
    columns: dict[str, np.ndarray] = {}
    units, texts = {}, {}
    for j, name in enumerate(names):
        block, col = int(info[0, j]), int(info[1, j])
        data = blocks.get(block or 2)
        if data is None:
            continue
        values = data[abs(col) - 1] * (1.0 if col >= 0 else -1.0)
        columns[name] = np.array(values, dtype=np.float64)
        text = descriptions[j]
        unit = ""
        if text.endswith("]") and "[" in text:
            text, _, unit = text[:-1].rpartition("[")
            unit = unit.split("|")[0]
        units[name], texts[name] = unit.strip(), text.strip()
    return Results(columns, units, texts, path)


# --------------------------------------------------------------------------- Parquet
class ParquetWriter:
    """results.parquet (module text): each block a row group."""

    def __init__(self, path: str | Path, columns: list[str], info: Info | None = None) -> None:
        pa, pq = _pyarrow()
        self._pa = pa
        self.path = Path(path)
        self.columns = list(columns)
        self.rows_written = 0
        info = info or {}
        fields = []
        for c in self.columns:
            unit, text = info.get(c, ("", ""))
            fields.append(pa.field(c, pa.float64(), nullable=False, metadata={"unit": unit, "description": text}))
        self.schema = pa.schema(fields, metadata={"hydrocosim": json.dumps({"format": "results", "version": 1})})
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._writer: Any = pq.ParquetWriter(str(self.path), self.schema)
        except OSError as e:
            raise _room(e, self.path) from None

    def write_block(self, block: np.ndarray) -> None:
        if block.size == 0:
            return
        if block.ndim != 2 or block.shape[1] != len(self.columns):
            raise ValueError(f"block has shape {block.shape}, expected (n, {len(self.columns)})")
        if self._writer is None:
            raise ValueError(f"{self.path}: the writer is closed")
        cols = np.ascontiguousarray(np.asarray(block, dtype=np.float64).T)
        batch = self._pa.RecordBatch.from_arrays([self._pa.array(c) for c in cols], schema=self.schema)
        try:
            self._writer.write_batch(batch)
        except OSError as e:
            self.close()
            raise _room(e, self.path) from None
        self.rows_written += block.shape[0]

    def close(self) -> None:
        if self._writer is not None:
            writer, self._writer = self._writer, None
            try:
                writer.close()
            except OSError as e:
                raise _room(e, self.path) from None

    def __enter__(self) -> ParquetWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _room(e: OSError, path: Path) -> OSError:
    return no_room_error(e, path) if is_no_room(e) else e


def read_parquet(path: str | Path) -> Results:
    """A results.parquet: its columns (float64, as the run computed them) with their units."""
    _, pq = _pyarrow()
    path = Path(path)
    table = pq.read_table(str(path))
    columns, units, texts = {}, {}, {}
    for f in table.schema:
        meta = {k.decode(): v.decode() for k, v in (f.metadata or {}).items()}
        columns[f.name] = table.column(f.name).to_numpy()
        units[f.name], texts[f.name] = meta.get("unit", ""), meta.get("description", "")
    return Results(columns, units, texts, path)


# --------------------------------------------------------------------------- several at once
class ResultsWriters:
    """Several writers fed the same blocks (``cosim run --format csv,mat``)."""

    def __init__(self, writers: list[Any]) -> None:
        self.writers = writers
        self.columns = writers[0].columns if writers else []

    @property
    def rows_written(self) -> int:
        return min((w.rows_written for w in self.writers), default=0)

    def write_block(self, block: np.ndarray) -> None:
        for w in self.writers:
            w.write_block(block)

    def close(self) -> None:
        first: BaseException | None = None
        for w in self.writers:
            try:
                w.close()
            except BaseException as e:  # every file is closed; the first failure is raised
                first = first or e
        if first is not None:
            raise first

    def __enter__(self) -> ResultsWriters:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------- reading
class Results(dict[str, np.ndarray]):
    """Columns of a results file by name (numpy float64 arrays), with ``units`` and
    ``descriptions`` by name ("" where the file says none) and the ``path`` read."""

    def __init__(
        self,
        columns: dict[str, np.ndarray],
        units: dict[str, str] | None = None,
        descriptions: dict[str, str] | None = None,
        path: Path | None = None,
    ) -> None:
        super().__init__(columns)
        self.units = {c: (units or {}).get(c, "") for c in columns}
        self.descriptions = {c: (descriptions or {}).get(c, "") for c in columns}
        self.path = path

    @property
    def names(self) -> list[str]:
        return list(self)


def results_file(path: str | Path) -> Path:
    """The results file of ``path``: the file itself, or in a run folder the first of
    results.mat, results.parquet, results.csv that it holds."""
    path = Path(path)
    if path.is_dir():
        for fmt in ("mat", "parquet", "csv"):
            if (path / FILE_NAMES[fmt]).is_file():
                return path / FILE_NAMES[fmt]
        raise CosimError(f"{path}: holds no results file ({', '.join(FILE_NAMES.values())})")
    if not path.is_file():
        raise CosimError(f"{path}: no such results file or run folder")
    return path
