"""Compile small CasADi Functions to C once and reuse the shared library.

The MPC's derivatives are written per stage (one interval of the horizon) and mapped; only those
stage functions are compiled, so the C file stays small (hundreds of kB, a few seconds of ``cc``)
instead of the 30 inlined copies that compiling the expanded NLP produces.

Libraries are cached by the SHA-256 of the generated C source and the compiler flags, in
``$GHMPC_CACHE_DIR`` or ``~/.cache/ghmpc/codegen``; two processes that compile the same source
race harmlessly (each writes a temporary file and renames it into place). Without a working C
compiler the Functions are returned unchanged (interpreted) and the caller is told so.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

log = logging.getLogger(__name__)

FLAGS = ("-O2", "-fPIC", "-shared")


def cache_dir() -> Path:
    """Folder of the compiled libraries (created on demand)."""
    env = os.environ.get("GHMPC_CACHE_DIR")
    base = Path(env) if env else Path.home() / ".cache" / "ghmpc"
    return base / "codegen"


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC``, else the first of cc, gcc, clang on the PATH."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return cand
    return None


def compile_functions(funcs: list[ca.Function], name: str) -> tuple[list[ca.Function], str]:
    """Compiled equivalents of ``funcs`` (same names and signatures) and a one-line note.

    Returns the input Functions unchanged when no compiler is available or compiling fails;
    the note then says why, for the run's log and report.
    """
    cc = find_compiler()
    if cc is None:
        return funcs, "interpreted (no C compiler found; set CC)"
    with tempfile.TemporaryDirectory(prefix="ghmpc-cg-") as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in funcs:
            gen.add(f)
        gen.generate(tmp + os.sep)
        src = Path(tmp) / f"{name}.c"
        code = src.read_bytes()
        key = hashlib.sha256(code + " ".join((cc,) + FLAGS).encode()).hexdigest()[:20]
        folder = cache_dir()
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:  # an unwritable home: a per-user temporary cache instead
            folder = Path(tempfile.gettempdir()) / f"ghmpc-codegen-{os.getuid()}"
            folder.mkdir(parents=True, exist_ok=True)
        target = folder / f"{name}-{key}.so"
        error = ""
        for _attempt in (1, 2):  # a damaged library in the cache is built again once
            failed = "" if target.exists() else _compile(cc, src, target)
            if failed:
                log.warning("compiling %s failed, using interpreted functions: %s", name,
                            failed[:300])
                return funcs, f"interpreted (compiling failed: {failed[:120]})"
            try:
                return [ca.external(f.name(), str(target)) for f in funcs], \
                    f"compiled ({target.name})"
            except RuntimeError as exc:
                target.unlink(missing_ok=True)
                error = str(exc)
        return funcs, f"interpreted (loading failed: {error[:120]})"


def _compile(cc: str, src: Path, target: Path) -> str:
    """Compile ``src`` into ``target`` atomically; the error text, or "" on success."""
    part = target.with_suffix(f".{os.getpid()}.tmp")
    try:
        subprocess.run([cc, *FLAGS, str(src), "-o", str(part), "-lm"], check=True,
                       capture_output=True, text=True, timeout=600)
        os.replace(part, target)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired, OSError) as exc:
        part.unlink(missing_ok=True)
        return (getattr(exc, "stderr", "") or str(exc)).strip() or type(exc).__name__
    return ""


__all__ = ["cache_dir", "compile_functions", "find_compiler"]
