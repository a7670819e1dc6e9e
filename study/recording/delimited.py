"""Reading a CSV or TSV table from elsewhere (a lab's objective measures, a session's
answers) strictly: every field as text, and a row with more fields than the header is an
error naming the file and the line, not a silent shift of the columns into the index
(pandas' default) or a silent loss of the extra fields (pandas with ``index_col=False``).
"""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import pandas as pd


def read_delimited(path: str | Path, *, sep: str = ",", kind: str = "CSV",
                   encoding: str = "utf-8", **options: object) -> pd.DataFrame:
    """The table at ``path`` as strings (empty fields stay ""). ValueError naming ``path``
    (and the line, where it can) when it cannot be read as a ``kind`` file or a row has
    more fields than the header. ``options``: further ``pandas.read_csv`` keywords."""
    path = Path(path)
    with warnings.catch_warnings():
        # pandas warns (and drops the extra fields) when a row is longer than the header
        warnings.simplefilter("error", pd.errors.ParserWarning)
        try:
            return pd.read_csv(path, sep=sep, dtype=str, keep_default_na=False,
                               index_col=False, encoding=encoding, **options)
        except pd.errors.ParserWarning:
            line = _first_long_line(path, sep, encoding)
            where = f"line {line}" if line is not None else "a line"
            raise ValueError(f"{path}: {where} has more fields than the header") from None
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as error:
            message = str(error).strip().removeprefix("Error tokenizing data. C error: ")
            raise ValueError(f"{path}: not a readable {kind} file: {message}") from None


def _first_long_line(path: Path, sep: str, encoding: str) -> int | None:
    """The line number (1 = the header) of the first row longer than the header."""
    with path.open(encoding=encoding, newline="", errors="replace") as handle:
        reader = csv.reader(handle, delimiter=sep)
        header = next(reader, [])
        for row in reader:
            if len(row) > len(header):
                return reader.line_num
    return None
