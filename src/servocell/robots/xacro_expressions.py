"""xacro's ``${...}`` and ``$(eval ...)`` expressions, evaluated without running code.

xacro evaluates each expression with Python's ``eval`` behind a filter that checks
names, not what the expression reaches: ``python.vars(python.type(d))[...]`` walks
from a string to ``os.system``. Here an expression is parsed (``ast``) and evaluated by
a small interpreter of a whitelisted subset instead, so nothing but arithmetic on the
file's own values can run:

- literals, names (the file's properties and xacro's symbols), arithmetic,
  comparisons, ``and``/``or``/``not``, ``a if c else b``, subscripts and slices,
  tuple/list/dict/set displays, f-strings, list/set/dict comprehensions and
  generator expressions;
- calls of the functions in :data:`SAFE_BUILTINS`, of ``math``'s functions and of
  xacro's own (``load_yaml``, ``arg``, ``tokenize``, ``dotify``, messages): nothing
  else (``type``, ``vars``, ``eval``, lambdas, classes, ``__import__`` cannot be
  named or reached);
- attributes only of xacro's namespaces (``math.pi``, ``xacro.load_yaml``: looked up as
  their entries, never as Python attributes), of loaded YAML (dotted access), and the
  methods in :data:`SAFE_METHODS` of plain strings, lists and dicts; never a name or
  key that starts with ``_``;
- a function (or a type) only where it is called, and a namespace only before its
  ``.name``: neither is ever a value, an argument or an item, so nothing that calls
  what it is given (``sorted(key=)``, ``max(key=)``) can be handed a function, and no
  namespace's contents can be copied out;
- sizes bounded (:data:`MAX_ITEMS` items built at once, :data:`MAX_POW_BITS` for
  ``**``, :data:`MAX_STEPS` evaluated nodes per expression), so ``9**9**9`` or
  ``'a' * 10**10`` are refused at once instead of exhausting the machine.

A construct outside the subset raises :class:`Refused`. The module uses the standard
library only: the confined child process (``_xacro_child.py``, run with ``python -I``)
loads it by path and installs :func:`install` into the ``xacro`` package.
"""

from __future__ import annotations

import ast
import builtins
import math
import operator
from collections.abc import Callable, Iterable, Mapping
from typing import Any

#: Built-in functions an expression may call (xacro exposes these and more: ``type``,
#: ``vars``, ``hash``, ``isinstance``, ``map``, ``filter`` are left out, as they reach
#: internals or take a function or a type as a value, which no expression may hold).
SAFE_BUILTINS: frozenset[str] = frozenset(
    {
        "abs", "all", "any", "bool", "complex", "dict", "divmod", "enumerate", "float",
        "frozenset", "int", "len", "list", "max", "min", "ord", "range", "repr",
        "reversed", "round", "set", "slice", "sorted", "str", "sum", "tuple", "zip",
    }
)  # fmt: skip
#: Methods an expression may call on a string, list or dict.
SAFE_METHODS: frozenset[str] = frozenset(
    {
        "capitalize", "count", "endswith", "get", "index", "items", "join", "keys",
        "lower", "lstrip", "replace", "rsplit", "rstrip", "split", "startswith", "strip",
        "title", "upper", "values",
    }
)  # fmt: skip
#: Largest number of items one operation may build (a list, a string's characters).
MAX_ITEMS = 10_000_000
#: Largest result of ``**`` on integers, in bits.
MAX_POW_BITS = 100_000
#: Evaluated nodes per expression.
MAX_STEPS = 2_000_000


class Refused(Exception):
    """An expression outside the evaluated subset (its text is not repeated)."""


_BINARY: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.FloorDiv: operator.floordiv,
    ast.Mod: operator.mod,
    ast.Pow: operator.pow,
    ast.BitAnd: operator.and_,
    ast.BitOr: operator.or_,
    ast.BitXor: operator.xor,
}
_UNARY: dict[type, Callable[[Any], Any]] = {
    ast.UAdd: operator.pos,
    ast.USub: operator.neg,
    ast.Not: operator.not_,
    ast.Invert: operator.invert,
}
_COMPARE: dict[type, Callable[[Any, Any], Any]] = {
    ast.Eq: operator.eq,
    ast.NotEq: operator.ne,
    ast.Lt: operator.lt,
    ast.LtE: operator.le,
    ast.Gt: operator.gt,
    ast.GtE: operator.ge,
    ast.In: lambda a, b: a in b,
    ast.NotIn: lambda a, b: a not in b,
    ast.Is: operator.is_,
    ast.IsNot: operator.is_not,
}
_CONTAINERS = (str, bytes, list, tuple, dict, set, frozenset, range)
#: Types whose SAFE_METHODS may be called: exactly these, no subclass (xacro's
#: NameSpace and YAML wrappers are dicts and lists with more behind them).
_PLAIN = (str, list, tuple, dict)


