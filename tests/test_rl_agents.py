"""RL agents beside the other controllers: train/ship.py, reproduce with several agents, the shipped agents."""

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

from stable_baselines3 import SAC  # noqa: E402

from train.common import TrainArgs, train  # noqa: E402
from wam_ofc_gym.policies.sb3 import SB3Policy  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
AGENTS = ROOT / "agents"
RL_RESULTS = ROOT / "reference" / "rl" / "results.json"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A tiny SAC run (400 decisions), selected on 2 validation targets: a run directory train/ship.py takes."""
    import torch

    from train.select import main as select

    torch.set_num_threads(1)
    tmp = tmp_path_factory.mktemp("sac")
    args = TrainArgs(run_dir=str(tmp), progress_bar=False, eval_freq=10**9, checkpoint_freq=0, total_timesteps=400,
                     n_envs=2, frame_skip=10)
    _, run, _ = train(args, "sac", SAC, {"policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 32,
                                         "learning_starts": 100, "buffer_size": 5000})
    select([str(run), "--n-targets", "2"])
    return run


def test_ship_writes_the_agent_its_sidecar_and_record(run, tmp_path, monkeypatch):
    import train.ship as ship

    out = tmp_path / "agents"
    rec = ship.main([str(run), "--name", "tiny_s1", "--out", str(out)])
    assert (out / "tiny_s1.zip").read_bytes() == (run / "agent_selected.zip").read_bytes()
    assert SB3Policy.load(out / "tiny_s1.zip").spec.env_id == "WamReach4-v0"
    saved = json.loads((out / "tiny_s1.train.json").read_text())
    assert saved == rec and rec["optimizer_state"] == "kept"
    assert rec["seed"] == 1 and rec["decisions"] == 400 and rec["selected"] == "agent.zip"
    assert rec["command"].startswith("python -m train.") and rec["bytes"] == (out / "tiny_s1.zip").stat().st_size
    with pytest.raises(SystemExit, match="exists"):
        ship.main([str(run), "--name", "tiny_s1", "--out", str(out)])
    with pytest.raises(SystemExit, match="--name"):
        ship.main([str(run), "--name", "../evil", "--out", str(out)])
    # a run stopped before its end (no summary.json): recorded as stopped, with its last checkpoint's decisions
    stopped = tmp_path / "stopped"
    shutil.copytree(run, stopped)
    (stopped / "summary.json").unlink()
    for n in (100, 300):
        shutil.copyfile(stopped / "agent.zip", stopped / "checkpoints" / f"agent_{n}_steps.zip")
    rec = ship.main([str(stopped), "--name", "tiny_stopped", "--out", str(out)])
    assert rec["stopped_early"] and rec["decisions"] == 300 and rec["planned_decisions"] == 400
    # over the limit: shipped without the optimizer's state, acting as the run's agent; still over it: refused
    full = (run / "agent_selected.zip").read_bytes()
    lean = ship.without_optimizer_state(full)
    assert len(lean) < len(full)
    monkeypatch.setattr(ship, "MAX_AGENT_BYTES", len(lean) + 1)
    rec = ship.main([str(run), "--name", "lean", "--out", str(out)])
    assert rec["optimizer_state"] == "dropped" and rec["bytes"] == (out / "lean.zip").stat().st_size == len(lean)
    a, b = SB3Policy.load(run / "agent_selected.zip"), SB3Policy.load(out / "lean.zip")
    obs = np.random.default_rng(0).normal(size=(16,) + a.model.observation_space.shape).astype(np.float32)
    assert np.array_equal(a.model.predict(obs, deterministic=True)[0], b.model.predict(obs, deterministic=True)[0])
    assert not b.model.actor.optimizer.state_dict()["state"] and a.model.actor.optimizer.state_dict()["state"]
    monkeypatch.setattr(ship, "MAX_AGENT_BYTES", 100)
    with pytest.raises(SystemExit, match="bytes"):
        ship.main([str(run), "--name", "big", "--out", str(out)])
    assert not (out / "big.zip").exists()


def test_reproduce_tables_only_with_a_directory_of_agents(run, tmp_path):
    """Two agents (the same file under two names) each get their own rows, with identical numbers; the tables
    run without the studies; bad agent arguments fail before any job."""
    from wam_ofc_gym.report_rl import rl_table
    from wam_ofc_gym.reproduce import reproduce, rl_agents

    agents = tmp_path / "agents"
    agents.mkdir()
    for name in ("a", "b"):
        shutil.copyfile(run / "agent_selected.zip", agents / f"{name}.zip")
        shutil.copyfile(run / "agent_selected.json", agents / f"{name}.json")
    res = reproduce(tmp_path / "out", quick=True, n_trials=1, tasks=("wam4",), rl_model=agents, studies=False,
                    plots=False, progress=False)
    row = res["tasks"]["wam4"]["center"]
    assert {"ilqg", "ilqg_mpc", "rl:a", "rl:b"} <= set(row)
    assert row["rl:a"] == row["rl:b"]
    assert [a["name"] for a in res["rl_agents"]] == ["rl:a", "rl:b"] and not res["meta"]["studies"]
    assert "fig4" not in res and "compliance" not in res and "noise_study" not in res
    assert "| center | rl:a |" in (tmp_path / "out" / "results.md").read_text()
    table = rl_table(res)
    assert "`a`" in table and "`b`" in table and "× ILQG" in table

    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="holds no agent"):
        rl_agents(tmp_path / "empty")
    other = tmp_path / "other"
    other.mkdir()
    shutil.copyfile(agents / "a.zip", other / "a.zip")
    shutil.copyfile(agents / "a.json", other / "a.json")
    with pytest.raises(ValueError, match="both be the controller"):
        rl_agents([agents, other])
    with pytest.raises(ValueError, match="none of the tasks"):
        reproduce(tmp_path / "out7", tasks=("wam7",), rl_model=agents / "a.zip", studies=False)
    assert not (tmp_path / "out7").exists()


def _shipped():
    return sorted(AGENTS.glob("*.zip"))


def test_agents_are_shipped_small_with_records():
    """Every shipped agent is < 2 MB, has its sidecar and training record, and the record's checksum matches."""
    import hashlib

    files = _shipped()
    assert files, f"no agents in {AGENTS}"
    for f in files:
        assert f.stat().st_size < 2 * 1024 * 1024, f
        rec = json.loads(f.with_suffix(".train.json").read_text())
        assert rec["sha256"] == hashlib.sha256(f.read_bytes()).hexdigest()
        assert SB3Policy.load(f).spec.env_id == rec["env_id"]


