"""Lane versions of scalar kernels, generated from their source: one physics, two layouts.

The lane kernel (:mod:`quadafc.sim._lane_template`) keeps a chunk of ``W`` scenarios in one
structure-of-arrays buffer ``Z``: quantity row ``r`` of lane ``l`` is ``Z[r * W + l]``.
LLVM vectorises a loop over ``l`` when every access in it is that affine form; it does
not when the same kernel is handed strided views (measured: no vector instructions, 1.2x
slower than the scalar loop). So instead of second, hand-written copies of eqs. (10)-(21)
or of a controller, :class:`Lanifier` rewrites a scalar kernel's source:

- the kernel's array parameters become row offsets ``o_<name>`` into ``Z``, and every
  ``name[e]`` becomes ``Z[(o_name + e) * W + l]`` (``name[i, j]`` of a 2-D parameter with
  ``n`` columns: row ``o_name + i * n + j``); ``v = name[a:]`` makes ``v`` an alias at
  offset ``a``;
- its scalar parameters become rows too (each lane its own value), read at the top of the
  loop body, and the body is wrapped in ``for l in range(W):``;
- a function it calls with an array argument is rewritten the same way, without its own
  loop (it takes ``Z, l`` and the offsets) and compiled to be inlined, so the whole call
  tree is one loop body; scalar helpers (``sincos``) are called as they are;
- ``same_in_every_lane(x)`` (:func:`quadafc._jit.same_in_every_lane`) becomes ``x`` read
  from lane 0, for a value the batch shares (a layout offset), so the accesses it indexes
  stay contiguous;
- ``if`` on a module constant (a composed scheme's ``AFC = False``) keeps only the branch
  taken, so disabled blocks (bound to None) are never visited;
- globals are imported from their module under a prefixed name, so kernels of several
  modules live in one generated file.

Anything else (a slice used as a value, an array used whole, ``return`` at the top level,
a call of something without Python source) raises :class:`NotLaneable` naming the
construct; the lane kernel then calls that kernel per lane instead. A kernel declared
``kernel(lane_view=True)`` is not rewritten: the rewrite calls it as it is for each lane,
on strided views of the lane's rows.
tests/test_lane_kernel.py checks rewritten kernels against the scalar ones.
"""

from __future__ import annotations

import ast
import builtins
import copy
import inspect
import textwrap
import types
from typing import Any

from quadafc._jit import (
    KERNEL,
    LANE_CALL,
    LANE_VIEW,
    PER_LANE,
    lanes_assume,
    options_source,
    same_in_every_lane,
)

__all__ = ["Lanifier", "NotLaneable"]

# Callees of a rewritten kernel: the package kernels' options, inlined into the lane loop
_INNER_OPTS = "cache=_CACHE, forceinline=True, " + options_source(KERNEL)


class NotLaneable(ValueError):
    """A kernel uses a construct the lane rewrite does not support."""


def _static(expr: ast.expr, glob: dict[str, Any]) -> tuple[bool, Any]:
    """(True, value) when ``expr`` is built only of constants and module constants."""
    for node in ast.walk(expr):
        if isinstance(node, ast.Name):
            v = glob.get(node.id, _static)
            if v is _static or not isinstance(v, (bool, int, float)):
                return False, None
        elif not isinstance(node, (ast.Constant, ast.Compare, ast.BoolOp, ast.UnaryOp,
                                   ast.BinOp, ast.Load, ast.operator, ast.cmpop, ast.boolop,
                                   ast.unaryop)):  # fmt: skip
            return False, None
    names = {n.id: glob[n.id] for n in ast.walk(expr) if isinstance(n, ast.Name)}
    return True, eval(compile(ast.Expression(expr), "<static>", "eval"), {}, names)


