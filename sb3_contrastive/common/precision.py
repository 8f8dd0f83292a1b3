"""Precision of the gradient updates: float32, or bfloat16 mixed precision (``torch.autocast``)."""

import torch as th

# "bfloat16" runs the networks' matmuls and convolutions in bfloat16 under torch.autocast; weights, optimiser
# states, representations, logits, action distributions and losses stay float32.
PRECISIONS = ("float32", "bfloat16")


def autocast(device: th.device, precision: str) -> th.autocast:
    """
    :param device: Device of the update
    :param precision: One of ``PRECISIONS``
    :return: The context of an update's forward pass (backward passes run outside it, as torch recommends)
    """
    return th.autocast(device.type, dtype=th.bfloat16, enabled=precision == "bfloat16")


def full_precision(tensor: th.Tensor) -> th.autocast:
    """
    :param tensor: A tensor on the device of the computation
    :return: A context in which autocast is off, for arithmetic whose rounding matters (logits over a batch)
    """
    return th.autocast(tensor.device.type, enabled=False)
