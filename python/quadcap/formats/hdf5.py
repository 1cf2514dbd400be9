"""What every quadcap results file shares.

- Written atomically: a hidden temporary file in the destination folder, renamed into place only
  when the writer completes; on any error or interruption nothing is left behind.
- Root attributes: `kind` (the format), the validated config (YAML text), `quadcap_version`,
  `seed` (-1 when none), `created` (UTC, ISO 8601).
- Time series share the dataset `time` (s), an HDF5 dimension scale attached to their first axis,
  so netCDF tools and xarray (engine h5netcdf) see `time` as a coordinate. Column names of a
  matrix are a second dimension scale of strings (`state`, `rotor`, `channel`, ...). Time
  series are chunked and grow along time: a long run streams to its file a stretch at a time.
- Datasets carry a `units` attribute. No compression filter: gzip and lzf make the file smaller
  but take several times the simulation time to write (docs/method.md §10.4,
  benchmarks/bench_write.py).
"""

from __future__ import annotations

import contextlib
import glob
import io
import json
import os
import tempfile
from collections.abc import Iterator, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from quadcap import interrupt
from quadcap.schema import (
    ConfigError,
    address_space_left,
    describe,
    is_input,
    package_version,
    reads,
)

KIND = "kind"
TIME = "time"
CHUNK_BYTES = 1 << 20  # HDF5 chunk of a growing series
_STRING = h5py.string_dtype()


def h5py_string() -> Any:
    """The variable-length UTF-8 string type of labels and name lists."""
    return _STRING


# The outputs checked not to exist (no `force`), by absolute path, and the name of each:
# their commit must not replace a file that appeared since (another run writing the same name).
_exclusive: dict[str, str] = {}
NAME_MAX = 255  # bytes of a file name on Linux and macOS file systems
_TEMPORARY_EXTRA = len(".") + len(".XXXXXXXX.tmp")  # what the temporary adds to a name


PATH_MAX = 4096  # bytes of a whole path on Linux


def shown(path: str | Path) -> str:
    """A path as a one-line message shows it: as written, or escaped and cut."""
    text = str(path)
    return text if text.isprintable() and len(text) <= 160 else describe(text)


def check_name(path: str | Path, option: str) -> Path:
    """`path` if the system can take its name (checked before pathlib looks at it: a name or
    path over the limit is an OSError there, not False), else a ConfigError naming `option`."""
    path = Path(path)
    name = len(os.fsencode(path.name))
    if name + _TEMPORARY_EXTRA > NAME_MAX:
        raise ConfigError(
            f"{option}: file name {describe(path.name)} is too long "
            f"({name} bytes; at most {NAME_MAX - _TEMPORARY_EXTRA})"
        )
    whole = len(os.fsencode(os.path.abspath(path)))
    if whole + _TEMPORARY_EXTRA >= PATH_MAX:
        raise ConfigError(
            f"{option}: path {describe(str(path))} is too long "
            f"({whole} bytes; at most {PATH_MAX - 1 - _TEMPORARY_EXTRA})"
        )
    too_long = next((p for p in path.parts if len(os.fsencode(p)) > NAME_MAX), None)
    if too_long is not None:
        raise ConfigError(f"{option}: folder name {describe(too_long)} is too long")
    return path


def check_output(path: str | Path, option: str, force: bool = False) -> Path:
    """An output file that can be written, or a ConfigError naming `option` (the parameter that
    gave it): its folder exists and is writable, it is not a folder, and it does not exist unless
    `force`. Called before any computation; without `force` the commit (`atomic_path`,
    `together`) refuses a file of that name that appeared since."""
    if isinstance(path, str) and path.endswith(os.sep) and not os.path.isdir(path):
        raise ConfigError(f"{option}: {shown(path)} ends in {os.sep}, expected a file name")
    path = check_name(path, option)
    folder = path.parent if str(path.parent) else Path(".")
    if is_input(path):
        raise ConfigError(
            f"{option}: {shown(path)} is an input of this command; an output "
            "cannot replace it, not even with `force`"
        )
    if path.is_dir():
        raise ConfigError(f"{option}: {shown(path)} is a directory, expected a file name")
    if not folder.is_dir():
        raise ConfigError(f"{option}: folder {shown(folder)} does not exist")
    if path.exists() and not force:
        raise ConfigError(f"{option}: {shown(path)} exists; pass `force` to replace it")
    try:  # access() is not enough: root passes it on read-only and virtual file systems
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise ConfigError(
            f"{option}: folder {shown(folder)} is not writable ({exc.strerror})"
        ) from None
    os.close(fd)
    os.unlink(probe)
    if force:
        _exclusive.pop(os.path.abspath(path), None)
    else:
        _exclusive[os.path.abspath(path)] = option
    return path


