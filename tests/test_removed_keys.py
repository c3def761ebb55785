"""torchrl_attention.training.removed_keys: a removed key is refused in one line naming what replaced it, whether
the command line, a config file (top-level or nested) or a checkpoint holds it (checkpoints: tests/test_resume.py)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from configs import CONF, compose_config
from torchrl_attention.training.config import validate_config
from torchrl_attention.training.removed_keys import REMOVED_KEYS, removed_key, removed_key_in_error, removed_keys_in

ROOT = Path(__file__).resolve().parents[1]
TOP_LEVEL = [key for key in REMOVED_KEYS if "." not in key]
NESTED = [key for key in REMOVED_KEYS if "." in key]


def _nested(key, value):
    """``{"a": {"b": value}}`` for ``"a.b"``."""
    for part in reversed(key.split(".")):
        value = {part: value}
    return value


def _conf_dir(tmp_path, **experiments):
    """A user's config folder (``--config-dir``) holding ``experiment/<name>.yaml`` for each ``name=body``, a
    global package (as the app's experiment files are), and a variant ``att_ppo_old`` whose critic sets
    ``beta``."""
    folder = tmp_path / "my_conf"
    (folder / "experiment").mkdir(parents=True)
    for name, body in experiments.items():
        (folder / "experiment" / f"{name}.yaml").write_text("# @package _global_\n" + yaml.safe_dump(body))
    (folder / "variant").mkdir()
    (folder / "variant" / "att_ppo_old.yaml").write_text(
        "defaults:\n  - att_ppo\n  - _self_\ncritic:\n  beta: 3\n")
    return folder


def _compose_with(folder, *overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=[*overrides, f"hydra.searchpath=['file://{folder}']"])


def test_removed_key_names_the_new_key_for_a_key_or_an_override():
    assert removed_key("variant.critic.beta_ker") == (
        "variant.critic.beta_ker was removed: set critic_kernel.beta_ker instead")
    assert removed_key("+beta_ret=30") == "beta_ret was removed: set ret_temperature.beta instead"
    assert removed_key("~learn_beta_critic") == "learn_beta_critic was removed: set critic_temperature=learned instead"
    assert removed_key("critic_temperature.beta=3") is None


@pytest.mark.parametrize("key", TOP_LEVEL)
def test_removed_key_in_error_reads_a_top_level_key_of_a_config_file(tmp_path, key):
    # the schema has no such key: Hydra's composition fails, naming it
    folder = _conf_dir(tmp_path, old={key: 3})
    with pytest.raises(ConfigCompositionException) as info:
        _compose_with(folder, "experiment=old")
    assert removed_key_in_error(info.value) == f"{key} was removed: set {REMOVED_KEYS[key]} instead"


def test_removed_key_in_error_leaves_any_other_unknown_key_alone(tmp_path):
    folder = _conf_dir(tmp_path, typo={"beta_critc": 3}, nested_typo={"optim": {"beta_critic": 3}})
    for experiment in ("typo", "nested_typo"):
        with pytest.raises(ConfigCompositionException) as info:
            _compose_with(folder, f"experiment={experiment}")
        assert removed_key_in_error(info.value) is None
    assert removed_key_in_error(ValueError("beta_critic")) is None


@pytest.mark.parametrize("key", NESTED)
def test_validate_config_refuses_a_nested_removed_key_of_a_config_file(tmp_path, key):
    # variant.critic and variant.estimator take any key: the file composes, validate_config refuses it first
    folder = _conf_dir(tmp_path, old=_nested(key, 3))
    cfg = _compose_with(folder, "experiment=old")
    with pytest.raises(ValueError) as info:
        validate_config(cfg)
    assert str(info.value) == f"{key} was removed: set {REMOVED_KEYS[key]} instead"


def test_validate_config_refuses_a_removed_key_before_any_other_check():
    cfg = OmegaConf.create({"env": {"name": "Nope-v5"}, "variant": {"name": "ppo"}, "beta_ret": 30})
    with pytest.raises(ValueError, match=r"^beta_ret was removed: set ret_temperature.beta instead$"):
        validate_config(cfg)


def test_removed_keys_are_in_no_config_the_app_composes():
    # the defaults, each variant and each experiment preset compose without a removed key, and validate
    for overrides in [[], *([f"variant={v}"] for v in ("ppo", "att_critic", "att_ppo")),
                      *([f"experiment={p.stem}"] for p in sorted((CONF / "experiment").glob("*.yaml")))]:
        cfg = compose_config(*overrides)
        assert removed_keys_in(cfg) is None, overrides
        validate_config(cfg)


@pytest.fixture(scope="module")
def app_results(tmp_path_factory):
    """The app's main, as ``python scripts/train.py <case>`` runs it, on each case (tests/train_cases.py: one
    process; a case that passes validation stops before training)."""
    tmp = tmp_path_factory.mktemp("removed_keys")
    folder = _conf_dir(tmp, old={"beta_critic": 3}, old_nested={"variant": {"critic": {"beta": 3}}},
                       typo={"beta_critc": 3}, fine={"seed": 3})
    cases = {"command line": ["beta_critic=3"],
             "file": ["--config-dir", str(folder), "experiment=old"],
             "file, multirun": ["-m", "--config-dir", str(folder), "experiment=old", "seed=0,1"],
             "nested in an experiment file": ["--config-dir", str(folder), "experiment=old_nested"],
             "nested in a variant file": ["--config-dir", str(folder), "variant=att_ppo_old"],
             "typo in a file": ["--config-dir", str(folder), "experiment=typo"],
             "a valid file": ["--config-dir", str(folder), "experiment=fine"],
             "its config": ["--cfg", "job", "--config-dir", str(folder), "experiment=fine"]}
    out = subprocess.run([sys.executable, str(ROOT / "tests" / "train_cases.py"), str(tmp / "runs"),
                          json.dumps(list(cases.values()))], cwd=ROOT, capture_output=True, text=True, timeout=600,
                         env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stderr[-3000:]
    return dict(zip(cases, json.loads(out.stdout)))


@pytest.mark.parametrize("case, line", [
    ("command line", "beta_critic was removed: set critic_temperature.beta instead"),
    ("file", "beta_critic was removed: set critic_temperature.beta instead"),
    ("file, multirun", "beta_critic was removed: set critic_temperature.beta instead"),
    ("nested in an experiment file", "variant.critic.beta was removed: set critic_temperature.beta instead"),
    ("nested in a variant file", "variant.critic.beta was removed: set critic_temperature.beta instead"),
])
def test_app_refuses_a_removed_key_in_one_line_exit_status_1(app_results, case, line):
    result = app_results[case]
    assert (result["code"], result["stderr"]) == (1, f"train.py: bad configuration: {line}\n")
    assert not (Path(result["run_dir"]) / "metrics.csv").exists()


def test_app_leaves_any_other_unknown_key_of_a_file_to_hydra(app_results):
    result = app_results["typo in a file"]
    assert result["code"] == 1
    assert "Key 'beta_critc' not in 'TrainConfig'" in result["stderr"].splitlines(), result["stderr"]


def test_app_composes_a_valid_file_as_hydra_alone_does(app_results):
    # the check before Hydra changes nothing Hydra composes: the run starts with the same config
    valid = app_results["a valid file"]
    assert "this configuration passed validation: a run would start" in valid["stderr"]
    saved = OmegaConf.load(Path(valid["run_dir"]) / ".hydra" / "config.yaml")
    assert OmegaConf.to_yaml(saved) == OmegaConf.to_yaml(compose_config("seed=3"))
    shown = app_results["its config"]
    assert (shown["code"], shown["stdout"]) == (0, OmegaConf.to_yaml(compose_config("seed=3")))
