"""Every public function and class of the public API has a numpydoc docstring.

In the manner of python-control's ``control/tests/docstrings_test.py``: the public API is
``cosim.__all__`` and the public modules of ``biglide`` (and the modules ``cosim.__all__``'s names
come from); a public name is one without a leading underscore, defined in the module itself.
Two rules:

* weak, everywhere: a docstring exists;
* strong, on :data:`STRONG`: the docstring parses as numpydoc and, for a function (or a class's
  ``__init__`` / public method) with parameters, has a ``Parameters`` section naming each of
  them (``*args`` and ``**kwargs`` included, as ``*args`` / ``**kwargs``); a function that
  returns a value (its source says so: :func:`_returns_a_value`) has a ``Returns`` (or
  ``Yields``) section.

The fields of a dataclass or a NamedTuple are documented where they are declared: a field
followed by its own docstring (the form Sphinx's autodoc reads), or one whose ``field(metadata=
...)`` carries a ``description`` (:class:`biglide.parameters.Parameters`), needs no line in the
class's ``Parameters`` section; the others do. An enumeration is not called with its members'
values by users (``Mode(1)`` looks a member up): its constructor is not checked.
"""

from __future__ import annotations

import ast
import dataclasses
import enum
import importlib
import inspect
import textwrap
import warnings

import pytest
from numpydoc.docscrape import NumpyDocString

import cosim

#: public modules whose names are checked by the weak rule
PUBLIC_MODULES = sorted(
    {
        "biglide.control",
        "biglide.dynamics",
        "biglide.kinematics",
        "biglide.lmi",
        "biglide.metrics",
        "biglide.paper",
        "biglide.parameters",
        "biglide.pdc_design",
        "biglide.plant",
        "biglide.plots",
        "biglide.stability",
        "biglide.trajectory",
        "biglide.ts_model",
        *cosim._WHERE.values(),
    }
)

#: modules held to the strong rule (numpydoc sections naming every parameter): all of them
STRONG = PUBLIC_MODULES

#: public names known to lack a docstring, each to be documented (an entry whose name gains a
#: docstring fails, strict xfail, so that the list only shrinks)
MISSING: set[str] = set()


def _public(module_name):
    """(qualified name, object) of the public functions and classes defined in a module, with
    the public methods of those classes."""
    mod = importlib.import_module(module_name)
    names = getattr(mod, "__all__", None) or [n for n in vars(mod) if not n.startswith("_")]
    for name in sorted(names):
        obj = getattr(mod, name)
        if not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue
        if getattr(obj, "__module__", None) != module_name:
            continue  # imported from elsewhere: checked where it is defined
        yield f"{module_name}.{name}", obj
        if inspect.isclass(obj):
            for mname, meth in vars(obj).items():
                if mname.startswith("_") or not inspect.isfunction(meth):
                    continue
                yield f"{module_name}.{name}.{mname}", meth


def _cosim_api():
    """The objects of ``cosim.__all__`` (functions and classes)."""
    for name in cosim.__all__:
        obj = getattr(cosim, name)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            yield f"cosim.{name}", obj


def _declared_with_docstring(cls) -> set[str]:
    """The fields of a dataclass or NamedTuple documented where they are declared: an annotated
    name followed by a string (an attribute docstring), or a dataclass field whose metadata has a
    ``description``."""
    out: set[str] = set()
    if dataclasses.is_dataclass(cls):
        out |= {f.name for f in dataclasses.fields(cls) if f.metadata.get("description")}
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):  # no source (compiled): the Parameters section must say it all
        return out
    body = ast.parse(source).body[0].body  # type: ignore[attr-defined]
    for stmt, after in zip(body, body[1:]):
        if (
            isinstance(stmt, ast.AnnAssign)
            and isinstance(stmt.target, ast.Name)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
            and isinstance(after.value.value, str)
            and after.value.value.strip()
        ):
            out.add(stmt.target.id)
    return out


def _is_record(cls) -> bool:
    """A dataclass or a NamedTuple (whose constructor's parameters are its fields)."""
    return dataclasses.is_dataclass(cls) or (issubclass(cls, tuple) and hasattr(cls, "_fields"))


def _parameters(obj):
    """The parameter names a docstring must name (``self``/``cls`` left out; for a dataclass or
    NamedTuple, the fields not documented where they are declared)."""
    out = _signature(obj)
    if inspect.isclass(obj) and _is_record(obj):
        declared = _declared_with_docstring(obj)
        out = [p for p in out if p not in declared]
    return out


