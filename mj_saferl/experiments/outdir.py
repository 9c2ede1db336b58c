"""Output directories this tool writes, and the only directories it will ever replace or delete.

Every run directory holds a marker file (:data:`MARKER`, first line :data:`MARKER_FORMAT`). ``--overwrite``
replaces an existing directory only if it is recognisably a run directory written by this tool: the marker
with its format tag, ``summary.json`` and ``config.toml``, and no sub-directories. Anything else is refused
with one line, whatever the flags: the current directory or one of its ancestors, the home directory, a
filesystem root, a symlink, a non-empty directory without the marker.

A run is filled under ``.NAME.incomplete-PID`` beside the target (never the target itself) and renamed
when complete; stale temporary directories of processes that no longer exist are removed.
"""

from __future__ import annotations

import errno
import os
import re
import shutil
from pathlib import Path

from ..config import ConfigError

MARKER = ".mj_saferl-run"
MARKER_FORMAT = "mj_saferl-run 1"
RUN_FILES = ("summary.json", "config.toml")  # with the marker: what a replaceable run directory must hold
_TMP = re.compile(r"^\.(?P<name>.+)\.(?:incomplete|replaced)-(?P<pid>\d+)$")


def write_marker(d: Path) -> None:
    (Path(d) / MARKER).write_text(MARKER_FORMAT + "\n")


def has_marker(d: Path) -> bool:
    try:
        with open(Path(d) / MARKER, encoding="utf-8", errors="replace") as fh:
            return fh.readline(64).strip() == MARKER_FORMAT
    except OSError:
        return False


def _abs(p: Path) -> Path:
    """Absolute, '..' collapsed, symlinks NOT followed (a symlink must be seen as one)."""
    return Path(os.path.abspath(os.fspath(p)))


def forbidden_reason(path: Path) -> str | None:
    """Why ``path`` may never be a run directory this tool creates or replaces (None: no objection)."""
    p = _abs(path)
    if p.parent == p:
        return "is a filesystem root"
    try:
        cwd = Path(os.getcwd()).resolve()
    except OSError:
        cwd = None
    real = p.resolve()
    if cwd is not None and (real == cwd or real in cwd.parents):
        return "is the current directory" if real == cwd else "is an ancestor of the current directory"
    home = Path(os.path.expanduser("~"))
    if home.is_absolute() and real == home.resolve():
        return "is the home directory"
    if p.is_symlink():
        return "is a symlink"
    if os.path.ismount(p):
        return "is a mount point"
    return None


def replaceable_reason(d: Path) -> str | None:
    """Why the existing non-empty directory ``d`` is not a run directory this tool wrote (None: it is)."""
    if not has_marker(d):
        return f"has no {MARKER} marker (not a run directory written by mj-saferl)"
    missing = [f for f in RUN_FILES if not (d / f).is_file()]
    if missing:
        return f"has the marker but no {', '.join(missing)}"
    subdirs = sorted(e.name for e in d.iterdir() if e.is_dir() and not e.is_symlink())
    if subdirs:
        return f"holds sub-directories ({', '.join(subdirs[:3])}); a run directory has none"
    return None


def pid_alive(pid: int) -> bool:
    """Whether process pid exists (a process of another user counts)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale(parent: Path, name: str) -> list[Path]:
    """Remove ``.NAME.incomplete-PID`` / ``.NAME.replaced-PID`` directories in ``parent`` whose process is
    gone and which carry the marker (so: written by this tool). Returns what was removed."""
    removed: list[Path] = []
    try:
        entries = list(Path(parent).iterdir())
    except OSError:
        return removed
    for e in entries:
        m = _TMP.match(e.name)
        if (
            m is None
            or m["name"] != name
            or pid_alive(int(m["pid"]))
            or e.is_symlink()
            or not e.is_dir()
            or not has_marker(e)
        ):
            continue
        shutil.rmtree(e, ignore_errors=True)
        removed.append(e)
    return removed


def _oserror(what: str, path: Path, exc: OSError) -> ConfigError:
    reason = exc.strerror or str(exc)
    if exc.errno == errno.ENAMETOOLONG:
        reason = "file name too long"
    return ConfigError(f"out: cannot {what} {path}: {reason}")


def check_out(out: Path, overwrite: bool) -> Path:
    """Every objection to writing a run directory at ``out``, before anything runs. Returns the absolute path."""
    p = _abs(out)
    try:
        why = forbidden_reason(p)
    except OSError as exc:  # e.g. a name longer than the filesystem allows
        raise _oserror("create", p, exc) from None
    if why:
        raise ConfigError(f"out: {out} {why}; expected a new directory (or a run directory mj-saferl wrote)")
    try:
        exists = p.exists()
        if exists and not p.is_dir():
            raise ConfigError(f"out: {out} exists and is not a directory, expected a new or empty directory")
        if exists and any(p.iterdir()):
            if not overwrite:
                raise ConfigError(
                    f"out: {out} exists and is not empty, expected a new or empty directory "
                    "(or overwrite=True for a run directory mj-saferl wrote)"
                )
            why = replaceable_reason(p)
            if why:
                raise ConfigError(f"out: {out} {why}; refusing to replace it even with overwrite=True")
    except OSError as exc:
        raise _oserror("create", p, exc) from None
    return p


def prepare_out(out: Path, overwrite: bool) -> Path:
    """Check ``out``, create and mark the temporary directory beside it; return the temporary directory."""
    p = check_out(out, overwrite)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _oserror("create", p.parent, exc) from None
    clean_stale(p.parent, p.name)
    tmp = p.parent / f".{p.name}.incomplete-{os.getpid()}"
    assert tmp != p and tmp.parent == p.parent
    try:
        if tmp.exists() and not tmp.is_symlink() and has_marker(tmp):
            shutil.rmtree(tmp)  # our own process's leftover (a previous run in this process)
        tmp.mkdir()
        write_marker(tmp)
    except OSError as exc:
        raise _oserror("create", tmp, exc) from None
    return tmp


def finish_out(tmp: Path, out: Path, overwrite: bool) -> None:
    """Move the complete ``tmp`` to ``out``. An existing ``out`` is checked again (it may have changed while
    the episode ran); a run directory this tool wrote is moved aside, replaced, then deleted."""
    p = check_out(out, overwrite)
    aside = None
    if p.exists() and any(p.iterdir()):
        aside = p.parent / f".{p.name}.replaced-{os.getpid()}"
        os.replace(p, aside)
    os.replace(tmp, p)  # an empty directory at p is replaced atomically
    if aside is not None:
        shutil.rmtree(aside)
