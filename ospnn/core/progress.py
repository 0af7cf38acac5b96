"""Progress lines for long work (native builds, code generation, compilation, simulation).

Lines go to standard error so that ``--json`` output on standard output stays clean. Set
``OSPNN_QUIET=1`` to silence them.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from typing import Iterator


def report(message: str) -> None:
    """Print one progress line to standard error."""
    if os.environ.get("OSPNN_QUIET") != "1":
        print(f"[ospnn] {message}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def step(message: str) -> Iterator[None]:
    """Report ``message ...`` before a step and ``message: done in N s`` after it."""
    report(f"{message} ...")
    start = time.perf_counter()
    yield
    report(f"{message}: done in {time.perf_counter() - start:.1f} s")
