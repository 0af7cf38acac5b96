"""Code generation as an explicit pipeline: describe -> generate -> build -> load.

``describe`` is the caller's: a list of CasADi Functions (and any hand-written C that drives
them). :func:`build_library` generates C with CasADi's CodeGenerator into a build folder in the
cache named by a hash of the serialized Functions, the extra sources, the compiler and its
flags, compiles it with ``gcc -O3`` into a shared library and records the flags and timings in
the folder's ``manifest.json``. A warm call finds the folder intact and compiles nothing.
:func:`load_library` opens the result with ctypes. The generated sources stay in the folder
for anyone to read.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from ospnn.core import progress
from ospnn.core.cache import building_entry, cache_root, content_key, verify_manifest, write_manifest

GENERATED = "ospnn_generated"  # ospnn_generated.c / .h
LIBRARY = "libospnn.so"
CFLAGS = ("-O3", "-fPIC", "-shared", "-std=c99")


class CodegenError(RuntimeError):
    """Generated code failed to compile or load."""


@dataclass(frozen=True)
class BuiltLibrary:
    """A compiled library in its build folder, with how it was made."""

    folder: Path
    library: Path
    compiled: bool
    """True when this call compiled it, False when the cache served it."""
    manifest: dict


def _compiler() -> tuple[str, str]:
    cc = os.environ.get("CC", "gcc")
    try:
        version = subprocess.run([cc, "--version"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        raise CodegenError(f"no working C compiler '{cc}' (set CC, or apt-get install gcc)") from exc
    return cc, version.splitlines()[0]


def build_library(name: str, functions: list[ca.Function], extra_sources: list[Path] = ()) -> BuiltLibrary:
    """Generate C for ``functions``, compile it with ``extra_sources``, cache by content."""
    cc, cc_version = _compiler()
    sources = {Path(p).name: Path(p).read_text() for p in extra_sources}
    key = content_key(
        name, [f.serialize() for f in functions], sources, CFLAGS, cc_version, ca.__version__
    )
    folder = cache_root() / "codegen" / f"{name}-{key}"
    manifest = verify_manifest(folder)
    if manifest is not None:
        return BuiltLibrary(folder, folder / LIBRARY, False, manifest)
    with building_entry(folder) as tmp:
        t0 = time.perf_counter()
        gen = ca.CodeGenerator(f"{GENERATED}.c", {"with_header": True})
        for f in functions:
            gen.add(f)
        gen.generate(str(tmp) + os.sep)
        for src in extra_sources:
            shutil.copy(src, tmp / Path(src).name)
        t_gen = time.perf_counter() - t0
        c_files = [f"{GENERATED}.c", *(Path(p).name for p in extra_sources if str(p).endswith(".c"))]
        size_kb = sum((tmp / c).stat().st_size for c in c_files) / 1024
        cmd = [cc, *CFLAGS, *c_files, "-o", LIBRARY, "-lm"]
        with progress.step(f"compiling {name} ({size_kb:.0f} kB of C) with {' '.join(CFLAGS)}"):
            t1 = time.perf_counter()
            done = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
            t_cc = time.perf_counter() - t1
        if done.returncode != 0:
            raise CodegenError(f"compiling {name} failed:\n{' '.join(cmd)}\n{done.stderr[-4000:]}")
        manifest = {
            "name": name,
            "functions": [f.name() for f in functions],
            "command": cmd,
            "compiler": cc_version,
            "casadi": ca.__version__,
            "generate_seconds": t_gen,
            "compile_seconds": t_cc,
            "c_kilobytes": size_kb,
        }
        write_manifest(tmp, manifest)
    manifest = verify_manifest(folder)
    return BuiltLibrary(folder, folder / LIBRARY, True, manifest)


def load_library(built: BuiltLibrary) -> ctypes.CDLL:
    """Open a built library with ctypes."""
    try:
        return ctypes.CDLL(str(built.library))
    except OSError as exc:
        raise CodegenError(f"cannot load {built.library}: {exc}") from exc
