"""Docstrings as a contract, in the manner of python-control's ``docstrings_test.py``.

1. every ``param()`` field of every parameter set has a doc and, when it holds a number, a unit
   (``"1"`` for a dimensionless one);
2. every ``>>>`` example of every module runs and prints what it shows: pyproject's pytest
   configuration passes ``--doctest-modules`` over the four packages, so each example is a
   test item of the default run (``replay/atomic.py::replay.atomic.strict_json``);
3. in every module of the four packages (private ``_name`` modules aside), every public
   function documents each argument in its numpydoc ``Parameters`` section, and every float or
   array argument states its unit in brackets (``[Pa]``, ``[s]``, ``[1]``) or names its type
   as one that carries units itself; the CLI's commands document theirs as typer ``help``
   texts instead (that is what ``--help`` shows). :data:`PENDING` lists the functions not
   written up yet, each checked to still fail, so fixing one means deleting its line.
"""

from __future__ import annotations

import dataclasses
import doctest
import importlib
import inspect
import pkgutil
import re
import tomllib
import types
import typing
from collections.abc import Iterator
from pathlib import Path

import pytest

from replay.params import Validated

PACKAGES = ("replay", "schemes", "importers", "reports")
ROOT = Path(__file__).resolve().parents[1]

# the typer commands: their arguments are documented by typer.Option/Argument(help=...)
CLI_MODULE = "replay.cli"

# public functions whose Parameters sections are still to be written (module.function); empty
# now, and kept empty: a new public function is documented when it lands.
# test_pending_entries_still_fail refuses a line whose function passes.
PENDING: frozenset[str] = frozenset()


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


def test_pytest_runs_the_examples_of_every_package() -> None:
    # the >>> examples run as pytest items (--doctest-modules over the packages), so the
    # default `pytest` run, and a failing example, show each one by name
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    options = config["tool"]["pytest"]["ini_options"]
    assert "--doctest-modules" in options["addopts"].split()
    assert set(PACKAGES) <= set(options["testpaths"])
    assert {"ELLIPSIS", "NORMALIZE_WHITESPACE"} <= set(options["doctest_optionflags"])


@pytest.mark.parametrize("module", DOCTEST_MODULES, ids=lambda m: m.__name__)
def test_examples_are_found_by_the_doctest_finder(module: types.ModuleType) -> None:
    # a >>> that doctest does not see (outside any docstring) would never run
    assert doctest.DocTestFinder().find(module), f"{module.__name__}: no example found"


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


def _is_private_module(name: str) -> bool:
    return any(part.startswith("_") for part in name.split("."))


CHECKED = [
    m.__name__ for m in MODULES if not _is_private_module(m.__name__) and m.__name__ != CLI_MODULE
]


def _problems(fname: str, fn: typing.Callable[..., object]) -> list[str]:
    doc = inspect.getdoc(fn) or ""
    documented = documented_parameters(doc)
    problems = []
    for arg in inspect.signature(fn).parameters.values():
        if arg.name in ("self", "cls"):
            continue
        if arg.name not in documented:
            problems.append(f"{fname}({arg.name}): not in its Parameters section")
        elif _needs_unit(str(arg.annotation), documented[arg.name]):
            problems.append(f"{fname}({arg.name}): a number or array without a [unit]")
    return problems


def test_every_package_module_is_checked() -> None:
    assert {"schemes.models.trunk", "importers.load", "reports.turns", "replay.pipeline"} <= set(
        CHECKED
    )
    assert "schemes.models._validate" not in CHECKED  # private: its helpers are internal


@pytest.mark.parametrize("name", CHECKED)
def test_public_functions_document_every_argument_with_its_unit(name: str) -> None:
    module = importlib.import_module(name)
    problems = []
    for fname, fn in _public_functions(module):
        if f"{name}.{fname}" not in PENDING:
            problems.extend(_problems(fname, fn))
    assert not problems, f"{name}:\n" + "\n".join(problems)


def test_pending_entries_still_fail() -> None:
    for entry in sorted(PENDING):
        module_name, fname = entry.rsplit(".", 1)
        fn = dict(_public_functions(importlib.import_module(module_name))).get(fname)
        assert fn is not None, f"{entry}: no such public function (delete it from PENDING)"
        assert _problems(fname, fn), f"{entry} is documented now: delete it from PENDING"


def test_every_cli_option_has_a_help_text() -> None:
    cli = importlib.import_module(CLI_MODULE)
    problems = []
    for fname, fn in _public_functions(cli):
        if not fname.endswith("_cmd"):
            continue
        hints = typing.get_type_hints(fn, include_extras=True)
        for arg in inspect.signature(fn).parameters:
            metadata = getattr(hints.get(arg), "__metadata__", ())
            helps = [getattr(m, "help", None) for m in metadata]
            if not any(helps):
                problems.append(f"{fname}({arg}): no typer help text")
    assert not problems, "\n".join(problems)


def test_every_cli_command_shows_an_example() -> None:
    cli = importlib.import_module(CLI_MODULE)
    commands = [fn for name, fn in _public_functions(cli) if name.endswith("_cmd")]
    assert len(commands) >= 10
    missing = [fn.__name__ for fn in commands if "asreplay" not in (inspect.getdoc(fn) or "")]
    assert not missing, f"commands whose --help shows no example: {missing}"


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
