"""The policy registry and the checkpoint-loader registry: the built-in heuristics are always there, a
loader gets the specs it claims, a spec nobody reads is a one-line error, the agents' loader is found
through its entry point, and the core imports no agent."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from effcomm import policies
from effcomm.envs import GuideScoutConfig
from effcomm.evaluation import EvalResult, failure_probability
from effcomm.heuristics import HeuristicTwoPhase
from effcomm.policies import loader_names, make_policy, policy_names, register_loader, register_policy

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str) -> subprocess.CompletedProcess[str]:
    """Run ``code`` in a fresh interpreter (the registries are per process)."""
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)


@pytest.fixture
def registries(monkeypatch: pytest.MonkeyPatch) -> None:
    """Registrations made by a test are undone afterwards (the entry points are read before)."""
    policies.loader_names()
    monkeypatch.setattr(policies, "_REGISTRY", dict(policies._REGISTRY))
    monkeypatch.setattr(policies, "_LOADERS", dict(policies._LOADERS))


def test_builtins_survive_a_user_registration_made_first() -> None:
    """A user's register_policy before any lookup does not hide the built-in heuristics."""
    proc = _python(
        "from effcomm.policies import make_policy, policy_names, register_policy\n"
        "register_policy('mine', object)\n"
        "print(type(make_policy('hc-2phase')).__name__, ' '.join(policy_names()))\n"
    )
    assert proc.returncode == 0, proc.stderr
    names = ["HeuristicTwoPhase", "hc-2phase", "hc-bits", "hc-mmse", "hc-search", "mine"]
    assert proc.stdout.split() == names


@pytest.mark.usefixtures("registries")
def test_registered_policy_and_loader_are_used() -> None:
    register_policy("mine", HeuristicTwoPhase)
    seen: list[str] = []

    def load(spec: str) -> HeuristicTwoPhase:
        seen.append(spec)
        return HeuristicTwoPhase()

    register_loader("toy", lambda spec: spec.endswith(".toy"), load, "toy *.toy")
    assert isinstance(make_policy("mine"), HeuristicTwoPhase)
    assert isinstance(make_policy("runs/a:b/model.toy"), HeuristicTwoPhase)
    assert seen == ["runs/a:b/model.toy"]
    assert "toy" in loader_names() and "mine" in policy_names()
    assert {"hc-mmse", "hc-2phase", "hc-search"} <= set(policy_names())


@pytest.mark.usefixtures("registries")
def test_a_spec_nobody_reads_is_a_one_line_error_listing_what_exists() -> None:
    register_loader("toy", lambda spec: spec.endswith(".toy"), lambda spec: HeuristicTwoPhase(), "toy *.toy")
    with pytest.raises(ValueError) as info:
        make_policy("model.unknown")
    message = str(info.value)
    assert "\n" not in message and message.startswith("unknown policy 'model.unknown'")
    for name in ("hc-mmse", "hc-2phase", "hc-search", "toy (toy *.toy)", "rmaddpg"):
        assert name in message


def test_the_agents_loader_is_found_through_its_entry_point() -> None:
    """``.zip`` reaches the R-MADDPG loader without the caller importing ``agents``."""
    proc = _python(
        "import sys\n"
        "from effcomm.policies import make_policy\n"
        "assert not any(m == 'agents' or m.startswith('agents.') for m in sys.modules)\n"
        "try:\n"
        "    make_policy('missing/model.zip')\n"
        "except ValueError as exc:\n"
        "    print(exc)\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "missing/model.zip: checkpoint not found"


def test_importing_the_agents_registers_their_loader() -> None:
    import agents.loading  # noqa: F401

    assert "rmaddpg" in policies._LOADERS


def test_the_core_imports_no_agent_except_the_command_line() -> None:
    offenders = []
    for path in sorted((ROOT / "effcomm").rglob("*.py")):
        if path.name == "cli.py" and path.parent.name == "effcomm":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            offenders += [f"{path.relative_to(ROOT)}: {n}" for n in names if n.split(".")[0] == "agents"]
    assert offenders == []


def test_heuristics_do_not_import_the_evaluator() -> None:
    proc = _python(
        "import sys\n"
        "import effcomm.heuristics\n"
        "from effcomm.envs import GuideScoutConfig\n"
        "effcomm.heuristics.HeuristicSearch().warm_up(GuideScoutConfig())\n"
        "print('effcomm.evaluation' in sys.modules)\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"


def test_play_episodes_aggregates_like_the_evaluator() -> None:
    """The agents' in-training evaluation is the evaluator's P_fail plus its diagnostics, which do not
    depend on the chunking either."""
    from agents.loading import play_episodes

    cfg = GuideScoutConfig(snr_db=-4.0, steps_max=30)
    a = play_episodes(HeuristicTwoPhase(), cfg, 9000, seed=2, chunk_size=4096)
    b = play_episodes(HeuristicTwoPhase(), cfg, 9000, seed=2, chunk_size=16384)
    r = failure_probability("hc-2phase", cfg, 9000, seed=2)
    assert isinstance(r, EvalResult)
    assert (a.failures, a.p_fail, a.ci95, a.mean_steps) == (r.failures, r.p_fail, r.ci95, r.mean_steps)
    assert a.to_dict() == b.to_dict()
    assert 0.0 < a.frac_reached_xi <= 1.0 and np.isfinite(a.median_final_distance)
