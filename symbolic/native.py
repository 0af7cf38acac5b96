"""Build and run ``ospnn-derive``, the native component that runs Pinocchio on CasADi symbols.

PyPI's ``pin`` has no ``pinocchio.casadi`` module, but its wheel ships Pinocchio's headers and
the ``casadi`` wheel ships CasADi's C++ headers, Eigen and ``libcasadi``. This module compiles
the small C++ program in ``symbolic/native/`` against exactly the installed wheels (one
translation unit per algorithm group, in parallel), caches the binary under a key made of the
sources, flags, compiler and wheel versions, and runs it to write serialized CasADi Functions
(each dynamics Function twice: with the robot's inertial parameters as constants, and with
them as a symbolic input; see :func:`run_derive`).

Pipeline: :func:`toolchain` (locate headers and libraries) -> :func:`ensure_built` (compile,
link, cache) -> :func:`run_derive` (run on a URDF).
"""

from __future__ import annotations

import concurrent.futures
import importlib.metadata
import json
import os
import resource
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

from ospnn.core import progress
from ospnn.core.cache import building_entry, cache_root, content_key, single_builder, verify_manifest, write_manifest
from ospnn.core.errors import OspnnError

SOURCE_DIR = Path(__file__).parent / "native"
TRANSLATION_UNITS = (
    # heaviest first, so the two cores finish together
    "derive_coriolis.cpp",
    "derive_inertia.cpp",
    "derive_aba.cpp",
    "derive_kinematics.cpp",
    "derive_gravity_rnea.cpp",
    "derive_main.cpp",
    "derive_common.cpp",
)
BINARY = "ospnn-derive"
# Compile definitions that Pinocchio's CMake config supplies and a hand build must give.
DEFINES = (
    "BOOST_MPL_LIMIT_LIST_SIZE=30",
    "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "BOOST_FUSION_INVOKE_MAX_ARITY=12",
    "PINOCCHIO_WITH_URDFDOM",
)
OPT_FLAGS = ("-std=c++17", "-O1", "-w")


class NativeBuildError(OspnnError, RuntimeError):
    """The native component could not be built or does not match the installed wheels."""


@dataclass(frozen=True)
class Toolchain:
    """Where the installed wheels keep what the native build needs."""

    pin_version: str
    casadi_version: str
    urdfdom_headers_version: str
    include_dirs: tuple[Path, ...]
    library_dirs: tuple[Path, ...]
    libraries: tuple[str, ...]
    compiler: str
    compiler_version: str


def _distribution_root(name: str) -> tuple[str, Path]:
    try:
        dist = importlib.metadata.distribution(name)
    except importlib.metadata.PackageNotFoundError as exc:
        raise NativeBuildError(
            f"the Python package '{name}' is not installed; install the project "
            "(make setup, or pip install -e .) so the pinned wheels are present"
        ) from exc
    return dist.version, Path(dist.locate_file(""))


def toolchain() -> Toolchain:
    """Locate Pinocchio's, CasADi's, Eigen's and urdfdom's headers and libraries."""
    pin_version, site = _distribution_root("pin")
    casadi_version, _ = _distribution_root("casadi")
    urdf_version, _ = _distribution_root("cmeel-urdfdom-headers")
    prefix = site / "cmeel.prefix"
    casadi_dir = site / "casadi"
    needed = {
        "Pinocchio headers (wheel 'pin')": prefix / "include" / "pinocchio" / "autodiff" / "casadi.hpp",
        "urdfdom headers (wheel 'cmeel-urdfdom-headers')": prefix / "include" / "urdfdom_headers",
        "CasADi C++ headers (wheel 'casadi')": casadi_dir / "include" / "casadi" / "casadi.hpp",
        "Eigen headers (wheel 'casadi')": casadi_dir / "include" / "eigen3" / "Eigen",
        "libcasadi (wheel 'casadi')": casadi_dir / "libcasadi.so",
        "libpinocchio_parsers (wheel 'libpinocchio')": prefix / "lib" / "libpinocchio_parsers.so",
    }
    missing = [f"{what}: {path}" for what, path in needed.items() if not path.exists()]
    if missing:
        raise NativeBuildError("the native build is missing:\n  " + "\n  ".join(missing))
    compiler = os.environ.get("CXX", "g++")
    try:
        version = subprocess.run(
            [compiler, "--version"], capture_output=True, text=True, check=True
        ).stdout.splitlines()[0]
    except (OSError, subprocess.CalledProcessError) as exc:
        raise NativeBuildError(
            f"no working C++ compiler '{compiler}' (set CXX, or apt-get install g++)"
        ) from exc
    return Toolchain(
        pin_version=pin_version,
        casadi_version=casadi_version,
        urdfdom_headers_version=urdf_version,
        include_dirs=(
            prefix / "include",
            prefix / "include" / "urdfdom_headers",
            casadi_dir / "include",
            casadi_dir / "include" / "eigen3",
        ),
        library_dirs=(prefix / "lib", casadi_dir),
        libraries=("pinocchio_parsers", "pinocchio_default", "casadi"),
        compiler=compiler,
        compiler_version=version,
    )


def _compile_flags(tc: Toolchain) -> list[str]:
    major, minor, patch = (tc.urdfdom_headers_version.split(".") + ["0", "0"])[:3]
    defines = list(DEFINES) + [
        f"PINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION={major}",
        f"PINOCCHIO_URDFDOM_HEADERS_MINOR_VERSION={minor}",
        f"PINOCCHIO_URDFDOM_HEADERS_PATCH_VERSION={patch}",
    ]
    return [*OPT_FLAGS, *(f"-D{d}" for d in defines), *(f"-I{p}" for p in tc.include_dirs)]


