"""Compiled CasADi functions in the control loop: zero-copy evaluation, and C code cached on disk.

CasADi evaluates a function in its virtual machine, or as C code it generates. The control step
(:mod:`flexopt.control.stepfunction`) runs ~5x faster as C compiled by the system's C compiler;
the shared library is cached on disk, keyed by a hash of the generated source, so each size of
problem is compiled once per machine (about a second) and every later process loads it. Without
a working compiler the same function runs in the virtual machine (same numbers, slower), and a
warning says so once.
"""
from __future__ import annotations

import hashlib
import os
import shlex
import signal
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

#: Flags of the C compiler: -O1 (as fast as -O2 here and compiles in 2/3 of the time), no
#: fast-math (IEEE semantics: log(0) = -inf is relied on).
CFLAGS = ("-O1", "-fPIC", "-shared")
_lock = threading.Lock()
_warned: set[str] = set()
_built = [0]  # libraries compiled by this process (not loaded from the cache)
_seconds = [0.0]  # and the time (s) their compiles took
#: Crude compile time (s) of C source of n bytes: ESTIMATE[0] (n / 100 kB) ** ESTIMATE[1], a
#: least-squares fit in log-log of the step functions of 2, 4 and 8 modules (74-690 kB: 0.4-15 s
#: with cc -O1 on the 2-core development machine; the largest took twice the fit).
ESTIMATE = (0.55, 1.36)
#: Every compile says so on stderr when it starts and when it ends; one expected to take longer
#: than this (s) also gives its estimate, and how long it has been running every PROGRESS_EVERY s.
ANNOUNCE = 3.0
PROGRESS_EVERY = 10.0
#: Longest a compile may take (s).
TIMEOUT = 600.0


class CompileKilled(RuntimeError):
    """The C compiler was stopped by a signal (not a missing or failing compiler)."""


def compile_estimate(source_bytes: int) -> float:
    """The crude compile time (s) of ``source_bytes`` of generated C (see ESTIMATE)."""
    return ESTIMATE[0] * (source_bytes / 1e5) ** ESTIMATE[1]


def compilations() -> int:
    """How many libraries this process has compiled so far (loads from the disk cache excluded):
    a benchmark checks that none happened inside its timed loop."""
    return _built[0]


def compile_seconds() -> float:
    """How long (s) this process's compiles took in all (a run's summary reports it)."""
    return _seconds[0]


class Buffered:
    """A CasADi function evaluated through its buffer interface: inputs and outputs are
    preallocated arrays bound once (about 1 us of overhead per call instead of ~30 us).

    ``args`` / ``out``: arrays (float64, contiguous, of the input's or output's number of
    nonzeros) to bind instead of fresh ones, keyed by the input's or output's index or name,
    e.g. one function's output as another's input, so that chained calls copy nothing. The other
    outputs are views into one block, so that :meth:`snapshot` copies them all at once.
    Not thread-safe: keep one per thread."""

    def __init__(self, fun: ca.Function, args: dict[int | str, np.ndarray] | None = None,
                 out: dict[int | str, np.ndarray] | None = None):
        self._buf, self._eval = fun.buffer()
        self.names_in, self.names_out = fun.name_in(), fun.name_out()
        args = {self.names_in.index(k) if isinstance(k, str) else k: v for k, v in (args or {}).items()}
        out = {self.names_out.index(k) if isinstance(k, str) else k: v for k, v in (out or {}).items()}
        self.args = [args[i] if i in args else np.zeros(fun.nnz_in(i)) for i in range(fun.n_in())]
        own = [i for i in range(fun.n_out()) if i not in out]
        self._own = set(own)
        self.block = np.zeros(sum(fun.nnz_out(i) for i in own))
        self._slices: list[tuple[int, int]] = []
        self.out = [None] * fun.n_out()
        start = 0
        for i in range(fun.n_out()):
            if i in out:
                self.out[i] = out[i]
                self._slices.append((0, 0))
                continue
            stop = start + fun.nnz_out(i)
            self.out[i] = self.block[start:stop]
            self._slices.append((start, stop))
            start = stop
        self._own_slices = [(self.names_out[i], a, b) for i, (a, b) in enumerate(self._slices) if i in self._own]
        #: where each output in the block lies in it, by name: (start, stop)
        self.slices = {name: (a, b) for name, a, b in self._own_slices}
        for i, arr in enumerate(self.args):
            assert arr.dtype == np.float64 and arr.size == fun.nnz_in(i) and arr.flags.c_contiguous
            self._buf.set_arg(i, memoryview(arr))
        for i, arr in enumerate(self.out):
            assert arr.dtype == np.float64 and arr.size == fun.nnz_out(i)
            self._buf.set_res(i, memoryview(arr))

    def arg(self, name: str) -> np.ndarray:
        """The bound array of the input ``name`` (write into it in place)."""
        return self.args[self.names_in.index(name)]

    def output(self, name: str) -> np.ndarray:
        """The bound array of the output ``name`` (overwritten by the next evaluation)."""
        return self.out[self.names_out.index(name)]

    def __call__(self, *args) -> list[np.ndarray]:
        """The outputs (column-major, flat; overwritten by the next call) for these inputs."""
        for arr, value in zip(self.args, args):
            arr[:] = np.ravel(value)
        self._eval()
        return self.out

    def evaluate(self) -> None:
        """Evaluate with the inputs as they are in ``args``."""
        self._eval()

    def snapshot(self) -> dict[str, np.ndarray]:
        """A copy of the block's outputs by name (one copy; views into it); the outputs bound to
        outside arrays are left out."""
        block = self.block.copy()
        return {name: block[a:b] for name, a, b in self._own_slices}