@contextlib.contextmanager
def output_folder(path: str | Path, option: str) -> Iterator[Path]:
    """A folder for outputs, checked like `check_output` (a ConfigError naming `option`) and
    created if missing; removed again if the block fails while it is still empty, so a refused
    or interrupted command leaves no folder either."""
    path = check_name(path, option)
    if os.path.lexists(path) and not path.is_dir():
        raise ConfigError(f"{option}: {shown(path)} is not a folder")
    created = not path.is_dir()
    if created:
        parent = path.parent if str(path.parent) else Path(".")
        if not parent.is_dir():
            raise ConfigError(f"{option}: folder {shown(parent)} does not exist")
        try:
            path.mkdir()
        except OSError as exc:
            raise ConfigError(
                f"{option}: cannot create folder {shown(path)} ({exc.strerror})"
            ) from None
    try:
        yield path
    except BaseException:
        if created:
            with contextlib.suppress(OSError):
                path.rmdir()
        raise


def _commit(pairs: Sequence[tuple[Path, Path]]) -> None:
    """Moves each temporary to its name; the commit point of a command. A name checked without
    `force` (`check_output`) is taken with an exclusive hard link, which fails if a file of
    that name appeared meanwhile: then the names already linked are removed again, and the
    ConfigError says so (the temporaries are removed by the caller). Signals are held until
    every name is in place (`interrupt.finishing`), and then end the command at once."""
    interrupt.finishing()
    linked: list[Path] = []
    try:
        for tmp, path in sorted(pairs, key=lambda p: os.path.abspath(p[1]) not in _exclusive):
            option = _exclusive.get(os.path.abspath(path))
            if option is None:
                os.replace(tmp, path)
                continue
            try:
                os.link(tmp, path)
            except FileExistsError:
                raise ConfigError(
                    f"{option}: {path} was created by another program while this run "
                    "worked; it is kept and nothing was written (pass `force` to replace it)"
                ) from None
            except OSError:  # no hard links on this file system: check, then rename
                if os.path.lexists(path):
                    raise ConfigError(
                        f"{option}: {path} was created by another program while this run "
                        "worked; it is kept and nothing was written (pass `force` to replace it)"
                    ) from None
                os.replace(tmp, path)
                continue
            linked.append(path)
            os.unlink(tmp)
    except BaseException:
        for path in linked:
            with contextlib.suppress(OSError):
                os.unlink(path)
        raise
    for _, path in pairs:
        _exclusive.pop(os.path.abspath(path), None)
    interrupt.committed([str(path) for _, path in pairs])


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside `path`, renamed to it when the block completes (any file type);
    inside `together`, when that block completes (a `staged` path: at once, the group commits
    it)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would outlive the rename
    try:
        try:
            with interrupt.deferred():  # a signal while writing: acted on here, before the rename
                yield Path(tmp)
        except OSError as exc:  # a full disk, a file-size limit: named by the output's name
            raise _named(exc, path) from None
        if _together is None:
            _commit([(Path(tmp), path)])
        elif path in (t for t, _ in _together):  # a staged path is completed at once
            os.replace(tmp, path)
        else:
            _together.append((Path(tmp), path))  # renamed with the group
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


_together: list[tuple[Path, Path]] | None = None


@contextlib.contextmanager
def together() -> Iterator[None]:
    """The files `atomic_path` writes in the block, and the `staged` ones, are renamed into
    place together when it completes: one commit point for a command with several outputs, so
    that the work between them stays interruptible and an error or interruption anywhere
    leaves none of them."""
    global _together
    if _together is not None:
        raise RuntimeError("together: already inside a group of outputs")
    pending: list[tuple[Path, Path]] = []
    _together = pending
    try:
        yield
        # a staged file no worker wrote (its log failed) is not an output
        _commit([(tmp, path) for tmp, path in pending if tmp.exists()])
    except BaseException:
        _remove(pending, staged_too=True)
        raise
    else:
        _remove(pending, staged_too=False)  # the temporaries of a worker that died writing
    finally:
        _together = None


