"""Read and write measurement records (DESIGN.md sections 3 and 8).

:func:`read_record` reads the native ``# trackid record 1`` CSV, an optional
JSON sidecar ``<stem>.json`` beside it, and German-locale exports (HBM catman,
MGCplus: ``;`` separators and decimal commas), with the units named in the
column headers. It returns a :class:`~trackid.record.Record` in SI units (m, s)
whose :attr:`~trackid.record.Record.notes` say what reading did: unit
conversions, missing samples, gaps, a clipped sensor.

What cannot be read is refused with a :class:`~trackid.record.RecordError`
whose message names the file, the line (1-based, as an editor shows it) and/or
the column, what was found and what was expected. What can be read but must
not enter a fit (NaN cells, gaps in time, samples at a clipped range limit) is
kept, marked False in :attr:`~trackid.record.Record.valid` and reported; the
deflection values themselves are never changed beyond the unit conversion.
:func:`missing_near` and :func:`check_coverage` tell the fit how much valid
data surrounds each axle.

:func:`write_record` writes the native format that :func:`read_record` reads
back to within the printed precision (1 nm, 1 us at the usual rates).
"""
from dataclasses import dataclass, replace
import io
import json
import math
from pathlib import Path
import re

import numpy as np
import pandas as pd

from trackid.record import Record, RecordError

__all__ = ["read_record", "write_record", "missing_near", "check_coverage",
           "LENGTH_UNITS", "TIME_UNITS", "RATE_TOLERANCE", "GAP_FACTOR",
           "CLIP_MIN_RUN", "CLIP_EXCESS", "CLIP_RESOLUTION_M"]

#: Length units accepted in a deflection column header, as the factor to m.
LENGTH_UNITS = {"m": 1.0, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "μm": 1e-6}
#: Time units accepted in the time column header, as the factor to s.
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "μs": 1e-6}
#: Largest relative difference between ``sampling_rate_hz`` and the rate of
#: the median time step before the record is refused [-].
RATE_TOLERANCE = 0.01
#: A time step longer than this many nominal steps is a gap [-].
GAP_FACTOR = 1.5
#: Fewest consecutive samples at a channel's extreme that make a clipped sensor.
CLIP_MIN_RUN = 5
#: A clipped flat top holds at least this many times the samples found one
#: quantisation step inside it; a smooth extremum on a coarse ADC grid holds
#: about 1.4 times as many (the widths of a parabola's top two code bands) [-].
CLIP_EXCESS = 3.0
#: Smallest level difference treated as distinct when looking for a clipped
#: flat top: the native format's print resolution (6 decimals in mm) [m].
CLIP_RESOLUTION_M = 1e-9

#: Cell texts read as a missing sample (besides an empty cell).
NA_TOKENS = ("", "nan", "NaN", "NAN")
#: Refuse a record whose gaps would need more filler samples than this.
MAX_GAP_SAMPLES = 10_000_000

_FORMAT_VERSION = "1"
_VERSION_LINE = re.compile(r"trackid\s+record\s+(\S+)\s*$", re.IGNORECASE)
_KEY_VALUE = re.compile(r"([^:]+?)\s*:\s*(.*)$")
# "obviously numeric": no leading zeros, so that codes such as '0012' stay text
_INT_TEXT = re.compile(r"[+-]?(?:0|[1-9]\d*)$")
_FLOAT_TEXT = re.compile(r"[+-]?(?:(?:0|[1-9]\d*)(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?$")
_DECIMAL_COMMA_TEXT = re.compile(r"[+-]?(?:0|[1-9]\d*),\d+$")
_NUMBER_CELL = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?$")
_UNIT_SUFFIX = re.compile(r"(?P<name>.+)_(?P<unit>[^_\s]+)$")
_UNIT_BRACKETS = re.compile(r"(?P<name>.*?)\s*(?:\[\s*(?P<u1>[^\]]*?)\s*\]|\(\s*(?P<u2>[^)]*?)\s*\))$")
_UNIT_IN = re.compile(r"(?P<name>.+?)\s+in\s+(?P<unit>\S+)$", re.IGNORECASE)
_TIME_NAME = re.compile(r"(?:time|zeit|t)(?![a-z])", re.IGNORECASE)
_SPECIAL_KEYS = ("sampling_rate_hz", "sensor_x_m")
_UNIT_HINT = ("a length unit (mm, um, µm or m) as a suffix ('{0}_mm') or in the header "
              "('{0} [mm]', '{0} (µm)', '{0} in mm')")
_MAX_LISTED = 5


# --- the file as text ----------------------------------------------------------------------

@dataclass(frozen=True)
class _MetaLine:
    key: str
    text: str
    line: int


@dataclass(frozen=True)
class _Layout:
    """Where things are in the file: metadata lines, header row, data text."""

    source: str
    meta: tuple
    comments: tuple
    header: str
    header_line: int
    data: str
    first_data_line: int
    sep: str = ","
    decimal: str = "."


