"""RL Baselines3 Zoo with R-MADDPG: ``python -m agents.zoo train|enjoy|record_video [zoo options]``.

Each command runs rl_zoo3's own script (``rl_zoo3.train.train``, ``rl_zoo3.enjoy.enjoy``, the
``rl_zoo3.record_video`` script) with its own options, after :func:`register` has added R-MADDPG the way
the zoo's maintainers recommend for an algorithm that is not in the zoo (their SBX guide): an entry
``"rmaddpg"`` in the shared ``rl_zoo3.ALGOS`` mapping, and a sampler in
``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER`` (with its converter) so that ``-optimize`` tunes it with
optuna. What this module adds for ``--algo rmaddpg`` (other algorithms run exactly as in the zoo):

* **Defaults.** ``--algo rmaddpg``, ``--env effcomm/GuideScout-v0``, ``--conf-file agents.zoo_hyperparams``
  (the project's ``agents/hyperparams/rmaddpg_paper.yml`` — R-MADDPG as the paper trains it; the warm start
  is ``effcomm train``'s — with ``default`` merged into every env id; one source of truth), ``-f logs`` for
  ``enjoy`` / ``record_video`` (the zoo's training folder, not its download folder), and ``--no-render``
  for ``enjoy`` (the env draws ``rgb_array`` frames; ``record_video`` records them).
* **Hyperparameters** (:class:`EffcommExperimentManager`). The keys are RMADDPG's constructor arguments
  (:func:`agents.train.algo_keys`) and ``effcomm train``'s run keys; unknown keys, ``normalize``
  (VecNormalize would rescale the channel noise the policy is handed) and ``noise_type`` (R-MADDPG has its
  own exploration, Eq. 14) are refused with one line. ``learning_rate`` takes ``effcomm train``'s forms
  (a number or ``lin_<start>_<end>``). Of the run keys, ``eval_freq`` / ``eval_episodes`` drive the P_fail
  evaluation (:class:`agents.callbacks.BatchedEvalCallback`, which replaces the zoo's mean-reward
  ``EvalCallback`` for rmaddpg: ``evaluations.csv``, ``best_model.zip`` selected on P_fail, TensorBoard
  ``eval/…`` with pictures) and ``final_eval_episodes`` evaluates the final model on held-out episodes
  (``final_eval.json``); checkpoints follow the zoo's ``--save-freq`` (``checkpoint_freq`` is unused) and
  a warm start (``warm_start``) needs ``effcomm train``. ``config.yml`` holds the same keys as the
  ``hyperparams`` of ``effcomm train``'s ``config.yml`` (tested).
* **Bad input** — an unknown algorithm or env id, a missing run folder, a bad hyperparameter — gives one
  line on stderr and exit status 2.

The zoo's envs are ``gym.make`` + ``Monitor`` in a ``DummyVecEnv`` (``effcomm train`` uses the faster
:class:`effcomm.envs.vec_env.GuideScoutVecEnv`); R-MADDPG reads the game from their ``config`` attribute.
Training env i plays stream ``seed + 10⁶ + i`` and the trials' evaluation envs ``seed + 2·10⁶ + i``
(``OffsetSeeds``), so that no training sees the evaluator's episodes (streams 0, 1, …).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import runpy
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rl_zoo3.exp_manager import ExperimentManager

ALGO = "rmaddpg"
#: The zoo's ``--conf-file`` for rmaddpg: a module whose ``hyperparams`` is the expanded project file.
CONF_MODULE = "agents.zoo_hyperparams"
DEFAULT_ENV_ID = "effcomm/GuideScout-v0"
COMMANDS = ("train", "enjoy", "record_video")
#: Keys of a zoo hyperparameter section that the zoo itself consumes (not passed to the algorithm).
ZOO_KEYS = {
    "policy",
    "n_envs",
    "n_timesteps",
    "env_wrapper",
    "vec_env_wrapper",
    "frame_stack",
    "callback",
    "monitor_kwargs",
    "env_kwargs",
}


# -- optuna ----------------------------------------------------------------------------------------
def sample_rmaddpg_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """R-MADDPG's search space for ``-optimize`` (``HYPERPARAMS_SAMPLER["rmaddpg"]``).

    Tuned: learning rate, τ, batch size, ν (``noise_decay``), ``policy_delay``, updates per vector step,
    γ and TD3's target smoothing; the network shapes stay Table I's.

    :param trial: the optuna trial. :param n_actions: size of the joint action (unused).
    :param n_envs: parallel episodes (unused). :param additional_args: the zoo's extras (unused).
    """
    sampled = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "tau": trial.suggest_float("tau", 0.005, 0.1, log=True),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 7, 11),
        "noise_decay": trial.suggest_float("noise_decay", 100.0, 6000.0, log=True),
        "policy_delay": trial.suggest_int("policy_delay", 1, 3),
        "gradient_steps": trial.suggest_int("gradient_steps", 1, 4),
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 0.003, 0.05, log=True),
        "target_policy_noise": trial.suggest_categorical("target_policy_noise", [0.0, 0.1, 0.2]),
    }
    converted = convert_rmaddpg_params(sampled)
    trial.set_user_attr("batch_size", converted["batch_size"])
    trial.set_user_attr("gamma", converted["gamma"])
    return converted


def convert_rmaddpg_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Sampled values → RMADDPG arguments (``HYPERPARAMS_CONVERTER["rmaddpg"]``, also used to load a trial).

    :param sampled_params: the trial's parameters (``batch_size_pow``, ``one_minus_gamma``, …).
    """
    out = dict(sampled_params)
    if "batch_size_pow" in out:
        out["batch_size"] = 2 ** int(out.pop("batch_size_pow"))
    if "one_minus_gamma" in out:
        out["gamma"] = 1.0 - float(out.pop("one_minus_gamma"))
    return out


