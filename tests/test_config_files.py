"""Training config files (``training.runs.load_config``): a config based on another (``base``) changes only what it
names, sections and overrides merge key by key along the chain, a base is found beside its config or among the
shipped ones (never in the working folder), and a bad chain (a loop, a missing or malformed base, an unknown key in a
base, a file that is not UTF-8) is refused with the file, the config that named it, and the fix."""

import json

import pytest

from ftmas_env.errors import OptionError
from training.benchmarl_trainer import DEFAULTS as BENCHMARL
from training.benchmarl_trainer import SECTIONS
from training.runs import CONFIGS, load_config

DEFAULTS = {"scenario": "paper-v0", "timesteps": 1, "seed": 0, "overrides": {}, "ppo": {"n_steps": 1, "gamma": 0.99}}


def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_a_chain_of_bases_applies_the_first_base_first_and_merges_sections_key_by_key(tmp_path, monkeypatch):
    """grand <- parent <- child (in a subfolder, its base named relative to its own folder, read from another
    working folder): each file's values win over its base's, a section's keys merge, and the result has no
    ``base`` key (so a run's config.json records the resolved settings)."""
    _write(tmp_path / "grand.yaml", "scenario: chain3-v0\ntimesteps: 5\nppo: {n_steps: 8, gamma: 0.9}\n")
    _write(tmp_path / "parent.json", json.dumps({"base": "grand.yaml", "timesteps": 6, "ppo": {"gamma": 0.95}}))
    child = _write(tmp_path / "sub" / "child.yaml", "base: ../parent.json\nppo: {n_steps: 16}\n")
    monkeypatch.chdir(_write(tmp_path / "elsewhere" / "x", "").parent)
    cfg = load_config(child, DEFAULTS, sections=("ppo",))
    assert cfg == {"scenario": "chain3-v0", "timesteps": 6, "seed": 0, "overrides": {},
                   "ppo": {"n_steps": 16, "gamma": 0.95}}
    assert DEFAULTS["ppo"] == {"n_steps": 1, "gamma": 0.99}  # the defaults are not changed


def test_a_bare_base_name_without_a_file_beside_it_is_the_shipped_config():
    """The shipped one-factor configs name their base by its file name: each resolves to the base's settings with
    only its own keys changed."""
    base = load_config("chain3-rl-mappo-scale037-v0", BENCHMARL, sections=SECTIONS)
    cfg = load_config(CONFIGS / "chain3-rl-mappo-scale037-gamma-0.999-v0.yaml", BENCHMARL, sections=SECTIONS)
    assert cfg == dict(base, timesteps=4_000_000, benchmarl=dict(base["benchmarl"], gamma=0.999))


def test_a_shipped_base_name_is_taken_from_any_folder(tmp_path):
    mine = _write(tmp_path / "mine.yaml", "base: chain3-rl-mappo-scale037-v0\nseed: 7\n")
    cfg = load_config(mine, BENCHMARL, sections=SECTIONS)
    assert cfg == dict(load_config("chain3-rl-mappo-scale037-v0", BENCHMARL, sections=SECTIONS), seed=7)


@pytest.mark.parametrize("files, match", [
    ({"a.yaml": "base: a.yaml\n"}, r"comes back to it \(\S*/a.yaml -> \S*/a.yaml\)"),
    ({"a.yaml": "base: b.yaml\n", "b.yaml": "base: a.yaml\n"}, r"/a.yaml -> \S*/b.yaml -> \S*/a.yaml\)"),
    ({"a.yaml": "base: missing.yaml\n"}, r"a.yaml: its base 'missing.yaml' is neither a file beside it"),
    ({"a.yaml": "base: chain3-rl-mapo-v0\n"}, r"nor a shipped config \(did you mean 'chain3-rl-mappo-v0'"),
    ({"a.yaml": "base: sub/missing.yaml\n"}, r"its base 'sub/missing.yaml' is neither"),
    ({"a.yaml": "base: 3\n"}, "'base' must name a config file"),
    ({"a.yaml": "base: ''\n"}, "'base' must name a config file"),
    ({"a.yaml": "base: [b.yaml]\n"}, "'base' must name a config file"),
    ({"a.yaml": "base: b.yaml\n", "b.yaml": "timestep: 3\n"},
     r"unknown key 'timestep' in config file .*b.yaml \(the base of .*a.yaml\)"),
    ({"a.yaml": "base: b.yaml\n", "b.yaml": "overrides: [3]\n"}, r"b.yaml \(the base of .*: key 'overrides' must be"),
    ({"a.yaml": "base: b.yaml\n", "b.yaml": "ppo: 3\n"}, r"b.yaml \(the base of \S*a.yaml\): key 'ppo' must be a"),
    ({"a.yaml": "base: b.yaml\n", "b.yaml": "- a list\n"}, r"b.yaml \(the base of \S*a.yaml\) must hold a mapping"),
    ({"a.yaml": "base: b.yaml\n", "b.yaml": "ppo: {n_steps: [\n"}, r"b.yaml \(the base of \S*a.yaml\) does not parse"),
])
def test_a_bad_base_chain_is_refused_with_the_file_that_names_it(tmp_path, files, match):
    for name, text in files.items():
        _write(tmp_path / name, text)
    with pytest.raises(OptionError, match=match):
        load_config(tmp_path / "a.yaml", DEFAULTS, sections=("ppo",))


