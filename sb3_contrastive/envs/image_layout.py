"""Image goals in either channel order: the envs return ``H x W x 3``, SB3's buffers hold them channels first."""

import numpy as np


def channels_last(images: np.ndarray) -> np.ndarray:
    """
    :param images: RGB images, ``(..., H, W, 3)`` or channels first, ``(..., 3, H, W)`` (as SB3's
        ``VecTransposeImage`` and its replay buffers hold them)
    :return: The images, ``(..., H, W, 3)``
    """
    images = np.asarray(images)
    if images.ndim >= 3 and images.shape[-1] != 3 and images.shape[-3] == 3:
        return np.moveaxis(images, -3, -1)
    return images
