"""The registry of controllers: built-in, installed (entry points) and a user's own file.

A scenario's ``controller.kind`` is resolved here, in this order:

1. a registered kind: the built-in ones (``fl``, ``asmc``, ``smc``, ``pid``, ``lqr``,
   ``geometric``) and any class passed to `register`;
2. an installed package's entry point in the group ``quadctl.controllers`` (name = kind, value
   ``module:Class``);
3. ``"path/to/file.py:ClassName"`` (a path relative to the scenario file's folder, else to the
   working directory) or ``"package.module:ClassName"``.

A class found by 2 or 3 is checked against the interface (`quadctl.control.interface`) and
registered under the string that found it, so the scenario keeps the kind as written.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from importlib.metadata import entry_points
from pathlib import Path
from typing import get_args

from numba.core.dispatcher import Dispatcher

from quadctl.control.interface import (
    OUTPUTS, Controller, ControllerInterfaceError, compiled, source_hash,
)

ENTRY_POINT_GROUP = "quadctl.controllers"

_REGISTRY: dict[str, type[Controller]] = {}
_BY_KEY: dict[str, type[Controller]] = {}


class UnknownControllerError(ValueError):
    """A controller kind that resolves to nothing (one-line message listing the known kinds)."""


def register(cls: type[Controller], kind: str | None = None, *, source: str = "builtin",
             spec: str = "") -> type[Controller]:
    """Check `cls` against the controller interface and register it under `kind` (default: its
    ``kind`` field's default). Usable as a class decorator. Returns the class."""
    check_interface(cls)
    kind = kind or cls.model_fields["kind"].default
    known = _REGISTRY.get(kind)
    if known is not None and known is not cls:
        if known.source == "builtin" and source == "builtin":
            raise ControllerInterfaceError(f"controller kind '{kind}' is registered twice")
    cls.source = source
    cls.spec = spec or kind
    if not isinstance(cls.step, Dispatcher):
        cls.step = compiled(cls.step)
    if source != "builtin":
        cls.source_digest = source_hash(cls)
    _REGISTRY[kind] = cls
    _REGISTRY.setdefault(cls.model_fields["kind"].default, cls)
    _BY_KEY[str(cls.kernel_key())] = cls
    return cls


def kind_values(cls) -> tuple:
    """The values the class's ``kind`` field accepts (its Literal's, else its default)."""
    args = get_args(cls.model_fields["kind"].annotation)
    return tuple(a for a in args if isinstance(a, str)) or (cls.model_fields["kind"].default,)


def registered_canonical(cls, data: dict) -> dict:
    """`data` with a kind that found `cls` by file, module or entry point replaced by the
    class's own kind (the spec is kept by the class: it is what the scenario dumps)."""
    if data.get("kind") in kind_values(cls):
        return data
    return {**data, "kind": cls.model_fields["kind"].default}


def check_interface(cls) -> None:
    """Raise ControllerInterfaceError (one line) unless `cls` is a usable controller class."""
    name = getattr(cls, "__name__", repr(cls))
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise ControllerInterfaceError(
            f"{name} is not a subclass of quadctl.control.Controller")
    field = cls.model_fields.get("kind")
    if field is None or not isinstance(field.default, str) or not field.default:
        raise ControllerInterfaceError(f"{name}: needs a field kind: Literal[\"...\"] = \"...\"")
    step = cls.step
    if step is None or not callable(step):
        raise ControllerInterfaceError(
            f"{name}: needs a class attribute step = a function "
            "step(cp, cs, t, y, r, u, internals, work)")
    fn = getattr(step, "py_func", step)
    try:
        import inspect

        n = len(inspect.signature(fn).parameters)
    except (TypeError, ValueError):
        n = 8
    if n != 8:
        raise ControllerInterfaceError(
            f"{name}.step takes {n} arguments; expected 8: (cp, cs, t, y, r, u, internals, work)")
    if not (isinstance(cls.internals, tuple) and all(isinstance(s, str) for s in cls.internals)):
        raise ControllerInterfaceError(f"{name}.internals must be a tuple of names (str)")
    if len(set(cls.internals)) != len(cls.internals):
        raise ControllerInterfaceError(f"{name}.internals has duplicate names")
    if "init" not in vars(cls) and not any("init" in vars(b) for b in cls.__mro__[1:-1]
                                           if b is not Controller and issubclass(b, Controller)):
        raise ControllerInterfaceError(
            f"{name}: needs a method init(self, model, control_period, x0) -> (cp, cs)")
    if cls.output not in OUTPUTS:
        raise ControllerInterfaceError(
            f"{name}.output = {cls.output!r}; expected one of {', '.join(map(repr, OUTPUTS))}")
    if not (isinstance(cls.work_size, int) and cls.work_size >= 1):
        raise ControllerInterfaceError(f"{name}.work_size must be a positive int")


def registered_kinds() -> list[str]:
    """Kinds registered in this process (built-ins first)."""
    _load_builtins()
    return list(_REGISTRY)


def known_kinds() -> list[str]:
    """Registered kinds and those installed packages offer through entry points."""
    kinds = registered_kinds()
    for ep in _entry_points():
        if ep.name not in kinds:
            kinds.append(ep.name)
    return kinds


def controller_class(kind: str, *, base_dir: Path | None = None) -> type[Controller]:
    """The controller class for ``controller.kind`` (see the module docstring for the order).

    Raises
    ------
    UnknownControllerError, ControllerInterfaceError
        With a one-line message.
    """
    _load_builtins()
    if not isinstance(kind, str):
        raise UnknownControllerError(
            f"controller kind {kind!r} must be a string; known: {', '.join(known_kinds())}")
    cls = _REGISTRY.get(kind)
    if cls is not None and (cls.source != "file" or cls.source_digest == source_hash(cls)):
        return cls              # (a file's class is looked up again once its file has changed)
    for ep in _entry_points():
        if ep.name == kind:
            try:
                obj = ep.load()
            except Exception as exc:   # a user's package: say what failed, in one line
                raise ControllerInterfaceError(
                    f"controller '{kind}' (entry point {ep.value}) does not import: "
                    f"{type(exc).__name__}: {_first_line(exc)}") from None
            return register(obj, kind, source="entry point", spec=kind)
    if ":" in kind:
        return _from_spec(kind, base_dir)
    raise UnknownControllerError(
        f"unknown controller kind {kind!r}; known: {', '.join(known_kinds())}, or "
        "'path/to/file.py:ClassName' or 'module:ClassName'")


def controller_for_key(key: str) -> type[Controller]:
    """The registered class whose `kernel_key` is `key` (used by the compiled dispatch)."""
    return _BY_KEY[key]


def _from_spec(kind: str, base_dir: Path | None) -> type[Controller]:
    target, _, cls_name = kind.rpartition(":")
    if not target or not cls_name.isidentifier():
        raise UnknownControllerError(
            f"controller kind {kind!r}: expected 'path/to/file.py:ClassName' or "
            "'module:ClassName'")
    if target.endswith(".py"):
        path = Path(target)
        candidates = [path] if path.is_absolute() else [
            p for p in ((base_dir / path) if base_dir else None, Path.cwd() / path) if p]
        found = next((p for p in candidates if p.is_file()), None)
        if found is None:
            raise UnknownControllerError(
                f"controller kind {kind!r}: file '{target}' not found (looked in "
                f"{', '.join(str(p.parent) for p in candidates)})")
        found = found.resolve()
        spec_str = f"{found}:{cls_name}"
        cached = _REGISTRY.get(spec_str)
        if cached is not None and cached.__dict__.get("source_digest") == source_hash(cached):
            _REGISTRY[kind] = cached      # registered before, and its file(s) are unchanged
            return cached
        module = _import_file(found, kind)
        source = "file"
    else:
        spec_str = kind
        try:
            module = importlib.import_module(target)
        except Exception as exc:
            raise ControllerInterfaceError(
                f"controller kind {kind!r}: module '{target}' does not import: "
                f"{type(exc).__name__}: {_first_line(exc)}") from None
        source = "module"
    cls = getattr(module, cls_name, None)
    if cls is None:
        raise UnknownControllerError(
            f"controller kind {kind!r}: '{target}' has no class '{cls_name}'")
    try:
        check_interface(cls)
    except ControllerInterfaceError as exc:
        raise ControllerInterfaceError(f"controller kind {kind!r}: {exc}") from None
    register(cls, spec_str, source=source, spec=spec_str)
    _REGISTRY[kind] = cls
    return cls


def _file_hash(path: Path) -> str:
    import hashlib

    return hashlib.sha1(path.read_bytes()).hexdigest()[:12]


def _import_file(path: Path, kind: str):
    """Import a user's controller file as a module of its own (named after its path and
    content, so that an edited file is a new module)."""
    name = f"quadctl_user_{path.stem}_{_file_hash(path)}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise ControllerInterfaceError(
            f"controller kind {kind!r}: '{path}' does not import: {type(exc).__name__}: "
            f"{_first_line(exc)}") from None
    return module


def _first_line(exc) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else "(no message)"


def _entry_points():
    try:
        return list(entry_points(group=ENTRY_POINT_GROUP))
    except Exception:   # pragma: no cover - broken metadata of some installed package
        return []


_BUILTINS_LOADED = False


def _load_builtins() -> None:
    global _BUILTINS_LOADED
    if not _BUILTINS_LOADED:
        _BUILTINS_LOADED = True
        import quadctl.control.params  # noqa: F401  (registers fl, asmc, smc)
        import quadctl.control.baselines  # noqa: F401  (registers pid, lqr, geometric)


def _rebuild(spec: str, data: dict):
    """Unpickle a controller: resolve its class by spec in this process, then its values."""
    cls = controller_class(spec)
    return cls.model_validate(registered_canonical(cls, data))