# -- the experiment manager ------------------------------------------------------------------------
def _experiment_manager_class() -> type[ExperimentManager]:
    from rl_zoo3.exp_manager import ExperimentManager
    from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

    class OffsetSeeds(VecEnvWrapper):
        """Adds ``offset`` to every seed given to the wrapped envs: env i then plays stream
        ``seed + offset + i`` of :class:`~effcomm.envs.guide_scout.GuideScoutEnv` (the algorithm re-seeds its
        env with the run's seed when it is built).

        :param venv: the zoo's vectorized envs. :param offset: added to the seeds.
        """

        def __init__(self, venv: VecEnv, offset: int) -> None:
            super().__init__(venv)
            self.offset = offset

        def seed(self, seed: int | None = None) -> Any:
            return self.venv.seed(None if seed is None else seed + self.offset)

        def reset(self) -> Any:
            return self.venv.reset()

        def step_wait(self) -> Any:
            return self.venv.step_wait()

    class EffcommExperimentManager(ExperimentManager):
        """The zoo's :class:`ExperimentManager`, with R-MADDPG's hyperparameters, P_fail evaluation and final
        held-out evaluation (see the module docstring); other algorithms are left as the zoo runs them."""

        run_params: dict[str, Any]

        def _ours(self) -> bool:
            return self.algo == ALGO

        def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
            """The zoo's reading, then R-MADDPG's refusals (:func:`check_zoo_hyperparams`); ``config.yml``
            records ``-n`` when it is given. :return: the hyperparameters and those saved to config.yml."""
            hyperparams, saved = super().read_hyperparameters()
            if self._ours():
                check_zoo_hyperparams(hyperparams)
                for key in set(saved) - set(hyperparams):  # the refused keys, when given as off
                    del saved[key]
                if self.n_timesteps > 0:  # config.yml records the steps trained, as effcomm train's does
                    saved["n_timesteps"] = self.n_timesteps
            return hyperparams, saved

        def _preprocess_hyperparams(self, hyperparams: dict[str, Any]) -> Any:
            """Take out and check the run keys (:data:`agents.train.RUN_KEYS`; missing ones from the
            project file's ``default``), add the policy, read ``learning_rate`` as ``effcomm train`` does,
            then the zoo's processing.

            :param hyperparams: the section read (changed in place, as the zoo does).
            """
            if not self._ours():
                return super()._preprocess_hyperparams(hyperparams)
            from agents.train import RUN_KEYS, learning_rate_schedule, validate_run

            defaults = _run_defaults()
            for key in RUN_KEYS - {"n_timesteps"}:
                hyperparams.setdefault(key, copy.deepcopy(defaults[key]))
            checked = dict(hyperparams)
            if self.n_timesteps > 0:
                checked["n_timesteps"] = self.n_timesteps
            checked.setdefault("learning_rate", 1e-3)
            validate_run(checked)
            self.run_params = {k: hyperparams.pop(k) for k in sorted(RUN_KEYS - {"n_envs", "n_timesteps"})}
            hyperparams.setdefault("policy", "MultiInputPolicy")
            # A copy: RMADDPG fills the world into its policy_kwargs, which must not reach config.yml.
            hyperparams["policy_kwargs"] = dict(hyperparams.get("policy_kwargs") or {})
            learning_rate = hyperparams.pop("learning_rate", None)
            out = super()._preprocess_hyperparams(hyperparams)
            if learning_rate is not None:
                out[0]["learning_rate"] = learning_rate_schedule(learning_rate)
            return out

        def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> Any:
            """The zoo's envs, on streams apart from the evaluator's (see :class:`OffsetSeeds`).

            :param n_envs: how many. :param eval_env: the trials' evaluation envs.
            :param no_log: no Monitor files.
            """
            if not self._ours():
                return super().create_envs(n_envs, eval_env, no_log)
            from agents.train import EVAL_STREAM_OFFSET, TRAIN_STREAM_OFFSET

            # Env i plays stream seed + offset + i: training never sees the evaluator's streams (seed 0, …),
            # and the trials' evaluation envs play the in-training evaluation stream, as effcomm train.
            seed, offset = self.seed, EVAL_STREAM_OFFSET if eval_env else TRAIN_STREAM_OFFSET
            self.seed = seed + offset
            try:
                env = super().create_envs(n_envs, eval_env, no_log)
            finally:
                self.seed = seed
            return OffsetSeeds(env, offset)

        def game_config(self) -> Any:
            """The :class:`~effcomm.envs.config.GuideScoutConfig` of the env the zoo trains on."""
            import gymnasium as gym

            kwargs = {k: v for k, v in self.env_kwargs.items() if k != "render_mode"}
            env = gym.make(self.env_name.gym_id, **kwargs)
            try:
                return env.unwrapped.config  # type: ignore[attr-defined]
            finally:
                env.close()

        def create_callbacks(self) -> None:
            """The zoo's callbacks (progress bar, checkpoints), with the P_fail evaluation
            (:class:`~agents.callbacks.BatchedEvalCallback`) in place of the mean-reward evaluation."""
            if not self._ours():
                super().create_callbacks()
                return
            from agents.callbacks import BatchedEvalCallback
            from agents.train import EVAL_STREAM_OFFSET

            zoo_eval_freq = self.eval_freq
            self.eval_freq = -1  # the mean-reward EvalCallback is replaced by the P_fail evaluation
            try:
                super().create_callbacks()
            finally:
                self.eval_freq = zoo_eval_freq
            every = int(self.run_params["eval_freq"])
            if self.optimize_hyperparameters or every <= 0 or zoo_eval_freq <= 0:
                return
            self.callbacks.append(
                BatchedEvalCallback(
                    self.game_config(),
                    n_episodes=int(self.run_params["eval_episodes"]),
                    seed=self.seed + EVAL_STREAM_OFFSET,
                    eval_freq=max(every // self.n_envs, 1),
                    log_dir=self.save_path,
                    verbose=1 if self.verbose >= 1 else 0,
                )
            )

        def save_trained_model(self, model: Any) -> None:
            """The zoo's save, then the final model on ``final_eval_episodes`` held-out episodes.

            :param model: the trained model.
            """
            super().save_trained_model(model)
            episodes = int(self.run_params.get("final_eval_episodes") or 0) if self._ours() else 0
            if episodes > 0:
                from agents.train import final_evaluation

                result = final_evaluation(
                    model, self.game_config(), episodes, self.args, Path(self.save_path)
                )
                print(f"final model on {episodes} held-out episodes: {result}", flush=True)

    return EffcommExperimentManager


def check_zoo_hyperparams(hyperparams: dict[str, Any]) -> None:
    """One-line ``ValueError`` for a zoo hyperparameter section R-MADDPG cannot run with.

    :param hyperparams: the section as read (file and ``-params`` overrides).
    """
    from agents.train import RUN_KEYS, algo_keys, warm_start_options

    unknown = sorted(
        set(hyperparams) - algo_keys() - RUN_KEYS - ZOO_KEYS - {"normalize", "noise_type", "noise_std"}
    )
    if unknown:
        raise ValueError(f"unknown hyperparameter(s) for rmaddpg: {', '.join(unknown)}")
    if hyperparams.get("normalize"):
        raise ValueError(
            "normalize is not supported for rmaddpg: VecNormalize would rescale the channel noise"
        )
    if hyperparams.get("noise_type") is not None:
        raise ValueError(
            "noise_type is not supported for rmaddpg: its exploration is built in (noise_decay, noise_scale, "
            "noise_min)"
        )
    for key in ("normalize", "noise_type", "noise_std"):
        hyperparams.pop(key, None)
    if warm_start_options(hyperparams).total_updates > 0:
        raise ValueError("warm_start is run by effcomm train only; set warm_start: {updates: 0} for the zoo")


def _run_defaults() -> dict[str, Any]:
    """The run keys' values in the ``default`` section of the project file."""
    from agents.train import HYPERPARAMS_PAPER, RUN_KEYS, load_hyperparams

    params = load_hyperparams("default", HYPERPARAMS_PAPER, [])
    return {k: params.get(k) for k in RUN_KEYS}


# -- registration and the command line -------------------------------------------------------------
def register() -> None:
    """Add ``rmaddpg`` to rl_zoo3 (idempotent): ``ALGOS``, the optuna sampler and converter, and the
    experiment manager that ``rl_zoo3.train`` uses."""
    import rl_zoo3
    import rl_zoo3.hyperparams_opt as opt
    import rl_zoo3.train

    import effcomm  # noqa: F401  (registers the Gymnasium ids)
    from agents.rmaddpg import RMADDPG

    # ALGOS is one dict shared by rl_zoo3, rl_zoo3.utils, .train, .enjoy, .exp_manager and record_video.
    rl_zoo3.ALGOS[ALGO] = RMADDPG
    opt.HYPERPARAMS_SAMPLER[ALGO] = sample_rmaddpg_params
    opt.HYPERPARAMS_CONVERTER[ALGO] = convert_rmaddpg_params
    manager = getattr(rl_zoo3.train, "_effcomm_manager", None)
    if manager is None:
        manager = _experiment_manager_class()
        rl_zoo3.train._effcomm_manager = manager  # type: ignore[attr-defined]
    rl_zoo3.train.ExperimentManager = manager  # type: ignore[misc]  # the class train() builds


def _has(argv: list[str], *flags: str) -> bool:
    """Whether one of ``flags`` is given in ``argv`` (as ``--flag value`` or ``--flag=value``).

    :param argv: command-line words. :param flags: option names.
    """
    return any(a in flags or any(a.startswith(f + "=") for f in flags) for a in argv)


def prepare(command: str, argv: list[str]) -> list[str]:
    """Validate the env id and the algorithm (registering rmaddpg) and add this module's defaults (module
    docstring) to the zoo's arguments.

    :param command: ``train``, ``enjoy`` or ``record_video``. :param argv: the zoo's arguments.
    :raises ValueError: unknown algorithm or env id (one line).
    """
    import importlib

    import gymnasium as gym

    import effcomm  # noqa: F401  (registers the Gymnasium ids; no torch)

    peek = argparse.ArgumentParser(add_help=False)
    peek.add_argument("--algo", default=ALGO)
    peek.add_argument("--env", default=DEFAULT_ENV_ID)
    peek.add_argument("--gym-packages", nargs="+", default=[])
    known, _ = peek.parse_known_args(argv)
    for module in known.gym_packages:
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise ValueError(f"cannot import --gym-packages module {module!r}: {exc}") from None
    if known.env not in gym.registry:
        ours = sorted(e for e in gym.registry if e.startswith("effcomm/"))
        raise ValueError(f"unknown env id {known.env!r}; the guide–scout ids are {', '.join(ours)}")
    spec = gym.spec(known.env)
    register()  # imports the zoo (and torch): after the cheap checks
    import rl_zoo3

    if known.algo not in rl_zoo3.ALGOS:
        choices = ", ".join(sorted(rl_zoo3.ALGOS))
        raise ValueError(f"unknown algorithm {known.algo!r}; choose one of {choices}")
    if known.algo == ALGO and "GuideScoutEnv" not in str(spec.entry_point):
        raise ValueError(f"rmaddpg plays the guide–scout game only, not {known.env!r}")
    out = list(argv)
    if not _has(argv, "--algo"):
        out += ["--algo", ALGO]
    if not _has(argv, "--env"):
        out += ["--env", DEFAULT_ENV_ID]
    if command == "train" and known.algo == ALGO and not _has(argv, "-conf", "--conf-file"):
        out += ["--conf-file", CONF_MODULE]
    if command in ("enjoy", "record_video") and not _has(argv, "-f", "--folder"):
        out += ["-f", "logs"]
    if command == "enjoy" and "human" not in _render_modes(spec) and not _has(argv, "--no-render"):
        out.append("--no-render")
    return out


def _render_modes(spec: Any) -> list[str]:
    """``metadata["render_modes"]`` of an env spec's class (imported, not instantiated).

    :param spec: a Gymnasium ``EnvSpec``.
    """
    from gymnasium.envs.registration import load_env_creator

    try:
        creator = (
            load_env_creator(spec.entry_point) if isinstance(spec.entry_point, str) else spec.entry_point
        )
    except (ImportError, AttributeError, ValueError):
        return []
    return list(getattr(creator, "metadata", {}).get("render_modes", []))


@contextlib.contextmanager
def _argv(argv: list[str]) -> Iterator[None]:
    """``sys.argv`` set to ``argv`` for the zoo's argument parsers, restored afterwards.

    :param argv: the script name and its arguments.
    """
    saved = sys.argv
    sys.argv = argv
    try:
        yield
    finally:
        sys.argv = saved


def run_zoo(command: str, argv: list[str]) -> None:
    """Run one of rl_zoo3's scripts with ``argv`` (already prepared, see :func:`prepare`).

    :param command: ``train``, ``enjoy`` or ``record_video``. :param argv: the script's arguments.
    """
    register()
    with _argv([f"rl_zoo3.{command}", *argv]):
        if command == "train":
            from rl_zoo3.train import train

            train()
        elif command == "enjoy":
            from rl_zoo3.enjoy import enjoy

            enjoy()
        else:
            runpy.run_module("rl_zoo3.record_video", run_name="__main__", alter_sys=False)


USAGE = f"""usage: python -m agents.zoo {{{",".join(COMMANDS)}}} [rl_zoo3 options]

Runs rl_zoo3's own train / enjoy / record_video script with R-MADDPG registered as --algo rmaddpg
(the default; --env defaults to {DEFAULT_ENV_ID}). `python -m agents.zoo COMMAND --help` lists the
zoo's options; docs/rmaddpg.md, "RL Zoo and TensorBoard", has examples."""


def main(argv: list[str] | None = None) -> int:
    """``python -m agents.zoo``; bad input exits with status 2 and one line on stderr.

    :param argv: the command and the zoo's arguments (default ``sys.argv[1:]``).
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(USAGE, file=sys.stdout if args else sys.stderr)
        return 0 if args else 2
    command, rest = args[0], args[1:]
    if command not in COMMANDS:
        print(f"error: unknown command {command!r}; choose one of {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    try:
        if not _has(rest, "-h", "--help"):
            rest = prepare(command, rest)
        run_zoo(command, rest)
    except (ValueError, AssertionError, FileNotFoundError) as exc:
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"error: {message}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # argparse: --help (0) or a bad option (2, its own two lines)
        return exc.code if isinstance(exc.code, int) else 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
