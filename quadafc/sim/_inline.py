"""Splice the lane rewrite's inner functions into their callers, on the generated module.

:class:`quadafc.sim._lanify.Lanifier` writes each callee of a stage as its own
``forceinline`` function of ``(Z, l, ...)``. Left as calls, Numba types and lowers every one
of them separately before LLVM inlines them (most of a lane kernel's compile time), and
LLVM fully unrolls a lane loop of constant trip count whose body is still a short call:
the eight scalar copies are never vectorised (measured: the sensors' lane loop, with the
derivative in it, compiled to scalar code). Spliced in, the body is one loop from the
start. Then statements of a lane loop that read nothing that varies across lanes (the
arguments bound to offsets, a ``same_in_every_lane`` value, which is lane 0's and never
written during a run) move before the loop, so the addresses built from them are ones
LLVM can bound.

Inlined: a call that is a whole statement (``f(...)``), a whole right-hand side (``x =
f(...)``, ``a, b = f(...)``, ``Z[...] = f(...)``, ``x += f(...)``) or a whole ``return``,
of a callee whose only ``return`` is its last statement. Locals are renamed per call site
and the arguments bound once, in order, before the body, as a call evaluates them. Any
other call stays a call (its function stays in the module).
"""

from __future__ import annotations

import ast
import copy
import itertools
from typing import Any

from quadafc.sim._lanify import store_counts, stored


def _is_inner(fn: ast.FunctionDef) -> bool:
    args = [a.arg for a in fn.args.args]
    if args[:2] != ["Z", "l"]:
        return False
    return any("forceinline" in ast.unparse(d) for d in fn.decorator_list)


def _returns(body: list[ast.stmt]) -> list[ast.Return]:
    return [n for st in body for n in ast.walk(st) if isinstance(n, ast.Return)]


class _Rename(ast.NodeTransformer):
    def __init__(self, names: dict[str, str]) -> None:
        self.names = names

    def visit_Name(self, node: ast.Name) -> Any:
        new = self.names.get(node.id)
        return ast.copy_location(ast.Name(new, node.ctx), node) if new else node


class _Inliner:
    def __init__(self, inners: dict[str, ast.FunctionDef]) -> None:
        self.inners = inners
        self.count = itertools.count()
        self.expanded: dict[str, list[ast.stmt] | None] = {}
        self.left: set[str] = set()  # inner functions still called somewhere

    def body_of(self, name: str) -> list[ast.stmt] | None:
        """The callee's body with its own calls inlined, or None when it cannot be."""
        if name not in self.expanded:
            self.expanded[name] = None  # (recursion guard)
            fn = self.inners[name]
            body = [
                s
                for s in fn.body
                if not (isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant))
            ]
            rets = _returns(body)
            if rets and not (len(rets) == 1 and body and body[-1] is rets[0]):
                self.expanded[name] = None
            else:
                self.expanded[name] = self.block(body)
        return self.expanded[name]

    def block(self, body: list[ast.stmt]) -> list[ast.stmt]:
        out: list[ast.stmt] = []
        for st in body:
            out.extend(self.stmt(st))
        return out

    def stmt(self, st: ast.stmt) -> list[ast.stmt]:
        value = getattr(st, "value", None)
        if (isinstance(st, (ast.Expr, ast.Assign, ast.AugAssign, ast.Return))
                and isinstance(value, ast.Call) and isinstance(value.func, ast.Name)
                and value.func.id in self.inners):  # fmt: skip
            if isinstance(st, ast.Expr):
                done = self.inline(value, None)
            elif isinstance(st, ast.Assign):
                done = self.inline(value, st.targets[0]) if len(st.targets) == 1 else None
            else:  # return f(...), x += f(...): through a temporary
                tmp = f"ret_i{next(self.count)}"
                done = self.inline(value, ast.Name(tmp, ast.Store()))
                if done is not None:
                    st.value = ast.Name(tmp, ast.Load())
                    done = [*done, st]
            if done is not None:
                return done
        for field in ("body", "orelse"):
            if hasattr(st, field) and isinstance(getattr(st, field), list):
                setattr(st, field, self.block(getattr(st, field)) or [ast.Pass()])
        for n in ast.walk(st):
            if (
                isinstance(n, ast.Call)
                and isinstance(n.func, ast.Name)
                and n.func.id in self.inners
            ):
                self.left.add(n.func.id)
        return [st]

    def inline(self, call: ast.Call, target: ast.expr | None) -> list[ast.stmt] | None:
        name = call.func.id  # type: ignore[attr-defined]
        fn = self.inners[name]
        body = self.body_of(name)
        if body is None or call.keywords:
            return None
        a0, a1 = call.args[:2] if len(call.args) >= 2 else (None, None)
        if not (
            isinstance(a0, ast.Name) and a0.id == "Z" and isinstance(a1, ast.Name) and a1.id == "l"
        ):
            return None
        params = [a.arg for a in fn.args.args][2:]
        k = next(self.count)
        names = {n: f"{n}_i{k}" for n in stored(fn) - {"Z", "l"}}
        out: list[ast.stmt] = []
        for p, a in zip(params, call.args[2:], strict=True):
            out.append(ast.Assign([ast.Name(names[p], ast.Store())], copy.deepcopy(a)))
        inlined = [_Rename(names).visit(copy.deepcopy(s)) for s in body]
        if inlined and isinstance(inlined[-1], ast.Return):
            ret = inlined.pop()
            if target is not None and ret.value is not None:
                inlined.append(ast.Assign([target], ret.value))
        elif target is not None:
            return None
        out.extend(inlined)
        return out


