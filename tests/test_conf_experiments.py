"""torchrl_attention/conf/experiment presets: they compose, quick sweeps exactly what README documents, thesis9 its 225 runs,
temperatures its 45."""

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from configs import CONF, compose_config


def _sweep(cfg):
    """The sweep grid of a preset: {key: [values]}, as Hydra's basic sweeper would expand it
    (a single value is a one-value axis)."""
    parser = OverridesParser.create()
    grid = {}
    for key, value in cfg.hydra.sweeper.params.items():
        (override,) = parser.parse_overrides([f"{key}={value}"])
        grid[key] = list(override.sweep_iterator()) if override.is_sweep_override() else [override.value()]
    return grid


@pytest.mark.parametrize("preset", ["quick", "paper"])
def test_experiment_preset_composes_at_the_thesis_budget(preset):
    cfg = compose_config(f"experiment={preset}", return_hydra_config=True)
    assert cfg.total_frames == 100_000 and cfg.frames_per_batch == 2_000
    grid = _sweep(cfg)
    assert grid["variant"] == ["ppo", "att_critic", "att_ppo"]
    assert grid["reward_norm"] == [False, True]
    for env in grid["env"]:  # every task names an env group file
        assert compose_config(f"experiment={preset}", f"env={env}", return_hydra_config=True).env.name.endswith("-v5")


def test_experiment_quick_resolves_to_documented_tasks_and_seeds():
    grid = _sweep(compose_config("experiment=quick", return_hydra_config=True))
    assert grid["env"] == ["inverted_pendulum", "inverted_double_pendulum"]
    assert grid["seed"] == [0, 1, 2]
    assert len(grid["env"]) * len(grid["variant"]) * len(grid["reward_norm"]) * len(grid["seed"]) == 36


def test_experiment_paper_is_nine_tasks_thirty_seeds():
    grid = _sweep(compose_config("experiment=paper", return_hydra_config=True))
    assert grid["env"] == ["inverted_pendulum", "inverted_double_pendulum", "hopper", "half_cheetah", "walker2d",
                           "reacher", "pusher", "ant", "humanoid"]
    assert grid["seed"] == list(range(30))


def test_experiment_thesis9_sweeps_the_225_runs_into_fixed_folders():
    grid = _sweep(compose_config("experiment=thesis9", return_hydra_config=True))
    assert set(grid) == {"env", "cell", "seed"}  # the five (variant, reward_norm) cells are one axis
    assert grid["seed"] == [0, 1, 2, 3, 4]
    paper = _sweep(compose_config("experiment=paper", return_hydra_config=True))["env"]
    assert sorted(grid["env"]) == sorted(paper) and len(grid["env"]) == 9  # paper's nine tasks
    assert grid["env"][:2] == ["hopper", "walker2d"]  # the tasks experiment=quick has not run go first
    runs, folders = set(), set()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        for env in grid["env"]:
            for cell in grid["cell"]:  # each job as the basic sweeper composes it (the seed is a plain value)
                cfg = compose("config", overrides=["experiment=thesis9", f"env={env}", f"cell={cell}"],
                              return_hydra_config=True)
                assert (cfg.total_frames, cfg.frames_per_batch, cfg.skip_complete) == (100_000, 2_000, True)
                OmegaConf.set_readonly(cfg, False)
                for seed in grid["seed"]:
                    cfg.seed = seed
                    runs.add((cfg.env.name, cfg.reward_norm, cfg.variant.name, cfg.seed))
                    folders.add(f"{cfg.hydra.sweep.dir}/{cfg.hydra.sweep.subdir}")
    tasks = {"InvertedPendulum-v5", "InvertedDoublePendulum-v5", "Hopper-v5", "HalfCheetah-v5", "Walker2d-v5",
             "Reacher-v5", "Pusher-v5", "Ant-v5", "Humanoid-v5"}
    cells = {(True, "ppo"), (True, "att_critic"), (True, "att_ppo"), (False, "ppo"), (False, "att_ppo")}
    assert runs == {(t, rn, v, s) for t in tasks for rn, v in cells for s in range(5)}
    assert len(runs) == 225
    # one folder per run, named by the run alone: no timestamp, the same on every rerun
    assert len(folders) == 225
    assert "multirun/thesis9/Hopper-v5/rnFalse/att_ppo/seed3" in folders
    assert all(f.startswith("multirun/thesis9/") and f.count("/") == 5 for f in folders)


