"""C99 source of a compiled controller's step, written from its Python source.

A compiled controller's ``step(p, x, meas, ref, u)`` is restricted Python that the lane
rewrite (:mod:`quadafc.sim._lanify`) already walks whole: it inlines the call tree, unrolls
the constant loops and folds the branches on module constants. :func:`emit_step` takes
that rewrite for one lane at a time (``Lanifier(scalar=True)``, so nothing is assumed that
the scalar step does not do) and prints it as C:

- the lane buffer's accesses ``Z[(o + i) * W + l]`` become ``o[i]``, where ``o`` is a
  pointer (the five records of the step, or a pointer derived from them by adding an
  offset) and ``i`` an integer expression;
- module constants become literals; every local is declared at the top of its function
  with the type inferred for it (``int``, ``long long`` for ``int()`` of a real, or the
  real type), and assignments whose value nobody reads are dropped;
- the callees the rewrite keeps as functions and the scalar helpers they call
  (:func:`quadafc._math.sincos`, a membership function) become ``static`` functions; a
  helper returning a tuple writes through pointers instead;
- the arithmetic keeps Python's meaning: ``min``/``max`` as Python picks, ``x ** n`` for an
  integer ``n`` by the square-and-multiply Numba uses, ``//`` and ``%`` floored,
  ``int()`` truncating, ``/`` of integers real.

A construct outside the subset raises :class:`NotExportable` naming it, as
:class:`~quadafc.sim._lanify.NotLaneable` does for the lanes. The real type is ``double``
or ``float``: with ``float``, literals carry the ``f`` suffix and the math functions are the
single-precision ones, so nothing is computed in double behind the user's back.
"""

from __future__ import annotations

import ast
import builtins
import importlib
import math
import re
import types
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadafc._jit import lanes_assume, same_in_every_lane
from quadafc.control.protocol import controller_name, step_function
from quadafc.sim._lanify import Lanifier, NotLaneable

__all__ = ["CStep", "NotExportable", "c_literal", "emit_step"]

#: The step's records, in the order of the protocol's arguments, and whether C may write them
RECORDS = (("p", False), ("x", True), ("meas", False), ("ref", False), ("u", True))


class NotExportable(ValueError):
    """A controller uses a construct the C emitter does not support."""


# -- types -------------------------------------------------------------------------------
# "b" bool, "i" int, "l" long long, "r" real, "p" pointer to real; a tuple for a helper's
# tuple return; None while unknown.
_ORDER = {"b": 0, "i": 1, "l": 2, "r": 3}


def _join(a: Any, b: Any, where: str) -> Any:
    if a is None:
        return b
    if b is None or a == b:
        return a
    if isinstance(a, tuple) or isinstance(b, tuple):
        if isinstance(a, tuple) and isinstance(b, tuple) and len(a) == len(b):
            return tuple(_join(x, y, where) for x, y in zip(a, b, strict=True))
        raise NotExportable(f"{where}: a value that is a tuple in one place and not in another")
    if "p" in (a, b):
        raise NotExportable(f"{where}: a name that is an array in one place and a number in "
                            "another")  # fmt: skip
    return a if _ORDER[a] >= _ORDER[b] else b


#: Python math (``math.x``, ``np.x``) -> the C function of that name (double; float adds f)
_MATH = {
    "sqrt": "sqrt", "exp": "exp", "log": "log", "sin": "sin", "cos": "cos", "tan": "tan",
    "asin": "asin", "arcsin": "asin", "acos": "acos", "arccos": "acos", "atan": "atan",
    "arctan": "atan", "atan2": "atan2", "arctan2": "atan2", "sinh": "sinh", "cosh": "cosh",
    "tanh": "tanh", "fabs": "fabs", "floor": "floor", "ceil": "ceil", "rint": "rint",
    "trunc": "trunc", "hypot": "hypot", "copysign": "copysign", "exp2": "exp2",
    "log10": "log10", "log2": "log2", "expm1": "expm1", "log1p": "log1p", "cbrt": "cbrt",
}  # fmt: skip
_MATH_TESTS = {"isfinite": "isfinite", "isnan": "isnan", "isinf": "isinf"}
_PURE_BUILTINS = {"min", "max", "abs", "int", "float", "bool"}


@dataclass
class _Fn:
    """One C function: the top step, a callee the rewrite kept, or a scalar helper."""

    name: str  # its C name
    tree: ast.FunctionDef
    resolve: Any  # global name -> object
    params: list[str]  # its C parameters (the lane buffer's Z and l dropped)
    where: str
    types: dict[str, Any] = field(default_factory=dict)
    ret: Any = None
    written: set[str] = field(default_factory=set)  # pointers written through
    fixed: dict[str, Any] = field(default_factory=dict)  # parameter types given, not inferred
    lane: bool = False  # a callee of the lane rewrite: its calls pass Z, l first


@dataclass(frozen=True)
class _Table:
    """A module-level tuple of numbers indexed at run time: a ``static const`` C array."""

    name: str
    type: str  # "i", "l" or "r"
    values: list[Any]


@dataclass(frozen=True)
class CStep:
    """The emitted step: C text of its static functions (callees first) and of the core
    function ``<prefix>_core(p, x, meas, ref, u)``, and what it needs."""

    source: str
    core: str  # the core function's name
    helpers: tuple[str, ...]  # the C names of the static functions, in order
    warnings: tuple[str, ...] = ()  # constants the real type changes (float: 1e-300 is 0)


def _global_map(source: str) -> dict[str, Any]:
    """The generated module's import aliases -> the objects they name."""
    out: dict[str, Any] = {}
    for node in ast.parse(source).body:
        if isinstance(node, ast.ImportFrom) and node.module:
            mod = importlib.import_module(node.module)
            for a in node.names:
                out[a.asname or a.name] = getattr(mod, a.name)
    return out


def _is(obj: Any, marker: Any) -> bool:
    return getattr(obj, "py_func", obj) is getattr(marker, "py_func", marker)


