"""The leaderboard's cell cache: keys that cover everything a cell's result depends on, and robust files.

A cell (entry, scenario, seed) is cached under a key that hashes
  - the suite id, the entry's name, the scenario id, its overrides, the seed and whether a trace is kept;
  - the scenario's full definition (``Scenario.to_dict``: what the registry built, data files included);
  - the entry's code: the project's own source for every entry; for ``module:factory`` also the source of
    the module and of every module it imports that is not part of the standard library or an installed
    distribution (an entry whose module has no Python source cannot be fingerprinted and is not cached);
  - every file a model entry loads (``model.zip``, ``vecnormalize.pkl``, ``config.json``);
  - the versions of the libraries in the table's machine line.
Each file records its key and cell; a file that does not parse or does not match is reported by name,
moved aside and recomputed. Files are written atomically (write, then rename).
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
import json
import os
import sys
import sysconfig
import time
import warnings
from pathlib import Path

from ftmas_env.errors import OptionError

PROJECT_ROOT = Path(__file__).resolve().parents[1]
PROJECT_PACKAGES = ("ftmas_env", "baselines", "training", "benchmarks")
KEY_FIELDS = ("suite", "policy", "scenario", "overrides", "seed", "trace")


class NotFingerprintable(Exception):
    """The code of an entry cannot be hashed: its cells are run every time and not cached."""


def _sha(*parts: bytes) -> str:
    h = hashlib.sha256()
    for part in parts:
        h.update(len(part).to_bytes(8, "little"))
        h.update(part)
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Hash of the project's source (every package's .py files) and of the scenario data files it ships."""
    files = sorted([f for package in PROJECT_PACKAGES for f in (PROJECT_ROOT / package).rglob("*.py")]
                   + list((PROJECT_ROOT / "ftmas_env" / "scenarios" / "data").glob("*.json")))
    return _sha(*(str(f.relative_to(PROJECT_ROOT)).encode() + f.read_bytes() for f in files))[:16]


@functools.lru_cache(maxsize=1)
def library_versions() -> dict:
    """Versions of the libraries a cell's numbers depend on (the table's machine line)."""
    import importlib.metadata as md

    versions = {}
    for pkg in ("ftmas-env", "numpy", "scipy", "gymnasium", "pettingzoo", "cvxpy", "clarabel", "stable-baselines3",
                "torch", "ray"):
        try:
            versions[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            continue
    return versions


def _installed_roots() -> list[Path]:
    paths = sysconfig.get_paths()
    roots = {paths[k] for k in ("stdlib", "platstdlib", "purelib", "platlib") if k in paths}
    return [Path(r).resolve() for r in roots]


def _is_user_source(origin: str | None) -> bool:
    if not origin or not origin.endswith(".py"):
        return False
    path = Path(origin).resolve()
    if any(path.is_relative_to(PROJECT_ROOT / p) for p in PROJECT_PACKAGES):
        return False  # covered by code_fingerprint
    return not any(path.is_relative_to(root) for root in _installed_roots())


def _imported_names(source: str, package: str) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = importlib.util.resolve_name("." * node.level + (node.module or ""), package) if node.level \
                else node.module
            if base:
                names.add(base)
                names.update(f"{base}.{alias.name}" for alias in node.names)
    return names


def module_fingerprint(module: str) -> str:
    """Hash of a module's source and of the user modules it imports, transitively.

    Raises NotFingerprintable when the entry's module has no Python source file.
    """
    spec = importlib.util.find_spec(module)
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        raise NotFingerprintable(f"module {module!r} has no Python source to fingerprint")
    seen: dict[str, bytes] = {}
    todo = [(module, spec.origin)]
    while todo:
        name, origin = todo.pop()
        if origin in seen:
            continue
        source = Path(origin).read_bytes()
        seen[origin] = source
        package = name if origin.endswith("__init__.py") else name.rpartition(".")[0]
        for imported in sorted(_imported_names(source.decode(errors="replace"), package)):
            if imported.split(".")[0] in sys.builtin_module_names:
                continue
            try:
                sub = importlib.util.find_spec(imported)
            except (ImportError, ValueError, AttributeError):
                continue  # a name imported from a module, not a module
            if sub is not None and _is_user_source(sub.origin):
                todo.append((imported, sub.origin))
    return _sha(*(o.encode() + s for o, s in sorted(seen.items())))[:16]


def entry_fingerprint(entry) -> str:
    """Hash of what an ``Entry`` runs beyond the project: its module's code, or every file its model loads."""
    if entry.kind == "factory":
        return module_fingerprint(entry.module)
    if entry.kind == "baseline":
        return ""  # covered by code_fingerprint
    from training.sb3_policy import model_files

    try:
        files = [f for f in model_files(entry.path) if f is not None]
    except Exception:
        return "missing"  # the cell fails and is not cached
    return _sha(*(f.name.encode() + f.read_bytes() for f in files))[:16]


def cell_key(task: dict) -> str:
    """The cache key of a cell (see the module docstring); NotFingerprintable if it cannot be cached."""
    blob = json.dumps({k: task[k] for k in KEY_FIELDS}, sort_keys=True)
    entry = entry_fingerprint(task["entry"])
    return _sha(blob.encode(), task["scenario_digest"].encode(), entry.encode(), code_fingerprint().encode(),
                json.dumps(library_versions(), sort_keys=True).encode())[:24]


def scenario_digest(scenario) -> str:
    """Hash of a scenario's full definition."""
    return _sha(json.dumps(scenario.to_dict(), sort_keys=True).encode())[:16]


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that a reader sees the old file or the new one, never a part."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class CellCache:
    """``OUT/.cache/<key>.json`` files, each ``{"key", "cell", "row"}``."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        if self.folder.parent.exists() and not self.folder.parent.is_dir():
            raise OptionError(f"--out {self.folder.parent} is a file: give a folder for the tables and the cache")
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OptionError(f"cannot make the cache folder {self.folder}: {exc.strerror}") from None
        self.problems: list[str] = []

    def _path(self, key: str) -> Path:
        return self.folder / f"{key}.json"

    def get(self, key: str, task: dict) -> dict | None:
        """The cached row of ``task``, or None; a corrupt or foreign file is reported and moved aside."""
        path = self._path(key)
        if not path.is_file():
            return None
        try:
            data = json.loads(path.read_text())
            row = data["row"]
            if data["key"] != key or data["cell"] != [task["policy"], task["scenario"], task["seed"]] \
                    or row["status"] not in ("ok", "n/a"):
                raise ValueError("it belongs to another cell")
        except (OSError, ValueError, KeyError, TypeError) as exc:
            aside = path.with_name(f"{path.name}.bad-{int(time.time())}")
            os.replace(path, aside)
            problem = f"cache file {path} is unusable ({type(exc).__name__}: {exc}); moved to {aside.name}, recomputing"
            warnings.warn(problem, stacklevel=2)
            self.problems.append(problem)
            return None
        return row

    def put(self, key: str, task: dict, row: dict) -> None:
        write_atomic(self._path(key), json.dumps({"key": key, "cell": [task["policy"], task["scenario"], task["seed"]],
                                                  "row": row}))
