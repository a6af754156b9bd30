"""The file side of every command-line tool: output paths checked before the work starts (one
:class:`~drill_env.cli.CLIError` line for a path that cannot be written), files written atomically
(alone or as a set), and JSON without non-finite numbers.
"""

from __future__ import annotations

import contextlib
import glob
import math
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from .cli import CLIError

# --------------------------------------------------------------------------------------------------
# output paths: checked before the work starts, written atomically


def _nearest_existing(path: Path) -> Path:
    p = path
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    return p


def _probe_writable(folder: Path, flag: str, given) -> None:
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=".write-test-")
    except OSError as exc:
        raise CLIError(f"{flag} {given}: cannot write in {folder}: {exc.strerror or exc}") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(name)


def _writable_ancestor(p: Path, flag: str, shown) -> Path:
    """The nearest existing ancestor of ``p`` (or ``p``), which must be a folder this process can write in."""
    anc = _nearest_existing(p)
    if not anc.is_dir():
        raise CLIError(f"{flag} {shown}: {anc} is a file, not a folder")
    _probe_writable(anc, flag, shown)
    return anc


def check_output_dir(path, flag: str = "--out", *, create: bool = False) -> Path:
    """Check that ``path`` is (or can be created as) a writable folder; raise :class:`CLIError` otherwise.

    One clear line for a path that is a file, a parent that is a file and a folder that cannot be written
    (checked by creating and removing a probe file, which also holds for root and read-only mounts).
    With ``create`` the folder is made. Returns ``Path(path)``.
    """
    p = Path(path)
    if os.path.lexists(p) and not p.is_dir():
        raise CLIError(f"{flag} {path}: exists and is not a folder")
    anc = _writable_ancestor(p, flag, path)
    if create:
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CLIError(f"{flag} {path}: cannot create the folder: {exc.strerror or exc}") from None
        if anc != p:
            _probe_writable(p, flag, path)
    return p


def check_output_file(path, flag: str, *, suffixes: Iterable[str] | None = None,
                      default_suffix: str | None = None) -> Path:
    """Check that a file can be written at ``path``; return the path that will really be written.

    Refuses a folder where a file is expected, a parent that is a file or cannot be written, and (given
    ``suffixes``, without dots, compared case-insensitively) an unknown file type, listing the allowed ones.
    A path without a suffix gets ``default_suffix`` (as matplotlib does when saving ``fig`` as ``fig.png``).
    """
    text = os.fspath(path)
    p = Path(text)
    if text.endswith(("/", os.sep)) or p.is_dir():
        raise CLIError(f"{flag} {text}: is a folder; give a file name")
    if not p.suffix and default_suffix:
        p = p.with_name(p.name + default_suffix)
        if p.is_dir():
            raise CLIError(f"{flag} {text}: {p} is a folder; give a file name")
    if suffixes is not None:
        allowed = sorted({s.lower().lstrip(".") for s in suffixes})
        if p.suffix.lower().lstrip(".") not in allowed:
            kind = f"unknown file type {p.suffix!r}" if p.suffix else "no file type"
            raise CLIError(f"{flag} {text}: {kind}; allowed: " + ", ".join("." + s for s in allowed))
    parent = p.parent
    if os.path.lexists(parent) and not parent.is_dir():
        raise CLIError(f"{flag} {text}: {parent} is a file, not a folder")
    _writable_ancestor(parent, flag, text)
    return p


def image_suffixes() -> list[str]:
    """The image file types matplotlib can write (``png``, ``pdf``, ``svg``, ...), without dots."""
    from matplotlib.backend_bases import FigureCanvasBase

    return sorted(FigureCanvasBase.get_supported_filetypes())


def check_image_path(path, flag: str = "--plot") -> Path:
    """:func:`check_output_file` for a matplotlib figure: a known image suffix, ``.png`` if none is given."""
    return check_output_file(path, flag, suffixes=image_suffixes(), default_suffix=".png")


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def temp_folder(parent: Path, prefix: str) -> Path:
    """A new temporary folder in ``parent`` with the usual folder permissions (``mkdtemp`` makes 0700), to be
    renamed onto a result folder (a shipped agent) once it is complete."""
    tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    os.chmod(tmp, 0o777 & ~_umask())
    return tmp


def _temp_beside(path: Path) -> Path:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a result file gets the usual permissions
    return Path(tmp)


def remove_stale_temps(paths: Iterable) -> list[Path]:
    """Delete the temporary files that :func:`atomic_outputs` left beside ``paths`` when a run was killed
    in the middle of writing them (``.<stem>.<random>.tmp<suffix>``); return what was removed."""
    removed = []
    for p in (Path(x) for x in paths):
        if not p.parent.is_dir():
            continue
        for t in p.parent.glob(f".{glob.escape(p.stem)}.*.tmp{glob.escape(p.suffix)}"):
            with contextlib.suppress(OSError):
                t.unlink()
                removed.append(t)
    return removed


@contextlib.contextmanager
def atomic_outputs(paths: Iterable, remove: Iterable = ()) -> Iterator[list[Path]]:
    """Write a set of files all or nothing: yields temporary paths beside ``paths`` (same suffixes).

    When the block succeeds every temporary file is renamed onto its path (after all of them were written),
    and then the files in ``remove`` (stale members of an older set, e.g. a figure this run does not make)
    are deleted. When the block raises, the temporary files are removed and nothing else changes.
    Parent folders must exist.
    """
    finals = [Path(p) for p in paths]
    temps: list[Path] = []
    try:
        for p in finals:
            temps.append(_temp_beside(p))
        yield list(temps)
    except BaseException:
        for t in temps:
            with contextlib.suppress(OSError):
                t.unlink()
        raise
    for t, p in zip(temps, finals, strict=True):
        os.replace(t, p)
    for r in remove:
        if Path(r) not in finals:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(r)


@contextlib.contextmanager
def atomic_output(path) -> Iterator[Path]:
    """One file written atomically: a temporary path beside ``path``, renamed onto it on success."""
    with atomic_outputs([path]) as (tmp,):
        yield tmp


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (a temporary file, then one rename); returns ``Path(path)``."""
    with atomic_output(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def json_safe(obj):
    """``obj`` with every non-finite float replaced by None and numpy scalars/arrays made plain Python.

    ``json.dumps(json_safe(x), allow_nan=False)`` then always gives valid JSON (no ``NaN``/``Infinity``).
    """
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "tolist") and not isinstance(obj, (str, bytes)):  # numpy scalars and arrays
        return json_safe(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def display_path(p: Path) -> str:
    """``p`` relative to the working directory when it is inside it (configs stay machine-independent)."""
    try:
        return str(Path(p).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


__all__ = ["display_path", "check_output_dir", "check_output_file", "check_image_path", "image_suffixes",
           "atomic_outputs", "atomic_output", "atomic_write_text", "remove_stale_temps", "json_safe"]
