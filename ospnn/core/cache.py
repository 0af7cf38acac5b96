"""The on-disk cache shared by every stage: where it is, content keys, atomic writes.

Everything ospnn generates (the native derivation tool, derived CasADi Functions, generated C,
compiled libraries, simulation results) lives under one cache folder, in entries named by a
hash of everything that determines their content. An entry is built in a temporary sibling
folder and renamed into place, so a crash never leaves a partial entry behind.

The folder is ``$OSPNN_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/ospnn`` (default
``~/.cache/ospnn``).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator


def cache_root() -> Path:
    """Return the cache folder (created when missing)."""
    env = os.environ.get("OSPNN_CACHE_DIR")
    if env:
        root = Path(env)
    else:
        root = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "ospnn"
    root.mkdir(parents=True, exist_ok=True)
    return root


def content_key(*parts: object) -> str:
    """Hash any JSON-serialisable parts (bytes are hashed raw) into a 16-hex-digit key."""
    digest = hashlib.sha256()
    for part in parts:
        if isinstance(part, bytes):
            data = part
        else:
            data = json.dumps(part, sort_keys=True, default=str).encode()
        digest.update(len(data).to_bytes(8, "little"))
        digest.update(data)
    return digest.hexdigest()[:16]


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@contextlib.contextmanager
def building_entry(final: Path) -> Iterator[Path]:
    """Yield a temporary folder to fill; on success rename it to ``final`` atomically.

    If ``final`` appeared meanwhile (another process built it) the new copy is discarded.
    On any exception the temporary folder is removed and ``final`` is left untouched.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=final.name + ".tmp-", dir=final.parent))
    try:
        yield tmp
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write a file so that readers see either the old content or the whole new content."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".tmp-", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the usual file mode
        with os.fdopen(fd, "wb") as handle:
            handle.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_manifest(folder: Path, info: dict) -> None:
    """Record the SHA-256 of every file in ``folder`` plus ``info`` in ``manifest.json``."""
    files = {
        p.name: file_digest(p)
        for p in sorted(Path(folder).iterdir())
        if p.is_file() and p.name != "manifest.json"
    }
    write_atomic(Path(folder) / "manifest.json", json.dumps({"files": files, **info}, indent=2))


def verify_manifest(folder: Path) -> dict | None:
    """Return the manifest if every listed file is present and intact, else ``None``."""
    try:
        manifest = json.loads((Path(folder) / "manifest.json").read_text())
        for name, digest in manifest["files"].items():
            if file_digest(Path(folder) / name) != digest:
                return None
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return manifest
