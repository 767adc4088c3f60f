"""Docstrings as a contract, in the manner of python-control's ``docstrings_test.py``.

1. every ``param()`` field of every parameter set has a doc and, when it holds a number, a unit
   (``"1"`` for a dimensionless one);
2. every ``>>>`` example of every module runs and prints what it shows;
3. in the modules of :data:`STRICT`, every public function documents each argument in its
   numpydoc ``Parameters`` section, and every float or array argument states its unit in
   brackets (``[Pa]``, ``[s]``, ``[1]``) or names its type as one that carries units itself.
"""

from __future__ import annotations

import dataclasses
import doctest
import importlib
import inspect
import pkgutil
import re
import types
import typing
from collections.abc import Iterator
from pathlib import Path

import pytest

from replay.params import Validated

PACKAGES = ("replay", "schemes", "importers", "reports")

# modules held to rule 3 (the ones written against it; add a module once it complies)
STRICT = (
    "importers.readers",
    "replay.atomic",
    "replay.config",
    "replay.decimate",
    "replay.results",
    "reports.analysis",
    "reports.metrics_config",
    "schemes.actual",
    "schemes.actual_enhanced",
    "schemes.evaluation",
    "schemes.haptic_feedforward",
    "schemes.model_feedforward",
    "schemes.model_mpc",
    "schemes.registry",
    "schemes.spec",
    "schemes.world_models",
)


def _modules() -> Iterator[types.ModuleType]:
    for package in PACKAGES:
        root = importlib.import_module(package)
        yield root
        for info in pkgutil.walk_packages(root.__path__, f"{package}."):
            yield importlib.import_module(info.name)


MODULES = list(_modules())


def _parameter_sets() -> list[type]:
    found: dict[str, type] = {}
    for module in MODULES:
        for obj in vars(module).values():
            if (
                inspect.isclass(obj)
                and issubclass(obj, Validated)
                and dataclasses.is_dataclass(obj)
                and obj.__module__ == module.__name__
            ):
                found[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return [found[k] for k in sorted(found)]


PARAMETER_SETS = _parameter_sets()


def _is_numeric(tp: object) -> bool:
    if tp in (int, float):
        return True
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType, tuple, list):
        return any(_is_numeric(a) for a in typing.get_args(tp) if a is not type(None))
    return False


def test_the_parameter_sets_are_found() -> None:
    names = {cls.__name__ for cls in PARAMETER_SETS}
    assert {"TrunkParameters", "BladderParameters", "MpcConfig", "TurnConfig"} <= names


@pytest.mark.parametrize("cls", PARAMETER_SETS, ids=lambda c: c.__qualname__)
def test_every_param_has_a_doc_and_a_unit(cls: type) -> None:
    hints = typing.get_type_hints(cls)
    problems = []
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            continue  # a nested table documents its own fields
        if not f.metadata.get("doc"):
            problems.append(f"{f.name}: no doc")
        if _is_numeric(hints[f.name]) and not f.metadata.get("unit"):
            problems.append(f'{f.name} ({hints[f.name]}): no unit ("1" if dimensionless)')
    assert not problems, f"{cls.__qualname__}: " + "; ".join(problems)


DOCTEST_MODULES = [m for m in MODULES if ">>>" in Path(str(m.__file__)).read_text(encoding="utf-8")]


def test_some_modules_have_examples() -> None:
    assert {"replay.params", "schemes.spec", "replay.decimate"} <= {
        m.__name__ for m in DOCTEST_MODULES
    }


@pytest.mark.parametrize("module", DOCTEST_MODULES, ids=lambda m: m.__name__)
def test_examples_run(module: types.ModuleType) -> None:
    result = doctest.testmod(
        module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, verbose=False
    )
    assert result.failed == 0, f"{module.__name__}: {result.failed} of {result.attempted} failed"


