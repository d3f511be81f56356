"""Site surveys: a manifest of records, fitted in batch into a results store.

A monitoring team measures many trains at many sites along a line. The
survey *manifest* (CSV or TOML) lists one record per row with where and when
it was measured; :func:`read_manifest` validates it and refuses, naming the
manifest and the row, what it cannot use. :func:`run_survey` fits every row
with :func:`trackid.identify.fit_record` on local worker processes or on a
Dask distributed cluster and writes each result to the SQLite store of
:mod:`trackid.store` as it finishes.

A record that cannot be fitted is stored with its error and the survey goes
on. A survey that is killed and started again resumes: a row is identified by
its record file, channel, train, speed and direction together with the content hashes of
the record and train files, so a finished row is neither redone nor
duplicated, and a row whose file or fit inputs changed is fitted again.
"""
from concurrent.futures import as_completed
from concurrent.futures.process import BrokenProcessPool
import csv
from dataclasses import dataclass, field
import datetime as dt
import hashlib
import importlib
import itertools
import json
import math
import multiprocessing
import os
from pathlib import Path
import re
import sys
import threading
import time
import tomllib

from . import __version__, store
from .identify import SLEEPER_SPACING_DEFAULT_M
from .params import EI_UIC60
from .passage import WINDOW_DEFAULT
from .record import RecordError
from .store import SurveyError
from .trains import TrainFileError, load_train
from .workers import available_cores, process_pool

try:
    import resource
except ImportError:      # not on Windows: peak memory is then not reported
    resource = None

__all__ = ["SurveyError", "ManifestRow", "Manifest", "FitOptions", "FitTask", "SurveyRun",
           "ProgressBar", "MANIFEST_COLUMNS", "OPTIONAL_COLUMNS", "read_manifest",
           "parse_km", "parse_date", "file_sha256", "row_key", "fit_one", "fit_task", "run_survey",
           "diagnose_available", "require_diagnose", "resolve_train"]

#: Columns every manifest row must give.
MANIFEST_COLUMNS = ("path", "site", "km", "rail", "sensor", "train", "date")
#: Columns a manifest may give: the channel of a multi-channel record, a
#: known speed [m/s] instead of the one found from the axle pattern, the known
#: direction of travel (``forward`` or ``reverse``: a symmetric train's is
#: otherwise reported ``forward``), free text.
OPTIONAL_COLUMNS = ("channel", "speed_m_s", "direction", "notes")

_CHAINAGE = re.compile(r"([+-]?\d+)\+(\d{1,3}(?:\.\d*)?)$")
_TOML_KEYS = ("label", "defaults", "records")


# --- the manifest ----------------------------------------------------------------------

@dataclass(frozen=True)
class ManifestRow:
    """One record of a survey, as the manifest lists it.

    Attributes
    ----------
    row : int
        CSV line number (1-based, as an editor shows it) or TOML entry number.
    place : str
        ``"line 7"`` or ``"[[records]] entry 3"``, for messages.
    path : str
        Record file as written, relative to the manifest's folder.
    site, rail, sensor : str
        Site id, rail (e.g. ``left``) and sensor position at the site.
    km : float
        Kilometre position of the sensor along the line [km].
    train : str
        Catalogue id, or a TOML train file relative to the manifest's folder.
    date : str
        ISO 8601 date or date and time of the measurement.
    channel : str or None
        Deflection channel, needed when the record has several.
    speed_m_s : float or None
        Known speed [m/s]; None to find it from the axle pattern.
    direction : {"forward", "reverse"} or None
        Known direction of travel; None to find it from the axle pattern.
    notes : str
    """

    row: int
    place: str
    path: str
    site: str
    km: float
    rail: str
    sensor: str
    train: str
    date: str
    channel: str | None = None
    speed_m_s: float | None = None
    direction: str | None = None
    notes: str = ""


@dataclass(frozen=True)
class Manifest:
    """A validated survey manifest.

    Attributes
    ----------
    path : pathlib.Path
        The manifest file, absolute.
    sha256 : str
        Hash of its content.
    label : str
        Name of the survey in reports.
    rows : tuple of ManifestRow
    """

    path: Path
    sha256: str
    label: str
    rows: tuple

    def record_path(self, row):
        """The record file of ``row``, resolved against the manifest's folder."""
        return (self.path.parent / row.path).resolve()


