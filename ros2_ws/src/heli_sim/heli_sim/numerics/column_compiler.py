"""A third back end for the column equations: traced once, compiled with numba.

The plant, observer and controllers are written once, on columns and an
operations namespace ``xp`` (:mod:`heli_sim.numerics.columns`): floats for one run,
(N,) arrays for a batch. Those functions branch on data only through
``xp.where`` (the batch needs that), so running one of them on *symbols*
records its whole arithmetic as a straight-line program. This module does
that and hands the program to numba:

* :class:`Symbol` — a traced float or bool; every operator and every ``xp``
  call appends one line ``vN = ...`` to the :class:`Program` being recorded
  (Python floats stay constants and are folded by Python itself, exactly as
  the scalar path computes them);
* :data:`TRACE` — the ``xp`` namespace that records; its operations are
  written as :class:`~heli_sim.numerics.columns.ScalarOps` computes them (the same
  ternaries, libm's functions), so the compiled kernel gives the scalar path's
  bits (the tests check it);
* :func:`trace` — records ``fn(TRACE, *args)`` where each argument is a
  template (nested tuples/lists/NamedTuples of floats; ``None`` is structure)
  as a function ``name(a0, a1, ..., o0, o1, ...)`` that reads each argument
  from a float64 array and writes each result into one;
* :func:`load_module` — writes traced functions, and any hand-written loop
  that calls them by name, as one Python module in the kernel cache
  (``$HELI_KERNEL_CACHE``, default ``~/.cache/heli_sil/kernels``) and
  imports it with every function compiled by ``numba.njit``.

The generated module's name is a hash of its source, so numba's own on-disk
cache (``cache=True``) compiles a program once per machine. Nothing here
imports ROS; numba is imported only when a kernel is compiled.
"""

from __future__ import annotations

from dataclasses import dataclass
import hashlib
import importlib.util
import math
import os
from pathlib import Path
import sys
from typing import Any, Callable


class TraceError(TypeError):
    """A traced function did something the straight-line program cannot express."""


class Program:
    """The lines recorded so far, one assignment per operation."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def emit(self, expr: str) -> "Symbol":
        name = f"v{len(self.lines)}"
        self.lines.append(f"{name} = {expr}")
        return Symbol(self, name)


def _ref(v: Any) -> str:
    """The source text of an operand: a symbol's name, or a constant that reads back bit-exact."""
    if isinstance(v, Symbol):
        return v.name
    if isinstance(v, bool):
        return "True" if v else "False"
    if isinstance(v, int):
        return f"({v})"
    if isinstance(v, float):
        if math.isnan(v):
            return "math.nan"
        if math.isinf(v):
            return "math.inf" if v > 0 else "(-math.inf)"
        return f"({v!r})"
    raise TraceError(f"cannot trace an operand of type {type(v).__name__}: {v!r}")


class Symbol:
    """A value of the program being recorded (float or bool)."""

    __slots__ = ("program", "name")

    def __init__(self, program: Program, name: str):
        self.program, self.name = program, name

    def _op(self, fmt: str, *args: Any) -> "Symbol":
        return self.program.emit(fmt.format(*(_ref(a) for a in args)))

    def __add__(self, o): return self._op("{} + {}", self, o)
    def __radd__(self, o): return self._op("{} + {}", o, self)
    def __sub__(self, o): return self._op("{} - {}", self, o)
    def __rsub__(self, o): return self._op("{} - {}", o, self)
    def __mul__(self, o): return self._op("{} * {}", self, o)
    def __rmul__(self, o): return self._op("{} * {}", o, self)
    def __truediv__(self, o): return self._op("{} / {}", self, o)
    def __rtruediv__(self, o): return self._op("{} / {}", o, self)
    def __pow__(self, o): return self._op("{} ** {}", self, o)
    def __rpow__(self, o): return self._op("{} ** {}", o, self)
    def __neg__(self): return self._op("-{}", self)
    def __pos__(self): return self
    def __abs__(self): return self._op("abs({})", self)
    def __lt__(self, o): return self._op("{} < {}", self, o)
    def __le__(self, o): return self._op("{} <= {}", self, o)
    def __gt__(self, o): return self._op("{} > {}", self, o)
    def __ge__(self, o): return self._op("{} >= {}", self, o)
    def __eq__(self, o): return self._op("{} == {}", self, o)   # type: ignore[override]
    def __ne__(self, o): return self._op("{} != {}", self, o)   # type: ignore[override]
    # Guards combine bools with | and & (numpy's element-wise or/and); on Python bools, or/and.
    def __or__(self, o): return self._op("({} or {})", self, o)
    def __ror__(self, o): return self._op("({} or {})", o, self)
    def __and__(self, o): return self._op("({} and {})", self, o)
    def __rand__(self, o): return self._op("({} and {})", o, self)
    __hash__ = object.__hash__

    def __bool__(self):
        raise TraceError(f"a Python branch on the traced value {self.name}: "
                         "write it with xp.where")

    def __float__(self):
        raise TraceError(f"float() of the traced value {self.name}: keep it a column")

    def __index__(self):
        raise TraceError(f"the traced value {self.name} used as an index")

    def __array__(self, *a, **k):
        raise TraceError(f"the traced value {self.name} handed to numpy: "
                         "the column functions use xp only")