def _size(value: Any) -> int:
    return len(value) if isinstance(value, _CONTAINERS) else 1


def _checked_binary(op: ast.operator, a: Any, b: Any) -> Any:
    if isinstance(op, ast.Pow) and isinstance(a, int) and isinstance(b, int):
        if b > 0 and abs(a) > 1 and b * math.log2(abs(a)) > MAX_POW_BITS:
            raise Refused("a power too large")
    if isinstance(op, ast.Mult):
        for seq, k in ((a, b), (b, a)):
            if isinstance(seq, (str, bytes, list, tuple)) and isinstance(k, int):
                if len(seq) * max(k, 0) > MAX_ITEMS:
                    raise Refused("a repetition too large")
    if isinstance(op, ast.Add) and _size(a) + _size(b) > MAX_ITEMS:
        raise Refused("a sequence too large")
    return _BINARY[type(op)](a, b)


class Evaluator:
    """Evaluate parsed expressions against xacro's symbol tables.

    Parameters
    ----------
    namespaces : tuple of type
        Symbol tables (xacro's ``Table``, ``NameSpace``): ``a.b`` is the entry ``a[b]``,
        and a table is never a value (it holds functions).
    functions : iterable of callable
        xacro's own functions an expression may call (``load_yaml``, ...), by identity.
    wrappers : tuple of type
        Loaded data with dotted access (xacro's YAML dict wrapper): ``a.b`` is ``a[b]``.
    """

    def __init__(
        self,
        namespaces: tuple[type, ...],
        functions: Iterable[Callable],
        wrappers: tuple[type, ...] = (),
    ) -> None:
        self.namespaces = namespaces
        self.wrappers = wrappers
        self._keyed = (*namespaces, *wrappers)
        safe = [getattr(builtins, n) for n in SAFE_BUILTINS]
        safe += [v for k, v in vars(math).items() if callable(v) and not k.startswith("_")]
        self._callable_ids = {id(f) for f in (*safe, *functions)}
        self._keep = (*safe, *functions)  # the ids stay valid while these live
        self._steps = 0

    def allow(self, function: Callable) -> None:
        """Let expressions call ``function`` too."""
        self._callable_ids.add(id(function))
        self._keep = (*self._keep, function)

    # --- entry points -------------------------------------------------------------------
    def evaluate(self, text: str, symbols: Mapping[str, Any], local: Mapping | None = None):
        """The value of expression ``text``; names from ``local`` then ``symbols``."""
        try:
            tree = ast.parse(str(text).strip(), mode="eval")
        except (SyntaxError, ValueError, MemoryError, RecursionError):
            raise Refused("not a Python expression") from None
        self._steps = 0
        scopes = [local] if local is not None else []
        return self._eval(tree.body, [*scopes, symbols])

    # --- the interpreter ----------------------------------------------------------------
    def _lookup(self, name: str, scopes: list[Mapping]) -> Any:
        if name.startswith("_"):
            raise Refused("a name starting with _")
        for scope in scopes:
            try:
                return scope[name]
            except KeyError:
                continue
        raise NameError(f"name '{name}' is not defined")

    def _attribute(self, value: Any, name: str) -> Any:
        if name.startswith("_"):
            raise Refused("an attribute starting with _")
        if isinstance(value, self._keyed):
            # an entry, never a Python attribute (a NameSpace is a dict: .values() etc.)
            try:
                return value[name]
            except KeyError:
                raise NameError(f"name '{name}' is not defined") from None
        if type(value) in _PLAIN and name in SAFE_METHODS:
            return getattr(value, name)
        raise Refused("an attribute outside xacro's namespaces")

    def _allowed(self, func: Any) -> bool:
        bound = getattr(func, "__self__", None)
        name = getattr(func, "__name__", "")
        is_method = type(bound) in _PLAIN and name in SAFE_METHODS
        return is_method or id(func) in self._callable_ids

    def _data(self, value: Any) -> Any:
        """``value`` if it may be a value: no function, type or namespace."""
        if callable(value) or isinstance(value, self.namespaces):
            raise Refused("a function or a namespace used as a value")
        return value

    def _call(self, func: Any, args: list, kwargs: dict) -> Any:
        if not self._allowed(func):
            raise Refused("a call of a function outside the allowed ones")
        for a in (*args, *kwargs.values()):
            self._data(a)
        if getattr(func, "__name__", "") == "get" and args and str(args[0]).startswith("_"):
            raise Refused("a key starting with _")
        if func is range:
            if len(range(*args)) > MAX_ITEMS:
                raise Refused("a range too large")
        result = func(*args, **kwargs)
        if _size(result) > MAX_ITEMS:
            raise Refused("a result too large")
        if isinstance(result, (list, tuple, set, frozenset)):
            for item in result:
                self._data(item)
        elif isinstance(result, dict):
            for item in result.values():
                self._data(item)
        return result

    def _comprehension(self, node, scopes: list[Mapping], make: Callable):
        out: list = []

        def loop(k: int, scope: dict) -> None:
            if k == len(node.generators):
                out.append(make([scope, *scopes]))
                if len(out) > MAX_ITEMS:
                    raise Refused("a comprehension too large")
                return
            gen = node.generators[k]
            if gen.is_async:
                raise Refused("an async comprehension")
            for item in self._eval(gen.iter, [scope, *scopes]):
                self._data(item)
                inner = dict(scope)
                self._bind(gen.target, item, inner)
                if all(self._eval(c, [inner, *scopes]) for c in gen.ifs):
                    loop(k + 1, inner)

        loop(0, {})
        return out

    def _bind(self, target: ast.expr, value: Any, scope: dict) -> None:
        if isinstance(target, ast.Name):
            if target.id.startswith("_"):
                raise Refused("a name starting with _")
            scope[target.id] = value
        elif isinstance(target, (ast.Tuple, ast.List)):
            values = list(value)
            if len(values) != len(target.elts):
                raise ValueError("cannot unpack: wrong number of values")
            for t, v in zip(target.elts, values, strict=True):
                self._bind(t, v, scope)
        else:
            raise Refused("a comprehension target that is not a name")

    def _eval(self, node: ast.AST, scopes: list[Mapping], role: str = "value") -> Any:
        """The value of ``node`` in its ``role``: ``"value"`` (data only), ``"callee"``
        (an allowed function) or ``"base"`` (what an attribute or subscript is taken of,
        which enforce their own rules)."""
        self._steps += 1
        if self._steps > MAX_STEPS:
            raise Refused("an expression that takes too many steps")
        value = self._node(node, scopes)
        if role == "callee":
            if not self._allowed(value):
                raise Refused("a call of a function outside the allowed ones")
            return value
        if role == "value":
            return self._data(value)
        return value

    def _node(self, node: ast.AST, scopes: list[Mapping]) -> Any:
        ev = self._eval
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name):
            return self._lookup(node.id, scopes)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            return _checked_binary(node.op, ev(node.left, scopes), ev(node.right, scopes))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
            return _UNARY[type(node.op)](ev(node.operand, scopes))
        if isinstance(node, ast.BoolOp):
            value = None
            for v in node.values:
                value = ev(v, scopes)
                if isinstance(node.op, ast.And) and not value:
                    return value
                if isinstance(node.op, ast.Or) and value:
                    return value
            return value
        if isinstance(node, ast.Compare):
            left = ev(node.left, scopes)
            for op, right_node in zip(node.ops, node.comparators, strict=True):
                right = ev(right_node, scopes)
                if not _COMPARE[type(op)](left, right):
                    return False
                left = right
            return True
        if isinstance(node, ast.IfExp):
            return ev(node.body if ev(node.test, scopes) else node.orelse, scopes)
        if isinstance(node, ast.Subscript):
            value, index = ev(node.value, scopes, "base"), ev(node.slice, scopes)
            if isinstance(index, str) and index.startswith("_"):
                raise Refused("a key starting with _")
            return value[index]
        if isinstance(node, ast.Slice):
            parts = (node.lower, node.upper, node.step)
            return slice(*(None if p is None else ev(p, scopes) for p in parts))
        if isinstance(node, ast.Attribute):
            return self._attribute(ev(node.value, scopes, "base"), node.attr)
        if isinstance(node, ast.Call):
            args: list = []
            for a in node.args:
                if isinstance(a, ast.Starred):
                    args.extend(self._data(x) for x in ev(a.value, scopes))
                else:
                    args.append(ev(a, scopes))
            kwargs = {}
            for kw in node.keywords:
                if kw.arg is None:
                    raise Refused("a ** argument")
                kwargs[kw.arg] = ev(kw.value, scopes)
            return self._call(ev(node.func, scopes, "callee"), args, kwargs)
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            items = [ev(e, scopes) for e in node.elts]
            kind = {ast.Tuple: tuple, ast.List: list, ast.Set: set}[type(node)]
            return kind(items)
        if isinstance(node, ast.Dict):
            if any(k is None for k in node.keys):
                raise Refused("a ** in a dict display")
            return {
                ev(k, scopes): ev(v, scopes) for k, v in zip(node.keys, node.values, strict=True)
            }
        if isinstance(node, (ast.ListComp, ast.GeneratorExp)):
            return self._comprehension(node, scopes, lambda s: ev(node.elt, s))
        if isinstance(node, ast.SetComp):
            return set(self._comprehension(node, scopes, lambda s: ev(node.elt, s)))
        if isinstance(node, ast.DictComp):
            pairs = self._comprehension(
                node, scopes, lambda s: (ev(node.key, s), ev(node.value, s))
            )
            return dict(pairs)
        if isinstance(node, ast.JoinedStr):
            return "".join(str(ev(v, scopes)) for v in node.values)
        if isinstance(node, ast.FormattedValue):
            value = ev(node.value, scopes)
            conv = {-1: lambda x: x, 115: str, 114: repr, 97: ascii}[node.conversion]
            spec = "" if node.format_spec is None else ev(node.format_spec, scopes)
            if not isinstance(value, (int, float, complex, str, bool)):
                raise Refused("formatting a value that is not a number or a string")
            return format(conv(value), spec)
        raise Refused(f"a {type(node).__name__} expression")


