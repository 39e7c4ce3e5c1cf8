"""Files that are never half written: write to a temp file in the same folder, then rename."""
from __future__ import annotations

import os
import secrets
from pathlib import Path

TMP_SUFFIX = ".tmp"          # atomic_write's temp files: ".<name>.<random>.tmp"


def atomic_write(path: Path, data: bytes, durable: bool = False) -> None:
    """Write to a temp file in the same folder, then rename: never half a file.

    The rename is atomic against a killed process; `durable` also fsyncs (power loss). The
    temp file is created with mode 0666 filtered by the process umask, like any new file.
    """
    path = Path(path)
    tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}{TMP_SUFFIX}"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            if durable:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def remove_temp_files(d: Path) -> list:
    """Temp files a killed process left behind (never renamed into place, so never read)."""
    gone = []
    if d.is_dir():
        for p in d.glob(".*" + TMP_SUFFIX):
            p.unlink(missing_ok=True)
            gone.append(p)
    return gone