class _Emitter:
    def __init__(self, real: str, prefix: str) -> None:
        if real not in ("double", "float"):
            raise NotExportable(f"real type {real!r}: double or float")
        self.real = real
        self.prefix = prefix
        self.fns: dict[str, _Fn] = {}
        self.order: list[str] = []
        self._helpers: dict[Any, str] = {}  # python function -> C name
        self.inferring = False
        self.warnings: set[str] = set()  # what the real type changes (a constant's value)
        self.tables: dict[int, _Table] = {}  # module tuples indexed at run time

    # -- collecting functions ------------------------------------------------------------
    def add_lane_source(self, source: str, top: str) -> None:
        glob = _global_map(source)
        for node in ast.parse(source).body:
            if not isinstance(node, ast.FunctionDef):
                continue
            params = [a.arg for a in node.args.args]
            if node.name == top:
                if params[0] != "Z":
                    raise NotExportable(f"{top}: not a lane rewrite")
                params = params[1:]
                name = f"{self.prefix}_core"
                body = _unlane(node.body, node.name)
                plain = {p: p.removeprefix("o_") for p in params}  # the records' own names
                body = [_Rename(plain).visit(st) for st in body]
                params = list(plain.values())
                fixed = {p: "p" for p in params}
            else:
                if params[:2] != ["Z", "l"]:
                    raise NotExportable(f"{node.name}: not a lane rewrite")
                params = params[2:]
                m = re.fullmatch(r"_(.+?)__(.+)__L\d+", node.name)
                name = self._unique("qa_" + (m.group(2) if m else node.name).lstrip("_"))
                body = node.body
                fixed = {}
            node.body = body
            fn = _Fn(name, node, glob.get, params, f"{node.name}", fixed=fixed,
                     lane=node.name != top)  # fmt: skip
            fn.types.update(fixed)
            self.fns[node.name] = fn
            self.order.append(node.name)

    def _unique(self, name: str) -> str:
        taken = {f.name for f in self.fns.values()}
        base, k = name, 1
        while name in taken:
            k += 1
            name = f"{base}_{k}"
        return name

    def helper(self, obj: Any, where: str) -> _Fn:
        """The C function of a scalar helper (a function without arrays), translated from
        its own source."""
        py = getattr(obj, "py_func", obj)
        if py in self._helpers:
            return self.fns[self._helpers[py]]
        if not isinstance(py, types.FunctionType):
            raise NotExportable(f"{where}: calls {obj!r}, which has no Python source")
        import inspect
        import textwrap

        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(py))).body[0]
        except (OSError, TypeError, SyntaxError) as e:
            raise NotExportable(f"{where}: calls {py.__name__}, whose source is unreadable "
                                f"({e})") from None  # fmt: skip
        if not isinstance(tree, ast.FunctionDef):
            raise NotExportable(f"{where}: calls {py.__name__}, not a function definition")
        if tree.args.vararg or tree.args.kwarg or tree.args.kwonlyargs or tree.args.defaults:
            raise NotExportable(f"{py.__module__}.{py.__name__}: default, keyword or star "
                                "arguments")  # fmt: skip
        body = tree.body
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
            body = body[1:]
        tree.body = body
        key = f"{py.__module__}.{py.__qualname__}"
        g = py.__globals__

        def resolve(name: str, g: dict[str, Any] = g) -> Any:
            return g[name] if name in g else getattr(builtins, name, None)

        fn = _Fn(self._unique("qa_" + py.__name__.lstrip("_")), tree, resolve,
                 [a.arg for a in tree.args.args], key)  # fmt: skip
        self.fns[key] = fn
        self.order.insert(0, key)
        self._helpers[py] = key
        return fn

    # -- type inference ------------------------------------------------------------------
    def infer(self) -> None:
        """Passes over every function (a pass may type a callee's parameters, or find a
        new helper) until one changes nothing."""
        self.inferring = True
        for _ in range(50):
            before = {k: _snapshot(self.fns[k]) for k in self.order}
            for key in list(self.order):
                self._infer_fn(self.fns[key])
            if {k: _snapshot(self.fns[k]) for k in self.order} == before:
                self.inferring = False
                return
        raise NotExportable("type inference did not settle")

    def _infer_fn(self, fn: _Fn) -> None:
        for st in fn.tree.body:
            self._infer_stmt(fn, st)

    def _set(self, fn: _Fn, name: str, t: Any) -> None:
        if name in fn.fixed:
            if t is not None and _join(fn.fixed[name], t, fn.where) != fn.fixed[name]:
                raise NotExportable(f"{fn.where}: assigns its parameter {name!r}")
            return
        fn.types[name] = _join(fn.types.get(name), t, f"{fn.where}: {name}")

    def _infer_stmt(self, fn: _Fn, st: ast.stmt) -> None:
        if isinstance(st, ast.Assign):
            t = self.type_of(fn, st.value)
            for target in st.targets:
                self._infer_target(fn, target, st.value, t)
        elif isinstance(st, ast.AugAssign):
            if isinstance(st.target, ast.Name):
                t = self.type_of(fn, ast.BinOp(ast.Name(st.target.id, ast.Load()), st.op,
                                               st.value))  # fmt: skip
                self._set(fn, st.target.id, t)
            else:
                self._mark_write(fn, st.target)
                self.type_of(fn, st.value)
        elif isinstance(st, ast.If | ast.While):
            self.type_of(fn, st.test)
            for s in st.body + st.orelse:
                self._infer_stmt(fn, s)
        elif isinstance(st, ast.For):
            if not isinstance(st.target, ast.Name):
                raise NotExportable(f"{fn.where}: for over {ast.unparse(st.target)}")
            self._range(fn, st.iter)
            self._set(fn, st.target.id, "i")
            for s in st.body:
                self._infer_stmt(fn, s)
        elif isinstance(st, ast.Return):
            if st.value is not None:
                if isinstance(st.value, ast.Tuple):
                    t = tuple(self.type_of(fn, e) for e in st.value.elts)
                else:
                    t = self.type_of(fn, st.value)
                fn.ret = _join(fn.ret, t, f"{fn.where}: return")
        elif isinstance(st, ast.Expr):
            self.type_of(fn, st.value)

    def _infer_target(self, fn: _Fn, target: ast.expr, value: ast.expr, t: Any) -> None:
        if isinstance(target, ast.Name):
            if isinstance(t, tuple):
                raise NotExportable(f"{fn.where}: {target.id} = a tuple")
            self._set(fn, target.id, t)
            if t == "p" and target.id in fn.written:  # written through: so is its base
                fn.written.add(self._pointer(fn, value)[0])
                fn.written.discard("")
        elif isinstance(target, ast.Tuple):
            if isinstance(value, ast.Tuple) and len(value.elts) == len(target.elts):
                parts = [self.type_of(fn, e) for e in value.elts]
            elif isinstance(t, tuple) and len(t) == len(target.elts):
                parts = list(t)
            elif t is None:
                parts = [None] * len(target.elts)
            else:
                raise NotExportable(f"{fn.where}: unpacks {ast.unparse(value)}")
            for e, pt in zip(target.elts, parts, strict=True):
                if not isinstance(e, ast.Name):
                    raise NotExportable(f"{fn.where}: unpacks into {ast.unparse(e)}")
                self._set(fn, e.id, pt)
        elif isinstance(target, ast.Subscript):
            self._mark_write(fn, target)
        else:
            raise NotExportable(f"{fn.where}: assigns {ast.unparse(target)}")

    def _mark_write(self, fn: _Fn, target: ast.expr) -> None:
        ptr, _ = self._element(fn, target)
        if ptr:
            fn.written.add(ptr)

    def _range(self, fn: _Fn, it: ast.expr) -> None:
        if not (isinstance(it, ast.Call) and isinstance(it.func, ast.Name)
                and self._obj(fn, it.func.id) is range and 1 <= len(it.args) <= 3):  # fmt: skip
            raise NotExportable(f"{fn.where}: for over {ast.unparse(it)} (only range)")
        for a in it.args:
            if self.type_of(fn, a) not in ("i", "l", "b", None):
                raise NotExportable(f"{fn.where}: range of a real ({ast.unparse(a)})")

    def _obj(self, fn: _Fn, name: str) -> Any:
        if name in fn.types or name in fn.params:
            return None
        return fn.resolve(name) if fn.resolve(name) is not None else getattr(builtins, name, None)

    def _const_type(self, v: Any, where: str) -> str:
        if isinstance(v, bool | np.bool_):
            return "b"
        if isinstance(v, int | np.integer):
            return "i" if -(2**31) <= int(v) < 2**31 else "l"
        if isinstance(v, float | np.floating):
            return "r"
        raise NotExportable(f"{where}: the constant {v!r} ({type(v).__name__})")

    def type_of(self, fn: _Fn, e: ast.expr) -> Any:
        w = fn.where
        if isinstance(e, ast.Constant):
            return self._const_type(e.value, w)
        if isinstance(e, ast.Name):
            if e.id in fn.types:
                return fn.types[e.id]
            if e.id in fn.params:
                return None
            obj = self._obj(fn, e.id)
            if isinstance(obj, bool | int | float | np.number):
                return self._const_type(obj, w)
            raise NotExportable(f"{w}: the name {e.id!r} ({type(obj).__name__})")
        if isinstance(e, ast.Attribute):
            return self._const_type(self._attribute(fn, e), w)
        if isinstance(e, ast.Subscript):
            if _lane_access(e) is None:
                item = self._table_item(fn, e)
                return item.type if isinstance(item, _Table) else self._const_type(item, w)
            self._element(fn, e)
            return "r"
        if isinstance(e, ast.BinOp):
            a, b = self.type_of(fn, e.left), self.type_of(fn, e.right)
            if "p" in (a, b):
                if isinstance(e.op, ast.Add | ast.Sub) and a == "p" and b != "p":
                    return "p"
                if isinstance(e.op, ast.Add) and b == "p" and a != "p":
                    return "p"
                raise NotExportable(f"{w}: {ast.unparse(e)} (arithmetic on an array)")
            if a is None or b is None:
                return None
            if isinstance(e.op, ast.Div):
                return "r"
            if isinstance(e.op, ast.Pow):
                return "r" if "r" in (a, b) else _join(a, b, w)
            if isinstance(e.op, ast.BitAnd | ast.BitOr | ast.BitXor | ast.LShift | ast.RShift):
                if "r" in (a, b):
                    raise NotExportable(f"{w}: {ast.unparse(e)} (a bit operation on a real)")
                return "i" if {a, b} <= {"b", "i"} else "l"
            t = _join(a, b, w)
            return "i" if t == "b" else t
        if isinstance(e, ast.UnaryOp):
            t = self.type_of(fn, e.operand)
            if isinstance(e.op, ast.Not):
                return "b"
            if t == "p":
                raise NotExportable(f"{w}: {ast.unparse(e)} (arithmetic on an array)")
            return "i" if t == "b" else t
        if isinstance(e, ast.Compare):
            for x in [e.left, *e.comparators]:
                if self.type_of(fn, x) == "p":
                    raise NotExportable(f"{w}: {ast.unparse(e)} (compares arrays)")
            for op in e.ops:
                if isinstance(op, ast.Is | ast.IsNot | ast.In | ast.NotIn):
                    raise NotExportable(f"{w}: {ast.unparse(e)} (is / in)")
            return "b"
        if isinstance(e, ast.BoolOp):
            ts = [self.type_of(fn, v) for v in e.values]
            if any(t not in ("b", None) for t in ts):
                raise NotExportable(f"{w}: {ast.unparse(e)} (and / or of values that are not "
                                    "tests)")  # fmt: skip
            return "b"
        if isinstance(e, ast.IfExp):
            self.type_of(fn, e.test)
            return _join(self.type_of(fn, e.body), self.type_of(fn, e.orelse), w)
        if isinstance(e, ast.Call):
            return self._call_type(fn, e)
        if isinstance(e, ast.Tuple):
            return tuple(self.type_of(fn, x) for x in e.elts)
        raise NotExportable(f"{w}: {ast.unparse(e)} ({type(e).__name__})")

    def _table_item(self, fn: _Fn, e: ast.Subscript) -> Any:
        """An element of a module-level tuple or 1-D array at a constant index, or, at an
        index known only at run time, the :class:`_Table` it is read from."""
        table = self._obj(fn, e.value.id) if isinstance(e.value, ast.Name) else None
        if isinstance(table, tuple | list | np.ndarray) and np.ndim(table) == 1 and len(table):
            values = list(np.asarray(table).tolist())
            if all(isinstance(v, bool | int | float) for v in values):
                index = _Printer(self, fn)._static(e.slice)
                if isinstance(index, int):
                    if -len(values) <= index < len(values):
                        return table[index]
                elif self.type_of(fn, e.slice) in ("i", "l", "b", None):
                    return self._table(fn, e.value.id, table, values)
        raise NotExportable(f"{fn.where}: {ast.unparse(e)} (indexing outside the records, "
                            "other than a module tuple of numbers)")  # fmt: skip

    def _table(self, fn: _Fn, name: str, obj: Any, values: list[Any]) -> _Table:
        key = id(obj)
        if key not in self.tables:
            real = any(isinstance(v, float) for v in values)
            big = not all(-(2**31) <= int(v) < 2**31 for v in values) if not real else False
            cname = self._unique_table("qa_" + name.split("__")[-1].lower().lstrip("_"))
            self.tables[key] = _Table(cname, "r" if real else "l" if big else "i", values)
        return self.tables[key]

    def _unique_table(self, name: str) -> str:
        taken = {t.name for t in self.tables.values()} | {f.name for f in self.fns.values()}
        base, k = name, 1
        while name in taken:
            k += 1
            name = f"{base}_{k}"
        return name

    def _attribute(self, fn: _Fn, e: ast.Attribute) -> Any:
        if isinstance(e.value, ast.Name):
            mod = self._obj(fn, e.value.id)
            if mod in (math, np) and isinstance(getattr(mod, e.attr, None), float):
                return getattr(mod, e.attr)
        raise NotExportable(f"{fn.where}: {ast.unparse(e)} (an attribute)")

    def _callee(self, fn: _Fn, e: ast.Call) -> tuple[str, Any]:
        """What a call calls: ("math", c name), ("test", c name), ("builtin", name),
        ("assume", None), ("fn", _Fn)."""
        w = fn.where
        if e.keywords:
            raise NotExportable(f"{w}: {ast.unparse(e)} (keyword arguments)")
        if isinstance(e.func, ast.Attribute) and isinstance(e.func.value, ast.Name):
            mod = self._obj(fn, e.func.value.id)
            if mod in (math, np):
                if e.func.attr in _MATH:
                    return "math", _MATH[e.func.attr]
                if e.func.attr in _MATH_TESTS:
                    return "test", _MATH_TESTS[e.func.attr]
                if e.func.attr in ("abs", "absolute"):
                    return "builtin", "abs"
                if e.func.attr in ("minimum", "fmin"):
                    return "builtin", "min"
                if e.func.attr in ("maximum", "fmax"):
                    return "builtin", "max"
                if e.func.attr in ("sign", "clip"):
                    return "rt", e.func.attr
            raise NotExportable(f"{w}: calls {ast.unparse(e.func)}")
        if not isinstance(e.func, ast.Name):
            raise NotExportable(f"{w}: calls {ast.unparse(e.func)}")
        if e.func.id in self.fns:  # a callee the rewrite kept (lane source)
            return "fn", self.fns[e.func.id]
        obj = self._obj(fn, e.func.id)
        if obj is None:
            raise NotExportable(f"{w}: calls {e.func.id!r}, unknown here")
        if obj in (min, max, abs, int, float, bool):
            return "builtin", obj.__name__
        if _is(obj, lanes_assume):
            return "assume", None
        if _is(obj, same_in_every_lane):
            return "assume", None
        if isinstance(obj, types.BuiltinFunctionType | type):
            raise NotExportable(f"{w}: calls {e.func.id} (only min, max, abs, int, float and "
                                "math functions)")  # fmt: skip
        return "fn", self.helper(obj, w)

    def _call_type(self, fn: _Fn, e: ast.Call) -> Any:
        kind, what = self._callee(fn, e)
        call_args = _call_args(what, e) if kind == "fn" else e.args
        args = [self.type_of(fn, a) for a in call_args]
        w = fn.where
        if kind == "assume":
            return args[0]
        if kind in ("math", "rt"):
            if "p" in args:
                raise NotExportable(f"{w}: {ast.unparse(e)} (math on an array)")
            return "r"
        if kind == "test":
            return "b"
        if kind == "builtin":
            if what == "int":
                return "l"
            if what == "float":
                return "r"
            if what == "bool":
                return "b"
            if what in ("min", "max") and len(e.args) < 2:
                raise NotExportable(f"{w}: {ast.unparse(e)} (min / max of one iterable)")
            t = None
            for a in args:
                t = _join(t, a, w)
            if t == "p":
                raise NotExportable(f"{w}: {ast.unparse(e)} (of an array)")
            return t
        callee: _Fn = what
        if len(args) != len(callee.params):
            raise NotExportable(f"{w}: calls {callee.where} with {len(args)} arguments")
        for name, t, a in zip(callee.params, args, call_args, strict=True):
            self._set(callee, name, t)
            if t == "p" and name in callee.written:  # written through there: here too
                ptr, _ = self._pointer(fn, a)
                if ptr:
                    fn.written.add(ptr)
        return callee.ret

    # -- pointers ------------------------------------------------------------------------
    def _pointer(self, fn: _Fn, e: ast.expr) -> tuple[str, list[tuple[int, ast.expr]]]:
        """A pointer expression as (its pointer name, the signed integer terms added)."""
        terms: list[tuple[int, ast.expr]] = []
        ptrs: list[str] = []

        def walk(x: ast.expr, sign: int) -> None:
            if isinstance(x, ast.BinOp) and isinstance(x.op, ast.Add | ast.Sub):
                walk(x.left, sign)
                walk(x.right, sign if isinstance(x.op, ast.Add) else -sign)
                return
            if isinstance(x, ast.Name) and fn.types.get(x.id) == "p":
                if sign < 0:
                    raise NotExportable(f"{fn.where}: subtracts the array {x.id}")
                ptrs.append(x.id)
                return
            terms.append((sign, x))

        walk(e, 1)
        if not ptrs and self.inferring:  # a callee's parameter not typed yet
            return "", terms
        if len(ptrs) != 1:
            raise NotExportable(f"{fn.where}: {ast.unparse(e)} (not one array plus an offset)")
        return ptrs[0], terms

    def _element(self, fn: _Fn, e: ast.expr) -> tuple[str, list[tuple[int, ast.expr]]]:
        row = _lane_access(e)
        if row is None:
            raise NotExportable(f"{fn.where}: {ast.unparse(e)} (indexing outside the records)")
        for t in self._pointer_types(fn, row):
            if t not in ("i", "l", "b", None):
                raise NotExportable(f"{fn.where}: {ast.unparse(e)} (a real index)")
        return self._pointer(fn, row)

    def _pointer_types(self, fn: _Fn, row: ast.expr) -> list[Any]:
        out = []

        def walk(x: ast.expr) -> None:
            if isinstance(x, ast.BinOp) and isinstance(x.op, ast.Add | ast.Sub):
                walk(x.left)
                walk(x.right)
            elif not (isinstance(x, ast.Name) and fn.types.get(x.id) == "p"):
                out.append(self.type_of(fn, x))

        walk(row)
        return out


