"""A policy as a command line or a suite names it, parsed once: ``Entry``.

An entry is a baseline name (``observer-smc``, ``oracle``, ...), a trained model (a ``.zip``, an exported
``policy.pt2``, or the run folder holding one), or ``module:factory`` (a callable ``factory(scenario) ->
Policy``). ``Entry.parse`` decides which, once, and finds the model's files; the leaderboard, its cache, the
sweeps and ``ftmas evaluate`` all take the parsed value. A model file is unpickled and a module is imported and
run with your rights: name only what you trust.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

from ftmas_env.errors import OptionError, suggest

KINDS = ("baseline", "model", "factory")


@dataclass(frozen=True)
class Entry:
    """``name`` as given (the tables' name), ``kind`` one of KINDS, ``path`` the model's file or folder (a
    model only)."""

    name: str
    kind: str
    path: str | None = None

    @classmethod
    def parse(cls, name: str, shipped: bool = False) -> Entry:
        """The entry ``name`` names. A model is a path relative to the working directory, or else a shipped
        model of that name (``models/<name>``, found wherever the project is installed); with ``shipped`` (a
        suite's default entries) only the project's own model folders count, and they must be there. OptionError
        for a name that is none of the three."""
        from baselines import POLICIES
        from training.sb3_policy import SHIPPED_ROOT, shipped_model

        if not isinstance(name, str) or not name:
            raise OptionError(f"an entry is a baseline name, a model path or module:factory, got {name!r}")
        if name in POLICIES:
            return cls(name, "baseline")
        if shipped:
            path = SHIPPED_ROOT / name
            if not path.exists():
                raise OptionError(f"the shipped model {name} is missing from this installation ({path}): reinstall "
                                  "ftmas-env, or name the entries to run with --policy")
            _check_model(name, path)
            return cls(name, "model", str(path))
        path = Path(name)
        if not path.exists():
            path = shipped_model(name) or path
        if path.exists():
            _check_model(name, path)
            return cls(name, "model", str(path))
        if Path(name).parts[:1] == ("models",):
            shipped_names = sorted(str(p.relative_to(SHIPPED_ROOT)) for p in (SHIPPED_ROOT / "models").glob("*")
                                   if p.is_dir() and p.name != "seeds")
            raise OptionError(f"entry {name!r}: no such model here, and no shipped model of that name (the shipped "
                              f"ones: {', '.join(shipped_names)}, and their seeds under models/seeds)")
        if ":" in name:
            module, _, attr = name.partition(":")
            if not module or not attr:
                raise OptionError(f"entry {name!r}: a factory entry is package.module:factory, with both parts")
            return cls(name, "factory")
        raise OptionError(f"entry {name!r} is not a baseline{suggest(name, POLICIES)}, not module:factory, and "
                          f"{path} does not exist: give a baseline name ({', '.join(sorted(POLICIES))}), "
                          "package.module:factory, or a model .zip, .pt2 or run folder")

    @property
    def learned(self) -> bool:
        """A trained model: its numbers are reproducible to float32 precision only."""
        return self.kind == "model"

    @property
    def module(self) -> str | None:
        """The module of a ``module:factory`` entry."""
        return self.name.partition(":")[0] if self.kind == "factory" else None

    def load(self, scenario):
        """The Policy of this entry for ``scenario``."""
        from ftmas_env import get_scenario

        if self.kind == "baseline":
            from baselines import make_policy

            return make_policy(self.name, scenario)
        if self.kind == "model":
            from training.sb3_policy import SB3Policy, model_files

            if model_files(self.path)[0].suffix == ".pt2":
                from training.exported import ExportedPolicy

                return ExportedPolicy(self.path, scenario)
            return SB3Policy(self.path, scenario)
        module, _, attr = self.name.partition(":")
        try:
            factory = getattr(importlib.import_module(module), attr)
        except ModuleNotFoundError as exc:
            if exc.name == module or module.startswith(f"{exc.name}."):
                raise OptionError(f"entry {self.name!r}: module {exc.name!r} is not importable (is its folder on the "
                                  "Python path, and is it spelled right?)") from None
            raise OptionError(f"entry {self.name!r}: importing {module!r} failed: the module {exc.name!r} it imports "
                              "is not installed") from None
        except SyntaxError as exc:
            raise OptionError(f"entry {self.name!r}: {exc.filename}, line {exc.lineno}: {exc.msg}") from None
        except AttributeError:
            raise OptionError(f"entry {self.name!r}: module {module!r} has no attribute {attr!r}") from None
        if not callable(factory):
            raise OptionError(f"entry {self.name!r}: {attr!r} is not callable; give a factory(scenario) -> Policy")
        return factory(get_scenario(scenario))


def _check_model(name: str, path: Path) -> None:
    """OptionError, when the entry is parsed, if ``path`` is a file that is no model, holds no model file, or its
    .zip is no zip archive."""
    import zipfile

    from training.sb3_policy import model_files

    if path.is_file() and path.suffix not in (".zip", ".pt2"):
        raise OptionError(f"entry {name!r} is a file but not a model: give a .zip saved by SB3, a policy.pt2, or "
                          "a training run folder")
    model = model_files(path)[0]  # OptionError naming the missing model file
    if model.suffix == ".zip" and not zipfile.is_zipfile(model):
        raise OptionError(f"entry {name!r}: {model} is not a zip archive, so not a model saved by SB3")


def parse_entries(names, shipped: bool = False) -> list[Entry]:
    """The entries named, each once, in order (a model named twice, by two paths to the same folder, once);
    OptionError for an empty list or a name that is no entry."""
    if isinstance(names, str) or not names or not all(isinstance(p, str) and p for p in names):
        raise OptionError(f"give the entries as a non-empty list of names, paths or module:factory, got {names!r}")
    entries: dict[tuple, Entry] = {}
    for name in names:
        entry = Entry.parse(name, shipped)
        key = (entry.kind, str(Path(entry.path).resolve()) if entry.learned else entry.name)
        entries.setdefault(key, entry)
    return list(entries.values())


def check_model_support(entries: list[Entry]) -> None:
    """OptionError, before anything runs, when model entries are named but the ``rl`` extra (torch and
    stable-baselines3) that loads them is not installed."""
    import importlib.util

    models = [e.name for e in entries if e.learned]
    if models and importlib.util.find_spec("stable_baselines3") is None:
        raise OptionError(f"the model entries ({', '.join(models[:3])}{', ...' if len(models) > 3 else ''}) need the "
                          "rl extra: pip install \"torch==2.13.0\" \"ftmas-env[rl]\", or name the entries to run "
                          "with --policy")
