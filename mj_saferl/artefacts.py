"""Writing artefacts: strict JSON, and every file under a temporary name beside it, renamed when complete.

A writer that fails (disk full, a file-size limit, an encoder that exits non-zero) raises
:class:`WriteError` naming the file and the reason; the temporary file is removed, so a half-written
artefact never appears under its final name.
"""

from __future__ import annotations

import json
import math
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np


class WriteError(OSError):
    """An artefact could not be written completely (its partial file was removed)."""


def json_safe(x):
    """Strict-JSON form: non-finite floats become None (null), NumPy scalars and arrays become Python."""
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    return x


def dumps(obj) -> str:
    """Strict JSON text (never NaN / Infinity), indented, with a final newline."""
    return json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n"


def partial_name(path: Path) -> Path:
    """The temporary name of ``path`` while it is written: beside it, hidden, same extension (writers pick
    the format by it)."""
    path = Path(path)
    return path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")


def _reason(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


@contextmanager
def atomic_path(path: str | Path, check=None) -> Iterator[Path]:
    """Yield a temporary path to write ``path`` through; when the block ends without an exception, the file
    must exist and be non-empty (and pass ``check(tmp_path)``, which raises or returns an error string), then
    it is renamed to ``path``. On any failure the temporary file is removed and :class:`WriteError` raised
    (KeyboardInterrupt and SystemExit pass through, after the clean-up)."""
    path = Path(path)
    tmp = partial_name(path)
    try:
        yield tmp
        if not tmp.is_file() or tmp.stat().st_size == 0:
            what = "an empty file" if tmp.exists() else "no file"
            raise WriteError(f"cannot write {path}: the writer produced {what}")
        if check is not None:
            problem = check(tmp)
            if problem:
                raise WriteError(f"cannot write {path}: {problem}")
        os.replace(tmp, path)
    except WriteError:
        _remove(tmp)
        raise
    except (KeyboardInterrupt, SystemExit):
        _remove(tmp)
        raise
    except Exception as exc:
        _remove(tmp)
        raise WriteError(f"cannot write {path}: {_reason(exc)}") from exc


def _remove(p: Path) -> None:
    try:
        p.unlink(missing_ok=True)
    except OSError:
        pass


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (temporary name, flushed and closed, then renamed)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
    return path


def write_json(path: str | Path, obj) -> Path:
    return write_text(path, dumps(obj))


def mp4_problem(path: Path) -> str | None:
    """Why ``path`` is not a complete MP4 (None if it is): its top-level boxes must tile the file exactly
    and include ftyp, moov (the index a player needs) and mdat."""
    try:
        size = os.path.getsize(path)
        seen = set()
        with open(path, "rb") as fh:
            pos = 0
            while pos < size:
                fh.seek(pos)
                head = fh.read(8)
                if len(head) < 8:
                    return f"truncated MP4 box header at byte {pos}"
                n = int.from_bytes(head[:4], "big")
                kind = head[4:8].decode("latin-1")
                if n == 1:
                    ext = fh.read(8)
                    if len(ext) < 8:
                        return f"truncated MP4 box header at byte {pos}"
                    n = int.from_bytes(ext, "big")
                elif n == 0:
                    n = size - pos
                if n < 8 or pos + n > size:
                    return f"MP4 box {kind!r} at byte {pos} runs past the end of the file ({size} bytes)"
                seen.add(kind)
                pos += n
    except OSError as exc:
        return f"cannot read it back ({_reason(exc)})"
    missing = [b for b in ("ftyp", "moov", "mdat") if b not in seen]
    if missing:
        return f"the encoder's output has no {', '.join(missing)} box (not a playable MP4)"
    return None


def png_problem(path: Path) -> str | None:
    """Why ``path`` is not a complete PNG (None if it is): signature, then chunks ending in IEND."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        return f"cannot read it back ({_reason(exc)})"
    if not data.startswith(b"\x89PNG\r\n\x1a\n"):
        return "not a PNG file"
    if not data.endswith(b"IEND\xaeB`\x82"):
        return "truncated PNG (no IEND chunk)"
    return None
