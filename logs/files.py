"""Log files on disk: where a new recording goes, what a killed run left, what to delete.

Never lose a log:

* :func:`resolve_target` turns a ``--record`` target into a new file: a folder gets
  :data:`DEFAULT_TEMPLATE`; a name template (``run-{start:%Y%m%dT%H%M%S}.mcap``: ``start``
  is the run's start, local time) is filled in, with ``-2``, ``-3``, ... when that name is
  taken; a plain file name that exists is refused unless ``overwrite``.
* The recorder holds an exclusive ``flock`` on every file it writes; a file without the MCAP
  end marker whose lock is free was left by a killed run. :func:`recover_unfinished` rebuilds
  each one beside itself (``NAME.recovered.mcap``; the original is kept), so the log of a
  crash survives the restart that follows it.
* :func:`apply_retention` keeps the newest ``keep_files`` files and the newest ``keep_gib``
  GiB of a target's family of files (those its template can produce, rotated and recovered
  ones included), deleting the oldest first and never a file being written.
"""

from __future__ import annotations

import datetime
import os
import re
from dataclasses import dataclass
from pathlib import Path

from logs.errors import LogError
from logs.reader import MAGIC

#: the file name a folder target gets
DEFAULT_TEMPLATE = "run-{start:%Y%m%dT%H%M%S}.mcap"
RECOVERED_SUFFIX = ".recovered.mcap"


class RecordTargetError(LogError, ValueError):
    """A ``--record`` target that cannot be used (existing file, bad template)."""


@dataclass(frozen=True, slots=True)
class Target:
    """A resolved ``--record`` target.

    Attributes:
        path: the new file of this run.
        pattern: glob (in ``path``'s folder) of the files the target produces, for recovery
            and retention; the file's own name for a plain file target.
        templated: True for a folder or template target (a new file per run).
    """

    path: Path
    pattern: str
    templated: bool


def template_glob(template: str) -> str:
    """The glob of the names a template produces: each ``{...}`` field becomes ``*``."""
    return re.sub(r"\{[^{}]*\}", "*", template)


def resolve_target(target: str | os.PathLike, start: datetime.datetime | None = None,
                   overwrite: bool = False) -> Target:
    """The file a run records to (see the module docstring); creates a missing folder.

    Raises:
        RecordTargetError: a plain file that exists (without ``overwrite``), or a template
            that does not format.
    """
    text = os.fspath(target)
    if not text:
        raise RecordTargetError("--record needs a file, a folder or a name template")
    start = start or datetime.datetime.now()
    p = Path(text).expanduser()
    if p.is_dir() or text.endswith(os.sep):
        folder, template = p, DEFAULT_TEMPLATE
    elif "{" in p.name:
        folder, template = p.parent, p.name
    else:
        if p.exists() and not overwrite:
            hint = ("; it is unfinished (killed run?): `soccerbot logs recover "
                    f"{p} OUT.mcap` rebuilds it") if is_unfinished(p) else ""
            raise RecordTargetError(
                f"{p} exists and --record never overwrites a log{hint}; give a folder or a "
                f"name template such as {p.parent / DEFAULT_TEMPLATE} for a new file per run, "
                "or add --overwrite")
        return Target(p, p.name, False)
    try:
        name = template.format(start=start)
    except (KeyError, IndexError, ValueError, AttributeError) as err:
        raise RecordTargetError(
            f"--record template {template!r} does not format ({type(err).__name__}: {err}); "
            "the only field is {start}, the run's start time, e.g. "
            "run-{start:%Y%m%dT%H%M%S}.mcap") from None
    if os.sep in name:
        raise RecordTargetError(f"--record template {template!r} makes a folder ({name!r}); "
                                "put the template in the file name only")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RecordTargetError(f"cannot create the log folder {folder}: {err}") from err
    path = folder / name
    stem, suffix = _split(name)
    k = 1
    while path.exists():
        k += 1
        path = folder / f"{stem}-{k}{suffix}"
    return Target(path, template_glob(template), True)


