"""The layers of docs/design.md: every module imports alone, and the lower layers never import the upper ones."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from zoo.runs import PRELOADED

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sb3_nsr", "wrappers", "zoo", "measure")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = sorted(module_name(p) for package in PACKAGES for p in (ROOT / package).rglob("*.py"))


def imported_modules(path: Path) -> set[str]:
    """Every module a file imports, at any depth of its code (function-level imports included)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


# PRELOADED: the third-party packages imported before ours, once, as the benchmark's job processes start with
# them. They hold no module of this project, so a module of ours that needs another of ours still has to import it,
# and they take most of each interpreter's start (torch alone ~1 s).
#: In a fresh interpreter: the third-party packages, then each module of ours in a child forked from it (so that
#: no module sees another of ours imported); prints {module: traceback} of those that failed.
IMPORT_EACH_ALONE = """
import importlib, json, os, sys, traceback
for package in sys.argv[1].split(","):
    importlib.import_module(package)
failures = {}
for module in sys.argv[2:]:
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(read)
        try:
            importlib.import_module(module)
            message = b""
        except BaseException:
            message = traceback.format_exc().encode()
        os.write(write, message)
        os._exit(1 if message else 0)
    os.close(write)
    with os.fdopen(read, "rb") as pipe:
        message = pipe.read().decode()
    if os.waitpid(pid, 0)[1]:
        failures[module] = message or "the import exited the child"
print(json.dumps(failures))
"""


@pytest.fixture(scope="module")
def import_failures() -> dict[str, str]:
    command = [sys.executable, "-c", IMPORT_EACH_ALONE, ",".join(PRELOADED), *MODULES]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=True)
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("module", MODULES)
def test_module_imports_alone_in_a_fresh_interpreter(module, import_failures):
    assert module not in import_failures, import_failures.get(module)


def test_a_module_that_needs_another_of_ours_unimported_fails_alone(tmp_path):
    # What the test above catches: a module that reads one of ours without importing it (here sb3_nsr.vdn, which
    # the package's __init__ would import first, but this check imports only third-party packages first).
    (tmp_path / "needs_vdn.py").write_text("import sys\nsys.modules['sb3_nsr.vdn'].VDN\n")
    command = [sys.executable, "-c", IMPORT_EACH_ALONE, ",".join(PRELOADED), "needs_vdn", "sb3_nsr.vdn"]
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{ROOT}"}
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=True, env=env)
    failures = json.loads(result.stdout.strip().splitlines()[-1])
    assert list(failures) == ["needs_vdn"] and "KeyError" in failures["needs_vdn"]


@pytest.mark.parametrize("path", sorted((ROOT / "sb3_nsr" / "envs").glob("*.py")), ids=lambda p: p.name)
def test_tasks_import_no_wrapper_algorithm_or_command(path):
    allowed = ("sb3_nsr.envs", "sb3_nsr.common.numpy_networks")
    ours = {name for name in imported_modules(path) if within(name, "sb3_nsr") or within(name, "wrappers") or within(name, "zoo")}
    assert all(any(within(name, a) for a in allowed) for name in ours), sorted(ours)


@pytest.mark.parametrize("path", sorted((ROOT / "wrappers").glob("*.py")), ids=lambda p: p.name)
def test_wrappers_import_nothing_of_the_library(path):
    assert not {name for name in imported_modules(path) if within(name, "sb3_nsr") or within(name, "zoo")}


@pytest.mark.parametrize("package", ["sb3_nsr", "wrappers"])
def test_the_library_never_reaches_into_the_zoo(package):
    reaching = {str(p.relative_to(ROOT)) for p in (ROOT / package).rglob("*.py") if any(within(n, "zoo") for n in imported_modules(p))}
    assert not reaching


@pytest.mark.parametrize("package", ["sb3_nsr", "wrappers", "zoo"])
def test_no_command_or_library_module_imports_a_measuring_tool(package):
    reaching = {str(p.relative_to(ROOT)) for p in (ROOT / package).rglob("*.py") if any(within(n, "measure") for n in imported_modules(p))}
    assert not reaching


def test_tasks_read_their_opponents_from_the_package_data(monkeypatch):
    import sb3_nsr
    from sb3_nsr.envs.opponents import EXPERT_DIR_VARIABLE, model_path, shipped_expert_dir

    monkeypatch.delenv(EXPERT_DIR_VARIABLE, raising=False)
    assert shipped_expert_dir() == Path(sb3_nsr.__file__).parent / "pretrained"
    assert model_path("PacManPlayer-v0").is_file()