def _call_args(callee: _Fn, e: ast.Call) -> list[ast.expr]:
    """A call's arguments as the C function takes them (a lane callee's Z, l dropped)."""
    if not callee.lane:
        return list(e.args)
    if len(e.args) < 2 or ast.unparse(e.args[0]) != "Z" or ast.unparse(e.args[1]) != "l":
        raise NotExportable(f"{callee.where}: called without the lane buffer")
    return list(e.args[2:])


def _snapshot(fn: _Fn) -> Any:
    return (tuple(sorted(fn.types.items())), fn.ret, tuple(sorted(fn.written)))


def _lane_access(e: ast.expr) -> ast.expr | None:
    """The row of a lane-buffer access ``Z[row * W + l]`` (or lane 0's, ``+ 0``), else None."""
    if not (isinstance(e, ast.Subscript) and isinstance(e.value, ast.Name) and e.value.id == "Z"):
        return None
    s = e.slice
    if not (isinstance(s, ast.BinOp) and isinstance(s.op, ast.Add)):
        return None
    lane = s.right
    if not ((isinstance(lane, ast.Name) and lane.id == "l")
            or (isinstance(lane, ast.Constant) and lane.value == 0)):  # fmt: skip
        return None
    m = s.left
    if not (isinstance(m, ast.BinOp) and isinstance(m.op, ast.Mult)
            and isinstance(m.right, ast.Name) and m.right.id == "W"):  # fmt: skip
        return None
    return m.left