class _Rewrite(ast.NodeTransformer):
    def __init__(self, owner: Lanifier, fn: Any, arrays: dict[str, ast.expr],
                 shapes: dict[str, int], scalars: set[str], top: bool) -> None:  # fmt: skip
        self.owner = owner
        self.fn = fn
        self.glob = fn.__globals__
        self.arrays = arrays  # name -> offset expression (a parameter's o_name, an alias's)
        self.shapes = shapes
        self.scalars = scalars
        self.top = top
        self.local: set[str] = set()

    # -- helpers ---------------------------------------------------------------------------
    def _where(self) -> str:
        return f"{self.fn.__module__}.{self.fn.__name__}"

    def _offset(self, node: ast.expr) -> ast.expr | None:
        """The Z row offset of an array expression (a name, an alias, ``a[lo:]``), else None."""
        if isinstance(node, ast.Name) and node.id in self.arrays:
            return self.arrays[node.id]
        if (isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name)
                and node.value.id in self.arrays
                and isinstance(node.slice, ast.Slice)):  # fmt: skip
            sl = node.slice
            if sl.step is not None:
                raise NotLaneable(f"{self._where()}: {ast.unparse(node)} (a strided slice)")
            base = self.arrays[node.value.id]
            if sl.lower is None:
                return base
            return ast.BinOp(base, ast.Add(), self.visit(sl.lower))
        return None

    @staticmethod
    def _flat(offset: ast.expr, index: ast.expr) -> ast.expr:
        row = ast.BinOp(offset, ast.Add(), index)
        return ast.BinOp(ast.BinOp(row, ast.Mult(), ast.Name("W", ast.Load())), ast.Add(),
                         ast.Name("l", ast.Load()))  # fmt: skip

    # -- rewriting -------------------------------------------------------------------------
    def visit_Subscript(self, node: ast.Subscript) -> Any:
        if isinstance(node.value, ast.Name) and node.value.id in self.arrays:
            name = node.value.id
            if isinstance(node.slice, ast.Slice):
                raise NotLaneable(f"{self._where()}: {ast.unparse(node)} (a slice as a value)")
            if isinstance(node.slice, ast.Tuple):
                if len(node.slice.elts) != 2 or name not in self.shapes:
                    raise NotLaneable(f"{self._where()}: {ast.unparse(node)} (2-D indexing of "
                                      "an array of unknown width)")  # fmt: skip
                i, j = (self.visit(e) for e in node.slice.elts)
                cols = ast.Constant(self.shapes[name])
                index: ast.expr = ast.BinOp(ast.BinOp(i, ast.Mult(), cols), ast.Add(), j)
            else:
                index = self.visit(node.slice)
            return ast.Subscript(ast.Name("Z", ast.Load()), self._flat(self.arrays[name], index),
                                 node.ctx)  # fmt: skip
        return self.generic_visit(node)

    def visit_Name(self, node: ast.Name) -> Any:
        if node.id in self.arrays:
            raise NotLaneable(f"{self._where()}: the array {node.id!r} used whole")
        if node.id in self.scalars and self.top and not isinstance(node.ctx, ast.Load):
            raise NotLaneable(f"{self._where()}: assigns its parameter {node.id!r}")
        if isinstance(node.ctx, ast.Load) and node.id not in self.local:
            return ast.Name(self.owner.global_name(self.fn, node.id), ast.Load())
        return node

    def visit_Assign(self, node: ast.Assign) -> Any:
        if len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            off = self._offset(node.value)
            if off is not None:  # an alias: v = a[lo:]
                self.arrays[node.targets[0].id] = off
                return None
        return self.generic_visit(node)

    def visit_If(self, node: ast.If) -> Any:
        # lanes_assume(c): the lanes take the fast branch, as a branch on a constant
        known, value = (True, True) if self._assumed(node.test) else _static(node.test, self.glob)
        if known:
            out: list[ast.stmt] = []
            for stmt in node.body if value else node.orelse:
                r = self.visit(stmt)
                out.extend([] if r is None else r if isinstance(r, list) else [r])
            return out or [ast.Pass()]
        return self.generic_visit(node)

    def visit_IfExp(self, node: ast.IfExp) -> Any:
        known, value = _static(node.test, self.glob)
        if known:
            return self.visit(node.body if value else node.orelse)
        return self.generic_visit(node)

    def visit_For(self, node: ast.For) -> Any:
        """A loop over a constant range is unrolled (its index substituted), so the lane
        loop is the innermost one, the only kind LLVM vectorises; the branches on the
        index (``if i == 3``) then fold."""
        it = node.iter
        body = _without_continue(node.body)
        if (isinstance(node.target, ast.Name) and not node.orelse and body is not None
                and isinstance(it, ast.Call) and isinstance(it.func, ast.Name)
                and it.func.id == "range" and not it.keywords):  # fmt: skip
            bounds = [_static(a, self.glob) for a in it.args]
            if all(k for k, _ in bounds) and all(isinstance(v, int) for _, v in bounds):
                values = range(*(v for _, v in bounds))
                if len(values) <= _UNROLL:
                    out: list[ast.stmt] = []
                    for v in values:
                        for stmt in body:
                            one = _Substitute(node.target.id, v).visit(copy.deepcopy(stmt))
                            r = self.visit(one)
                            if r is None:
                                continue
                            out.extend(r if isinstance(r, list) else [r])
                    return out or [ast.Pass()]
        return self.generic_visit(node)

    def _assumed(self, node: ast.expr) -> bool:
        if self.owner.scalar:  # one lane at a time: lanes_assume(c) is the test c
            return False
        return (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and _is_marker(self.glob.get(node.func.id), lanes_assume))  # fmt: skip

    def visit_Call(self, node: ast.Call) -> Any:
        if self._assumed(node):
            return ast.Constant(True)
        if (isinstance(node.func, ast.Name) and len(node.args) == 1 and not node.keywords
                and _is_marker(self.glob.get(node.func.id), same_in_every_lane)):  # fmt: skip
            # same_in_every_lane(x): x read from lane 0, so the rows it indexes do not vary
            return _Replace("l", ast.Constant(0)).visit(self.visit(node.args[0]))
        offsets = [self._offset(a) for a in node.args]
        if not any(o is not None for o in offsets):
            return self.generic_visit(node)
        if node.keywords or not isinstance(node.func, ast.Name):
            raise NotLaneable(f"{self._where()}: {ast.unparse(node)} (an array handed to a "
                              "call the rewrite cannot follow)")  # fmt: skip
        target = self.glob.get(node.func.id)
        if target is None:
            raise NotLaneable(f"{self._where()}: hands an array to {node.func.id!r}, which is "
                              "not a module-level function with Python source")  # fmt: skip
        if getattr(getattr(target, "py_func", target), LANE_VIEW, False):
            # called as it is, per lane: each array argument the lane's rows, strided by W
            views: list[ast.expr] = []
            for a, o in zip(node.args, offsets, strict=True):
                if o is None:
                    views.append(self.visit(a))
                    continue
                start = ast.BinOp(ast.BinOp(o, ast.Mult(), ast.Name("W", ast.Load())),
                                  ast.Add(), ast.Name("l", ast.Load()))  # fmt: skip
                views.append(ast.Subscript(ast.Name("Z", ast.Load()),
                                           ast.Slice(start, None, ast.Name("W", ast.Load())),
                                           ast.Load()))  # fmt: skip
            alias = self.owner.global_name(self.fn, node.func.id)
            return ast.Call(ast.Name(alias, ast.Load()), views, [])
        consts = []  # integer arguments known here (a set count): the callee's loops unroll
        bounds = _bounding_params(target)
        for i, (a, o) in enumerate(zip(node.args, offsets, strict=True)):
            known, value = _static(a, self.glob) if o is None and i in bounds else (False, None)
            if known and isinstance(value, int) and not isinstance(value, bool):
                consts.append((i, value))
        mask = tuple(o is not None for o in offsets)
        widths = tuple((i, self.shapes[a.id]) for i, a in enumerate(node.args)
                       if isinstance(a, ast.Name) and a.id in self.shapes)  # fmt: skip
        name = self.owner.inner(target, mask, self._where(), tuple(consts), widths)
        args: list[ast.expr] = [ast.Name("Z", ast.Load()), ast.Name("l", ast.Load())]
        for a, o in zip(node.args, offsets, strict=True):
            args.append(o if o is not None else self.visit(a))
        call = ast.Call(ast.Name(name, ast.Load()), args, [])
        spec = self.owner.shared_spec(target)
        if spec is not None:
            self.owner.shared_calls[id(call)] = (spec, offsets[spec[0]])
        return call

    def visit_Return(self, node: ast.Return) -> Any:
        if self.top:
            raise NotLaneable(f"{self._where()}: return")
        return self.generic_visit(node)