def parse_km(value):
    """A kilometre position from ``12.345``, ``12`` or chainage ``12+345`` [km].

    Returns
    -------
    float or None
        None when ``value`` is not a finite kilometre position.
    """
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value) if math.isfinite(value) else None
    text = str(value).strip()
    chainage = _CHAINAGE.match(text)
    if chainage:
        km, metres = chainage.groups()
        sign = -1.0 if km.startswith("-") else 1.0
        return float(km) + sign * float(metres) / 1000.0
    try:
        km = float(text)
    except ValueError:
        return None
    return km if math.isfinite(km) else None


def parse_date(value):
    """An ISO 8601 date (``2026-03-02``) or date and time, as ISO text.

    Returns
    -------
    str or None
        None when ``value`` is not an ISO 8601 date.
    """
    if isinstance(value, (dt.date, dt.datetime)):
        return value.isoformat()
    text = str(value).strip()
    for parse in (dt.date.fromisoformat, dt.datetime.fromisoformat):
        try:
            return parse(text).isoformat()
        except ValueError:
            continue
    return None


def read_manifest(path, *, label=None):
    """Read and validate a survey manifest (CSV or TOML).

    Parameters
    ----------
    path : str or path-like
        ``*.toml`` is read as TOML, anything else as CSV (``,`` or ``;``).
    label : str, optional
        Survey name; default the TOML ``label`` or the manifest's file stem.

    Returns
    -------
    Manifest

    Raises
    ------
    SurveyError
        Naming the manifest and the row: missing or unknown columns, an empty
        required cell, a bad kilometre, date or speed, a record listed twice,
        one sensor given two kilometre positions.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SurveyError(f"{path}: cannot read the manifest ({exc.strerror or exc}); expected "
                          "a CSV or TOML survey manifest") from exc
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise SurveyError(f"{path}: byte {exc.start} is not UTF-8; expected a UTF-8 "
                          "text manifest") from None
    if path.suffix.lower() == ".toml":
        entries, own_label = _toml_entries(text, path)
    else:
        entries, own_label = _csv_entries(text, path), None
    rows = tuple(_manifest_row(values, row, place, path) for row, place, values in entries)
    if not rows:
        raise SurveyError(f"{path}: the manifest lists no records; expected one row per record "
                          f"with the columns {', '.join(MANIFEST_COLUMNS)}")
    _check_unique(rows, path)
    _check_positions(rows, path)
    return Manifest(path.resolve(), hashlib.sha256(raw).hexdigest(),
                    label or own_label or path.stem, rows)


def _csv_entries(text, path):
    """(line number, place, {column: text}) per data row of a CSV manifest."""
    lines = [(n, line) for n, line in enumerate(text.splitlines(), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise SurveyError(f"{path}: the manifest is empty; expected a header row "
                          f"'{','.join(MANIFEST_COLUMNS)}' followed by one row per record")
    header_line, header = lines[0]
    # German-locale spreadsheets save CSV with ';' (and decimal commas)
    sep = ";" if ";" in header and "," not in header else ","
    columns = [c.strip().lower() for c in next(csv.reader([header], delimiter=sep))]
    _check_columns(columns, f"{path}: line {header_line}: header row")
    entries = []
    for n, line in lines[1:]:
        cells = next(csv.reader([line], delimiter=sep))
        if len(cells) != len(columns):
            raise SurveyError(f"{path}: line {n}: {len(cells)} fields; expected {len(columns)} "
                              f"as in the header on line {header_line} ({', '.join(columns)})")
        values = {c: v.strip() for c, v in zip(columns, cells)}
        if sep == ";":
            values["km"] = values["km"].replace(",", ".")
            if "speed_m_s" in values:
                values["speed_m_s"] = values["speed_m_s"].replace(",", ".")
        entries.append((n, f"line {n}", values))
    return entries


def _toml_entries(text, path):
    """(entry number, place, {column: value}) per ``[[records]]`` entry, and the label."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SurveyError(f"{path}: not valid TOML: {exc}") from None
    unknown = sorted(set(doc) - set(_TOML_KEYS))
    if unknown:
        raise SurveyError(f"{path}: unknown top-level key(s) {', '.join(unknown)}; expected "
                          "'label', a [defaults] table and [[records]] entries")
    records = doc.get("records")
    if not isinstance(records, list) or not all(isinstance(r, dict) for r in records):
        raise SurveyError(f"{path}: no [[records]] entries; expected one [[records]] table per "
                          f"record with the keys {', '.join(MANIFEST_COLUMNS)}")
    defaults = doc.get("defaults", {})
    if not isinstance(defaults, dict):
        raise SurveyError(f"{path}: 'defaults' must be a table of column values")
    _check_columns(list(defaults), f"{path}: [defaults]", complete=False)
    entries = []
    for i, entry in enumerate(records, start=1):
        place = f"[[records]] entry {i}"
        values = defaults | entry
        _check_columns(list(values), f"{path}: {place}")
        entries.append((i, place, values))
    label = doc.get("label")
    if label is not None and not isinstance(label, str):
        raise SurveyError(f"{path}: 'label' must be a string, got {label!r}")
    return entries, label


