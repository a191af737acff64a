"""Every public function, class and method of frictionfem has a docstring.

The public API of a module is its ``__all__`` when it has one, otherwise every name not starting
with an underscore that the module itself defines (functions, classes, numba-compiled functions);
for a public class, its public methods and properties defined in the class body. A dataclass's
generated ``Name(field: type, ...)`` text does not count as a docstring. The test fails naming
every public name without one (the docs build, ``python -m sphinx -W``, refuses them too).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import frictionfem


def _modules() -> list[str]:
    names = ["frictionfem"]
    for info in pkgutil.walk_packages(frictionfem.__path__, "frictionfem."):
        names.append(info.name)
    return sorted(names)


def _doc(obj) -> str:
    fn = getattr(obj, "py_func", None)           # a numba dispatcher: the Python function's docstring
    doc = (fn if fn is not None else obj).__doc__ or ""
    if inspect.isclass(obj) and hasattr(obj, "__dataclass_fields__") and doc.startswith(obj.__name__ + "("):
        return ""                                  # dataclasses' generated signature
    return doc.strip()


def _is_api_object(obj) -> bool:
    return inspect.isclass(obj) or inspect.isfunction(obj) or inspect.ismethod(obj) or hasattr(obj, "py_func")


def _public_names(mod) -> list[tuple[str, object]]:
    explicit = getattr(mod, "__all__", None)
    if explicit is not None:
        return [(n, getattr(mod, n)) for n in explicit if _is_api_object(getattr(mod, n))]
    out = []
    for n, obj in vars(mod).items():
        if n.startswith("_") or not _is_api_object(obj):
            continue
        home = getattr(getattr(obj, "py_func", obj), "__module__", None)
        if home == mod.__name__:
            out.append((n, obj))
    return out


def _class_members(cls) -> list[tuple[str, object]]:
    out = []
    for n, member in vars(cls).items():
        if n.startswith("_"):
            continue
        if isinstance(member, property):
            out.append((n, member.fget))
        elif isinstance(member, (staticmethod, classmethod)):
            out.append((n, member.__func__))
        elif inspect.isfunction(member):
            out.append((n, member))
    return out


def missing_docstrings() -> list[str]:
    """Qualified names of the public modules, functions, classes and methods without a docstring."""
    missing: list[str] = []
    seen: set[int] = set()
    for name in _modules():
        mod = importlib.import_module(name)
        if not (mod.__doc__ or "").strip():
            missing.append(f"{name} (module)")
        for n, obj in _public_names(mod):
            if not _doc(obj):
                missing.append(f"{name}.{n}")
            if inspect.isclass(obj) and id(obj) not in seen and obj.__module__.startswith("frictionfem"):
                seen.add(id(obj))
                for mn, member in _class_members(obj):
                    if not (member.__doc__ or "").strip():
                        missing.append(f"{obj.__module__}.{obj.__qualname__}.{mn}")
    return sorted(set(missing))


def test_every_public_name_has_a_docstring():
    missing = missing_docstrings()
    assert not missing, f"{len(missing)} public name(s) without a docstring:\n  " + "\n  ".join(missing)


def test_the_walk_sees_the_api():
    """The walk is not vacuous: it finds the entry points of every model."""
    names = set()
    for name in _modules():
        mod = importlib.import_module(name)
        names.update(f"{name}.{n}" for n, _ in _public_names(mod))
    for expected in ("frictionfem.simulate", "frictionfem.load_config", "frictionfem.sweep.run_sweep",
                     "frictionfem.fit.fit_rows", "frictionfem.oned.run.run_oned", "frictionfem.asperity.run.run_gw",
                     "frictionfem.granular.shear.run.run_shear", "frictionfem.friction.mu"):
        assert expected in names, expected
