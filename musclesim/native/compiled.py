"""Optional C compilation of casadi Functions (code generation + the system C compiler).

casadi evaluates a Function in its virtual machine (VM) by default: an interpreter over the
expression graph, about 4 ns per elementary operation. ``Function.generate`` writes the same graph
as plain C; compiled with ``gcc -O2`` it runs 5–15× faster (issue 5; numbers in
``benchmarks/run.py``). :func:`compile_function` does that once and caches the shared library:

* the C source is generated in memory (``CodeGenerator.dump``) and hashed together with the
  compiler command, so an unchanged graph is compiled once per machine, not once per process;
* the library is built under a temporary name and moved into place atomically, so concurrent
  processes (other developers' solves, dask workers) never load a half-written file;
* anything that goes wrong (no compiler, a compiler error, a library that does not load) is
  logged and the VM Function is returned instead, unless ``required=True``.

The cache lives in ``$MUSCLESIM_CACHE`` (default ``~/.cache/musclesim``); ``$MUSCLESIM_CC``
overrides the compiler (default ``gcc``, or ``$CC``), and ``MUSCLESIM_COMPILE=0`` turns
compilation off globally (everything then runs in the VM, with identical results to round-off).
The generated code evaluates the same operations in the same order as the VM, so results agree
to the last bits (the tests check 1e-12).
"""

from __future__ import annotations

import atexit
import hashlib
import logging
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

log = logging.getLogger("musclesim.native.compiled")

DEFAULT_FLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-shared")


def cache_dir() -> Path:
    """Directory of the compiled libraries (created on demand)."""
    root = os.environ.get("MUSCLESIM_CACHE")
    path = Path(root) if root else Path.home() / ".cache" / "musclesim"
    return path / "casadi-c"


def compiler() -> str | None:
    """The C compiler command, or None if none is available."""
    cc = os.environ.get("MUSCLESIM_CC") or os.environ.get("CC") or "gcc"
    return shutil.which(cc)


def cpu_key() -> str:
    """CPU model and feature flags: part of the cache key of ``-march=native`` builds, so that a
    cache shared between machines never serves one CPU's code to another."""
    try:
        text = Path("/proc/cpuinfo").read_text().splitlines()
        return "\n".join([ln for ln in text if ln.startswith(("model name", "flags"))][:2])
    except OSError:
        import platform

        return platform.processor() or platform.machine()


def compilation_enabled() -> bool:
    """False when ``MUSCLESIM_COMPILE=0`` or no C compiler is found."""
    if os.environ.get("MUSCLESIM_COMPILE", "1").strip().lower() in ("0", "false", "no", "off"):
        return False
    return compiler() is not None


def _source(fn: Any, name: str) -> str:
    import casadi as ca

    cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    cg.add(fn)
    return cg.dump()


def _run_parallel(cmds: list[list[str]], cc: str, scratch: Path) -> None:
    """Run the compile commands, as many at once as the machine has cores (each registered so
    that an exiting process can stop it, :func:`_stop_compilers`)."""
    jobs = max(1, os.cpu_count() or 1)
    pending, running = list(cmds), []
    try:
        while pending or running:
            while pending and len(running) < jobs:
                running.append(_spawn(pending.pop(0), scratch))
            proc = running.pop(0)
            _, err = proc.communicate()
            with _RUNNING_LOCK:
                _RUNNING.pop(proc, None)
            if proc.returncode != 0:
                raise RuntimeError(f"{cc} failed: {err.strip()[:2000]}")
    finally:
        for other in running:
            _kill(other)
            with _RUNNING_LOCK:
                _RUNNING.pop(other, None)


def library_path(src: str | Sequence[tuple[str, tuple[str, ...]]], name: str, *,
                 flags: tuple[str, ...] = DEFAULT_FLAGS, key_extra: str = "",
                 link_flags: tuple[str, ...] = ("-shared",)) -> Path:
    """Where :func:`build_library` caches the library of these arguments (it may not exist)."""
    cc = compiler() or ""
    parts = [(src, flags)] if isinstance(src, str) else [(s, tuple(f)) for s, f in src]
    key_items = [cc, key_extra] + (["one-step"] if isinstance(src, str) else list(link_flags))
    for s_, f_ in parts:
        key_items += [s_, *f_, "\1"]
    key = hashlib.sha256("\0".join(key_items).encode()).hexdigest()
    if isinstance(src, str):  # the key of libraries cached before parts existed
        key = hashlib.sha256("\0".join([src, cc, *flags, key_extra]).encode()).hexdigest()
    return cache_dir() / f"{name}_{key[:20]}.so"


_BACKGROUND: dict[Path, threading.Thread] = {}
#: compiler processes running now and their scratch folders (killed and removed at exit)
_RUNNING: dict[subprocess.Popen, Path] = {}
_RUNNING_LOCK = threading.Lock()