def _read_text(path):
    """The file's text and, if it was not UTF-8, a note saying how it was decoded."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise RecordError(f"{path}: cannot read the file ({exc.strerror or exc}); "
                          "expected a readable record file") from exc
    text, note = _decode(raw)
    if "\r" in text:
        # one line end for everything that follows, so line numbers match an editor's
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    return text, note


def _decode(raw):
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        # catman's "Unicode" export is UTF-16 with a byte-order mark
        return raw.decode("utf-16"), "decoded as UTF-16"
    try:
        return raw.decode("utf-8-sig"), None
    except UnicodeDecodeError:
        pass
    try:
        # German Windows exports write the micro sign as the single byte 0xB5
        return raw.decode("cp1252"), "decoded as Windows-1252 (not valid UTF-8)"
    except UnicodeDecodeError:
        return raw.decode("latin-1"), "decoded as Latin-1 (not valid UTF-8)"


def _split_header(text, source):
    """Split the text into '#' lines, the header row and the data text after it."""
    meta, comments = [], []
    pos, line_no, seen_content = 0, 0, False
    while pos < len(text):
        end = text.find("\n", pos)
        end = len(text) if end == -1 else end
        line = text[pos:end]
        line_no += 1
        pos = end + 1
        stripped = line.strip()
        if not stripped:
            continue
        seen_content = True
        if not stripped.startswith("#"):
            return _Layout(source, tuple(meta), tuple(comments), line, line_no,
                           text[pos:], line_no + 1)
        body = stripped[1:].strip()
        version = _VERSION_LINE.match(body)
        if version:
            if version.group(1) != _FORMAT_VERSION:
                raise RecordError(
                    f"{source}: line {line_no}: found '{body}', a record format this reader "
                    f"does not know; expected 'trackid record {_FORMAT_VERSION}'")
            continue
        pair = _KEY_VALUE.match(body)
        if pair:
            meta.append(_MetaLine(pair.group(1).strip(), pair.group(2).strip(), line_no))
        else:
            comments.append(line_no)
    if not seen_content:
        raise RecordError(f"{source}: the file is empty; expected a header row such as "
                          "'time_s,deflection_mm' followed by data rows")
    raise RecordError(f"{source}: line {line_no}: the file ends after its '#' lines; expected "
                      "a header row such as 'time_s,deflection_mm' followed by data rows")


def _first_data_row(data):
    # walk line by line: the data may be long and only its first row is wanted
    pos = 0
    while pos < len(data):
        end = data.find("\n", pos)
        end = len(data) if end == -1 else end
        if data[pos:end].strip():
            return data[pos:end]
        pos = end + 1
    return ""


def _detect_separators(layout):
    """The layout with its field separator and decimal mark set.

    A decimal comma is accepted only with ';' separators (German-locale
    exports); there the first data row decides which decimal mark the file uses.
    """
    header = layout.header
    if ";" in header:
        sep = ";"
        decimal = "," if "," in _first_data_row(layout.data) else "."
    elif "\t" in header:
        sep, decimal = "\t", "."
    elif "," in header:
        sep, decimal = ",", "."
    else:
        raise RecordError(
            f"{layout.source}: line {layout.header_line}: header row '{header.strip()}' has a "
            "single column; expected a time column and at least one deflection column "
            "separated by ',' or ';' (e.g. 'time_s,deflection_mm')")
    return replace(layout, sep=sep, decimal=decimal)


def _data_lines(layout):
    """(line number, text) of every non-blank data line, as pandas counts rows."""
    for offset, line in enumerate(layout.data.split("\n")):
        if line.strip():
            yield layout.first_data_line + offset, line


def _row_lines(layout):
    """File line number of each data row [1-based]; computed only to word a refusal."""
    return np.array([n for n, _ in _data_lines(layout)], dtype=int)


def _where(layout, line, column=None):
    place = f"{layout.source}: line {line}"
    return place if column is None else f"{place}, column '{column}'"


# --- metadata ------------------------------------------------------------------------------

def _canonical_key(key):
    # the keys the reader acts on are matched regardless of case
    return key.lower() if key.lower() in _SPECIAL_KEYS else key


def _parse_scalar(text, decimal="."):
    """A metadata value as int or float where it is obviously numeric, else the text."""
    if _INT_TEXT.match(text):
        return int(text)
    if _FLOAT_TEXT.match(text) and any(c.isdigit() for c in text):
        return float(text)
    if decimal == "," and _DECIMAL_COMMA_TEXT.match(text):
        return float(text.replace(",", "."))
    return text


def _read_sidecar(path):
    """The JSON sidecar ``<stem>.json`` beside ``path`` as (dict, path), or (None, None)."""
    sidecar = path.with_suffix(".json")
    if sidecar == path or not sidecar.is_file():
        return None, None
    try:
        content = json.loads(sidecar.read_text(encoding="utf-8-sig"))
    except json.JSONDecodeError as exc:
        raise RecordError(f"{sidecar}: line {exc.lineno}, column {exc.colno}: not valid JSON "
                          f"({exc.msg}); expected a JSON object of metadata keys") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordError(f"{sidecar}: cannot read the sidecar ({exc}); expected a UTF-8 "
                          "JSON object of metadata keys") from exc
    if not isinstance(content, dict):
        raise RecordError(f"{sidecar}: found a JSON {type(content).__name__}; expected a JSON "
                          "object of metadata keys (e.g. {\"train\": \"ICE1\"})")
    return content, sidecar


def _comparable(key, value, source, where):
    """A metadata value in a form in which header text and JSON values compare."""
    if key == "sensor_x_m":
        return _parse_sensor_positions(value, source, where)
    if isinstance(value, str):
        value = _parse_scalar(value.strip())
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    return value


def _merge_metadata(layout, sidecar, sidecar_path):
    """Header and sidecar metadata merged, with where each key came from.

    Returns
    -------
    metadata : dict
        Header values (numbers parsed), then sidecar-only keys as JSON gave them.
    origin : dict
        Per key, 'header line N' or 'sidecar <path>', for messages.
    """
    source = layout.source
    metadata, origin = {}, {}
    for entry in layout.meta:
        key = _canonical_key(entry.key)
        value = _parse_scalar(entry.text, layout.decimal)
        if key in metadata:
            if (_comparable(key, metadata[key], source, origin[key])
                    != _comparable(key, value, source, f"header line {entry.line}")):
                raise RecordError(
                    f"{source}: key '{key}' is '{metadata[key]}' on {origin[key]} but "
                    f"'{entry.text}' on header line {entry.line}; expected one value per key")
            continue
        metadata[key] = value
        origin[key] = f"header line {entry.line}"
    for raw_key, value in (sidecar or {}).items():
        key = _canonical_key(raw_key)
        here = f"sidecar {sidecar_path}"
        if key in metadata:
            if (_comparable(key, metadata[key], source, origin[key])
                    != _comparable(key, value, source, here)):
                raise RecordError(
                    f"{source}: key '{key}' is '{metadata[key]}' on {origin[key]} but "
                    f"{json.dumps(value, ensure_ascii=False)} in the {here}; expected the same "
                    "value in both places, or the key in only one of them")
            continue
        metadata[key] = value
        origin[key] = here
    return metadata, origin


def _header_sampling_rate(metadata, origin, source):
    """``sampling_rate_hz`` as a positive float [Hz], or None when not given."""
    if "sampling_rate_hz" not in metadata:
        return None
    value = metadata["sampling_rate_hz"]
    if isinstance(value, str):
        value = _parse_scalar(value.strip(), ",")
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or not math.isfinite(value) or value <= 0):
        raise RecordError(f"{source}: sampling_rate_hz ({origin['sampling_rate_hz']}) is "
                          f"'{metadata['sampling_rate_hz']}'; expected a positive number [Hz]")
    return float(value)


def _parse_sensor_positions(value, source, where):
    """``sensor_x_m`` ('void=0.0, ref=-9.0' or a JSON object) as a dict name -> x [m]."""
    example = "expected e.g. 'void=0.0, ref=-9.0' (metres, names as in the column headers)"
    if isinstance(value, dict):
        items = [(str(k).strip(), v, f"{k}: {v}") for k, v in value.items()]
    elif isinstance(value, str):
        # in a ';'-separated export the list may use ';' and decimal commas
        decimal = "," if ";" in value else "."
        items = []
        for part in value.split(";" if decimal == "," else ","):
            name, eq, number = part.partition("=")
            if not eq or not name.strip():
                raise RecordError(f"{source}: sensor_x_m ({where}): item '{part.strip()}' is not "
                                  f"'name=metres'; {example}")
            items.append((name.strip(), _parse_scalar(number.strip(), decimal), part.strip()))
    else:
        raise RecordError(f"{source}: sensor_x_m ({where}) is {json.dumps(value)}; {example}")
    positions = {}
    for name, x, text in items:
        if isinstance(x, str):
            x = _parse_scalar(x.strip())
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise RecordError(f"{source}: sensor_x_m ({where}): item '{text}' has no position in "
                              f"metres; {example}")
        if name in positions:
            raise RecordError(f"{source}: sensor_x_m ({where}) gives '{name}' twice; expected "
                              "one position per channel")
        positions[name] = float(x)
    return positions


def _sensor_positions(metadata, origin, columns, source):
    """Sensor positions keyed by channel name; unknown names are refused."""
    if "sensor_x_m" not in metadata:
        return {}
    where = origin["sensor_x_m"]
    given = _parse_sensor_positions(metadata["sensor_x_m"], source, where)
    # a position may name the channel ('void') or its full column header ('void_mm')
    alias = {c.header: c.name for c in columns} | {c.name: c.name for c in columns}
    unknown = [name for name in given if name not in alias]
    if unknown:
        raise RecordError(
            f"{source}: sensor_x_m ({where}) names {', '.join(repr(n) for n in unknown)}, "
            f"{'which is not a channel' if len(unknown) == 1 else 'which are not channels'} of "
            f"this record; expected channel names: {', '.join(c.name for c in columns)}")
    return {alias[name]: x for name, x in given.items()}


# --- columns and units ---------------------------------------------------------------------

@dataclass(frozen=True)
class _Column:
    index: int      # 0-based position in the row
    header: str     # as written, e.g. 'Weg [mm]'
    name: str       # without unit, e.g. 'Weg'
    unit: str
    factor: float   # to SI


def _split_unit(header):
    """Split a column header into (name, unit); unit is None when none is written.

    Accepts ``name_mm`` (only with a known unit, so that ``void_zone`` is a
    name), ``name [mm]``, ``name (µm)`` and ``name in mm``.
    """
    suffix = _UNIT_SUFFIX.match(header)
    if suffix and suffix.group("unit").lower() in (LENGTH_UNITS | TIME_UNITS):
        return suffix.group("name"), suffix.group("unit")
    brackets = _UNIT_BRACKETS.match(header)
    if brackets:
        return brackets.group("name"), brackets.group("u1") or brackets.group("u2") or ""
    written_in = _UNIT_IN.match(header)
    if written_in:
        return written_in.group("name"), written_in.group("unit")
    return header, None


def _header_fields(layout):
    """Column headers as written; a trailing separator adds no column."""
    fields = [f.strip().strip('"').strip() for f in layout.header.split(layout.sep)]
    trailing = len(fields) > 2 and fields[-1] == ""
    if trailing:
        fields = fields[:-1]
    if all(_NUMBER_CELL.match(f.replace(layout.decimal, ".")) for f in fields if f):
        raise RecordError(
            f"{layout.source}: line {layout.header_line}: found '{layout.header.strip()}'; "
            "expected a header row naming the columns (e.g. 'time_s,deflection_mm') before "
            "the data")
    for k, field in enumerate(fields, start=1):
        if not field:
            raise RecordError(f"{layout.source}: line {layout.header_line}, column {k}: the "
                              "column has no name; expected e.g. 'deflection_mm'")
    return fields, trailing


def _time_column(fields, layout):
    """The time column: the first whose name is time/t/zeit, with a time unit."""
    for k, header in enumerate(fields):
        name, unit = _split_unit(header)
        if _TIME_NAME.match(name.strip()):
            break
    else:
        raise RecordError(
            f"{layout.source}: line {layout.header_line}: header row '{layout.header.strip()}' "
            "has no time column; expected a first column named like 'time_s', 'time [s]', "
            "'t_s', 'time_ms' or 'Zeit [s]'")
    if unit is None or unit.lower() not in TIME_UNITS:
        found = "no unit" if unit is None else f"unit '{unit}'"
        raise RecordError(
            f"{layout.source}: line {layout.header_line}, column {k + 1} '{header}': the time "
            f"column has {found}; expected a time unit (s, ms or us) as in 'time_s', "
            "'time [s]' or 'time_ms'")
    return _Column(k, header, name.strip(), unit, TIME_UNITS[unit.lower()])


def _deflection_columns(fields, time_index, layout):
    """Every other column is a deflection channel with a length unit."""
    columns = []
    for k, header in enumerate(fields):
        if k == time_index:
            continue
        name, unit = _split_unit(header)
        name = name.strip()
        place = f"{layout.source}: line {layout.header_line}, column {k + 1} '{header}'"
        if unit is None or unit.lower() not in LENGTH_UNITS:
            found = "no length unit" if unit is None else f"unit '{unit}', not a length unit"
            raise RecordError(f"{place}: found {found}; expected "
                              + _UNIT_HINT.format(name or "deflection"))
        if not name:
            raise RecordError(f"{place}: the column has a unit but no name; expected e.g. "
                              f"'deflection_{unit}'")
        twin = next((c for c in columns if c.name == name), None)
        if twin is not None:
            raise RecordError(f"{place}: channel '{name}' is also column {twin.index + 1} "
                              f"'{twin.header}'; expected distinct channel names")
        columns.append(_Column(k, header, name, unit, LENGTH_UNITS[unit.lower()]))
    if not columns:
        raise RecordError(f"{layout.source}: line {layout.header_line}: header row "
                          f"'{layout.header.strip()}' has no deflection column; expected at "
                          "least one, e.g. 'deflection_mm'")
    return columns


# --- the numbers ---------------------------------------------------------------------------

def _parse_table_fast(layout, n_fields, trailing):
    """All data cells as floats with pandas' C parser, or None if anything is off.

    pandas pads a short row with NaN without a word, so the separator count
    is checked as well: n_rows * (n_fields - 1) separators in a clean table
    (one fewer per row where the header's trailing separator is missing from
    all rows).
    """
    try:
        frame = pd.read_csv(io.StringIO(layout.data), sep=layout.sep, decimal=layout.decimal,
                            header=None, names=list(range(n_fields)), index_col=False,
                            dtype=np.float64, na_values=list(NA_TOKENS),
                            keep_default_na=False, skipinitialspace=True, engine="c")
    except (ValueError, pd.errors.EmptyDataError):
        return None
    values = frame.to_numpy(dtype=float)
    expected = {values.shape[0] * (n_fields - 1)}
    if trailing:
        expected.add(values.shape[0] * (n_fields - 2))
    if layout.data.count(layout.sep) not in expected:
        return None
    return values


def _parse_cell(text, line_no, header, layout):
    cell = text.strip().strip('"').strip()
    if cell in NA_TOKENS:
        return math.nan
    if layout.decimal == ",":
        if "." not in cell and _NUMBER_CELL.match(cell.replace(",", ".")):
            return float(cell.replace(",", "."))
        expected = "a number with a decimal comma, as in the rest of this ';'-separated file"
    else:
        if _NUMBER_CELL.match(cell):
            return float(cell)
        expected = ("a number with a decimal point, as in the first data row" if "," in cell
                    else "a number (or an empty cell / NaN for a missing sample)")
    raise RecordError(f"{_where(layout, line_no, header)}: found '{text.strip()}'; "
                      f"expected {expected}")


def _parse_table_slow(layout, fields, n_fields, trailing):
    """Cell by cell in Python, to name the line and column of what pandas refused."""
    rows = []
    names = fields + [""] * (n_fields - len(fields))
    for line_no, line in _data_lines(layout):
        cells = line.split(layout.sep)
        if trailing and len(cells) == n_fields - 1:
            cells.append("")
        if len(cells) != n_fields:
            hint = ("; a decimal comma is accepted only with ';' separators"
                    if layout.sep == "," and len(cells) > n_fields else "")
            raise RecordError(
                f"{_where(layout, line_no)}: found {len(cells)} fields; expected {n_fields} as "
                f"in the header row (line {layout.header_line}: "
                f"{', '.join(fields)}){hint}")
        rows.append([_parse_cell(c, line_no, h, layout) for c, h in zip(cells, names)])
    return np.array(rows, dtype=float).reshape(len(rows), n_fields)


def _parse_table(layout, fields, trailing):
    """The data cells as an (n_rows, n_columns) float array, NaN where missing."""
    n_fields = len(fields) + int(trailing)
    values = _parse_table_fast(layout, n_fields, trailing)
    if values is None:
        values = _parse_table_slow(layout, fields, n_fields, trailing)
    if values.shape[0] == 0:
        raise RecordError(f"{_where(layout, layout.header_line)}: header row "
                          f"'{layout.header.strip()}' but no data rows after it; expected at "
                          "least two rows of numbers")
    if trailing:
        filled = np.flatnonzero(~np.isnan(values[:, -1]))
        if filled.size:
            line = _row_lines(layout)[filled[0]]
            raise RecordError(f"{_where(layout, line)}: found a value after the last named "
                              f"column; expected {len(fields)} columns as in the header row")
        values = values[:, :-1]
    if values.shape[0] < 2:
        line = _row_lines(layout)[0]
        raise RecordError(f"{_where(layout, line)}: found a single data row; expected at least "
                          "two to establish the time step")
    infinite = np.argwhere(np.isinf(values))
    if infinite.size:
        row, col = infinite[0]
        line = _row_lines(layout)[row]
        raise RecordError(f"{_where(layout, line, fields[col])}: found "
                          f"'{_cell_text(layout, line, col)}'; expected a finite number")
    return values


def _cell_text(layout, line_no, col):
    line = layout.data.split("\n")[line_no - layout.first_data_line]
    return line.split(layout.sep)[col].strip()


# --- time, sampling rate, gaps -------------------------------------------------------------

def _check_time_stamps(time, column, layout):
    """Refuse missing, duplicated or decreasing time stamps, naming the lines."""
    missing = np.flatnonzero(np.isnan(time))
    if missing.size:
        line = _row_lines(layout)[missing[0]]
        text = _cell_text(layout, line, column.index)
        raise RecordError(f"{_where(layout, line, column.header)}: found "
                          f"{repr(text) if text else 'an empty cell'}; expected a time stamp "
                          f"[{column.unit}] ({missing.size} missing in all)")
    step = np.diff(time)
    bad = np.flatnonzero(step <= 0)
    if not bad.size:
        return
    lines = _row_lines(layout)
    first = bad[0]
    before, after = lines[first], lines[first + 1]
    if step[first] == 0:
        what = (f"time stamp {time[first + 1] / column.factor:.9g} {column.unit} repeats "
                f"line {before}")
    else:
        what = (f"time {time[first + 1] / column.factor:.9g} {column.unit} is earlier than "
                f"{time[first] / column.factor:.9g} {column.unit} on line {before}")
    listed = ", ".join(str(lines[i + 1]) for i in bad[:10]) + (", ..." if bad.size > 10 else "")
    raise RecordError(f"{_where(layout, after, column.header)}: {what}; expected strictly "
                      f"increasing time stamps ({bad.size} duplicated or decreasing in all, "
                      f"on line(s) {listed})")


def _sampling_rate(time, header_rate, origin, column, layout):
    """Nominal sampling rate [Hz] and a note if it was taken from the time column.

    A header rate more than :data:`RATE_TOLERANCE` away from the rate of the
    median time step is refused. Without a header rate the rate is the inverse
    of the mean of the regular steps (within 0.5-1.5 median steps): the mean
    averages out the rounding of printed time stamps that the median keeps.
    """
    step = np.diff(time)
    median_step = float(np.median(step))
    median_rate = 1.0 / median_step
    if header_rate is not None:
        off = abs(median_rate - header_rate) / header_rate
        if off > RATE_TOLERANCE:
            raise RecordError(
                f"{layout.source}: sampling_rate_hz {header_rate:g} Hz "
                f"({origin['sampling_rate_hz']}) contradicts the time column "
                f"'{column.header}', whose median step {median_step:.6g} s means "
                f"{median_rate:.6g} Hz ({100 * off:.1f} % off); expected the two to agree "
                f"within {100 * RATE_TOLERANCE:g} %")
        return header_rate, None
    regular = step[(step > 0.5 * median_step) & (step < GAP_FACTOR * median_step)]
    rate = 1.0 / float(np.mean(regular))
    return rate, (f"sampling rate {rate:.6g} Hz taken from the time column (mean regular step "
                  f"{1 / rate:.6g} s); no sampling_rate_hz was given")


def _short_steps_note(time, rate, layout):
    short = np.flatnonzero(np.diff(time) < 0.5 / rate)
    if not short.size:
        return None
    line = _row_lines(layout)[short[0] + 1]
    return (f"time: {short.size} step(s) shorter than half the nominal step "
            f"{1 / rate:.6g} s, the first at line {line} (kept as read)")


def _spans(time, indices):
    """Human-readable time spans of runs of consecutive sample indices."""
    if not len(indices):
        return ""
    breaks = np.flatnonzero(np.diff(indices) > 1)
    starts = np.r_[indices[0], indices[breaks + 1]]
    ends = np.r_[indices[breaks], indices[-1]]
    parts = [f"{time[a]:.6f} s" if a == b else f"{time[a]:.6f}-{time[b]:.6f} s"
             for a, b in zip(starts[:_MAX_LISTED], ends[:_MAX_LISTED])]
    more = f" and {len(starts) - _MAX_LISTED} more" if len(starts) > _MAX_LISTED else ""
    return ", ".join(parts) + more


def _fill_gaps(time, values, rate, layout):
    """Insert NaN samples into gaps so that the time grid stays regular.

    A step longer than :data:`GAP_FACTOR` nominal steps is a gap; it receives
    round(step * rate) - 1 samples spaced evenly inside it, so the time stamps
    read stay as they are and strictly increasing.

    Returns
    -------
    time : numpy.ndarray
        Time with the inserted stamps [s].
    values : numpy.ndarray
        (n, n_channels), NaN at the inserted samples.
    inserted : numpy.ndarray of bool
        True at the inserted samples.
    note : str or None
    """
    step = np.diff(time)
    gaps = np.flatnonzero(step > GAP_FACTOR / rate)
    if not gaps.size:
        return time, values, np.zeros(time.size, bool), None
    counts = np.maximum(np.floor(step[gaps] * rate + 0.5).astype(np.int64) - 1, 1)
    total = int(counts.sum())
    if total > MAX_GAP_SAMPLES:
        line = _row_lines(layout)[gaps[np.argmax(counts)] + 1]
        raise RecordError(f"{_where(layout, line)}: the time gaps would need {total} missing "
                          f"samples; expected a continuous record (at most {MAX_GAP_SAMPLES})")
    shift = np.zeros(time.size, np.int64)
    shift[gaps + 1] = counts
    position = np.arange(time.size) + np.cumsum(shift)
    new_time = np.empty(time.size + total)
    new_values = np.full((new_time.size, values.shape[1]), np.nan)
    inserted = np.ones(new_time.size, bool)
    new_time[position] = time
    new_values[position] = values
    inserted[position] = False
    for i, m in zip(gaps, counts):
        k = np.arange(1, m + 1)
        new_time[position[i] + k] = time[i] + k * (step[i] / (m + 1))
    spans = ", ".join(f"{time[i]:.6f}-{time[i + 1]:.6f} s" for i in gaps[:_MAX_LISTED])
    more = f" and {gaps.size - _MAX_LISTED} more" if gaps.size > _MAX_LISTED else ""
    note = (f"time: {gaps.size} gap(s) longer than {GAP_FACTOR:g} nominal steps "
            f"({1 / rate:.6g} s), {total} missing samples inserted as NaN and marked invalid, "
            f"between {spans}{more}")
    return new_time, new_values, inserted, note


# --- clipped sensor ------------------------------------------------------------------------

def _quantisation_step(values):
    """Smallest difference between distinct values [same unit], 0 if none."""
    levels = np.unique(values[np.isfinite(values)])
    return float(np.diff(levels).min()) if levels.size > 1 else 0.0


def _runs(mask):
    """(start, stop) index pairs of the runs of True in ``mask``."""
    edges = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def _find_clipping(time, values, name):
    """Samples at a clipped range limit of one channel, and notes describing them.

    The limit is the channel's maximum or minimum when that extreme is held
    for at least :data:`CLIP_MIN_RUN` consecutive samples. "Held" means equal
    within half the record's quantisation step (the same ADC code), that
    step being at least :data:`CLIP_RESOLUTION_M`. Every sample at such a
    limit is returned, also in shorter runs, since its true value may lie
    beyond the limit. Two extremes are left alone although they are held
    that long: one that is also the channel's median, which is its resting
    line (a quiet baseline before the train arrives), and one holding fewer
    than :data:`CLIP_EXCESS` times the samples one quantisation step inside
    it, which is a smooth extremum on a coarse ADC grid, not a cut-off.
    """
    finite = np.isfinite(values)
    clipped = np.zeros(values.size, bool)
    if finite.sum() < CLIP_MIN_RUN:
        return clipped, []
    step = max(CLIP_RESOLUTION_M, _quantisation_step(values))
    tolerance = 0.5 * step
    low, high = float(np.nanmin(values)), float(np.nanmax(values))
    if high - low <= tolerance:
        clipped[finite] = True
        return clipped, [f"{name}: constant at {high * 1e3:.6f} mm over all {finite.sum()} "
                         "valid samples (dead or clipped sensor); all marked invalid, values kept"]
    resting = float(np.nanmedian(values))
    notes = []
    for level, inward, side in ((high, -step, "maximum"), (low, step, "minimum")):
        if abs(level - resting) <= tolerance:
            continue
        at_level = finite & (np.abs(values - level) <= tolerance)
        starts, stops = _runs(at_level)
        if not np.any(stops - starts >= CLIP_MIN_RUN):
            continue
        next_code = np.count_nonzero(np.abs(values - (level + inward)) <= tolerance)
        if at_level.sum() < CLIP_EXCESS * next_code:
            continue
        clipped |= at_level
        index = np.flatnonzero(at_level)
        notes.append(f"{name}: clipped at {level * 1e3:.6f} mm (its {side}, held for "
                     f"{int((stops - starts).max())} samples): {index.size} samples in "
                     f"{starts.size} run(s), {_spans(time, index)}; marked invalid, values kept")
    return clipped, notes


# --- reading -------------------------------------------------------------------------------

def read_record(path):
    """Read a measurement record into SI units, validating it.

    Parameters
    ----------
    path : str or path-like
        The record CSV: the native ``# trackid record 1`` format, or a
        ';'-separated export with decimal commas. A JSON sidecar
        ``<stem>.json`` beside it, if present, adds metadata keys; a key given
        in both places must have the same value.

    Returns
    -------
    trackid.record.Record
        Time [s] and deflection channels [m] (positive downward, values as
        read apart from the unit factor), ``valid`` False at missing, gap-filled
        and clipped samples, the nominal sampling rate [Hz], the metadata,
        sensor positions [m] and notes saying what reading did.

    Raises
    ------
    trackid.record.RecordError
        For an empty file, a header without data, a column without a
        recognisable unit, a non-numeric cell, missing, duplicated or
        decreasing time stamps, a sampling rate that contradicts the time
        column by more than 1 %, a header/sidecar conflict or a sensor
        position for an unknown channel. The message names the file, the line
        (1-based) and/or column, what was found and what was expected.

    Notes
    -----
    Missing cells (empty, ``nan``, ``NaN``) are kept as NaN. A time step
    longer than 1.5 nominal steps is a gap: NaN samples are inserted in it,
    evenly at about the nominal step, so that ``time`` stays regular and a
    window around an axle counts the gap as missing data. A channel's maximum or minimum held
    for at least 5 consecutive samples is a clipped range limit; the samples
    at it are marked invalid but not changed.
    """
    path = Path(path)
    source = str(path)
    text, encoding_note = _read_text(path)
    layout = _detect_separators(_split_header(text, source))
    notes = [encoding_note] if encoding_note else []
    if layout.decimal == ",":
        notes.append("read ';'-separated values with decimal commas")
    if layout.comments:
        notes.append(f"ignored {len(layout.comments)} '#' line(s) without 'key: value' "
                     f"(line {', '.join(map(str, layout.comments[:_MAX_LISTED]))})")

    sidecar, sidecar_path = _read_sidecar(path)
    metadata, origin = _merge_metadata(layout, sidecar, sidecar_path)
    if sidecar is not None:
        notes.append(f"metadata: read sidecar {sidecar_path.name} "
                     f"({', '.join(map(str, sidecar)) or 'no keys'})")
    header_rate = _header_sampling_rate(metadata, origin, source)

    fields, trailing = _header_fields(layout)
    time_column = _time_column(fields, layout)
    columns = _deflection_columns(fields, time_column.index, layout)
    sensor_x = _sensor_positions(metadata, origin, columns, source)

    table = _parse_table(layout, fields, trailing)
    time = table[:, time_column.index] * time_column.factor
    _check_time_stamps(time, time_column, layout)
    if time_column.factor != 1.0:
        notes.append(f"time: converted from {time_column.unit} to s")
    rate, rate_note = _sampling_rate(time, header_rate, origin, time_column, layout)
    notes += [n for n in (rate_note, _short_steps_note(time, rate, layout)) if n]

    values = np.column_stack([table[:, c.index] * c.factor for c in columns])
    read_missing = np.isnan(values)
    time, values, inserted, gap_note = _fill_gaps(time, values, rate, layout)
    notes += [gap_note] if gap_note else []

    channels, valid = {}, {}
    for j, column in enumerate(columns):
        if column.factor != 1.0:
            notes.append(f"{column.name}: converted from {column.unit} to m")
        missing = np.flatnonzero(~inserted)[read_missing[:, j]]
        if missing.size:
            notes.append(f"{column.name}: read {missing.size} missing sample(s) (empty cell or "
                         f"NaN) as NaN, marked invalid: {_spans(time, missing)}")
        clipped, clip_notes = _find_clipping(time, values[:, j], column.name)
        notes += clip_notes
        channels[column.name] = values[:, j].copy()
        valid[column.name] = np.isfinite(values[:, j]) & ~clipped

    if sensor_x and len(sensor_x) < len(columns):
        notes.append("sensor_x_m: no position for "
                     + ", ".join(c.name for c in columns if c.name not in sensor_x))
    return Record(time=time, channels=channels, valid=valid, sampling_rate_hz=rate,
                  metadata=metadata, sensor_x_m=sensor_x, source=source, notes=tuple(notes))


# --- coverage around the axles -------------------------------------------------------------

def missing_near(record, channel, times_s, half_width_s):
    """Fraction of missing or invalid samples around given times.

    Parameters
    ----------
    record : trackid.record.Record
    channel : str or None
        Channel name (``None`` for a single-channel record).
    times_s : float or array_like
        Centre times, typically the axle passing times [s].
    half_width_s : float
        Half width of the window around each time [s].

    Returns
    -------
    list of (float, float)
        (time [s], fraction missing [-]) per time. The expected number of
        samples is the number on the record's grid in the window plus, where
        the window reaches beyond the record, the samples the nominal rate
        would have given there; those count as missing.
    """
    name = record.channel_name(channel)
    if not half_width_s > 0:
        raise ValueError(f"half_width_s must be positive, got {half_width_s}")
    time = np.asarray(record.time, float)
    good = np.r_[0, np.cumsum(np.asarray(record.valid[name], bool))]
    centres = np.atleast_1d(np.asarray(times_s, float))
    start, end = centres - half_width_s, centres + half_width_s
    lo = np.searchsorted(time, start, side="left")
    hi = np.searchsorted(time, end, side="right")
    outside = (np.clip(time[0] - start, 0, 2 * half_width_s)
               + np.clip(end - time[-1], 0, 2 * half_width_s))
    expected = (hi - lo) + outside * record.sampling_rate_hz
    n_valid = good[hi] - good[lo]
    with np.errstate(divide="ignore", invalid="ignore"):
        fraction = np.where(expected > 0, 1.0 - n_valid / expected, 1.0)
    fraction = np.clip(fraction, 0.0, 1.0)
    return [(float(t), float(f)) for t, f in zip(centres, fraction)]


def check_coverage(record, channel, times_s, half_width_s, max_missing=0.2):
    """Refuse a channel that lacks valid data around every one of the given times.

    A gap near some axles leaves their loads to the samples that remain (the
    fit reports them and their larger standard errors); a gap near all of
    them leaves nothing to fit.

    Parameters
    ----------
    record : trackid.record.Record
    channel : str or None
        Channel name (``None`` for a single-channel record).
    times_s : float or array_like
        Axle passing times [s].
    half_width_s : float
        Half width of the window around each axle [s].
    max_missing : float, default 0.2
        Largest fraction of missing or invalid samples [-] of a covered time.

    Returns
    -------
    coverage : list of (float, float)
        :func:`missing_near`'s (time [s], fraction missing [-]) per time.
    short : list of int
        Indices of the times with more than ``max_missing`` missing.

    Raises
    ------
    trackid.record.RecordError
        When every time has more than ``max_missing`` missing, naming them
        and their fractions.
    """
    name = record.channel_name(channel)
    coverage = missing_near(record, name, times_s, half_width_s)
    short = [i for i, (_, f) in enumerate(coverage) if f > max_missing]
    if coverage and len(short) == len(coverage):
        listed = ", ".join(f"{t:.6f} s ({100 * f:.0f} % missing)" for t, f in coverage)
        raise RecordError(
            f"{record.source}: channel '{name}': too much data missing or invalid within "
            f"±{half_width_s:g} s of every axle time: {listed}; expected at most "
            f"{100 * max_missing:g} % missing near at least one axle")
    return coverage, short


# --- writing -------------------------------------------------------------------------------

#: Written units: (factor from m, decimals for 1 nm, column suffix).
_WRITE_UNITS = {"mm": (1e3, 6, "mm"), "um": (1e6, 3, "um"), "µm": (1e6, 3, "um"),
                "m": (1.0, 9, "m")}
#: Characters a written column header must not hold (separators, quotes, breaks).
_UNWRITABLE = ',;\t"\r\n'


def _time_decimals(rate):
    """Decimals of the time column: at least 6 (1 us), two digits below the step."""
    if not (rate and math.isfinite(rate) and rate > 0):
        return 6
    return max(6, math.ceil(-math.log10(1.0 / rate)) + 2)


def _format_column(values, decimals):
    fmt = f"{{:.{decimals}f}}".format
    return ["" if v != v else fmt(v) for v in np.asarray(values, float).tolist()]


def _metadata_text(key, value, path):
    if not isinstance(key, str) or not key.strip() or ":" in key or "\n" in key:
        raise RecordError(f"{path}: metadata key {key!r} cannot be written as a '# key: value' "
                          "line; expected a non-empty key without ':' or line breaks")
    if isinstance(value, float):
        text = repr(value)
    elif isinstance(value, (str, int)):
        text = str(value)
    else:
        text = json.dumps(value, ensure_ascii=False)
    if "\n" in text or "\r" in text:
        raise RecordError(f"{path}: metadata '{key}' contains a line break; expected a "
                          "single-line value")
    return f"# {key.strip()}: {text.strip()}"


def write_record(path, record, *, unit="mm"):
    """Write a record in the native ``# trackid record 1`` CSV format.

    Parameters
    ----------
    path : str or path-like
        Output file.
    record : trackid.record.Record
    unit : {'mm', 'um', 'm'}, default 'mm'
        Deflection unit of the written columns; printed to 1 nm (6 decimals in
        mm). Time is written in s to at least 6 decimals.

    Returns
    -------
    pathlib.Path
        ``path``, so that ``read_record(write_record(p, r))`` reads it back.

    Notes
    -----
    The header holds the record's metadata, ``sampling_rate_hz`` and
    ``sensor_x_m`` (when present) as ``# key: value`` lines; NaN is an empty
    cell. Text metadata that looks numeric is read back as a number.
    """
    path = Path(path)
    if unit not in _WRITE_UNITS:
        raise ValueError(f"unit must be one of {', '.join(_WRITE_UNITS)}, got {unit!r}")
    scale, decimals, suffix = _WRITE_UNITS[unit]
    # the record's own rate and positions replace what its metadata said, in place
    special = {"sampling_rate_hz": f"{record.sampling_rate_hz:.12g}"}
    if record.sensor_x_m:
        special["sensor_x_m"] = ", ".join(f"{n}={float(x)!r}"
                                          for n, x in record.sensor_x_m.items())
    meta = {}
    for key, value in record.metadata.items():
        key = _canonical_key(key)
        if key not in _SPECIAL_KEYS:
            meta[key] = value
        elif key in special:
            meta[key] = special[key]
    meta |= {k: v for k, v in special.items() if k not in meta}
    lines = ["# trackid record 1"] + [_metadata_text(k, v, path) for k, v in meta.items()]
    headers = []
    for name in record.channels:
        header = f"{name}_{suffix}"
        if any(c in header for c in _UNWRITABLE) or _split_unit(header) != (name, suffix):
            raise RecordError(f"{path}: channel name {name!r} would not read back from the "
                              f"column header '{header}'; expected a name without separators "
                              "(, ; tab), quotes or line breaks")
        headers.append(header)
    lines.append(",".join(["time_s"] + headers))
    cells = [_format_column(record.time, _time_decimals(record.sampling_rate_hz))]
    cells += [_format_column(np.asarray(v, float) * scale, decimals)
              for v in record.channels.values()]
    lines += map(",".join, zip(*cells))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
