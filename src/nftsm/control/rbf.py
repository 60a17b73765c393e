r"""RBF neural-network disturbance estimator, eqs (20)-(23), with the adaptive law of (25).

One network per speed channel ``i``; its input is the speed error :math:`x_i = e_i` (as in the
paper) or a configured vector (``estimator.inputs``, e.g. ``v, w, sin_theta, cos_theta, e``:
the paper's own :math:`\delta(q, \dot q, t)` arguments), its output :math:`\hat\delta_i = \hat W_i^{\mathsf T} H_i(e_i)`, and its weights adapt as
:math:`\dot{\hat W}_i = F_i H_i(e_i)\, e_i` (docs/paper-decisions.md#d11).

Kernels (eq (21)):

``gaussian`` (default)
    :math:`h_{ij} = \exp(-(x_i - c_{ij})^2 / (2 b_{ij}^2))`, what the paper calls Gaussian.
``literal``
    :math:`h_{ij} = \exp(-|x_i - c_{ij}| / (2 b_{ij}^2))`, eq (21) as printed (no square).

With the paper's centres, width and gain the network changes a disturbed run little; that comes
from its node placement, width and gain more than from its input (docs/paper-decisions.md#d12).
"""

from __future__ import annotations

import math

from nftsm.kernel.jit import compiled

GAUSSIAN = 0
LITERAL = 1

KERNEL_CODES = {"gaussian": GAUSSIAN, "literal": LITERAL}


@compiled
def rbf_activation(x: float, centre: float, width: float, kernel: int) -> float:
    r"""One basis function :math:`h_{ij}` of eq (21) for a scalar input (module kernels)."""
    d = x - centre
    if kernel == LITERAL:
        return math.exp(-abs(d) / (2.0 * width * width))
    return math.exp(-(d * d) / (2.0 * width * width))


@compiled
def rbf_activation_vector(features, centres, offset, width, kernel):
    r"""Basis function for a vector input: :math:`\exp(-\|x-c\|^2/2b^2)` (or the unsquared norm)."""
    distance_sq = 0.0
    for k in range(features.shape[0]):
        d = features[k] - centres[offset + k]
        distance_sq += d * d
    if kernel == LITERAL:
        return math.exp(-math.sqrt(distance_sq) / (2.0 * width * width))
    return math.exp(-distance_sq / (2.0 * width * width))


@compiled
def rbf_estimate_and_rate(features, error, weights, centres, width, gain, kernel, weight_rates):
    r"""Network output, eq (20)/(23), and the weight rate of eq (25) for one channel.

    Parameters
    ----------
    features : numpy.ndarray
        Network input, shape ``(d,)``; the paper's is ``(e_i,)``.
    error : float
        Speed error ``e_i`` driving adaptation.
    weights : numpy.ndarray
        Shape ``(n,)``: :math:`\hat W_i`.
    centres : numpy.ndarray
        Shape ``(n * d,)``: node ``j``'s centre at ``j * d``.
    width, gain : float
        Basis width ``b`` and adaptation gain ``F_i``.
    kernel : int
        Kernel code.
    weight_rates : numpy.ndarray
        Shape ``(n,)``, written with :math:`F_i h_{ij} e_i`.

    Returns
    -------
    float
        :math:`\hat\delta_i = \sum_j \hat w_{ij} h_{ij}`.
    """
    estimate = 0.0
    d = features.shape[0]
    for j in range(weights.shape[0]):
        if d == 1:
            activation = rbf_activation(features[0], centres[j], width, kernel)
        else:
            activation = rbf_activation_vector(features, centres, j * d, width, kernel)
        estimate += weights[j] * activation
        weight_rates[j] = gain * activation * error
    return estimate