def _kernels(cfg):
    """``(the critic's kernel name, attention-GAE's)`` as built, each at the default beta_ker."""
    from hydra.utils import instantiate

    critic, ret = instantiate(cfg.variant.critic.kernel), instantiate(cfg.variant.estimator.kernel)
    assert critic.beta_ker == ret.beta_ker == 1.0
    return critic.name, ret.name


def _temperatures(cfg):
    """``((critic temperature's class, its beta), (attention-GAE's, its beta or effective_keys))`` as built."""
    from hydra.utils import instantiate

    critic, ret = instantiate(cfg.variant.critic.temperature), instantiate(cfg.variant.estimator.ret_temperature)
    return ((type(critic).__name__, round(critic.beta, 4)),  # a learned one's float32 exp(log(beta))
            (type(ret).__name__, getattr(ret, "effective_keys", None) or ret.beta))


def test_experiment_temperatures_sweeps_the_45_runs_into_fixed_folders():
    grid = _sweep(compose_config("experiment=temperatures", return_hydra_config=True))
    assert grid == {"env": ["inverted_double_pendulum"], "cell": ["att_ppo_rn"],
                    "ret_temperature.beta": [10, 30, 100, 300, 1000], "critic_temperature.beta": [3, 10, 30],
                    "seed": [0, 1, 2]}
    runs, folders = set(), set()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        for beta_ret in grid["ret_temperature.beta"]:
            for beta_critic in grid["critic_temperature.beta"]:  # each job as the basic sweeper composes it
                cfg = compose("config", overrides=["experiment=temperatures", "env=inverted_double_pendulum",
                                                   "cell=att_ppo_rn", f"ret_temperature.beta={beta_ret}",
                                                   f"critic_temperature.beta={beta_critic}"], return_hydra_config=True)
                assert (cfg.total_frames, cfg.frames_per_batch, cfg.skip_complete) == (100_000, 2_000, True)
                assert (cfg.env.name, cfg.variant.name, cfg.reward_norm) == ("InvertedDoublePendulum-v5", "att_ppo",
                                                                             True)
                # the temperature groups reach the estimator and the critic (the interpolations resolve)
                assert _temperatures(cfg) == (("FixedTemperature", beta_critic), ("FixedTemperature", beta_ret))
                OmegaConf.set_readonly(cfg, False)
                for seed in grid["seed"]:
                    cfg.seed = seed
                    runs.add((cfg.variant.estimator.ret_temperature.beta, cfg.variant.critic.temperature.beta, cfg.seed))
                    folders.add(f"{cfg.hydra.sweep.dir}/{cfg.hydra.sweep.subdir}")
    assert runs == {(r, c, s) for r in (10, 30, 100, 300, 1000) for c in (3, 10, 30) for s in range(3)}
    assert len(runs) == 45
    # one folder per run, named by the run alone: no timestamp, the same on every rerun
    assert len(folders) == 45
    assert ("multirun/temperatures/InvertedDoublePendulum-v5/rnTrue/att_ppo/beta_ret300.0_beta_critic3.0/seed2"
            in folders)
    assert all(f.startswith("multirun/temperatures/") and f.count("/") == 6 for f in folders)