@pytest.mark.parametrize("agent", _shipped(), ids=lambda p: p.stem)
def test_shipped_agent_reproduces_its_table_row(agent):
    """Each shipped agent, on the center target with the table's trials and seed, gives the committed
    reference/rl/results.json numbers (the README's RL table is generated from that file)."""
    import gymnasium as gym

    from wam_ofc_gym.reproduce import TASKS, rl_controller_name
    from wam_ofc_gym.rollout import run_trials

    ref = json.loads(RL_RESULTS.read_text())
    name = rl_controller_name(agent)
    key = next(k for k, rows in ref["tasks"].items() if name in rows["center"])
    env = gym.make(TASKS[key].env_id)
    res = run_trials(env, SB3Policy.load(agent, env), n_trials=ref["meta"]["n_trials"], seed=ref["meta"]["seed"],
                     options={"target": "center"})
    got, want = res.aggregate(), ref["tasks"][key]["center"][name]
    # bit for bit on the machine that wrote the table; another CPU's SIMD code paths (numpy, MuJoCo, torch) move
    # the last bits, which the 7-DoF agent's unstable reaches amplify to ~3e-6 relative
    for metric in ("total_cost", "target_error_mm", "energy_abs", "final_speed"):
        np.testing.assert_allclose(got[metric]["mean"], want[metric]["mean"], rtol=1e-4, err_msg=metric)
    env.close()


if os.environ.get("CI") and not _shipped():  # pragma: no cover - the agents are part of the repository
    raise RuntimeError("CI: agents/ holds no shipped agent")


def test_guided_training_is_bitwise_deterministic(tmp_path):
    """The whole guided pipeline (teacher plans, DAgger, critic fit, PPO) run twice with one seed gives the same
    weights bit for bit (torch on the CPU with one thread; the README states what this covers)."""
    import zipfile

    import torch

    from train.guided import Args, main

    def weights(path):
        with zipfile.ZipFile(path) as z, z.open("policy.pth") as f:
            return torch.load(f, weights_only=True)

    runs = []
    for name in ("a", "b"):
        args = Args(n_targets=1, dagger_rounds=2, episodes_per_target=1, bc_steps=5, critic_episodes=1,
                    total_timesteps=64, n_envs=2, run_dir=str(tmp_path), progress_bar=False, eval_freq=10**9,
                    checkpoint_freq=0, exp_name=name, workers=0, finetune_lr_final=None)  # constant lr: PPO moves
        _, run, summary = main(args=args)
        assert summary["decisions"] > 0
        runs.append(run)
    # --init-from: PPO from run a's finished imitation gives run a's fine-tuning, bit for bit
    args = Args(total_timesteps=64, n_envs=2, run_dir=str(tmp_path), progress_bar=False, eval_freq=10**9,
                checkpoint_freq=0, exp_name="c", init_from=str(runs[0]), finetune_lr_final=None)
    _, run_c, summary = main(args=args)
    assert summary["pretrain"]["init_from"] == str(runs[0] / "agent_init.zip")
    assert summary["pretrain"]["dagger"] == json.loads((runs[0] / "pretrain.json").read_text())["dagger"]
    for file in ("agent_bc.zip", "agent_init.zip", "agent.zip"):
        for other in (runs[1], run_c):
            wa, wb = weights(runs[0] / file), weights(other / file)
            assert wa.keys() == wb.keys()
            for k in wa:
                assert torch.equal(wa[k], wb[k]), (file, other.name, k)
    before = weights(runs[0] / "agent_init.zip")
    after = weights(runs[0] / "agent.zip")
    assert any(not torch.equal(before[k], after[k]) for k in before), "PPO changed no weight"
    # --finetune-log-std applies to a run --init-from another (whose agent_init.zip has log std -3)
    assert torch.equal(before["log_std"], torch.full((4,), -3.0))
    _, run_f, _ = main(args=Args(total_timesteps=64, n_envs=2, run_dir=str(tmp_path), progress_bar=False, eval_freq=10**9,
                                 checkpoint_freq=0, exp_name="f", init_from=str(runs[0]), finetune_log_std=-4.0))
    assert torch.allclose(weights(run_f / "agent.zip")["log_std"], torch.full((4,), -4.0), atol=1e-2)
    with pytest.raises(ValueError, match="init_from"):
        main(args=Args(total_timesteps=64, run_dir=str(tmp_path), exp_name="d", init_from=str(tmp_path / "none")))
    with pytest.raises(ValueError, match="other env settings"):
        main(args=Args(total_timesteps=64, n_envs=2, run_dir=str(tmp_path), progress_bar=False, exp_name="e",
                       init_from=str(runs[0]), torque_limit=9.0))
