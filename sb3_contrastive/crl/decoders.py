"""Image decoder of the paper's model-based baseline (its Table 2: "taken from Ha and Schmidhuber")."""

import torch as th
from torch import nn

# World Models' VAE decoder (Ha and Schmidhuber 2018): a dense layer of 1024 read as a 1x1 map, then four stride-2
# transposed convolutions (kernels 5, 5, 6, 6) of 128, 64 and 32 channels and the image's, which draw 64x64 images.
HA_SCHMIDHUBER_CHANNELS = (1024, 128, 64, 32)
KERNEL_SIZES = (5, 5, 6, 6)
IMAGE_SIZE = 64


class ImageDecoder(nn.Module):
    """
    A latent vector to a channels-first 64x64 image in [0, 1]: ``Linear -> 1x1 map ->`` four stride-2 transposed
    convolutions with ReLUs between them and a sigmoid after the last.

    :param latent_dim: Size of the input vector
    :param image_channels: Channels of the image drawn
    :param channels: Width of the dense layer, then the channels of the first three transposed convolutions
        (Ha and Schmidhuber's ``HA_SCHMIDHUBER_CHANNELS`` by default; smaller ones draw the same size, cheaper)
    """

    def __init__(self, latent_dim: int, image_channels: int, channels: tuple[int, ...] = HA_SCHMIDHUBER_CHANNELS):
        super().__init__()
        if len(channels) != len(KERNEL_SIZES):
            raise ValueError(
                f"decoder_channels gives the dense width and the first three convolutions' channels: "
                f"{len(KERNEL_SIZES)} numbers, got {channels}."
            )
        self.dense = nn.Linear(latent_dim, channels[0])
        widths = (*channels, image_channels)
        layers: list[nn.Module] = []
        for index, kernel in enumerate(KERNEL_SIZES):
            layers += [nn.ConvTranspose2d(widths[index], widths[index + 1], kernel, stride=2), nn.ReLU()]
        layers[-1] = nn.Sigmoid()
        self.deconv = nn.Sequential(*layers)

    def forward(self, latent: th.Tensor) -> th.Tensor:
        """
        :param latent: ``(..., latent_dim)``
        :return: ``(..., image_channels, 64, 64)`` pixel means in [0, 1]
        """
        hidden = self.dense(latent.reshape(-1, latent.shape[-1]))
        # On the 1x1 map the first transposed convolution is a matrix product, which torch's CPU kernel is not:
        # the same numbers (tests/test_model_based.py), in a seventh of the time (88 against 634 ms forward and backward
        # at batch 256, Ha and Schmidhuber's widths, one thread beside two runs).
        first = self.deconv[0]
        maps = (hidden @ first.weight.flatten(1)).unflatten(1, first.weight.shape[1:]) + first.bias[:, None, None]
        images = self.deconv[1:](maps)
        return images.reshape(*latent.shape[:-1], *images.shape[1:])
