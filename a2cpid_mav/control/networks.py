"""Where the learner's small MLPs live in the flat parameter row of an axis.

Every axis has its own networks; all the weights of all networks of an axis live in one row of an
(axes, n_params) array, so Adam is one update and the state file is one array. A layer's weight is
stored (in, out) row-major, then its bias; the hidden layers are sigmoid and the last is linear
(``_kernel.c`` computes them; this module only places them and gives numpy views of them).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["DenseLayer", "MlpSpec", "ParamLayout"]

FloatArray = NDArray[np.float64]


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