def _symbols(*vals) -> Program | None:
    for v in vals:
        if isinstance(v, Symbol):
            return v.program
    return None


class TraceOps:
    """``xp`` that records: each operation as
    :class:`~heli_sim.numerics.columns.ScalarOps` computes it."""

    name = "trace"

    @staticmethod
    def _call(fn: str, *args):
        prog = _symbols(*args)
        if prog is None:        # all constants: Python computes it, as the scalar path would
            return SCALAR_FUNCTIONS[fn](*args)
        return prog.emit(f"{fn}({', '.join(_ref(a) for a in args)})")

    def sin(self, v): return self._call("math.sin", v)
    def cos(self, v): return self._call("math.cos", v)
    def sqrt(self, v): return self._call("math.sqrt", v)
    def atan2(self, y, x): return self._call("math.atan2", y, x)
    def copysign(self, a, b): return self._call("math.copysign", a, b)
    def isfinite(self, v): return self._call("math.isfinite", v)
    def abs(self, v): return self._call("abs", v)

    def nonfinite(self, v):
        prog = _symbols(v)
        if prog is None:
            return not math.isfinite(v)
        return prog.emit(f"not math.isfinite({_ref(v)})")

    @staticmethod
    def where(cond, a, b):
        if not isinstance(cond, Symbol):
            return a if cond else b
        return cond.program.emit(f"{_ref(a)} if {_ref(cond)} else {_ref(b)}")

    @staticmethod
    def sign(v):
        if not isinstance(v, Symbol):
            return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0 * v)
        r = _ref(v)
        return v.program.emit(f"1.0 if {r} > 0.0 else (-1.0 if {r} < 0.0 else 0.0 * {r})")

    @staticmethod
    def clip(v, lo, hi):
        prog = _symbols(v, lo, hi)
        if prog is None:
            return lo if v < lo else (hi if v > hi else v)
        r, rl, rh = _ref(v), _ref(lo), _ref(hi)
        return prog.emit(f"{rl} if {r} < {rl} else ({rh} if {r} > {rh} else {r})")


SCALAR_FUNCTIONS: dict[str, Callable] = {
    "math.sin": math.sin, "math.cos": math.cos, "math.sqrt": math.sqrt, "math.atan2": math.atan2,
    "math.copysign": math.copysign, "math.isfinite": math.isfinite, "abs": abs}

TRACE = TraceOps()


# -- templates: nested tuples / lists / NamedTuples of floats --------------------

def _is_namedtuple(v) -> bool:
    return isinstance(v, tuple) and hasattr(v, "_fields")


def flatten(tree) -> list:
    """The leaves of ``tree`` in order (None is structure, not a leaf)."""
    if tree is None:
        return []
    if isinstance(tree, (tuple, list)):
        return [leaf for t in tree for leaf in flatten(t)]
    return [tree]


def rebuild(tree, leaves: list, pos: int = 0):
    """``tree``'s structure, its leaves replaced from ``leaves[pos:]``; returns (tree', pos')."""
    if tree is None:
        return None, pos
    if isinstance(tree, (tuple, list)):
        items = []
        for t in tree:
            v, pos = rebuild(t, leaves, pos)
            items.append(v)
        if _is_namedtuple(tree):
            return type(tree)(*items), pos
        return (tuple(items) if isinstance(tree, tuple) else items), pos
    return leaves[pos], pos + 1


@dataclass
class TracedFunction:
    """A recorded program: ``name(a0, ..., o0, ...)`` reading each argument from a float64 array
    and writing each result into one; the templates give the layouts (result leaves: "f" float,
    "b" flag)."""

    name: str
    source: str
    arg_templates: tuple
    result_templates: tuple

    @property
    def result_sizes(self) -> tuple[int, ...]:
        return tuple(len(flatten(t)) for t in self.result_templates)

    def unpack(self, i: int, values) -> Any:
        """Result ``i`` (flat values) in the structure the traced function returned.

        Flags come back as bools.
        """
        kinds = flatten(self.result_templates[i])
        return rebuild(self.result_templates[i], [bool(v) if k == "b" else float(v)
                                                  for k, v in zip(kinds, values)])[0]


