"""Lane versions of scalar kernels, generated from their source: one physics, two layouts.

The lane kernel (:mod:`quadafc.sim._lane_template`) keeps a chunk of ``W`` scenarios in one
structure-of-arrays buffer ``Z``: quantity row ``r`` of lane ``l`` is ``Z[r * W + l]``.
LLVM vectorises a loop over ``l`` when every access in it is that affine form; it does
not when the same kernel is handed strided views (measured: no vector instructions, 1.2x
slower than the scalar loop). So instead of a second, hand-written copy of eqs. (10)-(21),
:func:`lane_source` rewrites a scalar kernel's source:

- the kernel's array parameters become row offsets ``o_<name>`` into ``Z``, and every
  ``name[e]`` becomes ``Z[(o_name + e) * W + l]``;
- its scalar parameters become rows too (each lane its own value), read at the top of the
  loop body;
- the body is wrapped in ``for l in range(W):``;
- the globals it uses are imported from its module under a prefixed name, so kernels of
  several modules can live in one generated file.

Only what a flat kernel needs is supported: indexing with one subscript, scalar helper
calls (``sincos``), local scalars and loops with constant bounds. Anything else (slicing,
an array handed to another function, ``return``) raises :class:`NotLaneable`, naming the
construct; tests/test_lane_kernel.py checks the lane version against the scalar kernel.
"""

from __future__ import annotations

import ast
import builtins
import inspect
import textwrap
from typing import Any

__all__ = ["NotLaneable", "lane_source"]


class NotLaneable(ValueError):
    """A kernel uses a construct the lane rewrite does not support."""


class _Rewrite(ast.NodeTransformer):
    def __init__(self, arrays: set[str], scalars: set[str], glob: dict[str, str], fn: str):
        self.arrays = arrays
        self.scalars = scalars
        self.glob = glob
        self.fn = fn

    def _row(self, name: str, index: ast.expr) -> ast.expr:
        off = ast.BinOp(ast.Name(f"o_{name}", ast.Load()), ast.Add(), index)
        flat = ast.BinOp(ast.BinOp(off, ast.Mult(), ast.Name("W", ast.Load())), ast.Add(),
                         ast.Name("l", ast.Load()))  # fmt: skip
        return flat

    def visit_Subscript(self, node: ast.Subscript) -> Any:
        if isinstance(node.value, ast.Name) and node.value.id in self.arrays:
            if isinstance(node.slice, (ast.Slice, ast.Tuple)):
                raise NotLaneable(f"{self.fn}: {ast.unparse(node)} (slices and 2-D indexing)")
            index = self.visit(node.slice)
            return ast.Subscript(ast.Name("Z", ast.Load()), self._row(node.value.id, index),
                                 node.ctx)  # fmt: skip
        return self.generic_visit(node)

    def visit_Name(self, node: ast.Name) -> Any:
        if node.id in self.arrays:
            raise NotLaneable(f"{self.fn}: the array {node.id!r} used whole")
        if node.id in self.scalars and not isinstance(node.ctx, ast.Load):
            raise NotLaneable(f"{self.fn}: assigns its parameter {node.id!r}")
        if node.id in self.glob and isinstance(node.ctx, ast.Load):
            return ast.Name(self.glob[node.id], ast.Load())
        return node

    def visit_Return(self, node: ast.Return) -> Any:
        raise NotLaneable(f"{self.fn}: return")


def _locals(tree: ast.FunctionDef) -> set[str]:
    out = {a.arg for a in tree.args.args}
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
    return out


def lane_source(kernel: Any, name: str, arrays: tuple[str, ...]) -> tuple[str, list[str]]:
    """The lane version of ``kernel`` as source text defining ``name(Z, o_<param>...)``
    (every parameter as a row offset; ``arrays`` are the parameters that are arrays, the
    others are scalars read per lane), and the import lines its globals need. The
    generated module must define ``W`` and ``l``-free helpers it calls."""
    fn = getattr(kernel, "py_func", kernel)
    tree = ast.parse(textwrap.dedent(inspect.getsource(fn))).body[0]
    if not isinstance(tree, ast.FunctionDef):
        raise NotLaneable(f"{fn.__name__}: not a function definition")
    params = [a.arg for a in tree.args.args]
    unknown = set(arrays) - set(params)
    if unknown:
        raise NotLaneable(f"{fn.__name__}: no parameters {sorted(unknown)}")
    scalars = set(params) - set(arrays)
    local = _locals(tree)
    tag = fn.__module__.replace(".", "_")
    glob: dict[str, str] = {}
    imports: list[str] = []
    for node in (n for stmt in tree.body for n in ast.walk(stmt)):  # not the decorators
        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load):
            n = node.id
            if n in local or n in glob:
                continue
            if n in fn.__globals__:
                glob[n] = f"_{tag}__{n}"
                imports.append(f"from {fn.__module__} import {n} as {glob[n]}")
            elif not hasattr(builtins, n):
                raise NotLaneable(f"{fn.__name__}: unknown name {n!r}")
    body = tree.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]  # the docstring
    rw = _Rewrite(set(arrays), scalars, glob, fn.__name__)
    new_body = [rw.visit(stmt) for stmt in body]
    reads = [ast.parse(f"{s} = Z[o_{s} * W + l]").body[0] for s in params if s in scalars]
    loop = ast.For(target=ast.Name("l", ast.Store()),
                   iter=ast.Call(ast.Name("range", ast.Load()), [ast.Name("W", ast.Load())], []),
                   body=reads + new_body, orelse=[])  # fmt: skip
    args = ast.arguments(posonlyargs=[], args=[ast.arg("Z")] + [ast.arg(f"o_{p}") for p in params],
                         kwonlyargs=[], kw_defaults=[], defaults=[])  # fmt: skip
    out = ast.FunctionDef(name=name, args=args, body=[loop], decorator_list=[], returns=None)
    out.type_params = []  # a field from Python 3.12 on; unparse reads it there
    ast.fix_missing_locations(out)
    return ast.unparse(out) + "\n", sorted(set(imports))