def _signature(obj):
    """The parameter names of ``obj`` (its constructor's for a class; ``self``/``cls`` left
    out)."""
    if inspect.isclass(obj) and issubclass(obj, enum.Enum):
        return []  # called with a member's value: a look-up, not a construction
    target = obj.__init__ if inspect.isclass(obj) else obj
    if not inspect.isfunction(target):  # a constructor inherited from a builtin (an exception)
        return []
    try:
        sig = inspect.signature(target)
    except (TypeError, ValueError):  # a builtin or compiled callable without a signature
        return []
    out = []
    for p in sig.parameters.values():
        if p.name in ("self", "cls"):
            continue
        prefix = {p.VAR_POSITIONAL: "*", p.VAR_KEYWORD: "**"}.get(p.kind, "")
        out.append(prefix + p.name)
    return out


def _documented(doc):
    """The names of a numpydoc docstring's Parameters and Other Parameters sections."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an unknown section or a malformed one fails
        parsed = NumpyDocString(doc)
    names = set()
    for section in ("Parameters", "Other Parameters"):
        for p in parsed[section]:
            for n in p.name.split(","):
                names.add(n.strip())
    return names


WEAK_CASES = sorted({name: obj for m in PUBLIC_MODULES for name, obj in _public(m)}.items())
WEAK_CASES += sorted(dict(_cosim_api()).items())
STRONG_CASES = [(n, o) for m in STRONG for n, o in _public(m)]


@pytest.mark.parametrize(
    ("name", "obj"),
    [
        pytest.param(n, o, id=n, marks=pytest.mark.xfail(strict=True, reason="no docstring yet"))
        if n in MISSING
        else pytest.param(n, o, id=n)
        for n, o in WEAK_CASES
    ],
)
def test_public_name_has_a_docstring(name, obj):
    assert inspect.getdoc(obj), f"{name} has no docstring"


@pytest.mark.parametrize(("name", "obj"), STRONG_CASES, ids=[n for n, _ in STRONG_CASES])
def test_numpydoc_names_every_parameter(name, obj):
    doc = inspect.getdoc(obj) or ""
    assert doc, f"{name} has no docstring"
    # a class documents its constructor's parameters in its own docstring (numpydoc's rule),
    # or in __init__'s
    if inspect.isclass(obj) and inspect.isfunction(obj.__init__):
        doc = (
            doc + "\n\n" + (inspect.getdoc(obj.__init__) or "") if "Parameters" not in doc else doc
        )
    params = _parameters(obj)
    if not params:
        return
    documented = _documented(doc)
    missing = [p for p in params if p not in documented]
    assert not missing, f"{name}: parameters not in its numpydoc Parameters section: {missing}"
    # a name the signature does not have: a stale entry, or prose numpydoc read as a parameter
    extra = sorted(documented - set(_signature(obj)))
    assert not extra, f"{name}: its Parameters section names what it does not take: {extra}"


def _returns_a_value(fn) -> bool:
    """Whether ``fn``'s source says it returns something: a return annotation other than None,
    or, without one, a ``return`` of a value or a ``yield`` in its own body (not in a nested
    function)."""
    try:
        node = ast.parse(textwrap.dedent(inspect.getsource(fn))).body[0]
    except (OSError, TypeError):  # no source (compiled): not decided here
        return False
    if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
        return False
    if node.returns is not None:
        return ast.unparse(node.returns) not in ("None", "NoReturn")

    def gives(n) -> bool:
        for c in ast.iter_child_nodes(n):
            if isinstance(c, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
                continue
            if isinstance(c, (ast.Yield, ast.YieldFrom)):
                return True
            if isinstance(c, ast.Return) and c.value is not None:
                if not (isinstance(c.value, ast.Constant) and c.value.value is None):
                    return True
            if gives(c):
                return True
        return False

    return gives(node)


RETURNING_CASES = [(n, o) for n, o in STRONG_CASES if inspect.isfunction(o) and _returns_a_value(o)]


@pytest.mark.parametrize(("name", "obj"), RETURNING_CASES, ids=[n for n, _ in RETURNING_CASES])
def test_numpydoc_says_what_is_returned(name, obj):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parsed = NumpyDocString(inspect.getdoc(obj) or "")
    assert parsed["Returns"] or parsed["Yields"], f"{name} returns a value: no Returns section"


def test_the_cases_are_not_empty():
    # a broken collection (an import renamed) must not pass by checking nothing
    assert len(WEAK_CASES) > 50 and len(STRONG_CASES) > 5 and len(RETURNING_CASES) > 50