def install(xacro_module: Any, substitution_args: Any) -> Evaluator:
    """Replace ``xacro``'s ``eval`` of expressions by an :class:`Evaluator`.

    ``xacro.safe_eval`` (``${...}``, YAML unit tags) and the ``eval`` of
    ``substitution_args._eval`` (``$(eval ...)``) are the only places xacro evaluates
    text; both are module globals looked up at call time, so assigning them here is
    enough.
    """
    symbols = xacro_module._global_symbols
    # what no expression may reach, even by name: the python namespace's type, vars,
    # hash, ... (xacro exposes them) go from this child's tables
    python = symbols.get("python")
    if isinstance(python, dict):
        for name in [k for k in dict.keys(python) if k not in SAFE_BUILTINS]:
            dict.__delitem__(python, name)
    own: list[Callable] = []
    ns = symbols.get("xacro")
    if ns is not None:
        own += [v for v in dict.values(ns) if callable(v)]
    # the deprecated top-level names (load_yaml, abs_filename, dotify, sorted, range)
    own += [
        v
        for k, v in symbols.items()
        if callable(v) and k in ("load_yaml", "abs_filename", "dotify", "sorted", "range")
    ]
    own += [xacro_module.YamlDictWrapper, xacro_module.YamlListWrapper.wrap]
    evaluator = Evaluator((xacro_module.Table,), own, (xacro_module.YamlDictWrapper,))

    def safe_eval(expr: str, globals: Mapping, locals: Mapping | None = None) -> Any:
        return evaluator.evaluate(expr, globals, locals)

    xacro_module.safe_eval = safe_eval

    def eval_substitution(expr: str, globals: Mapping, locals: Mapping | None = None) -> Any:
        # $(eval ...): names come from the wrapper of args and functions
        scope = locals if locals is not None else globals
        for name in ("arg", "dirname", "env", "optenv", "find"):
            try:
                evaluator.allow(scope[name])
            except (KeyError, TypeError):
                pass
        return evaluator.evaluate(expr, globals, locals)

    substitution_args.eval = eval_substitution
    return evaluator
