"""Files that other processes read while this one may be writing them."""

from __future__ import annotations

import os
from pathlib import Path


def write_text_atomic(path: Path, text: str) -> None:
    """``text`` into ``path`` under another name first, then renamed: a
    reader (a test polling for the file, ``auvhunt status``, a study's
    dashboard) finds the old file or the whole new one, never a part."""
    part = path.with_name(f"{path.name}.{os.getpid()}.part")
    try:
        part.write_text(text, encoding="utf-8")
        os.replace(part, path)
    finally:
        part.unlink(missing_ok=True)