def build_in_background(src: str | Sequence[tuple[str, tuple[str, ...]]], name: str, *,
                        flags: tuple[str, ...] = DEFAULT_FLAGS, key_extra: str = "") -> Path:
    """Start :func:`build_library` on a daemon thread (once per library) and return the path
    the library will have; a later caller finds it with ``path.exists()``. A process that
    exits first kills the compiler and removes its scratch folder (:func:`_stop_compilers`):
    no partial library and no orphan compiler is left (the build renames a finished file into
    place)."""
    path = library_path(src, name, flags=flags, key_extra=key_extra)
    if path.exists() or (path in _BACKGROUND and _BACKGROUND[path].is_alive()):
        return path
    _stop_compilers_on_sigterm()

    def work() -> None:
        try:
            build_library(src, name, flags=flags, key_extra=key_extra)
        except Exception as exc:  # noqa: BLE001 - the fast build stays in use
            log.warning("background build of %s failed: %s", name, exc)

    thread = threading.Thread(target=work, name=f"build {name}", daemon=True)
    _BACKGROUND[path] = thread
    thread.start()
    return path


def background_builds() -> bool:
    """Whether a first use compiles a fast unoptimised library and builds the optimised one in
    the background (default); ``MUSCLESIM_BACKGROUND_BUILD=0`` waits for the optimised build
    instead (benchmarks that time a cold start); ``=fast`` uses the fast build only and never
    starts the optimised one (:func:`fast_builds_only`)."""
    return os.environ.get("MUSCLESIM_BACKGROUND_BUILD", "1") != "0"


def fast_builds_only() -> bool:
    """``MUSCLESIM_BACKGROUND_BUILD=fast``: a library not yet optimised on this machine is used
    as its fast unoptimised build for the whole process, and no optimised build is started (the
    test suite: most of its kernels run for a second, while each optimised build costs ~18 s of
    a core; the two builds give bit-identical results, tests/test_sweeps_builds.py). An
    optimised library already in the cache is still used."""
    return os.environ.get("MUSCLESIM_BACKGROUND_BUILD", "1").strip().lower() == "fast"


#: The quick first build of a library (:func:`build_staged`): ~1-3 s to compile, 3-4x slower.
FAST_FLAGS: tuple[str, ...] = ("-O0", "-fPIC", "-shared")
#: Sources larger than this (characters of C) keep their -O0 build and start no optimised one:
#: the multiple-shooting step Jacobian of gait10dof18musc on contact spheres is 25 MB of C,
#: compiled at -O0 in 96 s, while gcc -O2 on it held 9 GB of memory and had not finished after
#: 20 minutes (2-core EPYC, 24 GB); the same model's collocation blocks, 5 MB of C, build at -O1
#: in 53 s.
LARGE_SOURCE = 12_000_000


def build_staged(src: str | Sequence[tuple[str, tuple[str, ...]]], name: str, *,
                 flags: tuple[str, ...] = DEFAULT_FLAGS, key_extra: str = "",
                 quick: Sequence[tuple[str, tuple[str, ...]]] | None = None
                 ) -> tuple[Path, Path | None]:
    """(library to load now, path of the optimised library still being built or None).

    ``src``: one C source compiled with ``flags``, or (source, flags) parts
    (:func:`build_library`); ``quick``: the quick build's parts (default: ``src`` at
    :data:`FAST_FLAGS`). The optimised build when it is in the cache, when ``flags`` are the
    fast ones or when ``MUSCLESIM_BACKGROUND_BUILD=0`` (then compiled now); otherwise the
    quick build now and the optimised one on a background thread (none with
    ``MUSCLESIM_BACKGROUND_BUILD=fast``): the caller loads the first and swaps in the second
    once ``path.exists()``. Both builds must compute the same results (the callers compile
    with ``-ffp-contract=off`` or none of the flags that reorder arithmetic)."""
    if ((isinstance(src, str) and flags == FAST_FLAGS) or not background_builds()
            or library_path(src, name, flags=flags, key_extra=key_extra).exists()):
        return build_library(src, name, flags=flags, key_extra=key_extra), None
    if quick is None:
        lib = build_library(src, name, flags=FAST_FLAGS, key_extra=key_extra)
    else:
        lib = build_library(quick, name, key_extra=key_extra)
    if fast_builds_only():
        return lib, None
    size = len(src) if isinstance(src, str) else sum(len(part) for part, _ in src)
    if size > LARGE_SOURCE:
        log.info("%s: %.0f MB of C: the unoptimised build stays (an optimised build of a source "
                 "this large needs gigabytes of memory and many minutes)", name, size / 1e6)
        return lib, None
    upgrade = build_in_background(src, name, flags=flags, key_extra=key_extra)
    log.info("%s: using the unoptimised build while the optimised one compiles in the "
             "background (once per machine)", name)
    return lib, upgrade


def wait_for_background_builds(timeout: float | None = None) -> None:
    """Join the background builds started so far (tests, benchmarks)."""
    for thread in list(_BACKGROUND.values()):
        thread.join(timeout)


@atexit.register
def _stop_compilers() -> None:
    """At exit, kill compilers still running for background builds and remove their scratch
    folders (their daemon threads die with the process, their cleanup would never run)."""
    with _RUNNING_LOCK:
        running = list(_RUNNING.items())
    for proc, scratch in running:
        if proc.poll() is None:
            _kill(proc)
        shutil.rmtree(scratch, ignore_errors=True)