def cache_dir() -> Path:
    """Where compiled functions are kept: $FLEXOPT_CACHE, else $XDG_CACHE_HOME/flexopt, else
    ~/.cache/flexopt."""
    if os.environ.get("FLEXOPT_CACHE"):
        return Path(os.environ["FLEXOPT_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "flexopt"


def compile_c(fun: ca.Function) -> ca.Function:
    """``fun`` as compiled C (generated by CasADi, compiled by $CC or cc, cached on disk); ``fun``
    itself, evaluated by CasADi's virtual machine, when compiling fails (warned once) or when
    FLEXOPT_NO_COMPILE is set. The two give the same numbers up to rounding."""
    if os.environ.get("FLEXOPT_NO_COMPILE"):
        return fun
    gen = ca.CodeGenerator(fun.name(), {"with_header": False})
    gen.add(fun)
    source = gen.dump()
    compiler = shlex.split(os.environ.get("CC", "cc"))
    key = hashlib.sha256("\0".join([source, ca.__version__, *compiler, *CFLAGS]).encode()).hexdigest()[:20]
    folder = cache_dir()
    library = folder / f"{fun.name()}-{key}.so"
    with _lock:
        if not library.exists():
            try:
                _build(source, compiler, folder, library, fun.name())
            except CompileKilled as exc:  # not a missing compiler: say what happened, cache nothing
                warnings.warn(f"flexopt: compiling {fun.name()}: {exc}; running it in CasADi's virtual "
                              "machine (slower) in this process", RuntimeWarning, stacklevel=2)
                return fun
            except (OSError, subprocess.SubprocessError) as exc:
                if fun.name() not in _warned:
                    _warned.add(fun.name())
                    hint = ("Install a C compiler or set CC." if isinstance(exc, FileNotFoundError)
                            else "Check the compiler ($CC or cc).")
                    warnings.warn(f"flexopt: compiling {fun.name()} failed ({_reason(exc)}); running it in "
                                  f"CasADi's virtual machine (slower). {hint}", RuntimeWarning, stacklevel=2)
                return fun
    return ca.external(fun.name(), str(library))


def _reason(exc: BaseException) -> str:
    """One line on why a compile failed: the compiler's first error line when it gave one."""
    if isinstance(exc, subprocess.CalledProcessError) and exc.stderr:
        lines = [line for line in exc.stderr.decode(errors="replace").splitlines() if "error" in line]
        return f"exit status {exc.returncode}: {(lines or ['?'])[0].strip()}"
    return str(exc)


def _build(source: str, compiler: list[str], folder: Path, library: Path, name: str = "f") -> None:
    """Compile into a temporary file beside the target, then rename: concurrent processes (joblib
    workers) never load a half-written library, and the last rename wins with identical bytes.

    A compile expected to take more than ANNOUNCE s prints its estimate and its progress on
    stderr. Ctrl-C stops it: KeyboardInterrupt propagates (the compiler, in the same process group,
    gets the SIGINT too; when it dies of it, or of SIGINT sent to this process alone, the
    compiler is stopped and KeyboardInterrupt raised). Another signal raises CompileKilled."""
    folder.mkdir(parents=True, exist_ok=True)
    estimate = compile_estimate(len(source))
    announce = estimate > ANNOUNCE
    about = f", about {estimate:.0f} s" if announce else ""
    print(f"flexopt: compiling {name} ({len(source) / 1e3:.0f} kB of C){about} (once per machine; Ctrl-C "
          f"stops it)", file=sys.stderr, flush=True)
    start = time.monotonic()
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        src = Path(tmp) / "f.c"
        src.write_text(source)
        out = Path(tmp) / "f.so"
        args = [*compiler, *CFLAGS, str(src), "-o", str(out), "-lm"]
        with subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as proc:
            try:
                while True:
                    try:
                        _, err = proc.communicate(timeout=PROGRESS_EVERY)
                        break
                    except subprocess.TimeoutExpired:
                        elapsed = time.monotonic() - start
                        if elapsed > TIMEOUT:
                            raise subprocess.TimeoutExpired(args, TIMEOUT) from None
                        if announce:
                            print(f"flexopt: compiling {name}: {elapsed:.0f} s", file=sys.stderr, flush=True)
            except BaseException:  # KeyboardInterrupt, timeout: do not leave the compiler running
                proc.kill()
                proc.wait()
                raise
        if proc.returncode == -signal.SIGINT:
            raise KeyboardInterrupt
        if proc.returncode < 0:
            raise CompileKilled(f"the compiler was killed by signal {signal.Signals(-proc.returncode).name}")
        if proc.returncode:
            raise subprocess.CalledProcessError(proc.returncode, args, stderr=err)
        os.replace(out, library)
    _built[0] += 1
    _seconds[0] += time.monotonic() - start
    print(f"flexopt: compiled {name} in {time.monotonic() - start:.1f} s", file=sys.stderr, flush=True)
