"""BYOL: self-supervised training of an image encoder on the episodes' robot images (from scratch, CPU).

Two augmented views of each image go through an online network (encoder -> projector -> predictor) and a target
network (encoder -> projector) whose weights are an exponential moving average of the online ones; the loss is
the symmetric negative cosine similarity between the online prediction of one view and the target projection of
the other (Grill et al., 2020). Augmentations run in torch on whole batches: random resized crop (one affine grid
per image), colour jitter, random greyscale and blur. No horizontal flip: mirroring a hand swaps the index and ring
fingers, which changes the action the image stands for.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dime_cli import interrupts
from dime_cli.learn.nets import ConvEncoder, F, images_to_tensor, mlp, nn, seed_everything, torch


@dataclass
class BYOLConfig:
    """Encoder and self-supervised training settings."""

    image_size: int = 64
    """Images are resized to this square size."""
    width: int = 32
    """Channels of the encoder's first stage (doubling at each of the 4 stages)."""
    embed_dim: int = 256
    """Size of the representation used for nearest neighbours."""
    proj_dim: int = 128
    """Output size of the projector and predictor."""
    hidden_dim: int = 512
    """Hidden size of the projector and predictor MLPs."""
    epochs: int = 40
    """Passes over the images."""
    batch_size: int = 64
    """Minibatch size."""
    lr: float = 1e-3
    """Adam learning rate."""
    tau: float = 0.99
    """Target network EMA rate."""
    seed: int = 0
    """Seed of initialisation, minibatches and augmentations."""


def augment(x: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """One random view of a batch (N, 3, S, S) in [0, 1]: crop, colour jitter, greyscale, blur."""
    n = x.shape[0]

    def u(lo: float, hi: float, *shape: int) -> torch.Tensor:
        return lo + (hi - lo) * torch.rand(n, *shape, generator=gen)

    scale = u(0.6, 1.0).sqrt()
    ratio = u(-0.25, 0.25).exp()
    sx, sy = scale * ratio.sqrt(), scale / ratio.sqrt()
    tx, ty = (1 - sx) * u(-1, 1), (1 - sy) * u(-1, 1)
    theta = torch.zeros(n, 2, 3)
    theta[:, 0, 0], theta[:, 0, 2], theta[:, 1, 1], theta[:, 1, 2] = sx, tx, sy, ty
    grid = F.affine_grid(theta, list(x.shape), align_corners=False)
    x = F.grid_sample(x, grid, mode="bilinear", padding_mode="reflection", align_corners=False)
    grey = (0.299 * x[:, 0] + 0.587 * x[:, 1] + 0.114 * x[:, 2]).unsqueeze(1)
    x = x * u(0.6, 1.4, 1, 1, 1)  # brightness
    mean = grey.mean(dim=(2, 3), keepdim=True)
    x = (x - mean) * u(0.6, 1.4, 1, 1, 1) + mean  # contrast
    x = (x - grey) * u(0.6, 1.4, 1, 1, 1) + grey  # saturation
    x = torch.where(torch.rand(n, 1, 1, 1, generator=gen) < 0.2, grey.expand_as(x), x)
    k = torch.tensor([1.0, 4.0, 6.0, 4.0, 1.0]) / 16.0
    blurred = F.conv2d(F.pad(x, (2, 2, 2, 2), mode="reflect"), (k[:, None] * k[None]).expand(3, 1, 5, 5), groups=3)
    x = torch.where(torch.rand(n, 1, 1, 1, generator=gen) < 0.5, blurred, x)
    return x.clamp(0, 1)


class BYOL(nn.Module):
    """Online and target networks around one encoder."""

    def __init__(self, config: BYOLConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = ConvEncoder(config.width, config.embed_dim)
        self.projector = mlp([config.embed_dim, config.hidden_dim, config.proj_dim], batchnorm=True)
        self.predictor = mlp([config.proj_dim, config.hidden_dim, config.proj_dim], batchnorm=True)
        self.target_encoder = copy.deepcopy(self.encoder).requires_grad_(False)
        self.target_projector = copy.deepcopy(self.projector).requires_grad_(False)

    def loss(self, v1: torch.Tensor, v2: torch.Tensor) -> torch.Tensor:
        """Symmetric BYOL loss of two views (2 - 2 cos, averaged over both directions)."""
        p1 = self.predictor(self.projector(self.encoder(v1)))
        p2 = self.predictor(self.projector(self.encoder(v2)))
        with torch.no_grad():
            z1 = self.target_projector(self.target_encoder(v1))
            z2 = self.target_projector(self.target_encoder(v2))

        def d(p: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
            return 2 - 2 * F.cosine_similarity(p, z, dim=-1).mean()

        return 0.5 * (d(p1, z2) + d(p2, z1))

    @torch.no_grad()
    def update_target(self) -> None:
        """Move the target weights towards the online ones (EMA with rate tau)."""
        tau = self.config.tau
        for online, target in ((self.encoder, self.target_encoder), (self.projector, self.target_projector)):
            for po, pt in zip(online.parameters(), target.parameters(), strict=True):
                pt.mul_(tau).add_(po.detach(), alpha=1 - tau)
            for bo, bt in zip(online.buffers(), target.buffers(), strict=True):
                bt.copy_(bo)


def train_byol(
    images: np.ndarray, config: BYOLConfig | None = None, progress: Callable[[int, float], None] | None = None
) -> tuple[ConvEncoder, list[float]]:
    """Train an encoder with BYOL on (N, H, W, 3) uint8 images; returns it (eval mode) and per-epoch losses."""
    config = config or BYOLConfig()
    seed_everything(config.seed)
    gen = torch.Generator().manual_seed(config.seed)
    x_all = images_to_tensor(images, config.image_size)
    model = BYOL(config)
    params = [*model.encoder.parameters(), *model.projector.parameters(), *model.predictor.parameters()]
    opt = torch.optim.Adam(params, lr=config.lr)
    n = len(x_all)
    bs = min(config.batch_size, n)
    losses: list[float] = []
    model.train()
    for epoch in range(config.epochs):
        order = torch.randperm(n, generator=gen)
        total, count = 0.0, 0
        for start in range(0, n - bs + 1, bs):
            x = x_all[order[start : start + bs]]
            loss = model.loss(augment(x, gen), augment(x, gen))
            opt.zero_grad()
            loss.backward()
            opt.step()
            model.update_target()
            total, count = total + loss.item() * len(x), count + len(x)
        losses.append(total / max(count, 1))
        if progress is not None:
            progress(epoch, losses[-1])
        interrupts.check()
    model.encoder.eval()
    return model.encoder, losses


@torch.no_grad()
def embed(encoder: ConvEncoder, images: np.ndarray, image_size: int, batch: int = 256) -> np.ndarray:
    """Representations (N, embed_dim) of (N, H, W, 3) uint8 images."""
    encoder.eval()
    out = [encoder(images_to_tensor(images[i : i + batch], image_size)).numpy() for i in range(0, len(images), batch)]
    return np.concatenate(out).astype(np.float64) if out else np.zeros((0, encoder.out_dim))
