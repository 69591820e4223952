"""The house by concept, checked on the source: rooms keep their private helpers, and
the things the package must have once (the flight clock, the images schema, the atomic
writer, the input checks) are defined once.

A room is a subpackage of heritage_survey (``flown``, ``plan``, ``io``, ...) or a
top-level module (``survey``, ``frame``, ...). The top-level private modules
``_checks`` and ``_resources`` are the package's shared internals: any room may use
them, by their public names.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "heritage_survey"
SHARED = {"_checks", "_resources"}


def _modules() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out.append((".".join(parts), path))
    return out


def _room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _is_package(module: str) -> bool:
    return (PKG.parent / Path(*module.split(".")) / "__init__.py").is_file()


def _resolve(module: str, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".") if _is_package(module) else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module: str, path: Path):
    """(target module, imported name or None, line) of every import of the package."""
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            target = _resolve(module, node)
            if not target.startswith("heritage_survey"):
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if (PKG.parent / Path(*sub.split("."))).with_suffix(".py").is_file() or _is_package(sub):
                    yield sub, None, node.lineno  # a module imported by name (from . import clock)
                else:
                    yield target, alias.name, node.lineno
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("heritage_survey"):
                    yield alias.name, None, node.lineno


def _cross_room_private(module: str, path: Path) -> list[str]:
    bad = []
    for target, name, line in _imports(module, path):
        if _room(target) == _room(module):
            continue
        inner = target.split(".")[2:] if _room(target) not in SHARED else []
        private_path = [p for p in inner if p.startswith("_")]
        if private_path or (name is not None and name.startswith("_")):
            what = f"{target}.{name}" if name else target
            bad.append(f"{module}:{line} imports {what}")
    return bad


def test_no_private_name_is_imported_across_rooms():
    bad = [b for module, path in _modules() for b in _cross_room_private(module, path)]
    assert not bad, "private names imported across rooms:\n" + "\n".join(bad)


def test_the_check_itself_sees_a_cross_room_private_import(tmp_path):
    """The walker is not blind: a private import from another room is reported, one from
    the same room or from the shared _checks is not."""
    fake = tmp_path / "join.py"
    fake.write_text("from ..plan.route import _Router\nfrom .sequence import _col\n"
                    "from .._checks import positive\nfrom ..flown import _pairs_base\n")
    bad = _cross_room_private("heritage_survey.flown.join", fake)
    assert len(bad) == 1 and "_Router" in bad[0]
    fake.write_text("from .flown import _pairs_base\n")
    assert len(_cross_room_private("heritage_survey.survey", fake)) == 1


def test_no_module_getattr():
    """No module-level __getattr__ hides an import cycle."""
    found = [str(p) for _, p in _modules() if re.search(r"^def __getattr__", p.read_text(), re.M)]
    assert not found


def _definitions(pattern: str) -> list[str]:
    rx = re.compile(pattern, re.M)
    return sorted(str(p.relative_to(PKG)) for _, p in _modules() if rx.search(p.read_text()))


@pytest.mark.parametrize("pattern, home", [
    (r"^def flight_order\(", ["plan/clock.py"]),                # the flight clock
    (r"^def (planned_times|flight_times|sortie_times_s)\(", ["plan/clock.py"]),
    (r"^\s*def leg_time_s\(", ["plan/clock.py", "plan/route.py"]),  # route's method delegates to the clock
    (r"^IMAGES = TableSchema\(", ["tables.py"]),                 # the images schema
    (r"IMAGE_COLUMNS", []),                                      # ... and no second copy of it
    (r"os\.replace\(|\.replace\(out\)|tempfile\.mkstemp\(", ["io/_atomic.py"]),  # the atomic writer
    (r"\.to_csv\([^)]*(path|out|tmp|/)|\.to_parquet\([^)]*(path|out|tmp|/)|np\.save\(open", []),
    (r"^def (_positive|_as_points|_number|_opt_float)\(", []),  # the input checks live in _checks
    (r"^def (as_points|positive|non_negative|integer|number)\(", ["_checks.py"]),
    (r"^def unique_image_names\(", ["io/exif.py"]),              # the duplicate-name rule
])
def test_defined_once(pattern, home):
    assert _definitions(pattern) == sorted(home)


def test_production_does_not_import_the_simulator():
    """The join, routing and the readers never depend on the test scaffolding."""
    users = sorted({str(p.relative_to(PKG)) for module, p in _modules() for target, _, _ in _imports(module, p)
                    if target.startswith("heritage_survey.synthetic") and _room(module) != "synthetic"})
    assert users == ["__init__.py", "demo.py"]