_UNROLL = 32  # longest constant loop unrolled
_RESERVED = frozenset(("W", "Z", "l"))  # the lane buffer, its width and the lane index


def _bounding_params(target: Any) -> frozenset[int]:
    """Positions of ``target``'s parameters that may bound a loop: read in a ``range(...)``
    or handed on to a call. Only those are specialised on a constant argument (a set
    count, so the callee's loops unroll); a channel index stays a parameter, so one
    rewrite serves every channel."""
    tree = _parsed(getattr(target, "py_func", target))
    if not isinstance(tree, ast.FunctionDef):
        return frozenset()
    params = [a.arg for a in tree.args.args]
    used: set[str] = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Call):
            used |= {m.id for a in n.args for m in ast.walk(a) if isinstance(m, ast.Name)}
    return frozenset(i for i, p in enumerate(params) if p in used)


def _is_marker(target: Any, marker: Any) -> bool:
    return getattr(target, "py_func", target) is getattr(marker, "py_func", 0)


def _jumps(stmts: list[ast.stmt]) -> bool:
    """Whether a break or continue of the enclosing loop is among ``stmts`` (not counting
    those of loops nested in them)."""
    todo: list[ast.AST] = list(stmts)
    while todo:
        n = todo.pop()
        if isinstance(n, (ast.Break, ast.Continue)):
            return True
        if isinstance(n, (ast.For, ast.While, ast.FunctionDef)):
            continue
        todo.extend(ast.iter_child_nodes(n))
    return False