class _Rename(ast.NodeTransformer):
    def __init__(self, names: dict[str, str]) -> None:
        self.names = names

    def visit_Name(self, node: ast.Name) -> Any:
        node.id = self.names.get(node.id, node.id)
        return node


def _unlane(body: list[ast.stmt], where: str) -> list[ast.stmt]:
    """The top function's body with its ``for l in range(W):`` loop opened (one lane)."""
    out: list[ast.stmt] = []
    for st in body:
        if (isinstance(st, ast.For) and isinstance(st.target, ast.Name) and st.target.id == "l"
                and ast.unparse(st.iter) == "range(W)"):  # fmt: skip
            out.extend(st.body)
        else:
            out.append(st)
    return out


# -- printing ----------------------------------------------------------------------------
_PREC = {  # C precedence, higher binds tighter
    ast.Or: 3, ast.And: 4, ast.BitOr: 5, ast.BitXor: 6, ast.BitAnd: 7, ast.Eq: 8, ast.NotEq: 8,
    ast.Lt: 9, ast.LtE: 9, ast.Gt: 9, ast.GtE: 9, ast.LShift: 10, ast.RShift: 10, ast.Add: 11,
    ast.Sub: 11, ast.Mult: 12, ast.Div: 12, ast.Mod: 12, ast.FloorDiv: 12,
}  # fmt: skip
_OPS = {
    ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.BitAnd: "&", ast.BitOr: "|",
    ast.BitXor: "^", ast.LShift: "<<", ast.RShift: ">>", ast.Eq: "==", ast.NotEq: "!=",
    ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=",
}  # fmt: skip


