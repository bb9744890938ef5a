"""Small batched MLPs with hand-derived backward passes, all weights of an axis in one flat vector.

Every axis has its own networks; the axes are batched, so one weight matrix has shape (axes, in, out)
and one activation (axes, samples, units). All the weights of all networks of an axis live in one row
of an (axes, n_params) array, so Adam is one vectorised update and the state file is one array.
Layers are bound once to the parameter and gradient arrays (views), which are then only ever updated
in place.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import expit

__all__ = ["BoundMlp", "DenseLayer", "MlpSpec", "ParamLayout", "sigmoid"]

FloatArray = NDArray[np.float64]


def sigmoid(x: FloatArray) -> FloatArray:
    """Logistic function, one ufunc call (stable for large |x|)."""
    out: FloatArray = expit(x)
    return out


@dataclass(frozen=True)
class DenseLayer:
    """Position of one affine layer's weight (in, out) and bias (out,) inside the flat parameter row.

    ``mask`` (in, out), if given, marks the weights that exist: the others stay zero (block-diagonal
    layers that hold two networks side by side). The owner of the parameters keeps them zero, see
    :meth:`MlpSpec.parameter_mask`.
    """

    n_in: int
    n_out: int
    weight_offset: int
    bias_offset: int
    mask: FloatArray | None = None

    def weight(self, params: FloatArray) -> FloatArray:
        """(axes, in, out) view into ``params`` (axes, n_params)."""
        flat = params[:, self.weight_offset : self.weight_offset + self.n_in * self.n_out]
        return flat.reshape(params.shape[0], self.n_in, self.n_out)

    def bias(self, params: FloatArray) -> FloatArray:
        """(axes, 1, out) view into ``params``."""
        return params[:, None, self.bias_offset : self.bias_offset + self.n_out]


@dataclass(frozen=True)
class MlpSpec:
    """An MLP: sigmoid hidden layers and a linear last layer (the caller squashes the output)."""

    layers: tuple[DenseLayer, ...]

    def bind(self, params: FloatArray, grads: FloatArray) -> BoundMlp:
        return BoundMlp(self, params, grads)

    def parameter_mask(self, n_params: int) -> FloatArray:
        """(n_params,) 1 for every parameter that exists, 0 for the masked-out weights of this network."""
        mask = np.ones(n_params)
        for layer in self.layers:
            if layer.mask is not None:
                mask[layer.weight_offset : layer.bias_offset] = layer.mask.ravel()
        return mask

    @property
    def span(self) -> slice:
        """The slice of the parameter row this network occupies."""
        return slice(self.layers[0].weight_offset, self.layers[-1].bias_offset + self.layers[-1].n_out)


class BoundMlp:
    """An :class:`MlpSpec` bound to a parameter array and a gradient array of the same shape."""

    def __init__(self, spec: MlpSpec, params: FloatArray, grads: FloatArray) -> None:
        self.spec = spec
        self._weights = [layer.weight(params) for layer in spec.layers]
        self._weights_t = [w.transpose(0, 2, 1) for w in self._weights]
        self._biases = [layer.bias(params) for layer in spec.layers]
        self._weight_grads = [layer.weight(grads) for layer in spec.layers]
        self._bias_grads = [layer.bias(grads) for layer in spec.layers]

    def forward(self, x: FloatArray) -> list[FloatArray]:
        """x (..., axes, samples, in) -> [x, h1, ..., output pre-activation], each (..., axes, samples, .)."""
        acts = [x]
        last = len(self._weights) - 1
        for i, (w, b) in enumerate(zip(self._weights, self._biases, strict=True)):
            pre = np.matmul(acts[-1], w)
            pre += b
            acts.append(pre if i == last else sigmoid(pre))
        return acts

    def backward(
        self, acts: Sequence[FloatArray], d_out: FloatArray, *, input_grad: bool = True
    ) -> FloatArray | None:
        """Write dL/dW, dL/db into the gradient array; return dL/dx (or None without ``input_grad``).

        One sample per axis: ``acts`` are the forward activations, each (axes, 1, units), and
        ``d_out`` is dL/d(output pre-activation), (axes, 1, out). Each call overwrites the gradients
        of this network's layers; masked-out weights get gradients too, the caller zeroes them.
        """
        delta = d_out
        last = len(self._weights) - 1
        for i in range(last, -1, -1):
            if i < last:
                h = acts[i + 1]
                delta = delta * h * (1.0 - h)
            np.matmul(acts[i].swapaxes(-1, -2), delta, out=self._weight_grads[i])
            self._bias_grads[i][...] = delta
            if i > 0 or input_grad:
                delta = np.matmul(delta, self._weights_t[i])
        return delta if input_grad else None


class ParamLayout:
    """Allocates consecutive slots of the flat parameter row to the layers of several MLPs."""

    def __init__(self) -> None:
        self.size = 0

    def mlp(self, widths: Sequence[int], masks: Sequence[FloatArray | None] | None = None) -> MlpSpec:
        """Reserve an MLP with layer widths ``widths`` = (inputs, hidden..., outputs)."""
        pairs = list(itertools.pairwise(widths))
        layer_masks = list(masks) if masks is not None else [None] * len(pairs)
        layers = []
        for (n_in, n_out), mask in zip(pairs, layer_masks, strict=True):
            weight_offset = self.size
            bias_offset = weight_offset + n_in * n_out
            self.size = bias_offset + n_out
            layers.append(DenseLayer(n_in, n_out, weight_offset, bias_offset, mask))
        return MlpSpec(tuple(layers))
