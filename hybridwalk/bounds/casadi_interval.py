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

**Replayed level by level** (issue 12): the program is put in single-assignment form and each
operation given its level (one more than its operands' highest; inputs and constants are level 0).
The operations of one level do not depend on each other, so each level runs as one numpy
operation per kind of operation over all of its instructions at once (operands gathered from a
table of live values, results written back), with the same outward rounding per element as one by
one: the same enclosure theorem, in about 35 levels instead of up to 33,000 instructions for
COMAN's Jacobians (``tests/test_bounds_casadi_interval.py`` compares it with the instruction by
instruction replay). The table holds only the values still to be read (slots are reused after a
value's last reader), and boxes are evaluated at most :data:`BOX_BLOCK` at a time.

Inputs and outputs are dense: an input (n,) or (n, N) (a trailing axis of N boxes, evaluated
together), an output (rows, cols) or (rows, cols, N); structural zeros are exact zeros. The
enclosure is first order in the box width (a straight-line program forgets that its
intermediate values move together), so it is meant for narrow boxes or for the remainder terms of
centred forms (:mod:`hybridwalk.tube.funnel`).
"""

from __future__ import annotations

import hashlib

import casadi as ca
import numpy as np

from hybridwalk.bounds.interval import Interval

__all__ = ["IntervalFunction", "SUPPORTED"]

_UNARY = {ca.OP_NEG: lambda a: -a, ca.OP_SQ: lambda a: a.square(), ca.OP_SQRT: lambda a: a.sqrt(),
          ca.OP_SIN: lambda a: a.sin(), ca.OP_COS: lambda a: a.cos(), ca.OP_ASIN: lambda a: a.asin(), ca.OP_TWICE: lambda a: a * 2.0,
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
        self._schedule = None  # made at the first call (:func:`_schedule`)
        self.in_shapes = [function.size_in(i) for i in range(function.n_in())]
        self.out_sparsity = [function.sparsity_out(i).get_triplet() for i in range(function.n_out())]
        self.out_shapes = [function.size_out(i) for i in range(function.n_out())]
        for i, (rows, cols) in enumerate(self.in_shapes):
            if cols != 1 or not function.sparsity_in(i).is_dense():
                raise ValueError(f"{self.name}: input {i} must be a dense column vector")

    def __call__(self, *args: Interval) -> tuple[Interval, ...]:
        """The outputs' enclosures for input boxes ``args`` (each (n,) or (n, N); floats are points)."""
        boxes, tail = self._boxes_of(args)
        N = int(np.prod(tail, dtype=int))
        flat = [(np.broadcast_to(b.lo, (b.shape[0], *tail)).reshape(-1, N),
                 np.broadcast_to(b.hi, (b.shape[0], *tail)).reshape(-1, N)) for b in boxes]
        outs = [(np.zeros((r, c, N)), np.zeros((r, c, N))) for r, c in self.out_shapes]
        for start in range(0, max(N, 1), BOX_BLOCK):
            cols = slice(start, min(start + BOX_BLOCK, N))
            self._levels([(lo[:, cols], hi[:, cols]) for lo, hi in flat], [(lo[..., cols], hi[..., cols])
                                                                             for lo, hi in outs])
        return tuple(Interval(lo.reshape(lo.shape[:2] + tail), hi.reshape(hi.shape[:2] + tail)) for lo, hi in outs)

    def _boxes_of(self, args: tuple) -> tuple[list[Interval], tuple[int, ...]]:
        """The input boxes (floats as points), checked against the inputs' sizes, and their common
        trailing shape."""
        if len(args) != len(self.in_shapes):
            raise ValueError(f"{self.name}: {len(self.in_shapes)} inputs, got {len(args)}")
        boxes = [a if isinstance(a, Interval) else Interval.of(a) for a in args]
        for i, (b, (rows, _)) in enumerate(zip(boxes, self.in_shapes)):
            if b.shape[0] != rows:
                raise ValueError(f"{self.name}: input {i} has {b.shape[0]} rows, expected {rows}")
        return boxes, np.broadcast_shapes(*[b.shape[1:] for b in boxes])

    def one_by_one(self, *args: Interval) -> tuple[Interval, ...]:
        """The same enclosures replayed instruction by instruction on CasADi's own work registers:
        the reference the level-by-level replay is tested and benchmarked against (far slower)."""
        boxes, tail = self._boxes_of(args)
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
                rows = boxes[a].shape[0]
                w[o] = Interval(np.broadcast_to(boxes[a].lo, (rows, *tail))[b], np.broadcast_to(boxes[a].hi, (rows, *tail))[b])
            else:
                rows, cols = self.out_sparsity[a]
                outs[a][0][rows[b], cols[b]], outs[a][1][rows[b], cols[b]] = w[o].lo, w[o].hi
        return tuple(Interval(lo, hi) for lo, hi in outs)

    def _levels(self, inputs: list, outs: list) -> None:
        """One block of boxes: the schedule (:func:`_schedule`) run on a table of live values."""
        if self._schedule is None:
            self._schedule = _scheduled(self.program)
        steps, ins, (c_slots, c_values), results, n_slots = self._schedule
        n = inputs[0][0].shape[1] if inputs else outs[0][0].shape[-1]
        lo, hi = np.empty((n_slots, n)), np.empty((n_slots, n))
        for slot, i, k in ins:
            lo[slot], hi[slot] = inputs[i][0][k], inputs[i][1][k]
        lo[c_slots] = c_values[:, None]
        hi[c_slots] = c_values[:, None]
        for binary, op, o, a, b in steps:
            r = op(Interval(lo[a], hi[a]), Interval(lo[b], hi[b])) if binary else op(Interval(lo[a], hi[a]))
            lo[o], hi[o] = r.lo, r.hi
        for slot, i, k in results:
            rows, cols = self.out_sparsity[i]
            outs[i][0][rows[k], cols[k]], outs[i][1][rows[k], cols[k]] = lo[slot], hi[slot]


#: Boxes evaluated together at most (the table of live values is slots x BOX_BLOCK floats, twice).
BOX_BLOCK = 1024


#: Schedules by program structure (the constants' values left out): the same program with other
#: constants (another gain set's, the same robot) is scheduled once per process.
_SCHEDULES: dict[bytes, tuple] = {}
_SCHEDULES_KEPT = 32
_OP_CODES = {id(f): i for i, f in enumerate((*_UNARY.values(), *_BINARY.values()))}


def _structure(program: tuple) -> bytes:
    """The SHA-256 digest of a program's structure: every instruction's kind, operation, result
    and operand registers (or output and non-zero), the constants' values left out."""
    rows = np.array([(kind, -1 if op is None else _OP_CODES[id(op)], o, 0 if kind == 2 else a, -1 if b is None else b)
                     for kind, op, o, a, b in program], dtype=np.int64)
    return hashlib.sha256(rows.tobytes()).digest()


def _scheduled(program: tuple) -> tuple:
    """:func:`_schedule` of ``program``, from :data:`_SCHEDULES` when a program of the same
    structure was scheduled before (the constants' values are this program's)."""
    key = _structure(program)
    if key not in _SCHEDULES:
        while len(_SCHEDULES) >= _SCHEDULES_KEPT:
            del _SCHEDULES[next(iter(_SCHEDULES))]
        _SCHEDULES[key] = _schedule(program)
    steps, ins, c_slots, results, n_slots = _SCHEDULES[key]
    c_values = np.array([a for kind, _, _, a, _ in program if kind == 2], dtype=float)   # in program order
    return steps, ins, (c_slots, c_values), results, n_slots


def _schedule(program: tuple) -> tuple:
    """The level-by-level form of a straight-line program (module docstring): steps (binary, op,
    result slots, operand slots a, b), the input slots (slot, input, row), the constants' slots (in
    program order; their values are each program's, :func:`_scheduled`), the output slots (slot,
    output, non-zero) and the number of slots. Every value gets a
    slot when it is computed and gives it back after the level of its last reader (outputs: never)."""
    level: list[int] = []
    last_read: list[int] = []
    register: dict[int, int] = {}
    ins, consts, results, ops = [], [], [], []

    def value(lv: int) -> int:
        level.append(lv)
        last_read.append(lv)
        return len(level) - 1

    for kind, op, o, a, b in program:
        if kind in (2, 3):
            v = value(0)
            if kind == 2:
                consts.append(v)
            else:
                ins.append((v, a, b))
            register[o] = v
        elif kind in (0, 1):
            args = (register[a],) if kind == 0 else (register[a], register[b])
            v = value(1 + max(level[x] for x in args))
            for x in args:
                last_read[x] = max(last_read[x], level[v])
            ops.append((level[v], kind, op, v, args))
            register[o] = v
        else:
            results.append((register[o], a, b))
    for v, _, _ in results:
        last_read[v] = len(program) + 1  # never given back
    by_level: dict[int, list] = {}
    for lv, kind, op, v, args in ops:
        by_level.setdefault(lv, []).append((kind, op, v, args))
    freed_after: dict[int, list[int]] = {}
    for v, lv in enumerate(last_read):
        freed_after.setdefault(lv, []).append(v)
    slot: dict[int, int] = {}
    free: list[int] = []
    n_slots = 0

    def take(v: int) -> int:
        nonlocal n_slots
        if free:
            slot[v] = free.pop()
        else:
            slot[v], n_slots = n_slots, n_slots + 1
        return slot[v]

    for v in [v for v, _, _ in ins] + consts:
        take(v)
    steps = []
    for lv in range(1, max(by_level, default=0) + 1):
        free.extend(slot[v] for v in freed_after.get(lv - 1, ()) if v in slot)
        groups: dict[tuple, list] = {}
        for kind, op, v, args in by_level.get(lv, ()):
            groups.setdefault((kind, op), []).append((v, args))
        for (kind, op), items in groups.items():
            result = np.array([take(v) for v, _ in items])
            a = np.array([slot[args[0]] for _, args in items])
            b = np.array([slot[args[1]] for _, args in items]) if kind == 1 else None
            steps.append((kind == 1, op, result, a, b))
    return (tuple(steps), tuple((slot[v], i, k) for v, i, k in ins),
            np.array([slot[v] for v in consts], dtype=int), tuple((slot[v], i, k) for v, i, k in results), n_slots)