class _Printer:
    def __init__(self, em: _Emitter, fn: _Fn) -> None:
        self.em = em
        self.fn = fn
        self.real = em.real
        self.temps: list[tuple[str, str]] = []
        self.calls: set[str] = set()
        self.needs: set[str] = set()
        self.tables: set[str] = set()

    def ctype(self, t: Any, name: str = "") -> str:
        if t == "p":
            return f"{self.real} *" if name in self.fn.written else f"const {self.real} *"
        return {"b": "int", "i": "int", "l": "long long", "r": self.real, None: self.real}[t]

    def lit(self, v: Any) -> str:
        if isinstance(v, bool | np.bool_):
            return "1" if v else "0"
        if isinstance(v, int | np.integer):
            v = int(v)
            return f"{v}LL" if not -(2**31) <= v < 2**31 else str(v)
        v = float(v)
        if self.real == "float" and math.isfinite(v):
            f = float(np.float32(v))
            if (f == 0.0) != (v == 0.0) or math.isinf(f):
                self.em.warnings.add(f"{self.fn.where}: the constant {v!r} is {f!r} in float")
        text = c_literal(v, self.real)
        return f"({text})" if text.startswith("-") else text  # (inside any expression)

    def math(self, name: str) -> str:
        return name + ("f" if self.real == "float" else "")

    # expressions return (text, precedence)
    def expr(self, e: ast.expr) -> str:
        if isinstance(e, ast.BinOp | ast.Name | ast.UnaryOp):
            v = self._static(e)
            if isinstance(v, int):
                return self.lit(v)
        return self._e(e)[0]

    def _wrap(self, e: ast.expr, prec: int) -> str:
        text, p = self._e(e)
        return text if p > prec else f"({text})"

    def _e(self, e: ast.expr) -> tuple[str, int]:
        fn, em = self.fn, self.em
        if isinstance(e, ast.Constant):
            return self.lit(e.value), 20
        if isinstance(e, ast.Name):
            if e.id in fn.types or e.id in fn.params:
                return _cname(e.id), 20
            return self.lit(em._obj(fn, e.id)), 20
        if isinstance(e, ast.Attribute):
            return self.lit(em._attribute(fn, e)), 20
        if isinstance(e, ast.Subscript):
            if _lane_access(e) is None:
                item = em._table_item(fn, e)
                if not isinstance(item, _Table):
                    return self.lit(item), 20
                self.tables.add(item.name)  # Python's negative indexes count from the end
                i, n = self._wrap(e.slice, 2), len(item.values)
                return f"{item.name}[{i} < 0 ? {i} + {n} : {i}]", 19
            ptr, terms = em._element(fn, e)
            return f"{_cname(ptr)}[{self._terms(terms)}]", 19
        if isinstance(e, ast.BinOp):
            ta, tb = em.type_of(fn, e.left), em.type_of(fn, e.right)
            if "p" in (ta, tb):
                ptr, terms = em._pointer(fn, e)
                return (f"{_cname(ptr)} + {self._terms(terms)}" if terms else _cname(ptr)), 11
            op = type(e.op)
            if op is ast.Pow:
                return self._pow(e, ta, tb), 20
            if op is ast.FloorDiv or op is ast.Mod:
                return self._floored(e, ta, tb), 20
            if op is ast.Div and ta != "r" and tb != "r":
                a = f"({self.real}){self._wrap(e.left, 13)}"
                return f"{a} / ({self.real}){self._wrap(e.right, 13)}", 12
            p = _PREC[op]
            if p <= 10:  # bits and shifts: every compound operand in brackets (-Wparentheses)
                left, right = self._wrap(e.left, 19), self._wrap(e.right, 19)
            else:
                left, right = self._wrap(e.left, p - 1), self._wrap(e.right, p)
            return f"{left} {_OPS[op]} {right}", p
        if isinstance(e, ast.UnaryOp):
            if isinstance(e.op, ast.Not):
                return f"!{self._wrap(e.operand, 13)}", 14
            if isinstance(e.op, ast.USub):
                inner = self._wrap(e.operand, 13)
                return (f"-({inner})" if inner.startswith("-") else f"-{inner}"), 14
            if isinstance(e.op, ast.UAdd):
                return self._e(e.operand)
            return f"~{self._wrap(e.operand, 13)}", 14
        if isinstance(e, ast.Compare):
            parts = []
            left = e.left
            for op, right in zip(e.ops, e.comparators, strict=True):
                p = _PREC[type(op)]
                parts.append(f"{self._wrap(left, p)} {_OPS[type(op)]} {self._wrap(right, p)}")
                left = right
            if len(parts) == 1:
                return parts[0], _PREC[type(e.ops[0])]
            return " && ".join(f"({x})" for x in parts), 4
        if isinstance(e, ast.BoolOp):
            op, p = ("&&", 4) if isinstance(e.op, ast.And) else ("||", 3)
            return f" {op} ".join(self._wrap(v, 4) for v in e.values), p
        if isinstance(e, ast.IfExp):
            t = em.type_of(fn, e)
            body, orelse = self._cast(e.body, t), self._cast(e.orelse, t)
            return f"{self._wrap(e.test, 2)} ? {body} : {orelse}", 2
        if isinstance(e, ast.Call):
            return self._call(e), 20
        raise NotExportable(f"{fn.where}: {ast.unparse(e)}")

    def _cast(self, e: ast.expr, t: Any) -> str:
        text = self._wrap(e, 2)
        if t == "r" and self.em.type_of(self.fn, e) != "r":
            return f"({self.real}){self._wrap(e, 13)}"
        return text

    def _terms(self, terms: list[tuple[int, ast.expr]]) -> str:
        folded = _fold([(s, self._static(x)) for s, x in terms])
        out = ""
        for s, x in folded:
            text = self.lit(x) if isinstance(x, int) else self._wrap(x, 11)
            if not out:
                out = (
                    text
                    if s > 0
                    else f"-{self.lit(x) if isinstance(x, int) else self._wrap(x, 13)}"
                )
            else:
                out += f" {'+' if s > 0 else '-'} {text}"
        return out

    def _static(self, x: ast.expr) -> Any:
        """An integer expression of constants and module constants as its value."""
        try:
            t = self.em.type_of(self.fn, x)
        except NotExportable:
            return x
        if t not in ("i", "l"):
            return x
        names = {n.id for n in ast.walk(x) if isinstance(n, ast.Name)}
        vals: dict[str, Any] = {}
        for n in names:
            if n in self.fn.types or n in self.fn.params:
                return x
            vals[n] = self.em._obj(self.fn, n)
        ok = all(isinstance(n, ast.Name | ast.Constant | ast.BinOp | ast.UnaryOp | ast.operator
                            | ast.unaryop | ast.Load) for n in ast.walk(x))  # fmt: skip
        if not ok:
            return x
        v = eval(compile(ast.Expression(x), "<index>", "eval"), {}, vals)
        return int(v) if isinstance(v, int | np.integer) and not isinstance(v, bool) else x

    def _pow(self, e: ast.BinOp, ta: Any, tb: Any) -> str:
        n = self._static(e.right) if tb in ("i", "l") else None
        if isinstance(n, int) and ta != "r" and n >= 0:
            self._need("powi_i")
            return f"qa_powi_i({self.expr(e.left)}, {n})"
        if tb in ("i", "l"):  # Numba's integer power: square and multiply
            self._need("powi")
            return f"qa_powi({self._as_real(e.left)}, {self.expr(e.right)})"
        return f"{self.math('pow')}({self._as_real(e.left)}, {self._as_real(e.right)})"

    def _as_real(self, e: ast.expr) -> str:
        if self.em.type_of(self.fn, e) == "r":
            return self.expr(e)
        return f"({self.real}){self._wrap(e, 13)}"

    def _need(self, what: str) -> bool:
        self.needs.add(what)
        return True

    def _floored(self, e: ast.BinOp, ta: Any, tb: Any) -> str:
        mod = isinstance(e.op, ast.Mod)
        if ta != "r" and tb != "r":
            t = "ll" if "l" in (ta, tb) else "i"
            self._need(f"{'mod' if mod else 'floordiv'}_{t}")
            return (
                f"qa_{'mod' if mod else 'floordiv'}_{t}({self.expr(e.left)}, {self.expr(e.right)})"
            )
        self._need("mod_r" if mod else "floordiv_r")
        name = "qa_mod_r" if mod else "qa_floordiv_r"
        return f"{name}({self._as_real(e.left)}, {self._as_real(e.right)})"

    def _call(self, e: ast.Call) -> str:
        fn, em = self.fn, self.em
        kind, what = em._callee(fn, e)
        args = e.args
        if kind == "assume":
            return self.expr(args[0])
        if kind == "math":
            return f"{self.math(what)}({', '.join(self._as_real(a) for a in args)})"
        if kind == "test":
            return f"{what}({self._as_real(args[0])})"
        if kind == "rt":
            self._need(what)
            return f"qa_{what}({', '.join(self._as_real(a) for a in args)})"
        if kind == "builtin":
            if what == "int":
                return f"(long long){self._wrap(args[0], 13)}"  # truncates, as int() does
            if what == "float":
                return f"({self.real}){self._wrap(args[0], 13)}"
            if what == "bool":
                return f"({self._wrap(args[0], 7)} != 0)"
            t = em.type_of(fn, e)
            if what == "abs":
                if t == "r":
                    return f"{self.math('fabs')}({self.expr(args[0])})"
                self._need(f"abs_{'ll' if t == 'l' else 'i'}")
                return f"qa_abs_{'ll' if t == 'l' else 'i'}({self.expr(args[0])})"
            suffix = {"r": "r", "l": "ll"}.get(t, "i")
            self._need(f"{what}_{suffix}")
            out = self._cast(args[0], t) if t == "r" else self.expr(args[0])
            for a in args[1:]:
                b = self._as_real(a) if t == "r" else self.expr(a)
                out = f"qa_{what}_{suffix}({out}, {b})"
            return out
        callee: _Fn = what
        if isinstance(callee.ret, tuple):
            raise NotExportable(f"{fn.where}: {ast.unparse(e)} (a tuple used as a value)")
        self.calls.add(callee.name)
        return f"{callee.name}({self._args(callee, _call_args(callee, e))})"

    def _args(self, callee: _Fn, args: list[ast.expr]) -> str:
        out = []
        for name, a in zip(callee.params, args, strict=True):
            t = callee.types.get(name)
            out.append(self._as_real(a) if t == "r" else self.expr(a))
        return ", ".join(out)

    # -- statements ----------------------------------------------------------------------
    def block(self, body: list[ast.stmt], ind: str) -> list[str]:
        out: list[str] = []
        for st in body:
            out.extend(self.stmt(st, ind))
        return out

    def stmt(self, st: ast.stmt, ind: str) -> list[str]:
        fn, em = self.fn, self.em
        if isinstance(st, ast.Pass):
            return []
        if isinstance(st, ast.Assign):
            out = []
            for target in st.targets:
                out.extend(self._assign(target, st.value, ind))
            return out
        if isinstance(st, ast.AugAssign):
            op = type(st.op)
            target = self.expr(st.target)
            if op in (ast.Pow, ast.FloorDiv, ast.Mod) or (
                op is ast.Div and em.type_of(fn, st.target) != "r"
            ):
                value = self.expr(ast.BinOp(st.target, st.op, st.value))
                return [f"{ind}{target} = {value};"]
            t = em.type_of(fn, st.target)
            value = self._as_real(st.value) if t == "r" else self.expr(st.value)
            return [f"{ind}{target} {_OPS[op]}= {value};"]
        if isinstance(st, ast.If):
            out = [f"{ind}if ({self.expr(st.test)}) {{", *self.block(st.body, ind + "    ")]
            orelse = [s for s in st.orelse if not isinstance(s, ast.Pass)]
            if len(orelse) == 1 and isinstance(orelse[0], ast.If):
                inner = self.stmt(orelse[0], ind)
                return [*out, f"{ind}}} else {inner[0].lstrip()}", *inner[1:]]
            if orelse:
                out += [f"{ind}}} else {{", *self.block(orelse, ind + "    ")]
            return [*out, f"{ind}}}"]
        if isinstance(st, ast.While):
            if any(not isinstance(x, ast.Pass) for x in st.orelse):
                raise NotExportable(f"{fn.where}: while ... else")
            return [f"{ind}while ({self.expr(st.test)}) {{", *self.block(st.body, ind + "    "),
                    f"{ind}}}"]  # fmt: skip
        if isinstance(st, ast.For):
            return self._for(st, ind)
        if isinstance(st, ast.Break):
            return [f"{ind}break;"]
        if isinstance(st, ast.Continue):
            return [f"{ind}continue;"]
        if isinstance(st, ast.Return):
            return self._return(st, ind)
        if isinstance(st, ast.Expr):
            if isinstance(st.value, ast.Constant):
                return []
            if isinstance(st.value, ast.Call):
                kind, what = em._callee(fn, st.value)
                if kind == "fn" and isinstance(what.ret, tuple):
                    raise NotExportable(f"{fn.where}: {ast.unparse(st)} (a tuple thrown away)")
                return [f"{ind}{self.expr(st.value)};"]
            return []
        raise NotExportable(f"{fn.where}: {ast.unparse(st).splitlines()[0]} "
                            f"({type(st).__name__})")  # fmt: skip

    def _assign(self, target: ast.expr, value: ast.expr, ind: str) -> list[str]:
        fn, em = self.fn, self.em
        if isinstance(target, ast.Tuple):
            names = [e.id for e in target.elts if isinstance(e, ast.Name)]
            if isinstance(value, ast.Tuple):
                reads = {n.id for v in value.elts for n in ast.walk(v) if isinstance(n, ast.Name)}
                if not reads & set(names):
                    out = []
                    for t, v in zip(target.elts, value.elts, strict=True):
                        out.extend(self._assign(t, v, ind))
                    return out
                out, tmps = [], []
                for v, n in zip(value.elts, names, strict=True):
                    tmp = f"tmp_{len(self.temps)}"
                    self.temps.append((tmp, self.ctype(fn.types.get(n), n)))
                    tmps.append(tmp)
                    out.append(f"{ind}{tmp} = {self._value(v, fn.types.get(n))};")
                return out + [f"{ind}{_cname(n)} = {t};" for n, t in zip(names, tmps, strict=True)]
            if isinstance(value, ast.Call):
                kind, callee = em._callee(fn, value)
                if kind == "fn" and isinstance(callee.ret, tuple):
                    self.calls.add(callee.name)
                    outs = ", ".join(f"&{_cname(n)}" for n in names)
                    args = self._args(callee, _call_args(callee, value))
                    return [f"{ind}{callee.name}({args}{', ' if args else ''}{outs});"]
            raise NotExportable(f"{fn.where}: unpacks {ast.unparse(value)}")
        if isinstance(target, ast.Name):
            value_text = self._value(value, fn.types.get(target.id))
            return [f"{ind}{_cname(target.id)} = {value_text};"]
        return [f"{ind}{self.expr(target)} = {self._value(value, 'r')};"]

    def _value(self, value: ast.expr, t: Any) -> str:
        if t == "r":
            return self._as_real(value)
        return self.expr(value)

    def _for(self, st: ast.For, ind: str) -> list[str]:
        assert isinstance(st.target, ast.Name) and isinstance(st.iter, ast.Call)
        if any(not isinstance(x, ast.Pass) for x in st.orelse):
            raise NotExportable(f"{self.fn.where}: for ... else")
        args = [self.expr(a) for a in st.iter.args]
        lo, hi, step = ("0", args[0], "1") if len(args) == 1 else (*args[:2], "1")
        if len(args) == 3:
            step = args[2]
        v = _cname(st.target.id)
        end = f"end_{v}_{len(self.temps)}"
        self.temps.append((end, "int"))
        k = self._static(st.iter.args[2]) if len(args) == 3 else 1
        if not isinstance(k, int) or k == 0:
            raise NotExportable(f"{self.fn.where}: range with a step not a non-zero constant")
        cmp = "<" if k > 0 else ">"
        head = f"{ind}for ({v} = {lo}, {end} = {hi}; {v} {cmp} {end}; {v} += {step}) {{"
        return [head, *self.block(st.body, ind + "    "), f"{ind}}}"]

    def _return(self, st: ast.Return, ind: str) -> list[str]:
        fn = self.fn
        if st.value is None:
            return [f"{ind}return;"]
        if isinstance(fn.ret, tuple):
            if not isinstance(st.value, ast.Tuple):
                raise NotExportable(f"{fn.where}: returns a tuple built elsewhere")
            out = [f"{ind}*out_{i} = {self._value(v, fn.ret[i])};"
                   for i, v in enumerate(st.value.elts)]  # fmt: skip
            return [*out, f"{ind}return;"]
        return [f"{ind}return {self._value(st.value, fn.ret)};"]