def _loads(node: ast.AST) -> set[str]:
    return {n.id for n in ast.walk(node) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load)}


def _is_lane_loop(st: ast.stmt) -> bool:
    return isinstance(st, ast.For) and isinstance(st.target, ast.Name) and st.target.id == "l"


def _hoist(fn: ast.FunctionDef) -> None:
    """Move each lane loop's lane-invariant assignments before it: a local assigned once in
    ``fn``, from names assigned nowhere in ``fn`` (parameters, globals) or by a statement
    moved already, never ``l`` (every element a lane reads is ``Z[... + l]``; one without
    it is lane 0's ``same_in_every_lane`` value)."""
    stores = store_counts(fn)
    for a in fn.args.args:
        stores.pop(a.arg, None)

    def block(body: list[ast.stmt]) -> list[ast.stmt]:
        out: list[ast.stmt] = []
        for st in body:
            if isinstance(st, ast.If):
                st.body = block(st.body)
                st.orelse = block(st.orelse)
            if not _is_lane_loop(st):
                out.append(st)
                continue
            assert isinstance(st, ast.For)
            moved: set[str] = set()
            kept: list[ast.stmt] = []
            for inner in st.body:
                target = (inner.targets[0] if isinstance(inner, ast.Assign)
                          and len(inner.targets) == 1 else None)  # fmt: skip
                if (isinstance(target, ast.Name) and stores.get(target.id) == 1
                        and all(n != "l" and (n not in stores or n in moved)
                                for n in _loads(inner.value))):  # fmt: skip
                    out.append(inner)
                    moved.add(target.id)
                else:
                    kept.append(inner)
            st.body = kept or [ast.Pass()]
            out.append(st)
        return out

    fn.body = block(fn.body)


def inline_inner(source: str, calls: frozenset[str] = frozenset()) -> str:
    """``source`` (a Lanifier module) with its inner functions spliced into their callers,
    the lane-invariant statements of each lane loop moved before it, and the inner
    functions no longer called dropped. The inner functions named in ``calls`` stay
    functions, called where they were, with their own callees spliced into them."""
    mod = ast.parse(source)
    inners = {f.name: f for f in mod.body if isinstance(f, ast.FunctionDef) and _is_inner(f)
              and f.name not in calls}  # fmt: skip
    il = _Inliner(inners)
    body: list[ast.stmt] = []
    for node in mod.body:
        if isinstance(node, ast.FunctionDef) and node.name not in inners:
            node.body = il.block(node.body)
            _hoist(node)
        body.append(node)
    # inner functions still called (by a call left in place) stay, with their own calls
    keep = set(il.left)
    todo = list(keep)
    while todo:
        n = todo.pop()
        for c in ast.walk(inners[n]):
            if (
                isinstance(c, ast.Call)
                and isinstance(c.func, ast.Name)
                and c.func.id in inners
                and c.func.id not in keep
            ):
                keep.add(c.func.id)
                todo.append(c.func.id)
    mod.body = [
        n
        for n in body
        if not (isinstance(n, ast.FunctionDef) and n.name in inners and n.name not in keep)
    ]
    return ast.unparse(ast.fix_missing_locations(mod))
