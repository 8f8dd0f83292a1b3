"""MLP towers: plain (the paper), with layer norm, or deep residual (the 1000-layer networks work)."""

import torch as th
from torch import nn


class ResidualBlock(nn.Module):
    """
    ``x + F(x)``, where ``F`` repeats ``Linear -> [LayerNorm] -> activation`` ``depth`` times at one width.

    :param width: Input and output size
    :param depth: Number of linear layers in the block
    :param activation_fn: Activation function
    :param layer_norm: Whether each linear layer is followed by a layer norm
    """

    def __init__(self, width: int, depth: int, activation_fn: type[nn.Module], layer_norm: bool = True):
        super().__init__()
        self.net = nn.Sequential(*[module for _ in range(depth) for module in _dense(width, width, activation_fn, layer_norm)])

    def forward(self, x: th.Tensor) -> th.Tensor:
        return x + self.net(x)


def _dense(input_dim: int, output_dim: int, activation_fn: type[nn.Module], layer_norm: bool) -> list[nn.Module]:
    return [nn.Linear(input_dim, output_dim), *([nn.LayerNorm(output_dim)] if layer_norm else []), activation_fn()]


def create_tower(
    input_dim: int,
    output_dim: int,
    net_arch: list[int],
    activation_fn: type[nn.Module] = nn.ReLU,
    layer_norm: bool = False,
    residual_block_size: int = 0,
    output_activation_fn: type[nn.Module] | None = None,
) -> nn.Sequential:
    """
    Build a tower. With ``residual_block_size = k > 0`` the first hidden layer maps the input to the
    common width and the remaining hidden layers form residual blocks of ``k`` layers each, so
    ``net_arch = [256] * 9`` with ``k = 4`` is one input layer and two blocks (depth 9, plus the output layer).

    :param input_dim: Input size
    :param output_dim: Output size (a final linear layer), or ``-1`` for none (the output is the last hidden layer)
    :param net_arch: Hidden layer sizes
    :param activation_fn: Activation function after each hidden layer
    :param layer_norm: Whether each hidden linear layer is followed by a layer norm
    :param residual_block_size: Linear layers per residual block (0: a plain MLP)
    :param output_activation_fn: Activation applied to the output (e.g. ``nn.Tanh``), or None
    :return: The tower
    """
    layers: list[nn.Module] = []
    if residual_block_size > 0:
        width, *rest = net_arch
        if any(size != width for size in rest) or len(rest) % residual_block_size != 0:
            raise ValueError(
                "Residual towers need hidden layers of one width, 1 + a multiple of "
                f"residual_block_size={residual_block_size} "
                f"of them (e.g. [256] * 9 for 2 blocks of 4), got net_arch={net_arch}."
            )
        layers += _dense(input_dim, width, activation_fn, layer_norm)
        layers += [
            ResidualBlock(width, residual_block_size, activation_fn, layer_norm)
            for _ in range(len(rest) // residual_block_size)
        ]
    else:
        for in_size, out_size in zip([input_dim, *net_arch[:-1]], net_arch, strict=True):
            layers += _dense(in_size, out_size, activation_fn, layer_norm)
    if output_dim > 0:
        layers.append(nn.Linear(net_arch[-1] if net_arch else input_dim, output_dim))
        if output_activation_fn is not None:
            layers.append(output_activation_fn())
    return nn.Sequential(*layers)