def _without_continue(stmts: list[ast.stmt]) -> list[ast.stmt] | None:
    """A loop body with its ``if c: ...; continue`` guards turned into ``if c: ... else:
    <the rest>``, so it can be unrolled; None when a break (or another continue) remains."""
    for i, st in enumerate(stmts):
        guard = isinstance(st, ast.If) and not st.orelse and bool(st.body)
        if (guard and isinstance(st.body[-1], ast.Continue)
                and not _jumps(st.body[:-1])):  # fmt: skip
            rest = _without_continue(stmts[i + 1 :])
            if rest is None:
                return None
            guard = ast.If(st.test, st.body[:-1] or [ast.Pass()], rest)
            return [*stmts[:i], ast.copy_location(guard, st)]
        if _jumps([st]):
            return None
    return list(stmts)


def _segments(body: list[ast.stmt], scalars: set[str], uniform: set[str],
              local: set[str]) -> tuple[list[Any], set[str]]:  # fmt: skip
    """A distributed body's items in order: hoisted assignments (statements: a local
    assigned once, from uniform values, constants and lane 0's elements only) and groups
    (lists) of statements for one lane loop each, every call statement a group of its own;
    and the hoisted names."""
    hoisted: set[str] = set()
    items: list[Any] = []
    current: list[ast.stmt] = []
    stores = store_counts(ast.Module(body=body, type_ignores=[]))  # a local assigned again
    # (bad = bad | ...) is the lane's own
    for st in body:
        target = st.targets[0] if isinstance(st, ast.Assign) and len(st.targets) == 1 else None
        if (isinstance(target, ast.Name) and isinstance(st, ast.Assign)
                and stores.get(target.id) == 1):  # fmt: skip
            inside = list(ast.walk(st.value))
            reads = {n.id for n in inside if isinstance(n, ast.Name)}
            # every array element a lane reads is a Z[... + l]; one without l is lane 0's
            # (same_in_every_lane): uniform too
            lane = reads & (scalars | (local - hoisted - uniform)) or "l" in reads
            if not lane:
                items += [current] if current else []
                current = []
                hoisted.add(target.id)
                items.append(st)
                continue
        if isinstance(st, ast.Expr) and isinstance(st.value, ast.Call):
            items += [current] if current else []
            items.append([st])
            current = []
        else:
            current.append(st)
    items += [current] if current else []
    return items, hoisted


