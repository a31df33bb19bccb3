"""The compensator's test oracle: the network evaluated with torch (the product evaluates it in plain
floats, ``NeuralCompensator``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wamrt.compensator.network import NetworkWeights


def torch_predict(weights: NetworkWeights, inputs: Sequence[Sequence[float]]) -> np.ndarray:
    """Reference evaluation with torch: dtau (n, 2) for inputs (n, 6)."""
    import torch

    x = torch.tensor(np.asarray(inputs, dtype=float), dtype=torch.float64)
    m = torch.tensor(weights.in_mean, dtype=torch.float64)
    s = torch.tensor(weights.in_std, dtype=torch.float64)
    w1 = torch.tensor(weights.W1, dtype=torch.float64)
    b1 = torch.tensor(weights.b1, dtype=torch.float64)
    w2 = torch.tensor(weights.W2, dtype=torch.float64)
    b2 = torch.tensor(weights.b2, dtype=torch.float64)
    h = torch.sigmoid(((x - m) / s) @ w1.T + b1)
    y = h @ w2.T + b2
    out = y * torch.tensor(weights.out_std, dtype=torch.float64) + torch.tensor(
        weights.out_mean, dtype=torch.float64
    )
    res = np.asarray(out.numpy())
    if weights.ripple_orders:
        # The ripple head from the transmission matrix itself: motor angle k = row k of J2MP . (0, q1, 0, q2).
        from wamrt.protocol.units import J2MP

        q = np.asarray(inputs, dtype=float)[:, :2]
        cols = []
        for k in (2, 3, 4):
            m = J2MP[k - 1][1] * q[:, 0] + J2MP[k - 1][3] * q[:, 1]
            for h in weights.ripple_orders:
                cols += [np.sin(h * m), np.cos(h * m)]
        res = res + np.stack(cols, axis=1) @ np.asarray(weights.Wr).T
    return res