def _check_columns(columns, where, *, complete=True):
    known = MANIFEST_COLUMNS + OPTIONAL_COLUMNS
    expected = (f"expected the columns {', '.join(MANIFEST_COLUMNS)} and optionally "
                f"{', '.join(OPTIONAL_COLUMNS)}")
    unknown = [c for c in columns if c not in known]
    if unknown:
        raise SurveyError(f"{where} has unknown column(s) {', '.join(map(repr, unknown))}; "
                          f"{expected}")
    repeated = sorted({c for c in columns if columns.count(c) > 1})
    if repeated:
        raise SurveyError(f"{where} has column(s) {', '.join(map(repr, repeated))} twice; "
                          f"{expected}")
    missing = [c for c in MANIFEST_COLUMNS if c not in columns]
    if complete and missing:
        raise SurveyError(f"{where} has no column(s) {', '.join(map(repr, missing))}; {expected}")


def _text(value, column, where):
    if isinstance(value, bool) or not isinstance(value, (str, int)):
        raise SurveyError(f"{where}: '{column}' is {value!r}; expected text")
    return str(value).strip()


def _manifest_row(values, row, place, source):
    where = f"{source}: {place}"
    cells = {}
    for column in MANIFEST_COLUMNS:
        value = values[column]
        cells[column] = value if column in ("km", "date") else _text(value, column, where)
        if cells[column] == "":
            raise SurveyError(f"{where}: column '{column}' is empty; expected "
                              + {"path": "the record file, relative to the manifest",
                                 "site": "a site id", "km": "a kilometre position",
                                 "rail": "the rail (e.g. left or right)",
                                 "sensor": "the sensor position at the site (e.g. A or void)",
                                 "train": "a catalogue id or a TOML train file",
                                 "date": "an ISO 8601 date"}[column])
    km = parse_km(cells["km"])
    if km is None:
        raise SurveyError(f"{where}: km is '{cells['km']}'; expected a kilometre position such "
                          "as 12.345 or chainage 12+345")
    date = parse_date(cells["date"])
    if date is None:
        raise SurveyError(f"{where}: date is '{cells['date']}'; expected an ISO 8601 date such "
                          "as 2026-03-02 or 2026-03-02T14:05")
    speed = values.get("speed_m_s", "")
    if speed != "":
        speed = _positive_number(speed)
        if speed is None:
            raise SurveyError(f"{where}: speed_m_s is '{values['speed_m_s']}'; expected a "
                              "positive speed in m/s, or an empty cell")
    channel = _text(values.get("channel", ""), "channel", where)
    direction = _text(values.get("direction", ""), "direction", where).lower()
    if direction not in ("", "forward", "reverse"):
        raise SurveyError(f"{where}: direction is '{values['direction']}'; expected forward "
                          "(the train's first catalogue vehicle first), reverse, or an empty cell")
    return ManifestRow(row, place, cells["path"], cells["site"], km, cells["rail"],
                       cells["sensor"], cells["train"], date, channel or None,
                       speed if speed != "" else None, direction or None,
                       _text(values.get("notes", ""), "notes", where))


def _positive_number(value):
    if isinstance(value, bool):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) and number > 0 else None


def _check_unique(rows, source):
    """A record file (and channel) may be listed once."""
    seen = {}
    for r in rows:
        key = (Path(os.path.normpath(r.path)).as_posix(), r.channel)
        if key in seen:
            what = r.path + (f", channel {r.channel}" if r.channel else "")
            raise SurveyError(f"{source}: {r.place} lists {what} again (first on "
                              f"{seen[key].place}); expected each record once")
        seen[key] = r