def _check_crossing(fn: Any, groups: list[list[ast.stmt]], names: set[str]) -> None:
    """Refuse a local of ``names`` that two lane loops of a distributed kernel share."""
    owner: dict[str, int] = {}
    for i, g in enumerate(groups):
        for n in (n for st in g for n in ast.walk(st) if isinstance(n, ast.Name)):
            if n.id in names and owner.setdefault(n.id, i) != i:
                raise NotLaneable(f"{fn.__name__}: the local {n.id!r} crosses the "
                                  "distributed lane loops")  # fmt: skip


def _shared_evaluation(g: list[ast.stmt], reads: list[ast.stmt],
                       shared: tuple[tuple[int, int, str], ast.expr]) -> ast.If:  # fmt: skip
    """A shared kernel's call ``g``: for lane 0 and broadcast when its flag row says every
    lane of the chunk has lane 0's inputs, else for every lane."""
    (_, width, flag), o_out = shared
    bcast = ast.parse(
        f"for i_ in range({width}):\n"
        f"    v_ = Z[(o_ + i_) * W]\n"
        f"    for l in range(1, W):\n"
        f"        Z[(o_ + i_) * W + l] = v_\n"
    ).body[0]
    bcast = _Replace("o_", o_out).visit(bcast)
    lane0 = [ast.parse("l = 0").body[0], *reads, *copy.deepcopy(g)]
    test = ast.parse(f"Z[{flag} * W] != 0.0", mode="eval").body
    return ast.If(test, [*lane0, bcast], [_lane_loop(reads + g)])


def _lane_loop(body: list[ast.stmt]) -> ast.For:
    return ast.For(target=ast.Name("l", ast.Store()),
                   iter=ast.Call(ast.Name("range", ast.Load()), [ast.Name("W", ast.Load())], []),
                   body=body or [ast.Pass()], orelse=[])  # fmt: skip


class _Replace(ast.NodeTransformer):
    """Replace loads of a name by an expression."""

    def __init__(self, name: str, expr: ast.expr) -> None:
        self.name = name
        self.expr = expr

    def visit_Name(self, node: ast.Name) -> Any:
        if node.id == self.name and isinstance(node.ctx, ast.Load):
            return copy.deepcopy(self.expr)
        return node


class _Substitute(ast.NodeTransformer):
    """Replace loads of a loop index by its value."""

    def __init__(self, name: str, value: int) -> None:
        self.name = name
        self.value = value

    def visit_Name(self, node: ast.Name) -> Any:
        if node.id == self.name and isinstance(node.ctx, ast.Load):
            return ast.copy_location(ast.Constant(self.value), node)
        return node


def _parsed(fn: Any) -> ast.stmt | Exception:
    """The first statement of ``fn``'s source, or why there is none."""
    try:
        return ast.parse(textwrap.dedent(inspect.getsource(fn))).body[0]
    except (OSError, TypeError, IndexError, SyntaxError) as e:
        return e


