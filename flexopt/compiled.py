"""Zero-copy evaluation of compiled CasADi functions in the control loop."""
from __future__ import annotations

import casadi as ca
import numpy as np


class Buffered:
    """A CasADi function evaluated through its buffer interface: inputs and outputs are
    preallocated arrays bound once (about 1 us of overhead per call instead of ~30 us).
    Not thread-safe: keep one per thread."""

    def __init__(self, fun: ca.Function):
        self._buf, self._eval = fun.buffer()
        self.args = [np.zeros(fun.nnz_in(i)) for i in range(fun.n_in())]
        self.out = [np.zeros(fun.nnz_out(i)) for i in range(fun.n_out())]
        for i, arr in enumerate(self.args):
            self._buf.set_arg(i, memoryview(arr))
        for i, arr in enumerate(self.out):
            self._buf.set_res(i, memoryview(arr))

    def __call__(self, *args) -> list[np.ndarray]:
        """The outputs (column-major, flat; overwritten by the next call) for these inputs."""
        for arr, value in zip(self.args, args):
            arr[:] = np.ravel(value)
        self._eval()
        return self.out
