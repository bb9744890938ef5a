"""Small batched MLPs with hand-derived backward passes, all weights of an axis in one flat vector.

Every axis has its own networks; the axes are batched, so one weight matrix has shape (axes, in, out)
and one activation (axes, units). All the weights of all networks of an axis live in one row of a
(axes, n_params) array, so Adam is one vectorised update and the state file is one array.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["DenseLayer", "MlpLayout", "ParamLayout", "sigmoid"]

FloatArray = NDArray[np.float64]


def sigmoid(x: FloatArray) -> FloatArray:
    # tanh form: stable for large |x| and as fast as exp.
    out: FloatArray = 0.5 * (1.0 + np.tanh(0.5 * x))
    return out


@dataclass(frozen=True)
class DenseLayer:
    """Position of one affine layer's weight (in, out) and bias (out,) inside the flat parameter row."""

    n_in: int
    n_out: int
    weight_offset: int
    bias_offset: int

    def weight(self, params: FloatArray) -> FloatArray:
        """(axes, in, out) view into ``params`` (axes, n_params)."""
        flat = params[:, self.weight_offset : self.weight_offset + self.n_in * self.n_out]
        return flat.reshape(params.shape[0], self.n_in, self.n_out)

    def bias(self, params: FloatArray) -> FloatArray:
        """(axes, out) view into ``params``."""
        return params[:, self.bias_offset : self.bias_offset + self.n_out]

    def forward(self, params: FloatArray, x: FloatArray) -> FloatArray:
        """x (axes, in) -> pre-activation (axes, out)."""
        out: FloatArray = np.matmul(x[:, None, :], self.weight(params))[:, 0, :] + self.bias(params)
        return out

    def backward(self, params: FloatArray, grads: FloatArray, x: FloatArray, d_out: FloatArray) -> FloatArray:
        """Accumulate dL/dW, dL/db into ``grads`` (same layout as params); return dL/dx (axes, in)."""
        self.weight(grads)[...] += x[:, :, None] * d_out[:, None, :]
        self.bias(grads)[...] += d_out
        d_in: FloatArray = np.matmul(self.weight(params), d_out[:, :, None])[:, :, 0]
        return d_in


@dataclass(frozen=True)
class MlpLayout:
    """An MLP: sigmoid hidden layers, a linear last layer (the caller applies its output squashing)."""

    layers: tuple[DenseLayer, ...]

    def forward(self, params: FloatArray, x: FloatArray) -> list[FloatArray]:
        """Activations: [x, h1, ..., h_last_hidden, output pre-activation], each (axes, units)."""
        acts = [x]
        for layer in self.layers[:-1]:
            acts.append(sigmoid(layer.forward(params, acts[-1])))
        acts.append(self.layers[-1].forward(params, acts[-1]))
        return acts

    def backward(
        self, params: FloatArray, grads: FloatArray, acts: Sequence[FloatArray], d_out: FloatArray
    ) -> FloatArray:
        """Back-propagate dL/d(output pre-activation); accumulate weight grads; return dL/dx."""
        delta = self.layers[-1].backward(params, grads, acts[-2], d_out)
        for i in range(len(self.layers) - 2, -1, -1):
            h = acts[i + 1]
            delta = self.layers[i].backward(params, grads, acts[i], delta * h * (1.0 - h))
        return delta


class ParamLayout:
    """Allocates consecutive slots of the flat parameter row to the layers of several MLPs."""

    def __init__(self) -> None:
        self.size = 0
        self.names: list[str] = []

    def mlp(self, name: str, widths: Sequence[int]) -> MlpLayout:
        """Reserve an MLP with layer widths ``widths`` = (inputs, hidden..., outputs)."""
        layers = []
        for n_in, n_out in itertools.pairwise(widths):
            weight_offset = self.size
            bias_offset = weight_offset + n_in * n_out
            self.size = bias_offset + n_out
            layers.append(DenseLayer(n_in, n_out, weight_offset, bias_offset))
        self.names.append(name)
        return MlpLayout(tuple(layers))