def _check_positions(rows, source):
    """A sensor (site, rail, sensor) has one kilometre position."""
    seen = {}
    for r in rows:
        first = seen.setdefault((r.site, r.rail, r.sensor), r)
        if abs(first.km - r.km) > 1e-9:
            raise SurveyError(
                f"{source}: {r.place} puts site {r.site}, rail {r.rail}, sensor {r.sensor} at "
                f"km {r.km:.3f}, {first.place} at km {first.km:.3f}; expected one position per "
                "sensor (give a second sensor its own name)")


# --- fit inputs and row identity -------------------------------------------------------

@dataclass(frozen=True)
class FitOptions:
    """The settings of :func:`trackid.identify.fit_record` shared by a survey.

    Attributes
    ----------
    ei_N_m2 : float
        Rail bending stiffness [N m^2].
    grouping : {"vehicle", "bogie", "train"}
    window : float
        Window half-width in multiples of L.
    sleeper_spacing_m : float
        Sleeper spacing for the support stiffness [m].
    diagnose : bool
        Also run ``trackid.diagnose.diagnose`` on every fitted record.
    """

    ei_N_m2: float = EI_UIC60
    grouping: str = "vehicle"
    window: float = WINDOW_DEFAULT
    sleeper_spacing_m: float = SLEEPER_SPACING_DEFAULT_M
    diagnose: bool = False

    @classmethod
    def from_json(cls, text):
        """The options a survey was run with, from :meth:`to_json` text."""
        d = json.loads(text)
        return cls(d["ei_N_m2"], d["grouping"], d["window_half_width_L"],
                   d["sleeper_spacing_m"], d["diagnose"])

    def to_json(self):
        """Canonical JSON (units in the keys): a survey is identified by it."""
        # EI in N m2: in MN m2, 6.4e6 would read 6.3999999999999995 and not map back
        return json.dumps({"ei_N_m2": self.ei_N_m2, "grouping": self.grouping,
                           "window_half_width_L": self.window,
                           "sleeper_spacing_m": self.sleeper_spacing_m,
                           "diagnose": self.diagnose}, sort_keys=True)


@dataclass(frozen=True)
class FitTask:
    """What a worker needs to fit one row; small and picklable.

    The train travels as a :class:`~trackid.trains.Train` so that workers do
    not need the train files; the record is read by the worker from
    ``record_path`` (on a cluster, a path all workers see).
    """

    record_id: int
    record_path: str
    train: object
    channel: str | None
    speed_m_s: float | None
    options: FitOptions
    direction: str | None = None


def file_sha256(path):
    """SHA-256 of a file's content, or None when it cannot be read."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    return h.hexdigest()


def resolve_train(folder, ref):
    """Load the train ``ref`` of a manifest row: a catalogue id, or a file
    relative to the manifest's ``folder`` (what has a suffix is a file)."""
    return load_train(Path(folder) / ref if Path(ref).suffix else ref)


def row_key(row, record_sha256, train_sha256):
    """The identity of a row's fit: record file, channel, train, speed, direction
    and the content of the record and train files.

    Site, kilometre, rail, sensor, date and notes are not part of it: correcting
    them updates the stored row without fitting it again.
    """
    ident = [Path(os.path.normpath(row.path)).as_posix(), row.channel, row.train,
             row.speed_m_s, record_sha256, train_sha256]
    if row.direction is not None:
        # appended only when given: the rows of stores written before the
        # column keep their keys, and resume without being fitted again
        ident.append(row.direction)
    return hashlib.sha256(json.dumps(ident).encode()).hexdigest()


def _train_sha256(train):
    # what the fit sees of the train; floats repr exactly
    return hashlib.sha256(repr((train.id, train.vehicles)).encode()).hexdigest()


