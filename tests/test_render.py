"""render_mode="rgb_array" on the Gymnasium env, the frames of effcomm.render and ``rollout --gif``."""

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.wrappers import RenderCollection
from PIL import Image

import effcomm  # noqa: F401  (registers the ids)
from effcomm.cli import main
from effcomm.envs import GuideScoutConfig, GuideScoutEnv
from effcomm.render import Frame, FrameRenderer


def _red_pixels(frame):
    r, g, b = (frame[..., i].astype(int) for i in range(3))
    return int(np.count_nonzero((r > 180) & (g < 90) & (b < 90)))


def test_rgb_array_passes_gymnasiums_checker_and_draws_the_episode():
    env = gym.make("effcomm/GuideScoutSmall-v0", render_mode="rgb_array")
    assert env.metadata["render_fps"] > 0 and "rgb_array" in env.metadata["render_modes"]
    gym_check_env(env.unwrapped)  # includes the render check
    env = RenderCollection(gym.make("effcomm/GuideScout-v0", render_mode="rgb_array"))
    env.reset(seed=0)
    for _ in range(3):
        env.step(env.action_space.sample())
    frames = env.render()
    assert len(frames) == 4  # after reset and after each step, as RecordVideo collects them
    for f in frames:
        assert f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3 and f.shape == frames[0].shape
        assert _red_pixels(f) > 10  # the treasure's star
    assert not np.array_equal(frames[0], frames[-1])


def test_bad_and_missing_render_mode():
    with pytest.raises(ValueError, match="render_mode") as exc:
        GuideScoutEnv(render_mode="human")
    assert "\n" not in str(exc.value)
    with pytest.raises(ValueError, match="render_mode"):
        GuideScoutEnv(render_mode="rgb")
    with warnings.catch_warnings(), pytest.raises(ValueError, match="render_mode"):
        warnings.simplefilter("ignore")  # Gymnasium warns first, then the env refuses the mode
        gym.make("effcomm/GuideScout-v0", render_mode="video")
    env = GuideScoutEnv()
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert env.render() is None
    with pytest.raises(RuntimeError, match="reset"):
        GuideScoutEnv(render_mode="rgb_array").render()


def test_frame_renderer_size_and_content():
    cfg = GuideScoutConfig(snr_db=-3.0)
    drawer = FrameRenderer(cfg, size=(400, 200))
    path = np.array([cfg.start, (270.0, 250.0), (280.0, 240.0)])
    frame = Frame(
        treasure=np.array([281.0, 240.0]),
        path=path,
        sent=np.array([0.6 + 0.2j, -1.0 + 0.0j]),
        received=np.array([0.9 + 0.1j, -1.4 + 0.3j]),
        t=2,
        arrived=False,
        title="test",
    )
    image = drawer.draw(frame)
    assert image.shape == (200, 400, 3) and image.dtype == np.uint8
    empty = drawer.draw(Frame(treasure=np.array([281.0, 240.0]), path=path[:1]))
    assert not np.array_equal(image, empty)
    drawer.close()
    with pytest.raises(ValueError, match="64"):
        FrameRenderer(cfg, size=(10, 10))


def test_rollout_gif(tmp_path, capsys):
    gif, png = tmp_path / "r.gif", tmp_path / "r.png"
    argv = ["rollout", "--policy", "hc-2phase", "--snr-db", "5", "--episode", "2", "--steps-max", "12"]
    argv += ["--gif", str(gif)]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["gif"] == str(gif) and out["png"] is None and not png.exists()
    with Image.open(gif) as im:
        assert im.is_animated and im.n_frames == out["steps"] + 1  # t = 0 … T
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.gif"]  # written atomically, no temporary left
    assert main(argv[:-2] + ["--out", str(png), "--gif", str(gif)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
