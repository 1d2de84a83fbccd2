"""Training config files (``training.runs.load_config``): a config based on another (``base``) changes only what it
names, sections merge key by key along the chain, and a bad chain (a loop, a missing or malformed base, an unknown
key in a base) is refused with the file and the fix."""

import json

import pytest

from ftmas_env.errors import OptionError
from training.benchmarl_trainer import DEFAULTS as BENCHMARL
from training.benchmarl_trainer import SECTIONS
from training.runs import CONFIGS, load_config

DEFAULTS = {"scenario": "paper-v0", "timesteps": 1, "seed": 0, "ppo": {"n_steps": 1, "gamma": 0.99}}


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
    assert cfg == {"scenario": "chain3-v0", "timesteps": 6, "seed": 0, "ppo": {"n_steps": 16, "gamma": 0.95}}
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
    ({"a.yaml": "base: a.yaml\n"}, r"comes back to it \(a.yaml -> a.yaml\)"),
    ({"a.yaml": "base: b.yaml\n", "b.yaml": "base: a.yaml\n"}, r"a.yaml -> b.yaml -> a.yaml"),
    ({"a.yaml": "base: missing.yaml\n"}, r"a.yaml: its base 'missing.yaml' is neither a file beside it"),
    ({"a.yaml": "base: sub/missing.yaml\n"}, r"its base 'sub/missing.yaml' is neither"),
    ({"a.yaml": "base: 3\n"}, "'base' must name a config file"),
    ({"a.yaml": "base: ''\n"}, "'base' must name a config file"),
    ({"a.yaml": "base: [b.yaml]\n"}, "'base' must name a config file"),
    ({"a.yaml": "base: b.yaml\n", "b.yaml": "timestep: 3\n"}, r"unknown key 'timestep' in config file .*b.yaml"),
    ({"a.yaml": "base: b.yaml\n", "b.yaml": "ppo: 3\n"}, r"b.yaml: key 'ppo' must be a mapping"),
    ({"a.yaml": "base: b.yaml\n", "b.yaml": "- a list\n"}, r"b.yaml must hold a mapping of settings"),
    ({"a.yaml": "base: b.yaml\n", "b.yaml": "ppo: {n_steps: [\n"}, r"b.yaml does not parse"),
])
def test_a_bad_base_chain_is_refused_with_the_file_that_names_it(tmp_path, files, match):
    for name, text in files.items():
        _write(tmp_path / name, text)
    with pytest.raises(OptionError, match=match):
        load_config(tmp_path / "a.yaml", DEFAULTS, sections=("ppo",))
