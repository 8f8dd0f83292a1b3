"""Features extractors: SB3's ``CombinedExtractor`` with its CNNs reading images minus their running mean."""

import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import CombinedExtractor
from torch import nn


class ImageCentering(nn.Module):
    """
    ``x - running_mean``: the running mean of the images it sees in training mode (an exponential moving average of
    the batch means, starting at the first batch's), per pixel and channel. Where most pixels never change (a maze
    whose point is 14 of 4,096 pixels), what is left is what moves. The mean is a buffer named as batch norm's
    (``running_mean``): it is saved with the model, and target networks copy it as SB3 copies batch norm statistics.

    :param shape: Shape of one image, as the CNN reads it (channels first)
    :param momentum: Weight of each new batch's mean
    """

    def __init__(self, shape: tuple[int, ...], momentum: float = 0.01):
        super().__init__()
        self.momentum = momentum
        self.register_buffer("running_mean", th.zeros(shape))
        self.register_buffer("num_batches_tracked", th.zeros((), dtype=th.long))

    def forward(self, images: th.Tensor) -> th.Tensor:
        if self.training:
            with th.no_grad():
                batch_mean = images.mean(dim=0)
                weight = 1.0 if self.num_batches_tracked == 0 else self.momentum
                self.running_mean.lerp_(batch_mean, weight)
                self.num_batches_tracked += 1
        return images - self.running_mean


class CenteredCombinedExtractor(CombinedExtractor):
    """
    SB3's ``CombinedExtractor`` (vector keys flattened, image keys through the Nature CNN) whose CNNs each read their
    key's images minus the running mean image (``ImageCentering``). SB3's CNN on the raw images of the image maze
    does not learn where the point is: a position regression from its features stays at the variance for 300 Adam
    steps, and learns with the static background subtracted (benchmarks/experiments/image_maze.md).

    :param observation_space: Dict observation space
    :param cnn_output_dim: Features of each image key's CNN
    :param normalized_image: Whether images are already in [0, 1] (SB3's argument)
    """

    def __init__(self, observation_space: spaces.Dict, cnn_output_dim: int = 256, normalized_image: bool = False):
        super().__init__(observation_space, cnn_output_dim, normalized_image)
        for key, subspace in observation_space.spaces.items():
            if is_image_space(subspace, normalized_image=normalized_image):
                self.extractors[key] = nn.Sequential(ImageCentering(subspace.shape), self.extractors[key])
