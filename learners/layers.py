"""A transposed convolution computed as a dense convolution plus a pixel shuffle (same maths, faster on CPU).

PyTorch's CPU ``conv_transpose2d`` is several times slower than its oneDNN ``conv2d`` at the
DCAE's sizes. A stride-``s`` transposed convolution with kernel ``k`` equals, per output phase
``(r_h, r_w)``, an ordinary ``ceil(k/s) x ceil(k/s)`` convolution of the input with the phase's
sub-kernel; stacking the ``s*s`` phases as output channels and applying ``pixel_shuffle`` gives the
full output, which is then cropped by the padding. With ``k`` a multiple of ``s`` (the DCAE's
``k=4, s=2``) no multiply is wasted.

The backward pass is written out too (``_SubPixelConvTranspose``): a transposed convolution is the adjoint
of the ordinary convolution with the same weight, so the input's gradient is ``conv2d(grad, weight)`` and
the weight's is that convolution's weight gradient with the roles of input and output swapped. Both are
oneDNN's fast dense convolutions, where autograd through the sub-pixel form would differentiate the
convolution over the padded input and the shuffle's copies (2x faster for the DCAE's first decoder layer).

``SubPixelConvTranspose2d`` subclasses ``nn.ConvTranspose2d``: same parameters, same state-dict
keys, same outputs and gradients (to float rounding), so checkpoints are interchangeable with the plain layer.
A layer whose weight is channels-last in memory (``model.to(memory_format=torch.channels_last)``) takes its
input channels-last too: the DCAE's decoder starts from an unflattened fully connected output, which is not.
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
    # Output channels are phase-major (r_h, r_w, c), so that in channels-last memory the shuffle below
    # moves whole pixels (C contiguous values) instead of single values.
    padded = F.pad(weight, (0, s * taps - k, 0, s * taps - k)).reshape(c_in, c_out, taps, s, taps, s)
    sub = padded.permute(3, 5, 1, 0, 2, 4).flip(-1, -2).reshape(s * s * c_out, c_in, taps, taps)
    sub_bias = None if bias is None else bias.repeat(s * s)
    extra_h = -(-max(0, p + out_h - s * (h + taps - 1)) // s)
    extra_w = -(-max(0, p + out_w - s * (w + taps - 1)) // s)
    if extra_h or extra_w:
        x = F.pad(x, (0, extra_w, 0, extra_h))
    z = F.conv2d(x, sub, sub_bias, padding=taps - 1)  # (B, s*s*C_out, H', W')
    b_, _, hh, ww = z.shape
    if z.is_contiguous(memory_format=torch.channels_last) and not z.is_contiguous():
        y = (z.permute(0, 2, 3, 1).reshape(b_, hh, ww, s, s, c_out).permute(0, 1, 3, 2, 4, 5)
             .reshape(b_, hh * s, ww * s, c_out).permute(0, 3, 1, 2))
    else:
        y = z.reshape(b_, s, s, c_out, hh, ww).permute(0, 3, 4, 1, 5, 2).reshape(b_, c_out, hh * s, ww * s)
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
        w = self.weight
        if w.is_contiguous(memory_format=torch.channels_last) and not w.is_contiguous():
            x = x.contiguous(memory_format=torch.channels_last)
        return _SubPixelConvTranspose.apply(x, w, self.bias, self.stride[0], self.padding[0], self.output_padding[0])


class _SubPixelConvTranspose(torch.autograd.Function):
    """``subpixel_conv_transpose2d`` with the transposed convolution's own gradients (the adjoint's, above)."""

    @staticmethod
    def forward(ctx, x, weight, bias, stride: int, padding: int, output_padding: int):
        ctx.save_for_backward(x, weight)
        ctx.stride, ctx.padding, ctx.has_bias = stride, padding, bias is not None
        # Under autocast (CPU or CUDA) the convolution ran in the autocast dtype; its gradients will too, as
        # autograd's own would. The backward runs outside autocast, so the dtype is kept here.
        device = x.device.type
        ctx.dtype = torch.get_autocast_dtype(device) if torch.is_autocast_enabled(device) else x.dtype
        return subpixel_conv_transpose2d(x, weight, bias, stride, padding, output_padding)

    @staticmethod
    def backward(ctx, grad):
        x, weight = ctx.saved_tensors
        s, p, dtype = ctx.stride, ctx.padding, ctx.dtype
        grad, w = grad.to(dtype), weight.to(dtype)
        grad_x = grad_w = grad_b = None
        if ctx.needs_input_grad[0]:
            grad_x = F.conv2d(grad, w, None, s, p).to(x.dtype)
        if ctx.needs_input_grad[1]:
            grad_w = torch.ops.aten.convolution_backward(
                x.to(dtype), grad, w, None, [s, s], [p, p], [1, 1], False, [0, 0], 1, [False, True, False])[1]
            grad_w = grad_w.to(weight.dtype)
        if ctx.has_bias and ctx.needs_input_grad[2]:
            grad_b = grad.sum((0, 2, 3)).to(weight.dtype)  # sum(dtype=) would first copy all of grad
        return grad_x, grad_w, grad_b, None, None, None
