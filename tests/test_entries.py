"""``training.entries.Entry``: an entry parsed once, and the same parse everywhere it is used."""

from pathlib import Path

import pytest

import benchmarks.cache as cache_mod
from baselines import POLICIES
from ftmas_env import get_scenario
from ftmas_env.errors import OptionError
from training.entries import Entry, parse_entries

ROOT = Path(__file__).resolve().parents[1]


def test_each_kind_of_entry_is_recognised(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert all(Entry.parse(name) == Entry(name, "baseline") for name in POLICIES)
    assert Entry.parse("tests.lb_entries:zero") == Entry("tests.lb_entries:zero", "factory")
    assert Entry.parse("tests.lb_entries:zero").module == "tests.lb_entries"
    model = Entry.parse("models/chain3-ars-v0")  # a shipped model, from another folder
    assert model.kind == "model" and model.learned and Path(model.path) == ROOT / "models" / "chain3-ars-v0"
    assert not Entry.parse("zero").learned


@pytest.mark.parametrize("name, match", [("", "baseline name"), (None, "baseline name"),
                                         ("observer_smc", "observer-smc"), ("no/such/folder", "does not exist")])
def test_a_name_that_is_no_entry_is_an_error_that_says_what_an_entry_is(name, match):
    with pytest.raises(OptionError, match=match):
        Entry.parse(name)


def test_a_file_that_is_not_a_model_is_refused_when_parsed(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(OptionError, match="not a model"):
        Entry.parse(str(tmp_path / "notes.txt"))


@pytest.mark.parametrize("name, match", [("os:nothing", "no attribute"), ("nosuchmodule:f", "not importable"),
                                         ("math:pi", "not callable")])
def test_a_factory_that_cannot_make_a_policy_is_an_error_when_loaded(name, match):
    with pytest.raises(OptionError, match=match):
        Entry.parse(name).load(get_scenario("paper-rl-v0"))


def test_a_list_of_entries_is_parsed_once_each_in_order():
    assert [e.name for e in parse_entries(["zero", "random", "zero"])] == ["zero", "random"]
    for bad in ([], "zero", ["zero", 3]):
        with pytest.raises(OptionError, match="non-empty list"):
            parse_entries(bad)


def test_the_cache_fingerprints_what_the_entry_runs():
    assert cache_mod.entry_fingerprint(Entry.parse("zero")) == ""  # a baseline: the project's code
    factory = cache_mod.entry_fingerprint(Entry.parse("tests.lb_entries:zero"))
    assert factory == cache_mod.module_fingerprint("tests.lb_entries")
    model = Entry.parse("models/chain3-ars-v0")
    assert cache_mod.entry_fingerprint(model) not in ("", "missing")
    assert cache_mod.entry_fingerprint(Entry("gone", "model", "no/such/model")) == "missing"


@pytest.mark.parametrize("make, match", [
    (lambda d: d.mkdir(), "no model at"),
    (lambda d: (d.mkdir(), (d / "config.json").write_text("{}")), "no model at"),
])
def test_a_folder_without_a_model_is_refused_when_parsed(tmp_path, make, match):
    make(tmp_path / "run")
    with pytest.raises(OptionError, match=match):
        Entry.parse(str(tmp_path / "run"))


def test_a_zip_that_is_no_archive_is_refused_when_parsed(tmp_path):
    (tmp_path / "model.zip").write_text("not a zip")
    with pytest.raises(OptionError, match="not a zip archive"):
        Entry.parse(str(tmp_path / "model.zip"))


@pytest.mark.parametrize("name", [":make", "mypackage.module:"])
def test_a_factory_with_an_empty_part_is_refused_when_parsed(name):
    with pytest.raises(OptionError, match="both parts"):
        Entry.parse(name)


def test_a_factory_module_that_fails_to_import_says_why(tmp_path, monkeypatch):
    (tmp_path / "needs_dep.py").write_text("import no_such_dependency_here\n\ndef make(s):\n    pass\n")
    (tmp_path / "bad_syntax.py").write_text("def make(:\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(OptionError, match="it imports is not installed"):
        Entry.parse("needs_dep:make").load(get_scenario("paper-rl-v0"))
    with pytest.raises(OptionError, match="bad_syntax.py, line 1"):
        Entry.parse("bad_syntax:make").load(get_scenario("paper-rl-v0"))


def test_one_model_named_by_two_paths_runs_once():
    entries = parse_entries(["zero", "models/chain3-ars-v0", str(ROOT / "models" / "chain3-ars-v0") + "/", "zero"])
    assert [e.name for e in entries] == ["zero", "models/chain3-ars-v0"]