def _stop_compilers_on_sigterm() -> None:
    """Make a SIGTERM (``kill``, ``timeout``, a CI runner stopping a job) stop the background
    compilers too. Python's default SIGTERM ends the process without running atexit, and the
    compilers run in their own sessions (:func:`_spawn`), so they would go on alone: a 25 MB
    kernel at -O1 held 9 GB for minutes after its run was killed. Installed once, from the main
    thread, only where SIGTERM still has its default action; the handler stops the compilers
    and then ends the process by the default action, as before."""
    if threading.current_thread() is not threading.main_thread():
        return
    try:
        if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
            return

        def on_sigterm(signum: int, frame: Any) -> None:
            _stop_compilers()
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGTERM)

        signal.signal(signal.SIGTERM, on_sigterm)
    except (ValueError, OSError):  # no signals here (e.g. an embedded interpreter)
        return


def _spawn(cmd: list[str], scratch: Path) -> subprocess.Popen:
    """Start a compiler in its own process group (registered in _RUNNING), so that killing it
    also stops the cc1/as/ld it runs."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    with _RUNNING_LOCK:
        _RUNNING[proc] = scratch
    return proc


def _kill(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        proc.kill()
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        pass


def build_library(src: str | Sequence[tuple[str, tuple[str, ...]]], name: str, *,
                  flags: tuple[str, ...] = DEFAULT_FLAGS, key_extra: str = "",
                  link_flags: tuple[str, ...] = ("-shared",)) -> Path:
    """Compile C source into a shared library in the cache and return its path.

    ``src``: one C source, compiled and linked in one command with ``flags``; or a sequence of
    (source, compile flags) parts, each compiled to an object file (``-c -fPIC``) and then
    linked with ``link_flags`` — so that one part can use e.g. ``-ffast-math`` without the
    library being linked with it (gcc < 13 then adds crtfastmath.o, which turns on
    flush-to-zero for the whole process when the library is loaded).

    The cache key is the hash of the sources, the compiler, all flags and ``key_extra`` (e.g.
    the casadi version, or the CPU model for ``-march=native``); an existing library is reused.
    Raises RuntimeError (with the compiler's message) when compilation fails or is disabled.
    """
    if not compilation_enabled():
        raise RuntimeError("C compilation is disabled (MUSCLESIM_COMPILE=0) or no compiler")
    cc = compiler()
    assert cc is not None
    parts = [(src, flags)] if isinstance(src, str) else [(s, tuple(f)) for s, f in src]
    lib = library_path(src, name, flags=flags, key_extra=key_extra, link_flags=link_flags)
    d = lib.parent
    d.mkdir(parents=True, exist_ok=True)
    if lib.exists():
        return lib
    t0 = time.perf_counter()

    with tempfile.TemporaryDirectory(dir=d) as tmp:
        def run(cmd: list[str]) -> None:
            _run_parallel([cmd], cc, Path(tmp))

        out = Path(tmp) / "lib.so"
        files = []
        for k, (s_, _) in enumerate(parts):
            files.append(Path(tmp) / f"{name}_{k}.c")
            files[-1].write_text(s_)
        if isinstance(src, str):
            run([cc, *flags, "-o", str(out), str(files[0]), "-lm"])
        else:
            objs = [c_file.with_suffix(".o") for c_file in files]
            cmds = [[cc, "-c", "-fPIC", *f_, "-o", str(o), str(c_file)]
                    for (_, f_), c_file, o in zip(parts, files, objs, strict=True)]
            _run_parallel(cmds, cc, Path(tmp))
            run([cc, *link_flags, "-o", str(out), *map(str, objs), "-lm"])
        os.replace(out, lib)
    log.info("compiled %s (%d kB of C) in %.2f s -> %s", name,
             sum(len(s_) for s_, _ in parts) // 1000, time.perf_counter() - t0, lib)
    return lib


def compile_function(fn: Any, *, flags: tuple[str, ...] = DEFAULT_FLAGS,
                     required: bool = False) -> Any:
    """``fn`` as a compiled casadi external Function (cached), or ``fn`` itself on failure.

    Parameters
    ----------
    fn : casadi.Function to compile (any Function casadi can generate code for)
    flags : compiler flags (part of the cache key)
    required : raise instead of falling back to the VM Function

    The returned Function has the same name, inputs and outputs as ``fn``.
    """
    import casadi as ca

    if not compilation_enabled():
        if required:
            raise RuntimeError("C compilation is disabled (MUSCLESIM_COMPILE=0) or no compiler")
        log.info("no C compilation for %s: running in the casadi VM", fn.name())
        return fn
    name = fn.name()
    try:
        lib = build_library(_source(fn, name), name, flags=flags, key_extra=ca.__version__)
        return ca.external(name, str(lib))
    except Exception as exc:  # noqa: BLE001 - any failure falls back to the VM
        if required:
            raise
        log.warning("C compilation of %s failed (%s: %s); using the casadi VM", name,
                    type(exc).__name__, exc)
        return fn
