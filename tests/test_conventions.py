"""Gymnasium conventions: ``import effcomm`` registers the ids cheaply; a finished episode must be reset;
the README's rollout of a later episode plays the evaluator's episode."""

import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from effcomm.envs import GuideScoutConfig, GuideScoutEnv
from effcomm.envs.streams import BLOCK
from effcomm.evaluation import failure_probability
from effcomm.policies import make_policy
from effcomm.rollout import trace_episode

HEAVY = ("torch", "numba", "matplotlib", "stable_baselines3", "pettingzoo", "scipy")


def test_import_effcomm_registers_ids_without_heavy_modules():
    code = (
        "import sys, json, gymnasium as gym\n"
        "import effcomm\n"
        f"after_import = sorted(m for m in {HEAVY!r} if m in sys.modules)\n"
        "env = gym.make('effcomm/GuideScout-v0'); env.reset(seed=0)\n"
        "ids = sorted(i for i in gym.registry if i.startswith('effcomm/'))\n"
        "print(json.dumps([after_import, ids]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    heavy, ids = json.loads(proc.stdout)
    assert heavy == []
    assert ids == [f"effcomm/GuideScout{name}-v0" for name in ("", "NoContext", "SNR", "Small")]
    import effcomm

    assert all(f"``{i}``" in (effcomm.__doc__ or "") for i in ids)  # the package docstring names them all


def _step_until_done(env, action):
    while True:
        _, reward, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            return reward, terminated, truncated


def test_step_after_termination_raises():
    # Small world, the scout walks straight to the treasure with a hand-made action.
    env = gym.make("effcomm/GuideScoutSmall-v0").unwrapped
    obs, _ = env.reset(seed=3)
    reward = terminated = None
    for _ in range(env.config.steps_max):
        p, g = obs["guide"][:2], obs["guide"][2:]
        a = np.clip((g - p) / env.config.k, -1, 1)
        obs, reward, terminated, truncated, _ = env.step(np.array([0, 0, a[0], a[1]], dtype=np.float32))
        if terminated or truncated:
            break
    assert terminated and reward > 5.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4, dtype=np.float32))
    env.reset()
    env.step(np.zeros(4, dtype=np.float32))  # a reset makes stepping legal again


def test_step_after_truncation_and_before_reset_raise():
    env = GuideScoutEnv(GuideScoutConfig(height=32, width=32, k=1.0, steps_max=3))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4, dtype=np.float32))
    env.reset(seed=0)
    _, terminated, truncated = _step_until_done(env, np.zeros(4, dtype=np.float32))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4, dtype=np.float32))


@pytest.mark.parametrize("episode", [3, BLOCK + 5])
def test_rollout_of_a_later_episode_is_the_evaluators_episode(episode):
    cfg = GuideScoutConfig(snr_db=-5.0)
    trace = trace_episode(make_policy("hc-2phase"), cfg, 0, episode)
    _, out = failure_probability("hc-2phase", cfg, 2 * BLOCK, seed=0, return_outcomes=True)
    assert trace.steps == out.steps[episode] and trace.arrived == bool(out.arrived[episode])
    assert len(trace.positions) == trace.steps == len(trace.messages)
    last = trace.positions[-1]
    assert (np.max(np.abs(last - trace.treasure)) <= 0.5) == trace.arrived


def test_rollout_traces_match_the_evaluator_on_failing_episodes():
    # At -5 dB about 29 % of episodes fail: a trace must follow the evaluator's episode step for step.
    cfg = GuideScoutConfig(snr_db=-5.0)
    _, out = failure_probability("hc-2phase", cfg, BLOCK, seed=1, return_outcomes=True)
    chosen = list(np.flatnonzero(~out.arrived)[:3]) + list(np.flatnonzero(out.arrived)[5:8])
    for i in chosen:
        trace = trace_episode(make_policy("hc-2phase"), cfg, 1, int(i))
        assert (trace.steps, trace.arrived) == (int(out.steps[i]), bool(out.arrived[i])), i
        power = np.abs(np.array(trace.messages)) ** 2
        assert power.sum() == pytest.approx(out.power_sum[i], rel=1e-9)