def _source_tree(fn: Any, scalar: bool = False) -> ast.FunctionDef:
    parsed = _parsed(fn)
    if isinstance(parsed, Exception):
        raise NotLaneable(f"{getattr(fn, '__name__', fn)}: no Python source ({parsed})")
    tree = parsed
    if not isinstance(tree, ast.FunctionDef):
        raise NotLaneable(f"{fn.__name__}: not a function definition")
    if getattr(fn, PER_LANE, False) and not scalar:
        raise NotLaneable(f"{fn.__name__}: declared to run per lane (kernel(lanes=False))")
    taken = sorted(stored(tree) & _RESERVED)
    if taken:  # the rewrite's own names: a local l would overwrite the lane index
        raise NotLaneable(f"{fn.__name__}: assigns {taken[0]!r}, a name the rewrite uses")
    return tree


def _body(tree: ast.FunctionDef) -> list[ast.stmt]:
    body = tree.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]  # the docstring
    return body


def store_counts(node: ast.AST) -> dict[str, int]:
    """How often each name is assigned in ``node`` (a local assigned once is hoistable)."""
    out: dict[str, int] = {}
    for n in ast.walk(node):
        if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store):
            out[n.id] = out.get(n.id, 0) + 1
    return out


def stored(tree: ast.FunctionDef) -> set[str]:
    """The parameters and the names assigned in ``tree``."""
    return {a.arg for a in tree.args.args} | set(store_counts(tree))


def _function(name: str, params: list[str], body: list[ast.stmt]) -> ast.FunctionDef:
    args = ast.arguments(posonlyargs=[], args=[ast.arg(p) for p in params], kwonlyargs=[],
                         kw_defaults=[], defaults=[])  # fmt: skip
    out = ast.FunctionDef(name=name, args=args, body=body or [ast.Pass()], decorator_list=[],
                          returns=None)  # fmt: skip
    out.type_params = []  # a field from Python 3.12 on; unparse reads it there
    return ast.fix_missing_locations(out)