#: C's keywords and names its headers may define: a local so named gets a trailing _
_C_RESERVED = frozenset(
    """auto break case char const continue default do double else enum
extern float for goto if inline int long register restrict return short signed sizeof static
struct switch typedef union unsigned void volatile while _Bool _Complex _Imaginary bool true
false NULL INFINITY NAN errno assert""".split()
)


def _cname(n: str) -> str:
    """The C name of a Python local (the emitter's own prefixes and C's words avoided)."""
    if n in _C_RESERVED or n.startswith(("qa_", "tmp_", "end_", "out_")):
        return n + "_"
    return n


def c_literal(v: float, real: str) -> str:
    """A real number as a C literal of type ``real`` (``float``: rounded to float first,
    with the ``f`` suffix), exact: ``repr`` round-trips; ``NAN``, ``INFINITY`` from math.h."""
    v = float(np.float32(v)) if real == "float" else float(v)
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "-INFINITY"
    text = repr(abs(v))
    if "e" not in text and "." not in text:
        text += ".0"
    text += "f" if real == "float" else ""
    return f"-{text}" if math.copysign(1.0, v) < 0 else text


def _fold(terms: list[tuple[int, Any]]) -> list[tuple[int, Any]]:
    """Signed index terms with the integer constants summed into one (last)."""
    const = sum(s * x for s, x in terms if isinstance(x, int))
    rest = [(s, x) for s, x in terms if not isinstance(x, int)]
    if const or not rest:
        rest.append((1 if const >= 0 else -1, abs(const)))
    return rest


