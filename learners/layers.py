"""A transposed convolution computed as a dense convolution plus a pixel shuffle (same maths, faster on CPU).

PyTorch's CPU ``conv_transpose2d`` is several times slower than its oneDNN ``conv2d`` at the
DCAE's sizes. A stride-``s`` transposed convolution with kernel ``k`` equals, per output phase
``(r_h, r_w)``, an ordinary ``ceil(k/s) x ceil(k/s)`` convolution of the input with the phase's
sub-kernel; stacking the ``s*s`` phases as output channels and applying ``pixel_shuffle`` gives the
full output, which is then cropped by the padding. With ``k`` a multiple of ``s`` (the DCAE's
``k=4, s=2``) no multiply is wasted.

``SubPixelConvTranspose2d`` subclasses ``nn.ConvTranspose2d``: same parameters, same state-dict
keys, same outputs (to float rounding), so checkpoints are interchangeable with the plain layer.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def subpixel_conv_transpose2d(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None,
                              stride: int, padding: int, output_padding: int) -> torch.Tensor:
    """``F.conv_transpose2d(x, weight, bias, stride, padding, output_padding)`` for square, undilated, ungrouped layers.

    Args:
        x: ``(B, C_in, H, W)``.
        weight: ``(C_in, C_out, k, k)``, the ConvTranspose2d layout.
        bias: ``(C_out,)`` or None.

    Returns:
        ``(B, C_out, (H-1)s - 2p + k + op, (W-1)s - 2p + k + op)``.
    """
    c_in, c_out, k, _ = weight.shape
    s, p = stride, padding
    taps = -(-k // s)
    h, w = x.shape[-2:]
    out_h = (h - 1) * s - 2 * p + k + output_padding
    out_w = (w - 1) * s - 2 * p + k + output_padding
    # Sub-kernels: kernel index kk = s*j + r -> phase r, tap j; a correlation needs the taps flipped.
    padded = F.pad(weight, (0, s * taps - k, 0, s * taps - k))
    sub = (padded.reshape(c_in, c_out, taps, s, taps, s)
           .permute(1, 3, 5, 0, 2, 4).flip(-1, -2)
           .reshape(c_out * s * s, c_in, taps, taps))
    sub_bias = None if bias is None else bias.repeat_interleave(s * s)
    extra_h = -(-max(0, p + out_h - s * (h + taps - 1)) // s)
    extra_w = -(-max(0, p + out_w - s * (w + taps - 1)) // s)
    z = F.conv2d(F.pad(x, (taps - 1, taps - 1 + extra_w, taps - 1, taps - 1 + extra_h)), sub, sub_bias)
    y = F.pixel_shuffle(z, s)
    return y[..., p:p + out_h, p:p + out_w]


class SubPixelConvTranspose2d(nn.ConvTranspose2d):
    """``nn.ConvTranspose2d`` computed by ``subpixel_conv_transpose2d`` (square, undilated, ungrouped only)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        square = (self.kernel_size[0] == self.kernel_size[1] and self.stride[0] == self.stride[1]
                  and self.padding[0] == self.padding[1] and self.output_padding[0] == self.output_padding[1])
        if not square or self.groups != 1 or self.dilation != (1, 1) or self.padding_mode != "zeros":
            raise ValueError("SubPixelConvTranspose2d supports square kernels, strides and paddings, groups=1, "
                             "dilation=1 and zero padding; use nn.ConvTranspose2d otherwise (fast_deconv=False)")

    def forward(self, x: torch.Tensor, output_size: list[int] | None = None) -> torch.Tensor:
        if output_size is not None:
            return super().forward(x, output_size)
        return subpixel_conv_transpose2d(x, self.weight, self.bias, self.stride[0], self.padding[0],
                                         self.output_padding[0])
