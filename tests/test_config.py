"""torchrl_attention.training.config and the app's configs (torchrl_attention/conf/): groups compose, the schema's types, validate_config's one clear message."""
import pytest
from omegaconf import OmegaConf

from configs import CONF, compose_config
from torchrl_attention.training.config import validate_config


@pytest.mark.parametrize("env", sorted(p.stem for p in (CONF / "env").glob("*.yaml")))
def test_config_env_group_composes_to_a_registered_v5_task(env):
    cfg = compose_config(f"env={env}")
    assert cfg.env.name.endswith("-v5")
    validate_config(cfg)


def test_config_env_group_holds_the_ten_tasks():
    names = {compose_config(f"env={p.stem}").env.name for p in (CONF / "env").glob("*.yaml")}
    assert names == {f"{n}-v5" for n in ("InvertedPendulum", "InvertedDoublePendulum", "Hopper",
                                         "HalfCheetah", "Walker2d", "Swimmer", "Reacher", "Pusher",
                                         "Ant", "Humanoid")}


@pytest.mark.parametrize("variant", ["ppo", "att_critic", "att_ppo"])
def test_config_variant_group_composes(variant):
    cfg = compose_config(f"variant={variant}")
    assert cfg.variant.name == variant
    OmegaConf.resolve(cfg)
    validate_config(cfg)


@pytest.mark.parametrize("logger", ["csv", "tensorboard", "wandb", "none"])
def test_config_logger_group_composes(logger):
    assert "backend" in compose_config(f"logger={logger}").logger


@pytest.mark.parametrize("launcher", ["local", "slurm"])
def test_config_launcher_group_composes(launcher):
    pytest.importorskip({"local": "hydra_plugins.hydra_joblib_launcher",
                         "slurm": "hydra_plugins.hydra_submitit_launcher"}[launcher])
    cfg = compose_config(f"hydra/launcher={launcher}", return_hydra_config=True)
    assert cfg.hydra.launcher._target_.startswith("hydra_plugins.")


def test_config_defaults_are_the_thesis_protocol():
    cfg = compose_config()
    assert (cfg.env.name, cfg.variant.name) == ("InvertedPendulum-v5", "att_ppo")
    assert (cfg.total_frames, cfg.frames_per_batch, cfg.memory_capacity) == (100_000, 2000, 6000)
    assert (cfg.gamma, cfg.lmbda) == (0.99, 0.95)
    assert cfg.critic_temperature == {"_target_": "torchrl_attention.temperature.FixedTemperature", "beta": 10.0}
    assert cfg.ret_temperature == {"_target_": "torchrl_attention.temperature.FixedTemperature", "beta": 100.0}
    assert cfg.variant.critic.temperature == cfg.critic_temperature
    assert cfg.variant.estimator.ret_temperature == cfg.ret_temperature
    assert cfg.critic_kernel == cfg.ret_kernel == {"_target_": "torchrl_attention.kernel.RBFKernel", "beta_ker": 1.0}
    assert cfg.variant.critic.kernel == cfg.critic_kernel and cfg.variant.estimator.kernel == cfg.ret_kernel
    assert (cfg.optim.lr, cfg.optim.epochs, cfg.optim.minibatch_size, cfg.loss.clip_epsilon) == (
        3e-4, 10, 64, 0.2)
    # the raw-reward fix (docs/results/raw_reward_ablation), the same for every variant
    assert cfg.optim.clip_grad == "per_module" and cfg.optim.max_grad_norm == 0.5
    assert (cfg.obs_norm, cfg.obs_clip, cfg.num_envs) == ("frozen", None, 8)
    assert cfg.variant.encoder.init == "default" and cfg.variant.critic.empty_memory == "constant"


def test_config_kernel_groups_build_the_kernels_beta_ker_one_number_or_each():
    from hydra.utils import instantiate

    from torchrl_attention.kernel import GaussianKernel, RBFKernel

    def kernels(*overrides):
        cfg = compose_config(*overrides)
        return instantiate(cfg.variant.critic.kernel), instantiate(cfg.variant.estimator.kernel)

    assert kernels() == (RBFKernel(1.0), RBFKernel(1.0))
    assert kernels("beta_ker=0.3") == (RBFKernel(0.3), RBFKernel(0.3))  # one number sets both
    assert kernels("critic_kernel=gaussian", "critic_kernel.beta_ker=0.5") == (GaussianKernel(0.5), RBFKernel(1.0))
    assert kernels("ret_kernel=gaussian", "ret_kernel.beta_ker=0.5") == (RBFKernel(1.0), GaussianKernel(0.5))
    assert kernels("cell=att_ppo_rn_gaussian") == (GaussianKernel(1.0), RBFKernel(1.0))
    assert kernels("cell=att_ppo_rn_calibrated") == (GaussianKernel(1.0), RBFKernel(1.0))