def test_a_bare_base_name_is_never_taken_from_the_working_folder(tmp_path, monkeypatch):
    """A base named ``mine.yaml`` beside neither the config nor among the shipped ones is refused, even where the
    working folder holds a ``mine.yaml``; a suffix-less name takes the file beside the config (``.yaml``) before
    a shipped config of that name."""
    config = _write(tmp_path / "cfg" / "a.yaml", "base: mine.yaml\n")
    _write(tmp_path / "mine.yaml", "seed: 42\n")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OptionError, match="its base 'mine.yaml' is neither a file beside it"):
        load_config(config, DEFAULTS)
    _write(tmp_path / "cfg" / "chain3-rl-mappo-v0.yaml", "seed: 77\n")
    _write(tmp_path / "cfg" / "b.yaml", "base: chain3-rl-mappo-v0\n")
    assert load_config(tmp_path / "cfg" / "b.yaml", BENCHMARL, sections=SECTIONS)["seed"] == 77
    (tmp_path / "cfg" / "folder.yaml").mkdir()
    _write(tmp_path / "cfg" / "c.yaml", "base: folder\n")
    with pytest.raises(OptionError, match="not a readable file"):
        load_config(tmp_path / "cfg" / "c.yaml", DEFAULTS)


def test_overrides_merge_along_the_chain_and_a_deeper_mapping_is_replaced_whole(tmp_path):
    _write(tmp_path / "b.yaml", "overrides: {horizon: 50.0, control_period: 5}\nppo: {n_steps: 8}\n")
    config = _write(tmp_path / "a.yaml", "base: b.yaml\noverrides: {horizon: 60.0}\n")
    cfg = load_config(config, DEFAULTS, sections=("ppo",))
    assert cfg["overrides"] == {"horizon": 60.0, "control_period": 5}


def test_a_file_that_is_not_utf8_or_a_link_loop_is_refused_with_its_name(tmp_path):
    (tmp_path / "bytes.yaml").write_bytes(b"seed: \xe9\xff\n")
    with pytest.raises(OptionError, match=r"bytes.yaml is not UTF-8 text"):
        load_config(tmp_path / "bytes.yaml", DEFAULTS)
    _write(tmp_path / "a.yaml", "base: bytes.yaml\n")
    with pytest.raises(OptionError, match=r"bytes.yaml \(the base of .*a.yaml\) is not UTF-8"):
        load_config(tmp_path / "a.yaml", DEFAULTS)
    (tmp_path / "l1.yaml").symlink_to(tmp_path / "l2.yaml")
    (tmp_path / "l2.yaml").symlink_to(tmp_path / "l1.yaml")
    with pytest.raises(OptionError, match="l1.yaml cannot be read"):
        load_config(tmp_path / "l1.yaml", DEFAULTS)


def test_recorded_keys_are_left_out_only_of_a_runs_record(tmp_path):
    """``normalize`` in a hand-written BenchMARL config is an unknown key (the route's switch is
    ``normalize_observation``), not silently dropped; in a run's config.json (it names its trainer) it is left
    out."""
    path = _write(tmp_path / "x.yaml", "base: chain3-rl-mappo-v0\nnormalize: false\n")
    with pytest.raises(OptionError, match="unknown key 'normalize'.*normalize_observation"):
        load_config(path, BENCHMARL, sections=SECTIONS)
    record = _write(tmp_path / "config.json", json.dumps({"trainer": "benchmarl", "normalize": False}))
    assert load_config(record, BENCHMARL, sections=SECTIONS) == load_config(None, BENCHMARL)