def _reads(body: list[ast.stmt]) -> set[str]:
    out: set[str] = set()
    for st in body:
        for n in ast.walk(st):
            if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load):
                out.add(n.id)
            elif isinstance(n, ast.AugAssign) and isinstance(n.target, ast.Name):
                out.add(n.target.id)
    return out


class _Dead(ast.NodeTransformer):
    """Drop ``pass``, docstrings and assignments to names nobody reads (whose values call
    nothing that writes)."""

    def __init__(self, em: _Emitter, fn: _Fn, live: set[str]) -> None:
        self.em, self.fn, self.live = em, fn, live

    def _pure(self, e: ast.expr) -> bool:
        for n in ast.walk(e):
            if isinstance(n, ast.Call):
                kind, what = self.em._callee(self.fn, n)
                if kind == "fn" and what.written:
                    return False
        return True

    def visit_Assign(self, node: ast.Assign) -> Any:
        names = [n.id for t in node.targets for n in ast.walk(t) if isinstance(n, ast.Name)
                 and isinstance(n.ctx, ast.Store)]  # fmt: skip
        simple = all(isinstance(t, ast.Name | ast.Tuple) for t in node.targets)
        if simple and names and not set(names) & self.live and self._pure(node.value):
            return None
        return node

    def visit_Pass(self, node: ast.Pass) -> Any:
        return None

    def visit_Expr(self, node: ast.Expr) -> Any:
        return None if isinstance(node.value, ast.Constant) else node

    def _body(self, node: Any, name: str) -> None:
        body = [x for s in getattr(node, name) for x in _as_list(self.visit(s))]
        setattr(node, name, body)

    def visit_If(self, node: ast.If) -> Any:
        self._body(node, "body")
        self._body(node, "orelse")
        if not node.body and not node.orelse and self._pure(node.test):
            return None
        if not node.body:
            node.body = [ast.Pass()]
        return node

    def visit_For(self, node: ast.For) -> Any:
        self._body(node, "body")
        return node

    visit_While = visit_For


def _as_list(x: Any) -> list[Any]:
    return [] if x is None else x if isinstance(x, list) else [x]


class _Subst(ast.NodeTransformer):
    """Replace loads of names by a name or a constant (``{name: expr}``)."""

    def __init__(self, subs: dict[str, ast.expr]) -> None:
        self.subs = subs

    def visit_Name(self, node: ast.Name) -> Any:
        v = self.subs.get(node.id) if isinstance(node.ctx, ast.Load) else None
        if v is None:
            return node
        if isinstance(v, ast.Name):
            return ast.copy_location(ast.Name(v.id, ast.Load()), node)
        return ast.copy_location(ast.Constant(v.value), node)


def _propagate(em: _Emitter, fn: _Fn) -> None:
    """Substitute the locals assigned once, at the top level, from a constant or from a
    name itself never reassigned (the rewrite's aliases ``o_x_i0 = o_x``, ``w = X_WORK``),
    so the C indexes ``x[37]`` rather than ``o_x_i7[w_i7 + 6]``. One pass, in order: a
    statement is rewritten with the substitutions found before it."""
    stores: dict[str, int] = {}
    for st in fn.tree.body:
        for n in ast.walk(st):
            if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store):
                stores[n.id] = stores.get(n.id, 0) + 1
    subs: dict[str, ast.expr] = {}
    body: list[ast.stmt] = []
    for st in fn.tree.body:
        if subs:
            st = _Subst(subs).visit(st)
        if (isinstance(st, ast.Assign) and len(st.targets) == 1
                and isinstance(st.targets[0], ast.Name)):  # fmt: skip
            name, v = st.targets[0].id, st.value
            if name not in fn.params and stores.get(name) == 1:
                value: ast.expr | None = None
                if isinstance(v, ast.Name) and (v.id in fn.types or v.id in fn.params):
                    if stores.get(v.id, 0) <= (0 if v.id in fn.params else 1):
                        value = v
                elif isinstance(v, ast.Name | ast.Constant):
                    obj = v.value if isinstance(v, ast.Constant) else em._obj(fn, v.id)
                    if isinstance(obj, bool | int | np.integer):
                        value = ast.Constant(int(obj) if not isinstance(obj, bool) else obj)
                if value is not None:
                    subs[name] = value
                    continue
        body.append(st)
    fn.tree.body = body


def _dead_code(em: _Emitter, fn: _Fn) -> None:
    for _ in range(100):
        before = ast.dump(ast.Module(body=fn.tree.body, type_ignores=[]))
        live = _reads(fn.tree.body) | set(fn.params)
        fn.tree.body = [x for s in fn.tree.body for x in _as_list(_Dead(em, fn, live).visit(s))]
        if ast.dump(ast.Module(body=fn.tree.body, type_ignores=[])) == before:
            return