class Lanifier:
    """Collects the rewritten functions of one generated module (:meth:`source`)."""

    def __init__(
        self, shared: dict[Any, tuple[int, int, str]] | None = None, *, scalar: bool = False
    ) -> None:
        """``shared``: kernels whose value may be the same for every lane of a chunk, as
        ``{kernel: (output argument position, its width, flag row)}``. In a distributed
        kernel (:meth:`top` with ``distribute``) a call of one is evaluated for lane 0
        alone and broadcast when row ``flag row`` (a name of the generated module) of lane
        0 is non-zero, and for every lane otherwise.

        ``scalar``: the rewrite is for a target that runs one lane at a time (the C
        emitter, :mod:`quadafc.export.c_emit`), not for vector lanes: kernels declared to
        run per lane are rewritten too, and ``lanes_assume(c)`` stays the test ``c`` with
        both branches kept, so the rewrite means exactly what the scalar kernel does."""
        self.scalar = scalar
        self._imports: dict[str, str] = {}  # alias -> import line
        self._defs: dict[tuple, tuple[str, str]] = {}  # (function, array mask) -> (name, text)
        self._order: list[tuple] = []
        self._calls: set[str] = set()  # rewrites of lane_call kernels: kept as functions
        self._shared = {getattr(k, "py_func", k): v for k, v in (shared or {}).items()}
        self.shared_calls: dict[int, tuple[tuple[int, int, str], ast.expr]] = {}

    def shared_spec(self, target: Any) -> tuple[int, int, str] | None:
        return self._shared.get(getattr(target, "py_func", target))

    def global_name(self, fn: Any, name: str) -> str:
        """The generated module's name for global ``name`` of ``fn``'s module."""
        if name in _RESERVED:
            raise NotLaneable(f"{fn.__module__}.{fn.__name__}: uses the name {name!r}")
        if name not in fn.__globals__:
            if hasattr(builtins, name):
                return name
            raise NotLaneable(f"{fn.__module__}.{fn.__name__}: unknown name {name!r}")
        alias = f"_{fn.__module__.replace('.', '_')}__{name}"
        self._imports[alias] = f"from {fn.__module__} import {name} as {alias}"
        return alias

    def inner(self, target: Any, mask: tuple[bool, ...], where: str,
              consts: tuple[tuple[int, int], ...] = (),
              widths: tuple[tuple[int, int], ...] = ()) -> str:  # fmt: skip
        """The name of ``target``'s rewrite without a loop, for array arguments ``mask``,
        the integer arguments ``consts`` ((position, value)) known at the call and the
        widths of its 2-D array arguments ``widths`` ((position, columns))."""
        fn = getattr(target, "py_func", target)
        if not isinstance(fn, types.FunctionType):
            raise NotLaneable(f"{where}: calls {target!r} with an array")
        key = (fn, mask, consts, widths)
        if key in self._defs:
            return self._defs[key][0]
        tree = _source_tree(fn, self.scalar)
        params = [a.arg for a in tree.args.args]
        if len(params) != len(mask):
            raise NotLaneable(f"{where}: calls {fn.__name__} with {len(mask)} arguments")
        name = f"_{fn.__module__.replace('.', '_')}__{fn.__name__}__L{len(self._defs)}"
        self._defs[key] = (name, "")  # (recursion guard)
        if getattr(fn, LANE_CALL, False):
            self._calls.add(name)
        arrays = {p: ast.Name(f"o_{p}", ast.Load()) for p, m in zip(params, mask, strict=True) if m}
        stmts = _body(tree)
        for i, value in consts:  # the parameter's loads become the constant
            stores = [n for st in stmts for n in ast.walk(st) if isinstance(n, ast.Name)
                      and n.id == params[i] and not isinstance(n.ctx, ast.Load)]  # fmt: skip
            if stores:
                continue  # (assigned in the body: left as it is)
            stmts = [_Substitute(params[i], value).visit(copy.deepcopy(st)) for st in stmts]
        shapes = {params[i]: n for i, n in widths}
        rw = _Rewrite(self, fn, arrays, shapes, set(params) - set(arrays), top=False)
        rw.local = stored(tree) - set(arrays)
        body = [s for s in (rw.visit(stmt) for stmt in stmts) if s is not None]
        body = [x for s in body for x in (s if isinstance(s, list) else [s])]
        sig = ["Z", "l"] + [f"o_{p}" if m else p for p, m in zip(params, mask, strict=True)]
        text = f"@numba.njit({_INNER_OPTS})\n" + ast.unparse(_function(name, sig, body)) + "\n"
        self._defs[key] = (name, text)
        self._order.append(key)
        return name

    def top(self, kernel: Any, name: str, arrays: tuple[str, ...],
            shapes: dict[str, int] | None = None, options: str = "",
            uniform: tuple[str, ...] = (), loop_free: bool = False,
            distribute: bool = False) -> None:  # fmt: skip
        """Add ``name(Z, o_<param>...)``: ``kernel`` for every lane of a chunk (every
        parameter a row offset; ``arrays`` the array ones, ``uniform`` scalars shared by
        every lane, passed as they are, the others scalars read per lane; ``shapes`` the
        widths of 2-D arrays). ``loop_free``: refuse a kernel whose rewrite keeps a loop
        inside the lane loop (LLVM then cannot vectorise it, and the rewrite is slower than
        calling the kernel per lane: measured 1.5-2x for the fuzzy schemes).

        ``distribute``: instead of one lane loop around the whole body, one per run of
        statements between calls, one per call, and none for a local computed from
        uniform values only (hoisted), so the calls that vectorise (the plant's derivative)
        are not held back by the ones that do not (a disturbance's loop over its
        components); a call of a ``shared`` kernel is evaluated once when its flag row
        says so. A local assigned in one of those loops and read in another is refused."""
        fn = getattr(kernel, "py_func", kernel)
        tree = _source_tree(fn, self.scalar)
        params = [a.arg for a in tree.args.args]
        unknown = (set(arrays) | set(uniform)) - set(params)
        if unknown:
            raise NotLaneable(f"{fn.__name__}: no parameters {sorted(unknown)}")
        scalars = set(params) - set(arrays) - set(uniform)
        n_defs = len(self._order)
        stmts = _body(tree)
        returns = bool(stmts) and isinstance(stmts[-1], ast.Return) and stmts[-1].value is not None
        if returns:  # a final ``return v`` stores v in the row o_result (the last argument)
            ret = stmts[-1]
            assert isinstance(ret, ast.Return) and ret.value is not None
            store = ast.Subscript(ast.Name("result", ast.Load()), ast.Constant(0), ast.Store())
            tree.body = [*stmts[:-1], ast.copy_location(ast.Assign([store], ret.value), ret)]
            if "result" in params:
                raise NotLaneable(f"{fn.__name__}: a parameter named 'result' and a return")
            params = [*params, "result"]
            arrays = (*arrays, "result")
            tree.args.args.append(ast.arg("result"))
        offs = {p: ast.Name(f"o_{p}", ast.Load()) for p in arrays}
        rw = _Rewrite(self, fn, offs, dict(shapes or {}), scalars, top=True)
        rw.local = stored(tree) - set(arrays)
        body = [s for s in (rw.visit(stmt) for stmt in _body(tree)) if s is not None]
        body = [x for s in body for x in (s if isinstance(s, list) else [s])]
        reads = [ast.parse(f"{s} = Z[o_{s} * W + l]").body[0] for s in params if s in scalars]
        if loop_free:
            trees = [body] + [ast.parse(self._defs[k][1]).body for k in self._order[n_defs:]]
            for stmts in trees:
                loops = [n for st in stmts for n in ast.walk(st)
                         if isinstance(n, (ast.For, ast.While))]  # fmt: skip
                if loops:
                    for k in self._order[n_defs:]:
                        del self._defs[k]
                    del self._order[n_defs:]
                    head = ast.unparse(loops[0]).splitlines()[0]
                    raise NotLaneable(f"{fn.__name__}: keeps a loop inside the lane loop "
                                      f"({head!r})")  # fmt: skip
        if distribute:
            stmts = self._distribute(fn, body, params, scalars, set(uniform), rw.local)
        else:
            stmts = [_lane_loop(reads + body)]
        sig = ["Z"] + [p if p in uniform else f"o_{p}" for p in params]
        out = _function(name, sig, stmts)
        deco = f"@numba.njit({options})\n" if options else ""
        self._defs[(name,)] = (name, deco + ast.unparse(out) + "\n")
        self._order.append((name,))

    def _distribute(self, fn: Any, body: list[ast.stmt], params: list[str], scalars: set[str],
                    uniform: set[str], local: set[str]) -> list[ast.stmt]:  # fmt: skip
        """The statements of a distributed kernel (see :meth:`top`): hoisted uniform
        assignments, and a lane loop (or a shared evaluation) per group of statements."""
        items, hoisted = _segments(body, scalars, uniform, local)
        groups = [g for g in items if isinstance(g, list)]
        _check_crossing(fn, groups, local - hoisted - set(params))
        result: list[ast.stmt] = []
        for g in items:
            if not isinstance(g, list):
                result.append(g)
                continue
            used = {n.id for st in g for n in ast.walk(st) if isinstance(n, ast.Name)}
            reads = [ast.parse(f"{p} = Z[o_{p} * W + l]").body[0] for p in params
                     if p in scalars and p in used]  # fmt: skip
            shared = None
            if len(g) == 1 and isinstance(g[0], ast.Expr):
                shared = self.shared_calls.get(id(g[0].value))
            result.append(_lane_loop(reads + g) if shared is None
                          else _shared_evaluation(g, reads, shared))  # fmt: skip
        return result

    def source(self, inline: bool = False) -> str:
        """Import lines, then every rewritten function (callees first); ``inline``: the
        callees spliced into their callers (:mod:`quadafc.sim._inline`)."""
        lines = sorted(self._imports.values())
        defs = [self._defs[k][1] for k in self._order]
        text = "\n\n".join(defs)
        if inline:
            from quadafc.sim._inline import inline_inner

            text = inline_inner(text, frozenset(self._calls))
        return "\n".join(lines) + "\n\n\n" + text