def build_key(tc: Toolchain) -> str:
    """Key of the native binary: sources, flags, compiler and wheel versions."""
    sources = {p.name: p.read_bytes().decode() for p in sorted(SOURCE_DIR.iterdir()) if p.is_file()}
    return content_key(
        sources, _compile_flags(tc), tc.compiler_version, tc.pin_version, tc.casadi_version
    )


def ensure_built(jobs: int | None = None) -> Path:
    """Return the path of a built ``ospnn-derive``, compiling it first when not cached.

    A cold build compiles seven translation units (a few minutes and a few GB of memory per
    compiler process); progress goes to standard error. ``jobs`` defaults to the core count.
    """
    tc = toolchain()
    entry = cache_root() / "native" / build_key(tc)
    if verify_manifest(entry) is not None:
        return entry / BINARY
    with single_builder(entry, "the native component") as needed:
        if not needed:
            return entry / BINARY
        flags = _compile_flags(tc)
        jobs = jobs or os.cpu_count() or 1
        progress.report(
            f"building the native Pinocchio/CasADi component ({len(TRANSLATION_UNITS)} units, "
            f"{jobs} in parallel, pin {tc.pin_version}, casadi {tc.casadi_version}) into {entry}"
        )
        start = time.perf_counter()
        with building_entry(entry) as tmp:
            def compile_one(name: str) -> tuple[str, float]:
                t0 = time.perf_counter()
                cmd = [tc.compiler, *flags, "-c", str(SOURCE_DIR / name), "-o", str(tmp / (name + ".o"))]
                done = subprocess.run(cmd, capture_output=True, text=True)
                if done.returncode != 0:
                    raise NativeBuildError(
                        f"compiling {name} failed:\n{' '.join(cmd)}\n{done.stderr[-4000:]}"
                    )
                return name, time.perf_counter() - t0

            with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as pool:
                futures = [pool.submit(compile_one, name) for name in TRANSLATION_UNITS]
                for count, future in enumerate(concurrent.futures.as_completed(futures), 1):
                    name, seconds = future.result()
                    progress.report(
                        f"  [{count}/{len(TRANSLATION_UNITS)}] {name} compiled in {seconds:.0f} s"
                    )
            link = [
                tc.compiler,
                *(str(tmp / (name + ".o")) for name in TRANSLATION_UNITS),
                "-o",
                str(tmp / BINARY),
                *(f"-L{p}" for p in tc.library_dirs),
                *(f"-Wl,-rpath,{p}" for p in tc.library_dirs),
                *(f"-l{lib}" for lib in tc.libraries),
            ]
            done = subprocess.run(link, capture_output=True, text=True)
            if done.returncode != 0:
                raise NativeBuildError(f"linking {BINARY} failed:\n{' '.join(link)}\n{done.stderr[-4000:]}")
            for obj in tmp.glob("*.o"):
                obj.unlink()
            versions = _binary_versions(tmp / BINARY)
            if versions != {"pinocchio": tc.pin_version, "casadi": tc.casadi_version}:
                raise NativeBuildError(
                    f"{BINARY} reports {versions}, but the installed wheels are pin "
                    f"{tc.pin_version} and casadi {tc.casadi_version}"
                )
            wall = time.perf_counter() - start
            # ru_maxrss of children is the largest resident set of any compiler process (KiB).
            peak_mib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
            write_manifest(
                tmp,
                {
                    "build_seconds": wall,
                    "peak_child_rss_mib": peak_mib,
                    "jobs": jobs,
                    "compile_flags": flags,
                    "compiler": tc.compiler_version,
                    "versions": versions,
                },
            )
        progress.report(f"native component built in {wall:.0f} s (peak compiler memory {peak_mib:.0f} MiB)")
    return entry / BINARY


def build_info() -> dict:
    """The manifest of the cached native build (timings, flags, versions); builds if needed."""
    binary = ensure_built()
    return json.loads((binary.parent / "manifest.json").read_text())


def _binary_versions(binary: Path) -> dict:
    out = subprocess.run([str(binary), "--version"], capture_output=True, text=True, check=True).stdout
    return dict(line.split(" ", 1) for line in out.strip().splitlines())


def run_derive(urdf: Path, frame: str, armature: list[float], out_dir: Path,
               locked_joints: tuple[tuple[str, float], ...] = ()) -> None:
    """Run the native component: write its serialized Functions as ``<name>.casadi`` files.

    M, C, g, rnea, aba with the URDF's inertias and ``armature`` (kg m^2, shape (nv,)) as
    constants; M_p, C_p, g_p, rnea_p, aba_p, the same algorithms with those as the last input
    ``pi`` (10 dynamic parameters per body in Pinocchio's ``toDynamicParameters`` order, then
    nv armatures); fk, J, Jdot of ``frame``. ``locked_joints`` ((name, position) pairs) are
    removed first with ``pinocchio::buildReducedModel`` (``--lock``), as
    :func:`ospnn.symbolic.description.load_description` does with ``pin.buildReducedModel``, so
    ``armature`` has one value per free joint.
    """
    binary = ensure_built()
    cmd = [
        str(binary),
        "--urdf", str(urdf),
        "--frame", frame,
        "--armature", ",".join(repr(float(a)) for a in armature),
        *(("--lock", ",".join(f"{name}={float(value)!r}" for name, value in locked_joints))
          if locked_joints else ()),
        "--out", str(out_dir),
    ]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        message = done.stderr.strip() or f"exit status {done.returncode}"
        raise NativeBuildError(f"{BINARY} failed on {urdf}: {message}")

