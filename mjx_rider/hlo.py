"""Diagnostics of compiled XLA programs (the text of ``jax.jit(f).lower(...).compile().as_text()``).

:func:`fusion_expansion` measures, per fused computation, how large its expression becomes when
every shared subexpression is written out again for each use: the work of an emitter that
computes each output element by walking the fusion's expression tree without reusing what it
computed for a neighbouring index. A chain of ``n`` dependent steps that each read all ``m``
entries of the previous one (quaternion products, 3 x 3 matrix products) fused into one kernel
grows like ``m^n``: that is how 15 unrolled Jacobi rotations of the helmet's inertia
(:func:`mjx_rider.helmet.principal`) became one H100 kernel that did not finish
(benchmarks/results/gpu_2026-12-15.md). The count is an upper bound of the recomputation, not a
timing; the CPU backend's fusions show the same structure as the GPU's for such chains.
"""

from __future__ import annotations

import re
from typing import NamedTuple

_COMPUTATION = re.compile(r"^(%[\w.\-]+) \([^\n]*\) -> [^\n]* \{$")
_INSTRUCTION = re.compile(r"^(ROOT )?(%[\w.\-]+) = [^=]*?\b[\w\-]+\((.*)$")
_OPERAND = re.compile(r"%[\w.\-]+")
_COMMENT = re.compile(r"/\*.*?\*/")


class Fusion(NamedTuple):
    expanded: float  # size of the expression tree from the root, shared subexpressions repeated
    instructions: int  # instructions of the fused computation
    name: str


def _computations(text: str) -> dict[str, list[str]]:
    comps: dict[str, list[str]] = {}
    name = None
    for line in text.splitlines():
        s = line.strip()
        m = _COMPUTATION.match(s)
        if m:
            name = m.group(1)
            comps[name] = []
        elif s == "}":
            name = None
        elif name is not None:
            comps[name].append(s)
    return comps


def _expanded(lines: list[str]) -> tuple[float, int]:
    ops: dict[str, list[str]] = {}
    root = None
    for s in lines:
        m = _INSTRUCTION.match(_COMMENT.sub("", s))
        if not m:
            continue
        # operands: the names inside the op's argument list (attributes follow its ")")
        args = m.group(3).split("), ", 1)[0]
        ops[m.group(2)] = _OPERAND.findall(args)
        if m.group(1):
            root = m.group(2)
    if root is None:
        return 0.0, len(ops)
    size: dict[str, float] = {}
    stack = [root]
    while stack:  # post-order without recursion (fusions can be thousands deep)
        n = stack[-1]
        todo = [a for a in ops.get(n, ()) if a in ops and a not in size]
        if todo:
            stack.extend(todo)
            continue
        stack.pop()
        size[n] = 1.0 + sum(size[a] for a in ops.get(n, ()) if a in ops)
    return size[root], len(ops)


def fusion_expansion(text: str, top: int | None = None) -> list[Fusion]:
    """Every fused computation of an optimized HLO module, largest expansion first."""
    out = [Fusion(*_expanded(body), name) for name, body in _computations(text).items()
           if "fused" in name or "fusion" in name]
    out.sort(key=lambda f: -f.expanded)
    return out[:top] if top else out