def _prepare(manifest):
    """Per manifest row, what the store and a worker need.

    Trains are loaded once per manifest entry; record files are hashed.

    Returns
    -------
    list of (dict, str, Train or None, str or None)
        Store row, the record file, the loaded train, and the error that stops
        the row before a fit (None when it can be fitted).
    """
    trains = {}
    out = []
    for row in manifest.rows:
        if row.train not in trains:
            try:
                train = resolve_train(manifest.path.parent, row.train)
                trains[row.train] = (train, _train_sha256(train), None)
            except (TrainFileError, OSError) as exc:
                trains[row.train] = (None, None, f"{manifest.path}: {row.place}: {exc}")
        train, train_sha, error = trains[row.train]
        path = manifest.record_path(row)
        sha = file_sha256(path)
        if error is None and sha is None:
            error = (f"{path}: cannot read the record file ({manifest.path}, {row.place}); "
                     "expected a readable record")
        values = {"row_key": row_key(row, sha, train_sha), "manifest_row": row.row,
                  "path": row.path, "file_sha256": sha, "site": row.site, "km": row.km,
                  "rail": row.rail, "sensor": row.sensor, "train": row.train,
                  "train_id": train.id if train else None, "date": row.date,
                  "channel": row.channel, "speed_given_m_s": row.speed_m_s,
                  "direction_given": row.direction, "notes": row.notes}
        out.append((values, str(path), train, error))
    return out


# --- the work on one row (runs in a worker) --------------------------------------------

# casadi solvers are cached per process and are not safe to call from several
# threads at once (concurrent solves crash the process), so a Dask worker with
# several threads fits one record at a time
_FIT_LOCK = threading.Lock()


def diagnose_available():
    """True when ``trackid.diagnose.diagnose`` exists."""
    try:
        module = importlib.import_module("trackid.diagnose")
    except ModuleNotFoundError as exc:
        if exc.name == "trackid.diagnose":
            return False
        raise
    return callable(getattr(module, "diagnose", None))


def require_diagnose():
    """Refuse ``--diagnose`` when ``trackid.diagnose`` does not provide ``diagnose``."""
    if not diagnose_available():
        raise SurveyError(
            f"--diagnose: this trackid ({__version__}) has no "
            "trackid.diagnose.diagnose(fit_result), so records cannot "
            "be diagnosed; run the survey without --diagnose")


def _peak_rss_MB():
    """Peak resident memory of this process so far [MB] (NaN where unknown)."""
    if resource is None:
        return math.nan
    # ru_maxrss is in kB on Linux
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def fit_one(task):
    """Read and fit the record of one row.

    Returns
    -------
    record : trackid.record.Record
    result : trackid.identify.FitResult
    """
    from .identify import fit_record
    from .io import read_record

    record = read_record(task.record_path)
    if task.channel is None and len(record.channels) > 1:
        # one row is one sensor: a record of several is listed once per channel
        raise RecordError(f"{record.source}: the record has {len(record.channels)} channels "
                          f"({', '.join(record.channels)}); expected the manifest row to name "
                          "one in its 'channel' column (list the record once per channel)")
    o = task.options
    return record, fit_record(record, task.train, channel=task.channel, ei=o.ei_N_m2,
                              grouping=o.grouping, window=o.window, speed_m_s=task.speed_m_s,
                              sleeper_spacing_m=o.sleeper_spacing_m, direction=task.direction)


def _fit(task):
    record, result = fit_one(task)
    o = task.options
    out = {"status": "ok", "fit": result.to_dict(), "verdict": None, "diagnosis": None}
    if o.diagnose:
        from .diagnose import diagnose

        diagnosis = diagnose(result)
        doc = diagnosis.to_dict() if hasattr(diagnosis, "to_dict") else dict(diagnosis)
        out["verdict"], out["diagnosis"] = doc.get("verdict"), doc
    return out


def fit_task(task):
    """Fit one row; a bad record becomes an error result, never an exception.

    Parameters
    ----------
    task : FitTask

    Returns
    -------
    dict
        ``status`` ("ok" or "error"), ``fit`` (the ``trackid.fit/1`` document),
        ``verdict`` and ``diagnosis`` (the ``trackid.diagnose/1`` document, when
        asked), ``error`` (text),
        and about the run: ``record_id``, ``fit_s`` [s], ``pid`` and
        ``peak_rss_MB`` of the worker process [MB].
    """
    start = time.perf_counter()
    with _FIT_LOCK:
        try:
            out = _fit(task)
        except (RecordError, TrainFileError) as exc:
            out = {"status": "error", "error": str(exc)}
        except Exception as exc:  # noqa: BLE001 - one faulty record must not stop a survey
            out = {"status": "error",
                   "error": f"{task.record_path}: unexpected {type(exc).__name__}: {exc} "
                            "(a trackid bug: please report it with this record)"}
    out.update(record_id=task.record_id, fit_s=time.perf_counter() - start, pid=os.getpid(),
               peak_rss_MB=_peak_rss_MB())
    return out


