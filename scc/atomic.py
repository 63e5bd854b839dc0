"""Files replaced atomically: a reader, or a crash, sees the old file or the whole new one.

The new content goes to a temporary file in the same directory (a name of its own, so that
several processes writing the same file at once, as they do the plant cache, never share one),
is flushed to disk, then renamed over the target. A private file (keys, credentials) is created
with mode 0600, so it is never readable by others, not even in between.
"""
from __future__ import annotations

import os
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO


def replace_file(path: Path | str, write: Callable[[BinaryIO], object], *, private: bool = False) -> None:
    """Replace ``path`` with what ``write`` writes to the binary file it is given."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600 if private else 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: Path | str, text: str, *, private: bool = False) -> None:
    """Replace ``path`` with ``text`` (UTF-8)."""
    data = text.encode("utf-8")
    replace_file(path, lambda f: f.write(data), private=private)
