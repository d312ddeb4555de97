"""The compiled per-sample kernels, made in a child process before a campaign flies them.

Compiling the drivers (:func:`ftfc.loop.batch.run_batch`, the JSBSim driver's
:func:`ftfc.loop.jsbsim.advance_held` and the step's entry points) takes about 50 s for the
batch driver and 40 s for the JSBSim driver (2026-12-24), and 400-500 MiB of LLVM's memory
(measured 2026-12-22), once per source version (:mod:`ftfc.core.jit` keeps them on disk).
A process that compiles and then flies keeps that memory as its floor: a 10,000-run linear
campaign with a cold cache peaked at 1,088 MiB against 610 MiB with the kernels loaded
(measured 2026-12-22). :func:`prepare_kernels` therefore compiles what a campaign needs in a
short-lived child process whose memory goes back to the system when it exits; the campaign
and its workers then load the kernels from the cache (two workers no longer compile the same
kernel at once, each with its own 500 MiB).

A kernel family is "ready" when this source version's cache folder holds its marker, written
after the child's compilation succeeded; the marker names the CPU numba compiled for (a cache
copied to another machine is compiled again).
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path

import numba

from ftfc.core.jit import jit_cache_dir

__all__ = ["KERNELS", "compile_kernels", "kernels_ready", "prepare_kernels", "kernels_for"]

#: Kernel families: what flying a task of each kind calls.
KERNELS = ("linear", "jsbsim")


def kernels_for(task_kinds: Iterable[str]) -> list[str]:
    """The kernel families tasks of ``task_kinds`` need (a JSBSim run flies a linear twin too)."""
    kinds = set(task_kinds)
    out = []
    if kinds & {"linear", "jsbsim"}:
        out.append("linear")
    if "jsbsim" in kinds:
        out.append("jsbsim")
    return out


def _marker(kind: str) -> Path:
    from llvmlite import binding

    return jit_cache_dir() / f"ready-{kind}-{binding.get_host_cpu_name()}"


def kernels_ready(kind: str) -> bool:
    """Whether family ``kind`` is compiled in this source version's cache (or nothing is
    compiled at all: ``NUMBA_DISABLE_JIT=1``)."""
    if kind not in KERNELS:
        raise ValueError(f"unknown kernel family {kind!r}; one of {', '.join(KERNELS)}")
    return bool(numba.config.DISABLE_JIT) or _marker(kind).exists()


def compile_kernels(kinds: Iterable[str]) -> None:
    """Compile (or load) the families ``kinds`` in this process and mark them ready."""
    for kind in kinds:
        if kind == "linear":
            from ftfc.loop import batch

            batch.warm_up()
        elif kind == "jsbsim":
            from ftfc.loop import jsbsim

            jsbsim.warm_up()
        else:
            raise ValueError(f"unknown kernel family {kind!r}; one of {', '.join(KERNELS)}")
        if not numba.config.DISABLE_JIT:
            _marker(kind).touch()


def prepare_kernels(kinds: Iterable[str], *, concurrent: bool = False) -> list[str]:
    """Compile the families of ``kinds`` that are not ready, each in a child process (all at
    once when ``concurrent``, else one after the other: their peaks then do not add up), and
    wait for them. Returns the families compiled. A child that fails is reported in one line on
    stderr and left to the flying process, which compiles what it lacks itself."""
    todo = [k for k in dict.fromkeys(kinds) if not kernels_ready(k)]
    if not todo:
        return []
    print(f"ftfc: compiling the per-sample kernels ({', '.join(todo)}) in a child process: once "
          "per install or code change, about a minute", file=sys.stderr, flush=True)
    groups = [[k] for k in todo] if concurrent else [todo]
    # the child imports this very package, wherever it was imported from
    package_root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [package_root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    children = []
    for group in groups:
        cmd = [sys.executable, "-c",
               f"from ftfc.experiment.kernels import compile_kernels; compile_kernels({group!r})"]
        children.append((group, subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                                                 stderr=subprocess.PIPE, text=True, env=env)))
    for group, child in children:
        _, err = child.communicate()
        if child.returncode != 0:
            last = (err or "").strip().splitlines()[-1:] or [f"exit status {child.returncode}"]
            print(f"ftfc: compiling {', '.join(group)} in a child process failed ({last[0]}); "
                  "the campaign compiles them itself", file=sys.stderr, flush=True)
    return [k for k in todo if kernels_ready(k)]
