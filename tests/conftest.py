import os

os.environ.setdefault("MPLBACKEND", "Agg")


import pytest  # noqa: E402


@pytest.fixture
def one_torch_thread():
    """Tiny networks: one torch thread is fastest and avoids oversubscribing the 2-core machine."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture
def relax_both():
    """A function ``(channel, mask) -> {relaxation: (m̂, ∂Σm̂/∂m)}`` for ``ste`` and ``gumbel``: a binary
    channel layer's forward value and gradient on 64 rows of the ``bits`` messages −0.9 … 0.9."""
    import torch

    from effcomm.torch_channel import ChannelLayer

    def run(channel, mask):
        m = torch.linspace(-0.9, 0.9, channel.bits).repeat(mask.shape[0], 1)
        out = {}
        for relaxation in ("ste", "gumbel"):
            x = m.clone().requires_grad_(True)
            y = ChannelLayer(channel=channel, relaxation=relaxation)(x, mask)
            y.sum().backward()
            assert x.grad is not None
            out[relaxation] = (y.detach(), x.grad)
        return out

    return run


@pytest.fixture
def train_small():
    """A function ``(run_dir, *argv) -> exit code``: ``effcomm train`` (:func:`agents.train.run`) on
    ``effcomm/GuideScoutSmall-v0`` into ``run_dir``, quietly, with the further options ``argv``."""
    import argparse

    from agents import train

    def run(run_dir, *argv):
        parser = train.add_arguments(argparse.ArgumentParser())
        base = ["--env-id", "effcomm/GuideScoutSmall-v0", "--run-dir", str(run_dir), "--verbose", "0"]
        return train.run(parser.parse_args([*base, *argv]))

    return run
