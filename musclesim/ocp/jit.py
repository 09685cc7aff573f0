"""casadi JIT options: compile a Function (and its derivatives) with the system C compiler."""

from __future__ import annotations

import shutil
import tempfile


def have_compiler() -> bool:
    """Whether a C compiler for casadi's 'shell' JIT is on PATH."""
    return shutil.which("gcc") is not None or shutil.which("cc") is not None


def jit_options(flags: tuple[str, ...] = ("-O1",)) -> dict:
    """Function options for JIT compilation, derivatives included; sources and objects go to the
    temporary directory and are removed after loading (nothing is left in the working folder)."""
    jit = {"jit": True, "compiler": "shell", "jit_cleanup": True,
           "jit_options": {"flags": list(flags), "directory": tempfile.gettempdir() + "/",
                           "cleanup": True}}
    return {**jit, "der_options": dict(jit)}