_SECTION = re.compile(r"^(?P<title>[A-Z][A-Za-z ]+)\n-{3,}\n", re.M)
_ITEM = re.compile(
    r"^(?P<names>\*{0,2}[A-Za-z_][\w]*(?:\s*,\s*\*{0,2}[A-Za-z_][\w]*)*)\s*(?::\s*(?P<type>.*))?$"
)


def documented_parameters(doc: str) -> dict[str, str]:
    """``name -> type and description`` of a numpydoc ``Parameters`` section."""
    sections = list(_SECTION.finditer(doc))
    for i, sec in enumerate(sections):
        if sec.group("title") != "Parameters":
            continue
        end = sections[i + 1].start() if i + 1 < len(sections) else len(doc)
        out: dict[str, str] = {}
        current: list[str] = []
        for line in doc[sec.end() : end].splitlines():
            item = _ITEM.match(line)
            if item and not line.startswith(" "):
                current = [n.strip().lstrip("*") for n in item.group("names").split(",")]
                for name in current:
                    out[name] = item.group("type") or ""
            else:
                for name in current:
                    out[name] += " " + line.strip()
        return {k: v.strip() for k, v in out.items()}
    return {}


def test_the_parser_reads_a_numpydoc_section() -> None:
    doc = "Sum.\n\nParameters\n----------\nx, y : float\n    Lengths [m].\nn : int\n\nReturns\n-------\nz\n"
    assert documented_parameters(doc) == {
        "x": "float Lengths [m].",
        "y": "float Lengths [m].",
        "n": "int",
    }


def _needs_unit(annotation: str, described: str) -> bool:
    kind = described.split(".")[0]  # the documented type and the first sentence
    if re.search(r"\b(bool|mapping|dict|str)\b", kind):
        return False  # flags, tables of columns and text carry no unit
    numeric = re.search(r"\b(float|ndarray|array)\b", f"{annotation} {kind}")
    return bool(numeric) and "[" not in described


def _public_functions(
    module: types.ModuleType,
) -> Iterator[tuple[str, typing.Callable[..., object]]]:
    public = getattr(module, "__all__", None)
    for name, obj in vars(module).items():
        if name.startswith("_") or (public is not None and name not in public):
            continue
        if inspect.isfunction(obj) and obj.__module__ == module.__name__:
            yield name, obj


@pytest.mark.parametrize("name", STRICT)
def test_public_functions_document_every_argument_with_its_unit(name: str) -> None:
    module = importlib.import_module(name)
    problems = []
    for fname, fn in _public_functions(module):
        doc = inspect.getdoc(fn) or ""
        documented = documented_parameters(doc)
        for arg in inspect.signature(fn).parameters.values():
            if arg.name in ("self", "cls"):
                continue
            if arg.name not in documented:
                problems.append(f"{fname}({arg.name}): not in its Parameters section")
            elif _needs_unit(str(arg.annotation), documented[arg.name]):
                problems.append(f"{fname}({arg.name}): a number or array without a [unit]")
    assert not problems, f"{name}:\n" + "\n".join(problems)


def test_docstrings_cite_nothing_outside_the_repository() -> None:
    root = Path(__file__).resolve().parents[1]
    outside = re.compile(r"\.\./shared|(?<![/\w])MODEL\.md")
    bad = [
        f"{m.__name__}: {line.strip()}"
        for m in MODULES
        for line in Path(str(m.__file__)).read_text(encoding="utf-8").splitlines()
        if outside.search(line)
    ]
    assert not bad, "\n".join(bad)
    assert (root / "docs" / "MODEL.md").is_file()


def test_the_unit_rule_flags_a_number_without_a_unit() -> None:
    assert _needs_unit("float", "float Time constant of the valve.")
    assert _needs_unit("np.ndarray", "array Commanded inner pressure.")
    assert not _needs_unit("float", "float Time constant of the valve [s].")
    assert not _needs_unit("np.ndarray | None", "bool array, optional Clipping flags.")
    assert not _needs_unit("str", "str The preset's name.")
