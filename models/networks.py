"""Reward networks: convolutional (variational) encoders, the decoder, the reward FCN and the three learners.

Images enter every network as float tensors of shape (B, 1, H, W) made by :func:`preprocess_images` from
uint8 B-mode images (N, rows, cols) of any size: resized with area averaging to the network's
``image_size`` and scaled to [0, 1] (``normalization="unit"``) or standardized per image to zero mean and
unit variance (``"standardize"``, which makes the reward blind to overall gain and brightness).

Learners (paper section III):

- :class:`PtrModel`: a convolutional VAE (encoder -> mean, log-variance; decoder) and a reward FCN on the
  sampled code, trained end to end (VAE loss + temporal ranking BCE).
- :class:`GpsrModel`: a VAE pre-trained on many images, frozen; the reward FCN on its mean code.
- :class:`MiGpsrModel`: a task encoder E_r and a domain encoder E_d (deterministic), a decoder on the
  CONCATENATION [Z_r, Z_d], the reward FCN on Z_r; a MINE statistics network (``models/mine.py``) is
  trained beside it to estimate I(Z_r; Z_d), which the encoders minimize.

Every model has ``reward(x) -> (B,)`` in [0, 1]: the deterministic reward used at inference.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from sonographer.errors import ConfigError, DataError

METHODS = ("ptr", "gpsr", "mi-gpsr")


@dataclass
class NetworkConfig:
    """Architecture of the reward networks (saved in every checkpoint).

    Attributes:
        image_size: (H, W) network input in pixels; each must be divisible by 2 ** len(channels).
        channels: output channels of the stride-2 4 x 4 convolutions of each encoder.
        latent_dim: size of each latent code (Z, Z_r, Z_d); 32 as in the paper.
        reward_hidden: hidden widths of the reward FCN.
        pool_rows: max-pool the last feature map over rows (depth) before the linear layer, so the
            encoder's code does not depend on the depth of a structure (lateral position still matters).
        normalization: "unit" ([0, 1]) or "standardize" (per image zero mean, unit variance).
    """

    image_size: tuple[int, int] = (64, 64)
    channels: tuple[int, ...] = (16, 32, 64, 64)
    latent_dim: int = 32
    reward_hidden: tuple[int, ...] = (64, 32)
    pool_rows: bool = False
    normalization: str = "unit"

    def __post_init__(self) -> None:
        self.image_size = tuple(int(v) for v in self.image_size)
        self.channels = tuple(int(v) for v in self.channels)
        self.reward_hidden = tuple(int(v) for v in self.reward_hidden)
        factor = 2 ** len(self.channels)
        if len(self.image_size) != 2 or any(v % factor or v <= 0 for v in self.image_size):
            raise ConfigError(f"image_size {self.image_size} must be two positive multiples of {factor} "
                              f"(2 ** number of encoder layers)")
        if self.normalization not in ("unit", "standardize"):
            raise ConfigError(f"normalization must be 'unit' or 'standardize', not {self.normalization!r}")
        if self.latent_dim <= 0:
            raise ConfigError(f"latent_dim must be positive, got {self.latent_dim}")

    def to_dict(self) -> dict:
        data = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in data.items()}

    @classmethod
    def from_dict(cls, data: dict) -> "NetworkConfig":
        return cls(**data)


def preprocess_images(images: np.ndarray, config: NetworkConfig) -> torch.Tensor:
    """uint8 or float images (N, rows, cols) -> float32 tensor (N, 1, H, W) for the networks.

    uint8 input is scaled by 1/255; float input must already be in [0, 1].  Resizing uses area averaging
    (OpenCV INTER_AREA) when the size differs from ``config.image_size``.
    """
    import cv2

    images = np.asarray(images)
    if images.ndim == 2:
        images = images[None]
    if images.ndim != 3 or images.shape[0] == 0:
        raise DataError(f"images must be a non-empty (N, rows, cols) stack; got shape {images.shape}")
    H, W = config.image_size
    scale = 1.0 / 255.0 if images.dtype == np.uint8 else 1.0
    out = np.empty((images.shape[0], H, W), np.float32)
    for n, image in enumerate(images):
        image = image.astype(np.float32) * scale
        if image.shape != (H, W):
            image = cv2.resize(image, (W, H), interpolation=cv2.INTER_AREA)
        out[n] = image
    if config.normalization == "standardize":
        mean = out.mean(axis=(1, 2), keepdims=True)
        std = out.std(axis=(1, 2), keepdims=True)
        out = (out - mean) / np.maximum(std, 1e-3)
    return torch.from_numpy(out)[:, None]


class ConvEncoder(nn.Module):
    """Stride-2 convolutions then a linear layer: (B, 1, H, W) -> (B, out_dim)."""

    def __init__(self, config: NetworkConfig, out_dim: int):
        super().__init__()
        layers: list[nn.Module] = []
        c_in = 1
        for c_out in config.channels:
            layers += [nn.Conv2d(c_in, c_out, 4, stride=2, padding=1), nn.ELU()]
            c_in = c_out
        self.features = nn.Sequential(*layers)
        factor = 2 ** len(config.channels)
        h, w = config.image_size[0] // factor, config.image_size[1] // factor
        self.pool_rows = config.pool_rows
        flat = c_in * w if config.pool_rows else c_in * h * w
        self.linear = nn.Linear(flat, out_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.features(x)
        if self.pool_rows:
            f = f.amax(dim=2)
        return self.linear(f.flatten(1))


class ConvDecoder(nn.Module):
    """Linear layer then stride-2 transposed convolutions: (B, in_dim) -> (B, 1, H, W), linear output."""

    def __init__(self, config: NetworkConfig, in_dim: int):
        super().__init__()
        factor = 2 ** len(config.channels)
        self.shape = (config.channels[-1], config.image_size[0] // factor, config.image_size[1] // factor)
        self.linear = nn.Linear(in_dim, int(np.prod(self.shape)))
        layers: list[nn.Module] = []
        chans = list(config.channels[::-1]) + [1]
        for i, (c_in, c_out) in enumerate(zip(chans[:-1], chans[1:])):
            layers.append(nn.ConvTranspose2d(c_in, c_out, 4, stride=2, padding=1))
            if i < len(chans) - 2:
                layers.append(nn.ELU())
        self.deconv = nn.Sequential(*layers)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        f = torch.nn.functional.elu(self.linear(z)).view(-1, *self.shape)
        return self.deconv(f)


class RewardHead(nn.Module):
    """The reward FCN: latent (B, latent_dim) -> reward (B,) in [0, 1] (sigmoid output)."""

    def __init__(self, latent_dim: int, hidden: tuple[int, ...] = (64, 32)):
        super().__init__()
        layers: list[nn.Module] = []
        d = latent_dim
        for h in hidden:
            layers += [nn.Linear(d, h), nn.ELU()]
            d = h
        layers.append(nn.Linear(d, 1))
        self.net = nn.Sequential(*layers)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.net(z)).squeeze(-1)


class VAE(nn.Module):
    """Convolutional VAE with a Gaussian encoder q(z|x) = N(mu, diag(exp(logvar))) and a linear decoder."""

    def __init__(self, config: NetworkConfig):
        super().__init__()
        self.latent_dim = config.latent_dim
        self.encoder = ConvEncoder(config, 2 * config.latent_dim)
        self.decoder = ConvDecoder(config, config.latent_dim)

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns (mu, logvar), each (B, latent_dim); logvar clamped to [-10, 10]."""
        h = self.encoder(x)
        mu, logvar = h[:, : self.latent_dim], h[:, self.latent_dim:]
        return mu, logvar.clamp(-10.0, 10.0)

    @staticmethod
    def sample(mu: torch.Tensor, logvar: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
        return mu + torch.exp(0.5 * logvar) * eps

    def loss(self, x: torch.Tensor, beta: float = 1.0, generator: torch.Generator | None = None
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """VAE loss per image (mean over the batch): (loss, sampled z, mu).

        Reconstruction: the per-pixel mean squared error (a Gaussian negative log-likelihood up to scale);
        the KL divergence to N(0, I) is divided by the number of pixels so that both terms are per pixel;
        ``beta`` weights the KL term.
        """
        mu, logvar = self.encode(x)
        z = self.sample(mu, logvar, generator)
        recon = self.decoder(z)
        rec = ((recon - x) ** 2).mean()
        kl = -0.5 * torch.mean(torch.sum(1 + logvar - mu**2 - logvar.exp(), dim=1)) / x[0].numel()
        return rec + beta * kl, z, mu


class _VaeRewardModel(nn.Module):
    """A VAE and the reward FCN on its code (shared by PTR and GPSR)."""

    def __init__(self, config: NetworkConfig):
        super().__init__()
        self.config = config
        self.vae = VAE(config)
        self.head = RewardHead(config.latent_dim, config.reward_hidden)


class PtrModel(_VaeRewardModel):
    """PTR: VAE + reward FCN on the sampled code, trained end to end with temporal ranking pairs."""

    method = "ptr"

    def reward(self, x: torch.Tensor) -> torch.Tensor:
        mu, _ = self.vae.encode(x)
        return self.head(mu)


class GpsrModel(_VaeRewardModel):
    """GPSR: a pre-trained (frozen) VAE encoder and the reward FCN on its mean code."""

    method = "gpsr"

    def reward(self, x: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            mu, _ = self.vae.encode(x)
        return self.head(mu)


class MiGpsrModel(nn.Module):
    """MI-GPSR: task encoder E_r, domain encoder E_d, decoder on [Z_r, Z_d], reward FCN on Z_r."""

    method = "mi-gpsr"

    def __init__(self, config: NetworkConfig):
        super().__init__()
        self.config = config
        self.encoder_r = ConvEncoder(config, config.latent_dim)
        # The domain code must describe the whole image (texture, gain), so it never pools rows away.
        domain_config = NetworkConfig(**{**config.to_dict(), "pool_rows": False})
        self.encoder_d = ConvEncoder(domain_config, config.latent_dim)
        self.decoder = ConvDecoder(config, 2 * config.latent_dim)
        self.head = RewardHead(config.latent_dim, config.reward_hidden)

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns (Z_r, Z_d), each (B, latent_dim)."""
        return self.encoder_r(x), self.encoder_d(x)

    def reconstruct(self, z_r: torch.Tensor, z_d: torch.Tensor) -> torch.Tensor:
        """Decodes the concatenation [Z_r, Z_d] (B, 2 latent_dim) -> (B, 1, H, W)."""
        return self.decoder(torch.cat([z_r, z_d], dim=1))

    def reward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.encoder_r(x))


MODEL_CLASSES = {"ptr": PtrModel, "gpsr": GpsrModel, "mi-gpsr": MiGpsrModel}


def build_model(method: str, config: NetworkConfig) -> nn.Module:
    """The learner for ``method`` ("ptr", "gpsr" or "mi-gpsr")."""
    if method not in MODEL_CLASSES:
        raise ConfigError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    return MODEL_CLASSES[method](config)


def count_parameters(module: nn.Module) -> int:
    """Number of trainable and frozen parameters of ``module``."""
    return sum(p.numel() for p in module.parameters())


__all__ = [
    "METHODS", "NetworkConfig", "preprocess_images", "ConvEncoder", "ConvDecoder", "RewardHead", "VAE",
    "PtrModel", "GpsrModel", "MiGpsrModel", "build_model", "count_parameters",
]