@pytest.mark.parametrize(
    "overrides, match",
    [
        (["env.name=NoSuchEnv-v5"], "env.name='NoSuchEnv-v5' is not a registered"),
        (["variant.name=dqn"], "variant.name='dqn' is not one of"),
        (["total_frames=1000", "frames_per_batch=2000"], "frames_per_batch=2000 must not exceed total_frames=1000"),
        (["frames_per_batch=2001"], "frames_per_batch=2001 must be a multiple of num_envs=8"),
        (["variant=att_ppo", "memory_capacity=1000"], "memory_capacity=1000 must be an int >= frames_per_batch=2000"),
        (["variant=att_critic", "memory_capacity=1000"], "memory_capacity=1000 must be an int >= frames_per_batch"),
        (["ret_temperature.beta=0"], "ret_temperature: beta must be a finite number > 0, got 0"),
        (["critic_temperature.beta=-1"], "critic_temperature: beta must be a finite number > 0, got -1"),
        (["critic_temperature=calibrated", "critic_temperature.effective_keys=0.5"],
         "critic_temperature: effective_keys must be a number >= 1, got 0.5"),
        (["critic_temperature=calibrated", "+critic_temperature.nope=1"], "critic_temperature: "),
        (["critic_kernel.beta_ker=0"], "critic_kernel: beta_ker must be a finite number > 0, got 0"),
        (["ret_kernel=gaussian", "ret_kernel.beta_ker=-1"], "ret_kernel: beta_ker must be a finite number > 0, got -1"),
        (["+critic_kernel.nope=1"], "critic_kernel: "),
        (["gamma=1.5"], r"gamma=1.5 must be in \[0, 1\]"),
        (["device=tpu9"], "device='tpu9' is not a torch device"),
        (["eval_episodes=0"], "eval_episodes=0 must be a positive int"),
        (["checkpoint_every=-1"], "checkpoint_every=-1 must be an int >= 0"),
        (["optim.clip_grad=global"], "optim.clip_grad='global' is not one of"),
        (["obs_clip=0"], "obs_clip=0.0 must be a positive number or null"),
    ],
)
def test_validate_config_bad_config_raises_one_clear_message(overrides, match):
    with pytest.raises(ValueError, match=match):
        validate_config(compose_config(*overrides))


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["threads=0"], "threads=0 must be a positive int"),
        (["optim.lr=-1"], "optim.lr=-1.0 must be a positive number"),
        (["optim.max_grad_norm=0"], "optim.max_grad_norm=0.0 must be a positive number"),
        (["loss.critic_coeff=nan"], "loss.critic_coeff=nan must be a number >= 0"),
        (["network.num_cells=[]"], "network.num_cells=[] must be a non-empty list of positive ints"),
        (["progress=fancy"], "progress='fancy' is not one of ['auto', 'bar', 'lines', 'none']"),
        (["variant=att_ppo", "variant.encoder.embed_dim=0"], "variant.encoder.embed_dim=0 must be a positive int"),
    ],
)
def test_validate_config_keys_that_failed_inside_a_run_raise_at_start(overrides, message):
    with pytest.raises(ValueError) as info:
        validate_config(compose_config(*overrides))
    assert str(info.value) == message


@pytest.mark.parametrize("override, key", [
    ("optim.epochs=true", "optim.epochs"),  # a bool is not an int
    ("optim.minibatch_size=false", "optim.minibatch_size"),
    ("seed=abc", "seed"),
    ("total_frames=1e5", "total_frames"),
    ("reward_norm=maybe", "reward_norm"),
    ("obs_clip=abc", "obs_clip"),
])
def test_config_schema_refuses_a_wrong_type_naming_the_key(override, key):
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException) as info:
        compose_config(override)
    message = f"{info.value}\n{info.value.__cause__}"
    assert f"Error merging override {override}" in message and f"full_key: {key}" in message, message


def test_validate_config_range_checks_untyped_configs_too():
    # a config that did not come through the schema (OmegaConf.create) still gets the range checks
    cfg = OmegaConf.create({"env": {"name": "InvertedPendulum-v5"}, "variant": {"name": "ppo"},
                            "total_frames": 100, "frames_per_batch": 100, "num_envs": 4,
                            "optim": {"epochs": True}})
    with pytest.raises(ValueError, match=r"^optim.epochs=True must be a positive int$"):
        validate_config(cfg)


def test_validate_config_ppo_ignores_memory_capacity():
    validate_config(compose_config("variant=ppo", "memory_capacity=10"))


@pytest.mark.parametrize("overrides, message", [
    (["memory_terminal_capacity=-1"], "memory_terminal_capacity=-1 must be an int >= 0 (0: never)"),
    (["variant.memory_terminal_capacity=-1"], "variant.memory_terminal_capacity=-1 must be an int >= 0 (0: never)"),
    (["variant.critic.compile=maybe"], "variant.critic.compile='maybe' must be true or false"),
    (["variant.critic.compile=1"], "variant.critic.compile=1 must be true or false"),
])
def test_validate_config_a_variant_copy_names_the_key_the_user_set(overrides, message):
    # the variant's copy (${memory_terminal_capacity}) is checked as the top-level key; set on its own, by its name
    for resolve in (False, True):
        cfg = compose_config(*overrides)
        if resolve:
            OmegaConf.resolve(cfg)
        with pytest.raises(ValueError) as info:
            validate_config(cfg)
        assert str(info.value) == message


@pytest.mark.parametrize("variant", ["att_critic", "att_ppo"])
def test_validate_config_checks_a_variant_copy_once_as_its_key(variant):
    from torchrl_attention.training.config import _COPIES, _copies

    cfg = compose_config(f"variant={variant}")
    for key, copies in _COPIES.items():
        for copy in copies:  # each copy interpolates its key in the variant configs: its key's check is its own
            assert _copies(cfg, copy, key), copy
            assert not _copies(compose_config(f"variant={variant}", f"{copy}=0"), copy, key), copy  # set on its own