def _remove(pending: list[tuple[Path, Path]], staged_too: bool) -> None:
    """Removes the temporaries a group left: those of workers stopped while writing a staged
    file, and with `staged_too` the files not committed."""
    for tmp, _ in pending:
        for path in (
            *((tmp,) if staged_too else ()),
            *tmp.parent.glob(f".{glob.escape(tmp.name)}.*.tmp"),
        ):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(path)


def staged(path: str | Path) -> Path:
    """Inside `together`: a hidden name beside `path` for another process (a worker) to write,
    renamed to `path` when the group completes if it was written, removed otherwise."""
    if _together is None:
        raise RuntimeError("staged: only inside together()")
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.staged")
    _together.append((tmp, path))
    return tmp


def _named(exc: OSError, path: Path) -> OSError:
    """`exc` as an OSError naming the output `path` (not its temporary, or nothing)."""
    if exc.errno is None:
        return OSError(f"{path}: {str(exc).splitlines()[0] if str(exc) else 'write failed'}")
    return OSError(exc.errno, os.strerror(exc.errno), str(path))


class _Guarded(io.FileIO):
    """The file under an HDF5 file being written (h5py's fileobj driver). A failed write (a full
    disk, a file-size limit) is recorded, not handed to HDF5: after a failed write HDF5 cannot
    close the file, h5py then reports "Exception ignored" for every object it frees, and the
    library's own clean-up at exit crashes on the half-closed file (SIGSEGV). The writer stops
    at its next dataset (`check_written`), HDF5 closes the file into the void, and the error is
    raised then."""

    error: OSError | None = None

    def write(self, data: Any) -> int:
        view = memoryview(data).cast("B")
        done = 0
        try:
            while done < len(view) and self.error is None:  # a raw write may be partial
                done += super().write(view[done:]) or 0
        except OSError as exc:
            self.error = exc
        return len(view)

    def readinto(self, buffer: Any) -> int:
        """Reads as HDF5's own POSIX driver does: zeros beyond the end of the file. HDF5 reads
        back space it allocated but has not written (the old contents of a string dataset it
        converts); after a failed write that space is not in the file, and h5py's driver would
        leave the rest of HDF5's buffer as it was, so HDF5 freed garbage pointers (SIGSEGV)."""
        view = memoryview(buffer).cast("B")
        done = super().readinto(view) or 0
        view[done:] = bytes(len(view) - done)
        return len(view)

    def truncate(self, size: int | None = None) -> int:
        try:
            return super().truncate(size)
        except OSError as exc:
            self.error = self.error or exc
            return self.tell() if size is None else size


_writing: list[_Guarded] = []  # the files of the results being written


def check_written() -> None:
    """Raises the write error of a results file being written, if one happened."""
    for raw in _writing:
        if raw.error is not None:
            raise raw.error


# Address space an HDF5 file's opening needs: HDF5 1.14's metadata cache (H5AC_create) does not
# check an allocation and dies by SIGSEGV when it fails (report of a replay file at 260 MB).
HDF5_ROOM = 12 << 20


def room_for_hdf5(path: str | Path) -> None:
    """MemoryError (the one 'out of memory' line) when the address-space limit leaves less than
    HDF5_ROOM to open `path`."""
    room = address_space_left()
    if room < HDF5_ROOM:
        raise MemoryError(
            f"opening {path} needs about {HDF5_ROOM >> 20} MB of address space, "
            f"{max(room, 0) / 2**20:.0f} MB is left under the limit"
        )


