"""The import graph, read from the source: packages import in one direction only, no module uses
another module's private names, and an import sits at the top of its module unless a comment says
why it is deferred (a heavy package kept off start-up)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Each package and the packages it may import (the arrows of docs/develop.md, "Layout and data flow").
LAYERS = {
    "common": set(),
    "models": {"common"},
    "fmu": {"common", "models"},
    "controllers": {"common", "models"},
    "cosim": {"common", "models", "fmu", "controllers"},
    "analysis": {"common", "models", "fmu", "controllers", "cosim"},
    "study": {"common", "models", "fmu", "controllers", "cosim", "analysis"},
    "tools": {"common", "models", "fmu", "controllers", "cosim", "analysis", "study"},
}
MODULE_WIDE = "# Imports inside functions are deferred"


def modules():
    for package in LAYERS:
        for path in sorted((ROOT / package).rglob("*.py")):
            yield package, path


def dotted(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return "smarobot." + ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path):
    """(node, the absolute module it imports from, the names) of every import of a module."""
    here = dotted(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            yield node, target, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield node, a.name, []


def test_every_package_is_in_the_layers():
    found = {p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file()} - {"tests", "bench"}
    assert found == set(LAYERS)


@pytest.mark.parametrize("package", LAYERS)
def test_packages_import_in_one_direction(package):
    wrong = []
    for pkg, path in modules():
        if pkg != package:
            continue
        for node, target, names in imports(path):
            targets = [target] if names or not target.startswith("smarobot") else [target]
            if target == "smarobot":                                # `from smarobot import x`
                targets = [f"smarobot.{n}" for n in names]
            for t in targets:
                if t.startswith("smarobot."):
                    other = t.split(".")[1]
                    if other != package and other not in LAYERS[package]:
                        wrong.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {t}")
    assert not wrong, "\n".join(wrong)


def test_no_module_uses_another_modules_private_names():
    wrong = []
    for _, path in modules():
        here = dotted(path)
        aliases = {}                     # local name -> smarobot module it is bound to
        for node, target, names in imports(path):
            if not target.startswith("smarobot"):
                continue
            if target != here:
                for n in names:
                    if n.startswith("_") and not n.startswith("__"):
                        wrong.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {target}.{n}")
            for a in node.names:
                if isinstance(node, ast.ImportFrom):
                    aliases[a.asname or a.name] = f"{target}.{a.name}"
                elif a.asname:
                    aliases[a.asname] = a.name
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and node.attr.startswith("_") and not node.attr.startswith("__")):
                wrong.append(f"{path.relative_to(ROOT)}:{node.lineno} reads {node.value.id}.{node.attr}")
    assert not wrong, "\n".join(wrong)


def test_imports_are_at_the_top_unless_a_comment_defers_them():
    wrong = []
    for _, path in modules():
        text = path.read_text()
        if MODULE_WIDE in text:           # the command line: every command imports its job when it runs
            continue
        lines = text.split("\n")
        for fn in ast.walk(ast.parse(text)):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    said = lines[node.lineno - 1] + lines[node.lineno - 2] + lines[node.lineno - 3]
                    if "# deferred" not in said:
                        wrong.append(f"{path.relative_to(ROOT)}:{node.lineno}: {lines[node.lineno - 1].strip()}")
    assert not wrong, "\n".join(wrong)