def trace(fn: Callable, arg_templates: tuple, name: str,
          flag_results: tuple[int, ...] = ()) -> TracedFunction:
    """Record ``fn(TRACE, *args)`` on symbols shaped like ``arg_templates``.

    ``fn`` must return a tuple; each entry becomes one output array. Results whose
    index is in ``flag_results`` hold flags (bools).
    """
    prog = Program()
    args = []
    for i, tmpl in enumerate(arg_templates):
        leaves = flatten(tmpl)
        args.append(rebuild(tmpl, [Symbol(prog, f"a{i}[{j}]") for j in range(len(leaves))])[0])
    results = fn(TRACE, *args)
    if not isinstance(results, tuple):
        raise TraceError(f"{name}: the traced function must return a tuple of results")
    body = list(prog.lines)
    templates = []
    for j, res in enumerate(results):
        leaves = flatten(res)
        for k, leaf in enumerate(leaves):
            if not isinstance(leaf, (Symbol, bool, int, float)):
                raise TraceError(f"{name}: result {j} has a leaf of type {type(leaf).__name__}")
            body.append(f"o{j}[{k}] = {_ref(leaf)}")
        kind = "b" if j in flag_results else "f"
        templates.append(rebuild(res, [kind] * len(leaves))[0])
    params = [f"a{i}" for i in range(len(arg_templates))] + [f"o{j}" for j in range(len(results))]
    src = (f"def {name}({', '.join(params)}):\n"
           f"    # traced from {getattr(fn, '__module__', '?')}."
           f"{getattr(fn, '__qualname__', '?')}\n"
           + "".join(f"    {line}\n" for line in body) + "    return 0\n")
    return TracedFunction(name, src, tuple(arg_templates), tuple(templates))


def kernel_cache_dir() -> Path:
    """Where generated modules and numba's cache live (``$HELI_KERNEL_CACHE`` or
    ``~/.cache/heli_sil/kernels``)."""
    env = os.environ.get("HELI_KERNEL_CACHE")
    if env:
        base = Path(env)
    else:
        cache_home = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
        base = cache_home / "heli_sil" / "kernels"
    base.mkdir(parents=True, exist_ok=True)
    return base


def load_module(tag: str, sources: list[str], jit_names: list[str], jit: bool = True,
                inline_names: tuple[str, ...] = ()):
    """Import the module made of ``sources`` (function definitions), numba compiling ``jit_names``.

    The module is a file in :func:`kernel_cache_dir` named by the hash of its text,
    so numba's ``cache=True`` reuses the machine code of an earlier process.
    ``jit=False`` gives the same functions uncompiled (for tests). ``inline_names``: the
    functions numba inlines into their callers (small ones called in a hot loop).

    The functions are compiled without numba's reference counting (``_nrt=False``): with
    it, every array passed to a call or sliced takes and drops a count by an atomic
    instruction, which was a fifth of a compiled loop's time (perf). So they cannot
    allocate an array (``np.zeros``, ``a[:] = b``): callers pass the room they need.
    """
    header = ("# Generated by heli_sim.numerics.column_compiler: do not edit "
              "(the cache file is named by its hash).\n"
              "import math\n\nimport numpy as np\n\n\n")
    footer = ""
    if jit:
        footer = ("\n\nimport numba  # noqa: E402\n\n"
                  f"for _name in {list(jit_names)!r}:\n"
                  f"    _inline = 'always' if _name in {tuple(inline_names)!r} else 'never'\n"
                  "    globals()[_name] = numba.njit(cache=True, nogil=True, _nrt=False,\n"
                  "                                  inline=_inline)(globals()[_name])\n")
    text = header + "\n\n".join(sources) + footer
    mod_name = f"heli_kernels_{tag}_{hashlib.sha256(text.encode()).hexdigest()[:16]}"
    if mod_name in sys.modules:
        return sys.modules[mod_name]
    path = kernel_cache_dir() / f"{mod_name}.py"
    if not path.exists() or path.read_text() != text:
        tmp = path.with_name(f"{path.name}.tmp{os.getpid()}")
        tmp.write_text(text)
        os.replace(tmp, path)    # atomic: a parallel process never imports half a file
    if jit and not list((path.parent / "__pycache__").glob(f"{mod_name}.*.nbi")):
        # numba has no machine code for this module yet: the first calls compile it (say so)
        print(f"compiling {tag} kernels with numba (once per machine, 10-20 s; "
              f"cache {path.parent})", file=sys.stderr, flush=True)
    spec = importlib.util.spec_from_file_location(mod_name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules[mod_name] = module
    return module