def test_experiment_temperatures_runs_seed_0_of_every_cell_first():
    """The basic sweeper runs the product of the params in their order: a sitting cut short leaves a map
    with every (beta_ret, beta_critic) cell at one seed, not a third of the cells at three."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    cfg = compose_config("experiment=temperatures", return_hydra_config=True)
    parser = OverridesParser.create()
    overrides = parser.parse_overrides([f"{key}={value}" for key, value in cfg.hydra.sweeper.params.items()])
    (jobs,) = BasicSweeper.split_arguments(overrides, max_batch_size=None)
    jobs = [dict(o.split("=", 1) for o in job) for job in jobs]
    assert len(jobs) == 45
    for k in range(3):  # jobs 15k .. 15k+14: seed k in each of the 15 cells
        block = jobs[15 * k:15 * (k + 1)]
        assert {job["seed"] for job in block} == {str(k)}
        assert len({(job["ret_temperature.beta"], job["critic_temperature.beta"]) for job in block}) == 15


def test_experiment_memory_sample_sweeps_the_15_runs_into_fixed_folders():
    grid = _sweep(compose_config("experiment=memory_sample", return_hydra_config=True))
    assert grid == {"seed": [0, 1, 2, 3, 4], "env": ["inverted_double_pendulum", "pusher", "reacher"],
                    "cell": ["att_ppo_rn"]}
    folders = set()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        for env in grid["env"]:
            cfg = compose("config", overrides=["experiment=memory_sample", f"env={env}", "cell=att_ppo_rn"],
                          return_hydra_config=True)
            assert (cfg.total_frames, cfg.frames_per_batch, cfg.skip_complete) == (100_000, 2_000, True)
            assert (cfg.variant.name, cfg.reward_norm) == ("att_ppo", True)
            # the sample size reaches the critic; the temperatures are the defaults (thesis9's)
            assert cfg.memory_sample == cfg.variant.critic.memory_sample == 1500
            assert _temperatures(cfg) == (("FixedTemperature", 10.0), ("FixedTemperature", 100.0))
            OmegaConf.set_readonly(cfg, False)
            for seed in grid["seed"]:
                cfg.seed = seed
                folders.add(f"{cfg.hydra.sweep.dir}/{cfg.hydra.sweep.subdir}")
    assert len(folders) == 15
    assert "multirun/memory_sample/Pusher-v5/rnTrue/att_ppo/memory_sample1500/seed3" in folders


def test_app_default_samples_the_memory_and_the_presets_of_committed_runs_pin_the_exact_critic():
    """memory_sample=1500 is the app's default (docs/results/memory_sample); quick, thesis9 and temperatures were run
    with the whole memory, so their presets say so, and a rerun (or a resumed sitting) computes the same."""
    assert compose_config().variant.critic.memory_sample == 1500
    for preset in ("quick", "thesis9", "temperatures"):
        cfg = compose_config(f"experiment={preset}", "variant=att_ppo", return_hydra_config=True)
        assert cfg.memory_sample is None and cfg.variant.critic.memory_sample is None, preset


def test_experiment_temperature_screen_sweeps_the_45_runs_and_its_corners_into_fixed_folders():
    grid = _sweep(compose_config("experiment=temperature_screen", return_hydra_config=True))
    cells = ["att_ppo_rn_learned", "att_ppo_rn_gaussian", "att_ppo_rn_learned_ret"]
    assert grid == {"seed": [0, 1, 2], "env": ["inverted_double_pendulum", "inverted_pendulum", "pusher", "hopper",
                                               "half_cheetah"], "cell": cells}
    # each design sets its objects: (critic kernel, (critic temperature, its beta), (attention-GAE's, its number))
    design = {"att_ppo_rn_learned": ("rbf", "LearnedTemperature", "FixedTemperature"),
              "att_ppo_rn_gaussian": ("gaussian", "FixedTemperature", "FixedTemperature"),
              "att_ppo_rn_learned_ret": ("rbf", "LearnedTemperature", "CalibratedTemperature")}
    folders = set()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        for corner in ([], [10.0, 3.0], [30.0, 30.0]):  # (beta_ret, beta_critic): floats, as the folders read them
            for env in grid["env"] if not corner else ["inverted_double_pendulum"]:  # the corners: on IDP
                for cell in cells:
                    calibrated_ret = design[cell][2] == "CalibratedTemperature"  # no beta_ret to set
                    given = [] if not corner else [f"critic_temperature.beta={corner[1]}"] + (
                        [] if calibrated_ret else [f"ret_temperature.beta={corner[0]}"])
                    cfg = compose("config", overrides=["experiment=temperature_screen", f"env={env}", f"cell={cell}",
                                                       *given], return_hydra_config=True)
                    assert (cfg.total_frames, cfg.frames_per_batch, cfg.skip_complete) == (100_000, 2_000, True)
                    assert (cfg.variant.name, cfg.reward_norm, cfg.memory_sample) == ("att_ppo", True, 1500)
                    (critic_kind, beta_critic), (ret_kind, ret_number) = _temperatures(cfg)
                    critic_kernel, ret_kernel = _kernels(cfg)
                    assert (critic_kernel, critic_kind, ret_kind) == design[cell]
                    assert ret_kernel == "rbf"
                    beta_ret, want_critic = corner or (100.0, 10.0)
                    assert beta_critic == want_critic and ret_number == (8 if calibrated_ret else beta_ret)
                    OmegaConf.set_readonly(cfg, False)
                    cfg.hydra.runtime.choices.cell = cell  # as the launched job has it
                    for seed in grid["seed"]:
                        cfg.seed = seed
                        folders.add(f"{cfg.hydra.sweep.dir}/{cfg.hydra.sweep.subdir}")
    assert len(folders) == 45 + 2 * 9  # one folder per run, named by the run alone
    assert ("multirun/temperature_screen/Hopper-v5/rnTrue/att_ppo/att_ppo_rn_learned_beta_ret100.0_beta_critic10.0"
            "/seed2" in folders)
    assert ("multirun/temperature_screen/InvertedDoublePendulum-v5/rnTrue/att_ppo/"
            "att_ppo_rn_gaussian_beta_ret10.0_beta_critic3.0/seed0" in folders)
    # a calibrated beta_ret has no beta: its folder reads 100.0, as when beta_ret was a top-level key
    assert ("multirun/temperature_screen/InvertedDoublePendulum-v5/rnTrue/att_ppo/"
            "att_ppo_rn_learned_ret_beta_ret100.0_beta_critic3.0/seed0" in folders)


def test_experiment_temperature_confirm_sweeps_the_90_runs_into_fixed_folders():
    grid = _sweep(compose_config("experiment=temperature_confirm", return_hydra_config=True))
    assert grid["seed"] == [0, 1, 2, 3, 4] and grid["cell"] == ["att_ppo_rn_learned_ret", "att_ppo_raw_learned_ret"]
    paper = _sweep(compose_config("experiment=paper", return_hydra_config=True))["env"]
    assert sorted(grid["env"]) == sorted(paper)  # thesis9's nine tasks
    runs, folders = set(), set()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        for env in grid["env"]:
            for cell in grid["cell"]:
                cfg = compose("config", overrides=["experiment=temperature_confirm", f"env={env}", f"cell={cell}"],
                              return_hydra_config=True)
                assert (cfg.total_frames, cfg.frames_per_batch, cfg.skip_complete, cfg.memory_sample) == (
                    100_000, 2_000, True, 1500)
                assert (cfg.variant.name, *_kernels(cfg)) == ("att_ppo", "rbf", "rbf")
                assert _temperatures(cfg) == (("LearnedTemperature", 10.0), ("CalibratedTemperature", 8))
                OmegaConf.set_readonly(cfg, False)
                cfg.hydra.runtime.choices.cell = cell  # as the launched job has it
                for seed in grid["seed"]:
                    cfg.seed = seed
                    runs.add((cfg.env.name, cfg.reward_norm, cfg.seed))
                    folders.add(f"{cfg.hydra.sweep.dir}/{cfg.hydra.sweep.subdir}")
    assert len(runs) == len(folders) == 90  # both reward settings of every task and seed, one folder each
    assert "multirun/temperature_confirm/Ant-v5/rnFalse/att_ppo/att_ppo_raw_learned_ret/seed4" in folders


def test_experiment_terminal_screen_sweeps_9_runs_of_the_reserve_cell_into_fixed_folders():
    grid = _sweep(compose_config("experiment=terminal_screen", return_hydra_config=True))
    assert grid == {"seed": [0, 1, 2], "env": ["inverted_pendulum", "inverted_double_pendulum", "hopper"],
                    "cell": ["att_ppo_rn_learned_ret_terminal"]}
    folders = set()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        for env in grid["env"]:
            cfg = compose("config", overrides=["experiment=terminal_screen", f"env={env}",
                                               "cell=att_ppo_rn_learned_ret_terminal"], return_hydra_config=True)
            base = compose("config", overrides=["experiment=temperature_screen", f"env={env}",
                                                "cell=att_ppo_rn_learned_ret"], return_hydra_config=True)
            # the screening's learned_ret run but for the reserve
            assert cfg.variant.memory_terminal_capacity == 2000 and base.variant.memory_terminal_capacity == 0
            for key in ("total_frames", "frames_per_batch", "memory_sample", "reward_norm", "memory_capacity"):
                assert cfg[key] == base[key], key
            for part in ("critic", "estimator"):
                assert cfg.variant[part] == base.variant[part], part
            OmegaConf.set_readonly(cfg, False)
            cfg.hydra.runtime.choices.cell = "att_ppo_rn_learned_ret_terminal"
            for seed in grid["seed"]:
                cfg.seed = seed
                folders.add(f"{cfg.hydra.sweep.dir}/{cfg.hydra.sweep.subdir}")
    assert len(folders) == 9
    assert ("multirun/terminal_screen/InvertedPendulum-v5/rnTrue/att_ppo/att_ppo_rn_learned_ret_terminal/seed0"
            in folders)
    # the confirmation's cells with the reserve: each is its cell without it, but for the reserve
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        for setting in ("rn", "raw"):
            cfg, base = (compose("config", overrides=["experiment=temperature_confirm", "env=hopper",
                                                      f"cell=att_ppo_{setting}_learned_ret{suffix}"])
                         for suffix in ("_terminal", ""))
            assert (cfg.memory_terminal_capacity, base.memory_terminal_capacity) == (2000, 0)
            OmegaConf.set_readonly(cfg, False)
            cfg.memory_terminal_capacity = cfg.variant.memory_terminal_capacity = 0
            assert cfg == base, setting


def _seed_folders(cfg, seeds) -> set:
    """The run folders a composed job of a preset gets for each of ``seeds`` (as Hydra's sweep names them)."""
    OmegaConf.set_readonly(cfg, False)
    folders = set()
    for seed in seeds:
        cfg.seed = seed
        folders.add(f"{cfg.hydra.sweep.dir}/{cfg.hydra.sweep.subdir}")
    return folders


@pytest.mark.parametrize("ratio,frames,envs,epochs", [("fpb2000", 2000, 8, 10), ("fpb1000", 1000, 8, 20),
                                                     ("fpb500", 500, 4, 40), ("fpb250", 250, 2, 80)])
def test_ratio_files_keep_the_gradient_steps_per_iteration_and_the_memory(ratio, frames, envs, epochs):
    """Each ratio takes the thesis's 320 minibatch steps per iteration (ceil(frames / 64) x epochs, as
    `optimise` cuts them), evaluates and checkpoints every 20,000 frames, and keeps the 6,000-transition
    memory; fpb2000 is the thesis protocol itself."""
    cfg = compose_config("experiment=ratio_screen", "cell=att_ppo_rn", f"ratio={ratio}")
    assert (cfg.frames_per_batch, cfg.num_envs, cfg.optim.epochs) == (frames, envs, epochs)
    assert -(-frames // cfg.optim.minibatch_size) * epochs == 320
    assert cfg.eval_every * frames == cfg.checkpoint_every * frames == 20_000
    assert cfg.memory_capacity == cfg.variant.memory_capacity == 6000 and cfg.memory_sample == 1500
    if ratio == "fpb2000":
        default = compose_config("cell=att_ppo_rn")
        assert (cfg.frames_per_batch, cfg.num_envs, cfg.optim.epochs, cfg.eval_every) == (
            default.frames_per_batch, default.num_envs, default.optim.epochs, default.eval_every)


def test_experiment_ratio_screen_sweeps_108_runs_into_fixed_folders():
    grid = _sweep(compose_config("experiment=ratio_screen", return_hydra_config=True))
    assert grid["seed"] == [0, 1, 2] and grid["ratio"] == ["fpb1000", "fpb500"]
    assert grid["cell"] == ["ppo_rn", "att_ppo_rn"] and len(grid["env"]) == 9
    folders = set()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        for env in grid["env"]:
            for cell in grid["cell"]:
                for ratio in grid["ratio"]:
                    cfg = compose("config", overrides=["experiment=ratio_screen", f"env={env}", f"cell={cell}",
                                                       f"ratio={ratio}"], return_hydra_config=True)
                    assert (cfg.total_frames, cfg.skip_complete, cfg.reward_norm) == (100_000, True, True)
                    folders |= _seed_folders(cfg, grid["seed"])
    assert len(folders) == 108
    assert "multirun/ratio_screen/Hopper-v5/rnTrue/ppo/fpb500/seed2" in folders


def test_experiment_paired_sample_runs_both_critics_on_the_same_unused_seeds():
    grid = _sweep(compose_config("experiment=paired_sample", return_hydra_config=True))
    assert grid == {"seed": list(range(10, 20)), "env": ["inverted_double_pendulum", "pusher"],
                    "memory_sample": [1500, None], "cell": ["att_ppo_rn"]}
    folders = set()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        for env in grid["env"]:
            for sample in ("1500", "null"):
                cfg = compose("config", overrides=["experiment=paired_sample", f"env={env}", "cell=att_ppo_rn",
                                                   f"memory_sample={sample}"], return_hydra_config=True)
                assert (cfg.total_frames, cfg.frames_per_batch, cfg.skip_complete) == (100_000, 2_000, True)
                assert (cfg.variant.name, cfg.reward_norm) == ("att_ppo", True)
                assert cfg.variant.critic.memory_sample == (None if sample == "null" else 1500)
                folders |= _seed_folders(cfg, grid["seed"])
    assert len(folders) == 40
    assert "multirun/paired_sample/Pusher-v5/rnTrue/att_ppo/memory_sampleNone/seed12" in folders


def test_experiment_critic_shadow_runs_both_variants_with_a_shadow_at_either_ratio():
    grid = _sweep(compose_config("experiment=critic_shadow", return_hydra_config=True))
    assert grid["seed"] == [0, 1, 2] and grid["cell"] == ["ppo_rn", "att_ppo_rn"] and len(grid["env"]) == 9
    for ratio, frames in ((None, 2000), ("fpb1000", 1000)):
        extra = [] if ratio is None else [f"ratio={ratio}"]
        cfg = compose_config("experiment=critic_shadow", "cell=ppo_rn", "env=hopper", *extra,
                             return_hydra_config=True)
        assert (cfg.shadow_critic, cfg.frames_per_batch, cfg.skip_complete) == (True, frames, True)
        OmegaConf.set_readonly(cfg, False)
        cfg.seed = 1
        assert f"{cfg.hydra.sweep.dir}/{cfg.hydra.sweep.subdir}" == \
            f"multirun/critic_shadow/Hopper-v5/rnTrue/ppo/fpb{frames}/seed1"


def _cell_configs(preset, grid, *extra):
    """Every (env, cell) config of a preset's grid, composed with ``extra`` overrides."""
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return [compose("config", overrides=[f"experiment={preset}", f"env={env}", f"cell={cell}", *extra],
                        return_hydra_config=True) for env in grid["env"] for cell in grid["cell"]]


def test_experiment_reuse_screen_sweeps_90_runs_at_the_ratio_given_into_fixed_folders():
    grid = _sweep(compose_config("experiment=reuse_screen", return_hydra_config=True))
    assert grid["seed"] == [0, 1, 2] and len(grid["env"]) == 6
    assert grid["cell"] == ["ppo_rn", "ppo_rn_reuse", "att_ppo_rn", "att_ppo_rn_reuse", "att_ppo_rn_residual"]
    folders, designs = set(), set()
    for cfg in _cell_configs("reuse_screen", grid, "ratio=fpb500"):
        assert (cfg.total_frames, cfg.skip_complete, cfg.reward_norm, cfg.frames_per_batch) == (
            100_000, True, True, 500)
        designs.add((cfg.variant.name, cfg.reuse.batches, cfg.residual_critic))
        folders |= _seed_folders(cfg, grid["seed"])
    assert designs == {("ppo", 0, False), ("ppo", 2, False), ("att_ppo", 0, False), ("att_ppo", 2, False),
                       ("att_ppo", 0, True)}
    assert len(folders) == 90
    assert "multirun/reuse_screen/Hopper-v5/rnTrue/ppo/reuse2_residualFalse/fpb500/seed2" in folders


def test_experiment_bisim_screen_sweeps_72_runs_with_the_encoder_objective_in_one_cell():
    grid = _sweep(compose_config("experiment=bisim_screen", return_hydra_config=True))
    assert grid["seed"] == [0, 1, 2] and len(grid["env"]) == 6
    assert grid["cell"] == ["ppo_rn", "ppo_rn_reuse", "att_ppo_rn", "att_ppo_rn_bisim"]
    folders, designs = set(), set()
    for cfg in _cell_configs("bisim_screen", grid, "ratio=fpb500"):
        assert (cfg.total_frames, cfg.skip_complete, cfg.reward_norm, cfg.frames_per_batch) == (
            100_000, True, True, 500)
        designs.add((cfg.variant.name, cfg.reuse.batches, cfg.bisim.coeff))
        folders |= _seed_folders(cfg, grid["seed"])
    assert designs == {("ppo", 0, 0.0), ("ppo", 2, 0.0), ("att_ppo", 0, 0.0), ("att_ppo", 0, 1.0)}
    assert len(folders) == 72
    assert "multirun/bisim_screen/HalfCheetah-v5/rnTrue/att_ppo/reuse0_bisim1.0/fpb500/seed2" in folders


def test_experiment_reuse_confirm_sweeps_180_runs_of_both_variants_with_reuse_at_500_frames():
    grid = _sweep(compose_config("experiment=reuse_confirm", return_hydra_config=True))
    assert grid["seed"] == [0, 1, 2, 3, 4] and len(grid["env"]) == 9 and grid["ratio"] == ["fpb500"]
    folders, designs = set(), set()
    for cfg in _cell_configs("reuse_confirm", grid, "ratio=fpb500"):
        assert (cfg.total_frames, cfg.skip_complete, cfg.frames_per_batch, cfg.optim.epochs) == (100_000, True, 500, 40)
        designs.add((cfg.variant.name, cfg.reward_norm, cfg.reuse.batches, cfg.residual_critic))
        folders |= _seed_folders(cfg, grid["seed"])
    assert designs == {(v, rn, 2, False) for v in ("ppo", "att_ppo") for rn in (True, False)}
    assert len(folders) == 180
    assert "multirun/reuse_confirm/Ant-v5/rnFalse/att_ppo/reuse2/fpb500/seed4" in folders