@contextlib.contextmanager
def create(
    path: str | Path, kind: str, *, config_text: str, seed: int | None
) -> Iterator[h5py.File]:
    """A new results file of `kind` with the root attributes, written atomically."""
    room_for_hdf5(path)
    with atomic_path(path) as tmp:
        raw = _Guarded(tmp, "r+b")
        _writing.append(raw)
        try:
            with h5py.File(raw, "w") as f:
                f.attrs[KIND] = kind
                f.attrs["config"] = config_text
                f.attrs["quadcap_version"] = package_version()
                f.attrs["seed"] = -1 if seed is None else seed
                f.attrs["created"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
                yield f
        except Exception:
            if raw.error is not None:  # the cause, whatever HDF5 made of it
                raise raw.error from None
            raise
        finally:
            _writing.remove(raw)
            raw.close()
        if raw.error is not None:  # in HDF5's last flush, as the file closed
            raise raw.error


def labels(f: h5py.File, name: str, values: Any, units: str = "") -> h5py.Dataset:
    """A dimension scale of column labels (strings or numbers) at the root of `f`."""
    if name in f:
        return f[name]
    data = np.array(values, dtype=_STRING) if isinstance(values[0], str) else np.asarray(values)
    ds = f.create_dataset(name, data=data)
    ds.make_scale(name)
    if units:
        ds.attrs["units"] = units
    return ds


def column_units(ds: h5py.Dataset, scale: h5py.Dataset, units: Sequence[str]) -> None:
    """The unit of each column of `ds` (its axis 1 runs along the label scale `scale`) as the
    dataset `<scale>_units` beside it, named in `ds`'s `coordinates` attribute: xarray and
    netCDF tools see a coordinate, so after `.sel(state="h")` the series carries its own
    column's unit (the `units` attribute, one string for the whole row, cannot follow a
    selection)."""
    group = ds.parent
    name = f"{scale.name.rsplit('/', 1)[-1]}_units"
    if name not in group:
        coordinate = group.create_dataset(name, data=np.array(list(units), dtype=_STRING))
        coordinate.dims[0].attach_scale(scale)
    ds.attrs["coordinates"] = name


def time_axis(f: h5py.File, rows: int) -> h5py.Dataset:
    """The `time` dimension scale (s), growing as rows are appended (`grow`)."""
    ds = growing(f, TIME, (), "s", rows)
    ds.make_scale(TIME)
    return ds


def growing(
    group: h5py.Group,
    name: str,
    columns: tuple[int, ...],
    units: str,
    rows: int,
    *,
    dims: Sequence[h5py.Dataset | None] = (),
) -> h5py.Dataset:
    """An empty series of float rows, extended by `grow` as a run goes; stored in chunks of
    about CHUNK_BYTES, or of the `rows` expected when fewer (a short run stays small)."""
    row_bytes = 8 * int(np.prod(columns, dtype=np.int64))
    chunk = max(1, min(rows, CHUNK_BYTES // row_bytes))
    ds = group.create_dataset(
        name, shape=(0, *columns), maxshape=(None, *columns), chunks=(chunk, *columns), dtype=float
    )
    ds.attrs["units"] = units
    for axis, scale in enumerate(dims):
        if scale is not None:
            ds.dims[axis].attach_scale(scale)
    return ds


def grow(ds: h5py.Dataset, rows: Any) -> None:
    """Appends rows to a `growing` series."""
    interrupt.checkpoint()  # a signal held during the write takes effect between datasets
    check_written()
    rows = np.asarray(rows)
    start = ds.shape[0]
    ds.resize(start + len(rows), axis=0)
    ds[start:] = rows


def series(
    group: h5py.Group,
    name: str,
    data: Any,
    units: str,
    *,
    dims: Sequence[h5py.Dataset | None] = (),
) -> h5py.Dataset:
    """A dataset with units, its axes attached to the given dimension scales (None: none)."""
    interrupt.checkpoint()  # a signal held during the write takes effect between datasets
    check_written()
    ds = group.create_dataset(name, data=np.asarray(data))
    ds.attrs["units"] = units
    for axis, scale in enumerate(dims):
        if scale is not None:
            ds.dims[axis].attach_scale(scale)
    return ds


class DamagedFile(Exception):
    """A results file that does not hold its format's layout, found by a reader's checks before
    it reads (`require`, `summary`, formats.simulation); `open_results` names the file."""


def require(f: h5py.Group, *keys: str, attrs: Sequence[str] = ()) -> None:
    """DamagedFile unless `f` holds each of `keys` (datasets or groups) and `attrs`."""
    for key in keys:
        if key not in f:
            raise DamagedFile(f"no {key}")
    for name in attrs:
        if name not in f.attrs:
            raise DamagedFile(f"no attribute {name}")


def group(f: h5py.Group, key: str) -> h5py.Group:
    """The group `key` of `f`, else DamagedFile."""
    member = f.get(key)
    if not isinstance(member, h5py.Group):
        key = f"{f.name}/{key}".lstrip("/")
        raise DamagedFile(f"no group {key}" if member is None else f"{key} is not a group")
    return member


def numbers(f: h5py.Group, key: str) -> h5py.Dataset:
    """The dataset `key` of `f` holding numbers (any shape), else DamagedFile."""
    ds = f.get(key)
    if not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in "fiub":
        what = "missing" if ds is None else "a group" if isinstance(ds, h5py.Group) else ds.dtype
        key = f"{f.name}/{key}".lstrip("/")
        raise DamagedFile(f"{key} is {what}, expected a dataset of numbers")
    return ds


def summary(f: h5py.File) -> dict[str, Any]:
    """The `summary` attribute: a JSON object (empty when there is none), else DamagedFile."""
    try:
        value = json.loads(text_attr(f, "summary", "{}"))
    except ValueError:
        raise DamagedFile("the summary attribute is not JSON") from None
    if not isinstance(value, dict):
        raise DamagedFile("the summary attribute is not a JSON object")
    return value


@contextlib.contextmanager
def open_results(path: str | Path, kinds: Sequence[str], option: str) -> Iterator[h5py.File]:
    """Opens a results file of one of `kinds` for reading. A file that is not one (not HDF5,
    another kind), does not hold its layout (DamagedFile) or cannot be read (HDF5's OSError) is
    one ConfigError naming the file; any other error of the reader is a bug and propagates."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{option}: {path}: is a directory, expected a results file")
    if path.exists() and not path.is_file():  # HDF5 would wait on a pipe for a writer
        raise ConfigError(f"{option}: {path}: not a regular file, expected a results file")
    reads(path)
    room_for_hdf5(path)
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as exc:
        reason = "no such file" if not path.exists() else f"not an HDF5 file ({_first(exc)})"
        raise ConfigError(f"{option}: {path}: {reason}") from None
    with f:
        try:
            kind = text_attr(f, KIND) if KIND in f.attrs else None
        except OSError as exc:  # the root's attributes cannot be decoded
            raise ConfigError(f"{option}: {path} is damaged ({_first(exc)})") from None
        if kind not in kinds:
            raise ConfigError(
                f"{option}: {path} is not a quadcap {' or '.join(kinds)} file "
                f"(kind {describe(kind)})"
            )
        try:
            try:
                _hard_links_only(f)
            except RuntimeError as exc:  # h5py's for a damaged group table ("bad symbol table")
                raise DamagedFile(str(exc)) from None
            yield f
        except (DamagedFile, OSError) as exc:
            raise ConfigError(
                f"{option}: {path} is damaged or incomplete ({_first(exc)})"
            ) from None


_DEPTH = 4  # groups within groups of a results file: the writers use 2
_LINKS = {h5py.SoftLink: "a soft link", h5py.ExternalLink: "a link to another file"}


def _hard_links_only(group: h5py.Group, depth: int = 0) -> None:
    """DamagedFile if the file holds a soft or external link (the writers make neither; a
    reader would follow it into another file, or loop) or groups nested deeper than any writer
    makes them (a hard link to a parent group)."""
    if depth > _DEPTH:
        raise DamagedFile(f"{group.name} is nested deeper than {_DEPTH} groups")
    for name in group:
        link = group.get(name, getlink=True)
        if not isinstance(link, h5py.HardLink):
            key = f"{group.name}/{name}".lstrip("/")
            raise DamagedFile(f"{key} is {_LINKS.get(type(link))}")
        member = group[name]
        if isinstance(member, h5py.Group):
            _hard_links_only(member, depth + 1)


def _first(exc: BaseException) -> str:
    """The start of an exception's text: HDF5's messages run over several lines."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text if len(text) <= 100 else text[:97] + "..."


def text_attr(f: h5py.File | h5py.Group, name: str, default: str = "") -> str:
    value = f.attrs.get(name, default)
    return value.decode(errors="replace") if isinstance(value, bytes) else str(value)
