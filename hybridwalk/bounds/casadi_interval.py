"""Rigorous enclosures of CasADi SX functions over boxes: the function's own instruction list,
replayed on :class:`hybridwalk.bounds.interval.Interval` operands.

An SX function (the generated ``forward_dynamics``, ``control``, their Jacobians and higher
derivatives by CasADi's algorithmic differentiation) is a straight-line program: every
instruction is one elementary operation (+, -, *, /, square, sqrt, sin, cos, a constant, an input
or output non-zero). :class:`IntervalFunction` reads that program once
(``Function.instruction_id / instruction_input / instruction_output / instruction_constant``) and
evaluates it operation by operation on intervals, each operation with outward rounding
(:mod:`hybridwalk.bounds.interval`). By the inclusion property of each operation the result
contains the exact real value of the program for every point of the input boxes: the enclosure is
of the function the program computes in exact arithmetic, whose constants are the program's
binary64 numbers (the model's numbers, as everywhere in :mod:`hybridwalk.bounds`). No string is
parsed or evaluated: the program is read through CasADi's API, and an operation outside the
supported set raises a clear error instead of being guessed.

Inputs and outputs are dense: an input (n,) or (n, N) (a trailing axis of N boxes, evaluated
together), an output (rows, cols) or (rows, cols, N); structural zeros are exact zeros. The
enclosure is first order in the box width (a straight-line program forgets that its
intermediate values move together), so it is meant for narrow boxes or for the remainder terms of
centred forms (:mod:`hybridwalk.tube.funnel`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hybridwalk.bounds.interval import Interval

__all__ = ["IntervalFunction", "SUPPORTED"]

_UNARY = {ca.OP_NEG: lambda a: -a, ca.OP_SQ: lambda a: a.square(), ca.OP_SQRT: lambda a: a.sqrt(),
          ca.OP_SIN: lambda a: a.sin(), ca.OP_COS: lambda a: a.cos(), ca.OP_TWICE: lambda a: a * 2.0,
          ca.OP_INV: lambda a: 1.0 / a, ca.OP_ASSIGN: lambda a: a}
_BINARY = {ca.OP_ADD: lambda a, b: a + b, ca.OP_SUB: lambda a, b: a - b, ca.OP_MUL: lambda a, b: a * b,
           ca.OP_DIV: lambda a, b: a / b}
_OP_NAMES = {getattr(ca, n): n[3:].lower() for n in dir(ca) if n.startswith("OP_")}
#: The operations :class:`IntervalFunction` replays (names as CasADi's ``OP_*`` constants, lower case).
SUPPORTED = tuple(sorted(_OP_NAMES[o] for o in (*_UNARY, *_BINARY, ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT)))


class IntervalFunction:
    """A CasADi SX function evaluated on interval boxes (module docstring).

    >>> x = ca.SX.sym("x", 2)
    >>> F = IntervalFunction(ca.Function("f", [x], [x[0] * ca.sin(x[1])]))
    >>> (y,) = F(Interval.of([1.0, 0.0], [2.0, 0.5]))
    >>> bool(y.lo[0, 0] <= 2 * np.sin(0.5) <= y.hi[0, 0]), bool(y.lo[0, 0] <= 0.0)
    (True, True)
    """

    def __init__(self, function: ca.Function) -> None:
        if not function.is_a("SXFunction"):
            function = function.expand()
        self.function = function
        self.name = function.name()
        self.n_work = function.sz_w()
        program = []
        for k in range(function.n_instructions()):
            op = function.instruction_id(k)
            ins, outs = function.instruction_input(k), function.instruction_output(k)
            if op in _BINARY:
                program.append((1, _BINARY[op], outs[0], ins[0], ins[1]))
            elif op in _UNARY:
                program.append((0, _UNARY[op], outs[0], ins[0], None))
            elif op == ca.OP_CONST:
                program.append((2, None, outs[0], float(function.instruction_constant(k)), None))
            elif op == ca.OP_INPUT:
                program.append((3, None, outs[0], ins[0], ins[1]))
            elif op == ca.OP_OUTPUT:
                program.append((4, None, ins[0], outs[0], outs[1]))
            else:
                raise ValueError(f"{self.name}: operation {_OP_NAMES.get(op, op)!r} is not supported by the interval "
                                 f"evaluation (supported: {', '.join(SUPPORTED)})")
        self.program = tuple(program)
        self.in_shapes = [function.size_in(i) for i in range(function.n_in())]
        self.out_sparsity = [function.sparsity_out(i).get_triplet() for i in range(function.n_out())]
        self.out_shapes = [function.size_out(i) for i in range(function.n_out())]
        for i, (rows, cols) in enumerate(self.in_shapes):
            if cols != 1 or not function.sparsity_in(i).is_dense():
                raise ValueError(f"{self.name}: input {i} must be a dense column vector")

    def __call__(self, *args: Interval) -> tuple[Interval, ...]:
        """The outputs' enclosures for input boxes ``args`` (each (n,) or (n, N); floats are points)."""
        if len(args) != len(self.in_shapes):
            raise ValueError(f"{self.name}: {len(self.in_shapes)} inputs, got {len(args)}")
        boxes = [a if isinstance(a, Interval) else Interval.of(a) for a in args]
        tail = np.broadcast_shapes(*[b.shape[1:] for b in boxes])
        for i, (b, (rows, _)) in enumerate(zip(boxes, self.in_shapes)):
            if b.shape[0] != rows:
                raise ValueError(f"{self.name}: input {i} has {b.shape[0]} rows, expected {rows}")
        los = [np.broadcast_to(b.lo, (b.shape[0], *tail)) for b in boxes]
        his = [np.broadcast_to(b.hi, (b.shape[0], *tail)) for b in boxes]
        outs = [(np.zeros((r, c, *tail)), np.zeros((r, c, *tail))) for r, c in self.out_shapes]
        w: list = [None] * self.n_work
        for kind, op, o, a, b in self.program:
            if kind == 1:
                w[o] = op(w[a], w[b])
            elif kind == 0:
                w[o] = op(w[a])
            elif kind == 2:
                w[o] = Interval.of(np.full(tail, a))
            elif kind == 3:
                w[o] = Interval(los[a][b], his[a][b])
            else:
                rows, cols = self.out_sparsity[a]
                lo, hi = outs[a]
                lo[rows[b], cols[b]], hi[rows[b], cols[b]] = w[o].lo, w[o].hi
        return tuple(Interval(lo, hi) for lo, hi in outs)