def _split(name: str) -> tuple[str, str]:
    suffix = Path(name).suffix
    return (name[: -len(suffix)], suffix) if suffix else (name, "")


def is_unfinished(path: Path) -> bool:
    """Whether ``path`` lacks the MCAP end marker (its writer was killed, or is writing)."""
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size < 16:
                return True
            fh.seek(size - 8)
            return fh.read(8) != MAGIC
    except OSError:
        return False


def is_being_written(path: Path) -> bool:
    """Whether a live recorder holds ``path``'s lock (see :func:`lock_file`)."""
    try:
        import fcntl
    except ImportError:  # no flock: assume nobody writes it
        return False
    try:
        with open(path, "rb") as fh:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
            except OSError:
                return True
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
            return False
    except OSError:
        return False


def lock_file(fh) -> None:
    """Take the exclusive lock that marks an open file as being written (released when the
    file is closed or the process dies, SIGKILL included)."""
    try:
        import fcntl
    except ImportError:
        return
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        pass  # someone else holds it (another writer): recording still works


def recovered_path(path: Path) -> Path:
    """``NAME.mcap`` -> ``NAME.recovered.mcap`` (beside it)."""
    stem, _ = _split(path.name)
    return path.with_name(stem + RECOVERED_SUFFIX)


def unfinished_logs(folder: Path, pattern: str) -> list[Path]:
    """Files of ``pattern`` in ``folder`` left unfinished by a killed run (not being written,
    not recovered yet), oldest first."""
    out = []
    for p in sorted(folder.glob(pattern)):
        if (p.is_file() and not p.name.endswith(RECOVERED_SUFFIX) and is_unfinished(p)
                and not recovered_path(p).exists() and not is_being_written(p)):
            out.append(p)
    return out


def recover_unfinished(folder: Path, pattern: str) -> list[str]:
    """Recover every unfinished log of ``pattern`` beside itself (see the module doc).

    Returns:
        One line per file: what was recovered, or the command to run when it could not be.
    """
    from logs.recover import recover

    lines = []
    for p in unfinished_logs(folder, pattern):
        out = recovered_path(p)
        tmp = out.with_name(f".{out.name}.part")
        try:
            report = recover(p, tmp)
            os.replace(tmp, out)
        except (LogError, OSError, ValueError) as err:
            tmp.unlink(missing_ok=True)
            lines.append(f"unfinished log {p} (killed run?) could not be recovered ({err}); "
                         f"run `soccerbot logs recover {p} {out}`")
            continue
        lines.append(f"unfinished log {p} (killed run?) recovered beside it: {out} "
                     f"({report.messages} messages in {report.chunks} chunks; the original "
                     "is kept)")
    return lines


def apply_retention(folder: Path, pattern: str, keep_files: int = 0, keep_gib: float = 0.0,
                    protect: tuple = ()) -> list[Path]:
    """Delete the oldest files of ``pattern`` beyond the newest ``keep_files`` files or the
    newest ``keep_gib`` GiB (0 = no limit of that kind); never one in ``protect`` or being
    written. Newest by modification time.

    Returns:
        The files deleted, oldest first.
    """
    if keep_files < 0 or keep_gib < 0:
        raise ValueError("keep_files and keep_gib must be >= 0 (0 = no limit)")
    if not keep_files and not keep_gib:
        return []
    keep = {Path(p).resolve() for p in protect}
    files = []
    for p in folder.glob(pattern):
        try:
            st = p.stat()
        except OSError:
            continue
        if p.is_file():
            files.append((st.st_mtime_ns, p.name, p, st.st_size))
    files.sort(reverse=True)  # newest first
    limit = keep_gib * (1 << 30)
    total, doomed = 0, []
    for i, (_, _, p, size) in enumerate(files):
        total += size
        over = (keep_files and i >= keep_files) or (keep_gib and total > limit)
        if over and p.resolve() not in keep and not is_being_written(p):
            doomed.append(p)
    deleted = []
    for p in reversed(doomed):  # oldest first
        try:
            p.unlink()
            deleted.append(p)
        except OSError:
            continue
    return deleted