_RUNTIME = {
    "powi": "static {r} qa_powi({r} x, long long n)\n{{\n    {r} r = {one};\n"
            "    if (n < 0) {{\n        x = {one} / x;\n        n = -n;\n    }}\n"
            "    while (n) {{\n        if (n & 1) {{\n            r *= x;\n        }}\n"
            "        x *= x;\n        n >>= 1;\n    }}\n    return r;\n}}",
    "powi_i": "static long long qa_powi_i(long long x, long long n)\n{{\n    long long r = 1;\n"
              "    while (n) {{\n        if (n & 1) {{\n            r *= x;\n        }}\n"
              "        x *= x;\n        n >>= 1;\n    }}\n    return r;\n}}",
    "floordiv_i": "static int qa_floordiv_i(int a, int b)\n{{\n    int q = a / b;\n"
                  "    return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;\n}}",
    "floordiv_ll": "static long long qa_floordiv_ll(long long a, long long b)\n{{\n"
                   "    long long q = a / b;\n"
                   "    return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;\n}}",
    "mod_i": "static int qa_mod_i(int a, int b)\n{{\n    int m = a % b;\n"
             "    return (m != 0 && ((m < 0) != (b < 0))) ? m + b : m;\n}}",
    "mod_ll": "static long long qa_mod_ll(long long a, long long b)\n{{\n    long long m = a % b;\n"
              "    return (m != 0 && ((m < 0) != (b < 0))) ? m + b : m;\n}}",
    "floordiv_r": "static {r} qa_floordiv_r({r} a, {r} b)\n{{\n    return {floor}(a / b);\n}}",
    "mod_r": "static {r} qa_mod_r({r} a, {r} b)\n{{\n    return a - {floor}(a / b) * b;\n}}",
    "abs_i": "static int qa_abs_i(int a)\n{{\n    return a < 0 ? -a : a;\n}}",
    "abs_ll": "static long long qa_abs_ll(long long a)\n{{\n    return a < 0 ? -a : a;\n}}",
    "sign": "static {r} qa_sign({r} a)\n{{\n    return a > {zero} ? {one} : (a < {zero} ? -{one} "
            ": a);\n}}",
    "clip": "static {r} qa_clip({r} a, {r} lo, {r} hi)\n{{\n    return a < lo ? lo : (a > hi ? hi "
            ": a);\n}}",
}  # fmt: skip


for _t, _c in (("r", "{r}"), ("i", "int"), ("ll", "long long")):  # Python's min and max
    _RUNTIME[f"min_{_t}"] = (
        f"static {_c} qa_min_{_t}({_c} a, {_c} b)\n{{{{\n    return b < a ? b : a;\n}}}}"
    )
    _RUNTIME[f"max_{_t}"] = (
        f"static {_c} qa_max_{_t}({_c} a, {_c} b)\n{{{{\n    return b > a ? b : a;\n}}}}"
    )


def _print_fn(em: _Emitter, fn: _Fn, static: bool) -> tuple[str, set[str], set[str]]:
    """The C text of ``fn``, the functions it calls and the runtime helpers it needs."""
    pr = _Printer(em, fn)
    body = pr.block(fn.tree.body, "    ")
    params = []
    for p in fn.params:
        t = fn.types.get(p)
        params.append(f"{pr.ctype(t, p)}{'' if t == 'p' else ' '}{_cname(p)}")
    if isinstance(fn.ret, tuple):
        params += [f"{pr.ctype(t)} *out_{i}" for i, t in enumerate(fn.ret)]
        ret = "void"
    else:
        ret = "void" if fn.ret is None else pr.ctype(fn.ret)
    head = f"{'static ' if static else ''}{ret} {fn.name}({', '.join(params) or 'void'})"
    present = {n.id for st in fn.tree.body for n in ast.walk(st) if isinstance(n, ast.Name)}
    locals_ = [n for n in fn.types if n not in fn.params and n in present]
    decl = []
    for n in locals_:
        t = fn.types[n]
        init = "0" if t == "p" else pr.lit(0.0) if t in ("r", None) else "0"
        decl.append(f"    {pr.ctype(t, n)}{'' if t == 'p' else ' '}{_cname(n)} = {init};")
    decl += [f"    {ct} {n} = 0;" for n, ct in pr.temps]
    read = _reads(fn.tree.body)
    unused = [f"    (void){_cname(n)};" for n in [*fn.params, *locals_] if n not in read]
    text = "\n".join([head, "{", *decl, *unused, *body, "}"])
    return text, pr.calls, pr.needs | {f"table:{t}" for t in pr.tables}


_SOURCES: dict[Any, str] = {}  # step function -> its one-lane rewrite (a second export, in
# the other real type, reuses it: the rewrite is half an export's time)


def _lane_source(fn: Any) -> str:
    if fn not in _SOURCES:
        lz = Lanifier(scalar=True)
        try:
            lz.top(fn, "ctl_lanes", tuple(r for r, _ in RECORDS), options="")
            _SOURCES[fn] = lz.source(inline=True)
        except NotLaneable as e:
            raise NotExportable(str(e)) from None
    return _SOURCES[fn]


def emit_step(controller: Any, real: str = "double", prefix: str | None = None) -> CStep:
    """The C of ``controller``'s step (:class:`CStep`): ``real`` ``"double"`` or
    ``"float"``, names prefixed by ``prefix`` (the scheme's name by default). Raises
    :class:`NotExportable` naming a construct outside the subset."""
    fn = step_function(controller)
    prefix = prefix or "".join(c if c.isalnum() else "_" for c in controller_name(controller))
    source = _lane_source(fn)
    em = _Emitter(real, prefix)
    em.add_lane_source(source, "ctl_lanes")
    em.infer()
    top = em.fns["ctl_lanes"]
    for name, writable in RECORDS:
        if name in top.written and not writable:
            raise NotExportable(f"{top.where}: writes into its {name!r} record")
    top.written |= {n for n, w in RECORDS if w}
    for key in em.order:
        _propagate(em, em.fns[key])
        _dead_code(em, em.fns[key])
    printed = {em.fns[k].name: _print_fn(em, em.fns[k], static=True)  # (the core too: the
               for k in em.order}  # library's public functions call it)  # fmt: skip
    reach, todo = set(), [top.name]  # only what the core calls: no unused static function
    while todo:
        name = todo.pop()
        if name not in reach:
            reach.add(name)
            todo.extend(printed[name][1])
    needs = sorted({n for k in reach for n in printed[k][2] if not n.startswith("table:")})
    used = {n[6:] for k in reach for n in printed[k][2] if n.startswith("table:")}
    tables = []
    for t in em.tables.values():
        if t.name in used:
            pr = _Printer(em, top)
            ct = {"i": "int", "l": "long long", "r": real}[t.type]
            vals = ", ".join(pr.lit(float(v) if t.type == "r" else int(v)) for v in t.values)
            tables.append(f"static const {ct} {t.name}[{len(t.values)}] = {{{vals}}};")
    zero, one = ("0.0f", "1.0f") if real == "float" else ("0.0", "1.0")
    floor = "floorf" if real == "float" else "floor"
    runtime = [_RUNTIME[k].format(r=real, one=one, zero=zero, floor=floor) for k in needs]
    order = [em.fns[k].name for k in em.order if em.fns[k].name in reach]
    body = [printed[n][0] for n in order]
    return CStep("\n\n".join([*tables, *runtime, *body]) + "\n", top.name, tuple(order[:-1]),
                 tuple(sorted(em.warnings)))  # fmt: skip