# --- running the batch -----------------------------------------------------------------

def _completed_local(tasks, workers):
    """Results of ``tasks`` as they finish, on ``workers`` long-lived processes.

    The processes are started once and kept for the whole batch, so that each
    builds its casadi problems once (they are cached per shape and process).
    """
    # 'spawn': workers start from a clean interpreter, inheriting no state
    pool = process_pool(workers, mp_context=multiprocessing.get_context("spawn"))
    try:
        futures = [pool.submit(fit_task, t) for t in tasks]
        for future in as_completed(futures):
            yield future.result()
    except BrokenProcessPool:
        raise SurveyError(
            "a worker process died (killed, out of memory, or it could not start: a script "
            "that calls run_survey must do so under 'if __name__ == \"__main__\":'); the "
            "results finished so far are stored: run the survey again to resume it") from None
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _completed_dask(tasks, address, notes):
    """Results of ``tasks`` as they finish, on the Dask cluster at ``address``."""
    try:
        from distributed import Client, as_completed as dask_completed
        from distributed.scheduler import KilledWorker
    except ImportError:
        raise SurveyError("--scheduler needs dask.distributed: pip install "
                          "'trackid[survey]'") from None
    try:
        # how long to try is Dask's setting distributed.comm.timeouts.connect
        client = Client(address, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise SurveyError(f"cannot connect to the Dask scheduler at {address} ({exc}); "
                          "expected the address of a running scheduler, e.g. "
                          "tcp://10.0.0.5:8786") from None
    with client:
        threads = {w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()}
        if max(threads, default=1) > 1:
            notes.append(f"Dask workers run {max(threads)} threads; a worker fits one record at "
                         "a time (casadi solvers are not thread-safe): start workers with "
                         "--nthreads 1 and more --nworkers to use the cores")
        futures = client.map(fit_task, tasks, pure=False)
        task_of = dict(zip(futures, tasks))
        for future in dask_completed(futures, loop=client.loop):
            try:
                yield future.result()
            except KilledWorker as exc:
                task = task_of[future]
                yield {"status": "error", "record_id": task.record_id,
                       "error": f"{task.record_path}: the Dask worker fitting it died ({exc}); "
                                "out of memory?"}


@dataclass(frozen=True)
class SurveyRun:
    """What one call of :func:`run_survey` did.

    Attributes
    ----------
    survey_id : int
    label : str
    n_rows : int
        Rows of the manifest.
    n_done_before : int
        Rows already finished by an earlier run of the same survey.
    n_ok, n_error : int
        Rows fitted, and rows stored with an error, by this run.
    n_removed : int
        Stored results of rows that are no longer in the manifest, removed.
    elapsed_s : float
        Wall time [s].
    workers : int or str
        Local worker processes started (0 when nothing was left to fit), or
        the scheduler address.
    peak_rss_MB : dict
        Peak resident memory per worker process id [MB].
    notes : tuple of str
    """

    survey_id: int
    label: str
    n_rows: int
    n_done_before: int
    n_ok: int
    n_error: int
    n_removed: int
    elapsed_s: float
    workers: object
    peak_rss_MB: dict = field(default_factory=dict)
    notes: tuple = ()


def run_survey(manifest, db, *, options=FitOptions(), workers=None, scheduler=None,
               label=None, retry_errors=False, progress=None):
    """Fit every row of a manifest into a results store, resuming what is there.

    Parameters
    ----------
    manifest : str, path-like or Manifest
    db : str or path-like
        SQLite results store (created if absent).
    options : FitOptions
        A survey is identified by its manifest path and these options; running
        it again resumes it.
    workers : int, optional
        Local worker processes (default: the cores available).
    scheduler : str, optional
        Address of a Dask distributed scheduler; the work runs there instead.
    label : str, optional
        Survey name in reports (default: the manifest's).
    retry_errors : bool
        Fit again the rows stored with an error (e.g. after a fix in trackid).
    progress : object, optional
        With ``start(total, done)``, ``advance(result)`` and ``close()``,
        e.g. :class:`ProgressBar`.

    Returns
    -------
    SurveyRun

    Raises
    ------
    SurveyError
        For a manifest or store that cannot be used, ``--diagnose`` without
        ``trackid.diagnose``, a scheduler that cannot be reached or a worker
        process that died; what was stored before is kept.
    """
    t0 = time.perf_counter()
    if not isinstance(manifest, Manifest):
        manifest = read_manifest(manifest, label=label)
    if options.diagnose:
        require_diagnose()
    label = label or manifest.label
    conn = store.open_store(db)
    try:
        survey_id = store.begin_survey(conn, manifest_path=str(manifest.path),
                                       manifest_sha256=manifest.sha256, label=label,
                                       options_json=options.to_json(), n_rows=len(manifest.rows),
                                       toolkit_version=__version__)
        prepared = _prepare(manifest)
        pending, n_removed = store.sync_rows(conn, survey_id, [p[0] for p in prepared],
                                             retry_errors=retry_errors)
        failed, tasks = [], []
        for values, path, train, error in prepared:
            record_id = pending.get(values["row_key"])
            if record_id is None:
                continue
            if error is not None:
                failed.append({"status": "error", "error": error, "record_id": record_id})
            else:
                tasks.append(FitTask(record_id, path, train, values["channel"],
                                     values["speed_given_m_s"], options,
                                     values["direction_given"]))
        n_done_before = len(manifest.rows) - len(pending)
        notes = []
        if scheduler:
            results, where = _completed_dask(tasks, scheduler, notes), scheduler
        else:
            where = min(workers or available_cores(), len(tasks))
            results = _completed_local(tasks, where) if tasks else iter(())
        counts = {"ok": 0, "error": 0}
        peak = {}
        if progress is not None:
            progress.start(len(manifest.rows), n_done_before)
        for result in itertools.chain(failed, results):
            store.store_result(conn, result["record_id"], result)
            counts[result["status"]] += 1
            if "pid" in result:
                peak[result["pid"]] = max(peak.get(result["pid"], 0.0), result["peak_rss_MB"])
            if progress is not None:
                progress.advance(result)
        store.finish_survey(conn, survey_id)
    finally:
        conn.close()
        if progress is not None:
            progress.close()
    return SurveyRun(survey_id, label, len(manifest.rows), n_done_before, counts["ok"],
                     counts["error"], n_removed, time.perf_counter() - t0, where, peak,
                     tuple(notes))


# --- progress on the terminal ----------------------------------------------------------

class ProgressBar:
    """A one-line progress bar on a stream (stderr), redrawn at most ten times a second.

    On a stream that is not a terminal (a log file) it writes a line at every
    tenth of the work instead.

    Parameters
    ----------
    stream : file-like
    width : int
        Characters of the bar.
    """

    def __init__(self, stream=sys.stderr, *, width=30):
        self.stream = stream
        self.width = width
        self.tty = hasattr(stream, "isatty") and stream.isatty()

    def start(self, total, done=0):
        self.total, self.done, self.errors = total, done, 0
        self.first, self.t0, self.last = done, time.perf_counter(), -1.0
        self.decile, self.shown = 10 * done // max(total, 1), None
        self._draw(force=True)

    def advance(self, result):
        self.done += 1
        self.errors += result["status"] == "error"
        self._draw()

    def close(self):
        if hasattr(self, "total"):
            self._draw(force=True)
            if self.tty:
                self.stream.write("\n")
            self.stream.flush()

    def _draw(self, force=False):
        now = time.perf_counter()
        decile = 10 * self.done // max(self.total, 1)
        if self.tty and not force and now - self.last < 0.1:
            return
        if not self.tty and (decile == self.decile if not force else self.done == self.shown):
            return
        self.last, self.decile, self.shown = now, decile, self.done
        fitted = self.done - self.first
        rate = fitted / (now - self.t0) if now > self.t0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else math.nan
        filled = int(self.width * self.done / max(self.total, 1))
        text = (f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} records"
                f", {self.errors} errors, {rate:.1f}/s"
                + (f", {left:.0f} s left" if math.isfinite(left) and self.done < self.total
                   else ""))
        self.stream.write(("\r" + text) if self.tty else (text + "\n"))
        self.stream.flush()
