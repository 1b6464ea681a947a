"""The house rules that keep the tree navigable, checked on the source: which room may import which,
no function over 150 lines, no path of a development machine in the tree."""

from __future__ import annotations

import ast
import json
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_FUNCTION_LINES = 150


def _modules(folder: str) -> list[Path]:
    return sorted(p for p in (ROOT / folder).rglob("*.py") if "__pycache__" not in p.parts)


def _imports(path: Path) -> set[str]:
    """Every module a file imports (absolute names; relative imports resolved against its package)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    pkg = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                out.add(".".join([*base, node.module] if node.module else base))
            elif node.module:
                out.add(node.module)
    return out


def _offenders(folder: str, forbidden) -> list[str]:
    return [f"{p.relative_to(ROOT)} imports {m}" for p in _modules(folder) for m in sorted(_imports(p)) if forbidden(p, m)]


def _top(m: str) -> str:
    return m.split(".")[0]


def test_the_library_imports_no_orchestration():
    bad = _offenders("robosaber", lambda p, m: _top(m) in {"pipeline", "stages", "ray", "duckdb"})
    assert not bad, bad


def test_lower_rooms_import_nothing_above_them():
    """``game/`` and ``motion/`` use only each other and ``robosaber.errors`` of the library."""
    allowed = {"robosaber.game", "robosaber.motion", "robosaber.errors"}

    def above(p: Path, m: str) -> bool:
        return m.startswith("robosaber") and m != "robosaber" and not any(m == a or m.startswith(a + ".") for a in allowed)

    bad = _offenders("robosaber/game", above) + _offenders("robosaber/motion", above)
    assert not bad, bad


def test_stages_import_no_other_stage_and_commands_import_no_stage():
    def other_stage(p: Path, m: str) -> bool:
        return _top(m) == "stages" and m not in ("stages", f"stages.{p.stem}")

    bad = [x for x in _offenders("stages", other_stage) if not x.startswith("stages/__init__.py")]
    assert not bad, bad
    cli = [p for p in _modules("pipeline") if p.stem == "cli" or p.stem.startswith("commands")]
    bad = [f"{p.relative_to(ROOT)} imports {m}" for p in cli for m in _imports(p) if _top(m) == "stages"]
    assert not bad, bad


@pytest.mark.parametrize("folder", ["robosaber", "pipeline", "stages"])
def test_no_function_is_longer_than_the_house_limit(folder):
    long = []
    for p in _modules(folder):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert not long, long


def test_no_path_of_a_development_machine_in_the_tree():
    files = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-co", "--exclude-standard"], capture_output=True,
                           text=True, check=True).stdout.split()
    pattern = re.compile(r"(?<![\w.])/(?:work|root|home/[a-z_][\w-]*)/[\w.-]")
    bad = []
    for name in files:
        path = ROOT / name
        if path.suffix not in {".py", ".md", ".json", ".yaml", ".yml", ".toml", ".sh", ".txt", ".cfg", ""} or not path.is_file():
            continue
        try:
            text = path.read_text()
        except (UnicodeDecodeError, OSError):
            continue
        bad += [f"{name}:{i + 1}" for i, line in enumerate(text.splitlines()) if pattern.search(line)]
        if name.startswith("models/") and path.suffix == ".json":
            # a model's records (args, data) name files relative to the checkout, never absolutely
            bad += [f"{name}: absolute path {v!r}" for v in _strings(json.loads(text)) if v.startswith("/")]
    assert not bad, bad


def _strings(value) -> list[str]:
    if isinstance(value, str):
        return [value]
    if isinstance(value, dict):
        return [s for v in value.values() for s in _strings(v)]
    if isinstance(value, list):
        return [s for v in value for s in _strings(v)]
    return []


def test_cited_documents_are_the_projects_own():
    """Docstrings cite ``docs/<file>.md`` (which exists), never a document outside the repository."""
    files = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-co", "--exclude-standard", "*.py", "*.sh"],
                           capture_output=True, text=True, check=True).stdout.split()
    bare = re.compile(r"(?<![\w/])(beatsaber|map-formats|replay-formats|reference-systems|stack-notes)\.md")
    cited = re.compile(r"docs/([\w.-]+\.md)")
    bad = []
    for name in files:
        text = (ROOT / name).read_text()
        bad += [f"{name}: bare citation {m.group(0)}" for m in bare.finditer(text)]
        bad += [f"{name}: docs/{m.group(1)} does not exist" for m in cited.finditer(text) if not (ROOT / "docs" / m.group(1)).is_file()]
    assert not bad, bad


def test_ruff_finds_nothing():
    """The linter the project configures (``[tool.ruff]`` in pyproject.toml) passes on the whole tree."""
    import shutil
    import sys

    ruff = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")
    if ruff is None:
        pytest.fail("ruff is not installed: pip install -e '.[test]' brings it")
    res = subprocess.run([ruff, "check", "--no-cache", "."], cwd=ROOT, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
