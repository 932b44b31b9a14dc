"""The schema as data: presets frozen and complete, the saved form with its format version, dotted
paths into table fields, the refusals of bad values, and the migration of format 1's committed
results onto today's built-in experiments."""

import json
import sys
from pathlib import Path

import pytest

from bipedjax.config import Config, ConfigError
from bipedjax.config.io import FORMAT, FORMAT_1_COMMIT, from_dict, get_path, override, replace_path, to_dict
from bipedjax.config.presets import FROZEN, PRESETS, missing_fields, preset

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("name", sorted(FROZEN))
def test_a_frozen_preset_states_every_field_but_the_runs_own(name):
    assert missing_fields(name) == []
    config = preset(name).validate()
    # frozen: its values are its table's, whatever the defaults are
    for section, values in FROZEN[name].items():
        for field, value in values.items():
            got = getattr(getattr(config, section), field)
            assert (list(got) if isinstance(got, tuple) else got) == (list(value) if isinstance(value, tuple) else value)


def test_the_presets_by_name():
    assert PRESETS[0] == "default" and preset("default") == Config()
    paper = preset("paper")
    assert (paper.agent.algo, paper.reward.name, paper.agent.actor_hidden, paper.env.reset_randomize) == \
        ("ddpg", "r3", (400, 300), 0.5)
    assert paper.agent.critic_target_range == () and paper.train.lr_anneal_to == 1.0  # the paper's, past any budget
    with pytest.raises(ConfigError, match="unknown preset 'fast'"):
        preset("fast")


def test_the_saved_form_carries_its_format_and_reads_back():
    data = to_dict(Config())
    assert data["format"] == FORMAT and from_dict(json.loads(json.dumps(data))) == Config()
    del data["format"]  # a config of before the format: format 1
    with pytest.raises(ConfigError, match=f"format 1 .*check out commit {FORMAT_1_COMMIT}"):
        from_dict(data, what="the saved run")
    with pytest.raises(ConfigError, match="unknown field 'nope'"):
        from_dict({**to_dict(Config()), "nope": 1})


def test_dotted_paths_reach_into_table_fields():
    config = replace_path(Config(), "randomize.stds.mass", 0.2)
    assert config.randomize.stds == {**Config().randomize.stds, "mass": 0.2}
    assert get_path(config, "randomize.stds.mass") == 0.2 and get_path(config, "reward.scales.yaw_sq") == 0.0
    config, value = override(config, "reward.scales.yaw_sq", "-1")
    assert value == -1.0 and config.reward.table()["yaw_sq"] == -1.0
    config, _ = override(config, "randomize.stds", '{"friction": 0.3}')  # a whole table as JSON
    assert config.randomize.stds == {"friction": 0.3}
    with pytest.raises(ConfigError, match="unknown config key 'env.nope'"):
        get_path(config, "env.nope")
    with pytest.raises(ConfigError, match="a table's entry has no fields"):
        replace_path(config, "reward.scales.alive.x", 1.0)
    with pytest.raises(ConfigError, match="unknown reward term 'speed'"):
        replace_path(Config(), "reward.scales.speed", 1.0).validate()


CLAIMS = ("recipe", "c1-rewards", "c2-agents", "c3-noise", "c4-stats")


@pytest.mark.parametrize("name", CLAIMS)
def test_the_committed_claims_are_found_again_under_todays_specs(name):
    """The migration of the store (scripts/migrate_store.py) maps each arm a claim's committed
    results were trained on (format 1, results.json) onto the arm of today's built-in spec that
    computes the same runs: `experiment.py NAME --no-train` on a migrated store finds them. A claim
    rerun on format 2 (recipe, since issue 44) stores the built-in arm's own config."""
    sys.path.insert(0, str(ROOT / "scripts"))
    from migrate_store import migrate_config, same_runs

    from bipedjax.config.reward import REWARDS, TERM_NAMES
    from bipedjax.experiments.builtin import EXPERIMENTS
    from bipedjax.experiments.spec import arm_config
    from bipedjax.experiments.store import key_data

    results = json.loads((ROOT / "experiments" / "claims" / name / "results.json").read_text())
    exp = EXPERIMENTS[name]
    for arm in exp.arms:
        saved = results["arms"][arm.name]["config"]
        if saved.get("format") == FORMAT:
            assert same_runs(key_data(from_dict(saved)), key_data(arm_config(exp, arm))), (name, arm.name)
            continue
        migrated, note = migrate_config(saved, to_dict(Config()), REWARDS, TERM_NAMES)
        assert same_runs(key_data(from_dict(migrated)), key_data(arm_config(exp, arm))), (name, arm.name)
        assert note == "", note  # summed in the same order: the same floats


def test_the_migration_refuses_removed_levers():
    sys.path.insert(0, str(ROOT / "scripts"))
    from migrate_store import MigrationError, migrate_config

    from bipedjax.config.reward import REWARDS, TERM_NAMES

    for saved, words in (({"env": {"foot_contacts": "spheres"}}, "corner-sphere feet"),
                         ({"agent": {"critic_layer_norm": True}}, "layer norm"),
                         ({"exploration": {"noise": "gaussian"}}, "Gaussian"),
                         ({"reward": {"name": "r1", "extra_scales": {"step_length": 10.0}}}, "step_length")):
        with pytest.raises(MigrationError, match=words):
            migrate_config(saved, to_dict(Config()), REWARDS, TERM_NAMES)
    # the old names map to today's tables
    for old, new, scales in (("r1-swing", "default", {}), ("r3-uncapped", "r3", {}),
                             ("r1-capped", "r1", {"forward_velocity": 0.0, "forward_velocity_capped": 1.0})):
        migrated, _ = migrate_config({"reward": {"name": old}}, to_dict(Config()), REWARDS, TERM_NAMES)
        assert (migrated["reward"]["name"], migrated["reward"]["scales"]) == (new, scales), old
