"""The neural torque compensator (paper Sec. 3, Eq. 2): one hidden layer of 8 sigmoid units.

Inputs (q1, q2 rad, qd1, qd2 rad/s, qdd1, qdd2 rad/s^2), normalised: positions and accelerations by the
training set's mean and standard deviation, velocities by a fixed scale (``VELOCITY_SCALE``, uncentred) so
the sigmoids resolve the friction curve near qd = 0; outputs dtau (N m, joints q1, q2), the torque the
(identified) nominal model misses: tau_measured - tau_model. Trained with torch by back-propagation
(``train_network``); evaluated in the control loop from exported JSON weights in plain floats
(``NeuralCompensator``), with the normalisation folded into the first and last layers.

Optionally (``ripple_orders``, not the paper's network) a linear ripple head beside it: dtau gains
sum_k,h (a sin(h m_k) + b cos(h m_k)) over the motors k that drive the planar joints (WAM motors 2, 3, 4)
at their angles m_k (rad, from the measured joint angles through the transmission,
``wamrt.protocol.units.joint_to_motor``) and the orders h (cycles per motor turn). A motor's torque ripple
(cogging) is periodic in its own angle, at 100 or more cycles per joint turn through the WAM's gearing: a
smooth function no small network of the joint angles represents, a Fourier series in the motor angle
exactly. The angles count from the encoders' zero, so the learned phases hold for an arm zeroed at the
same pose (libbarrett's zeroing keeps it).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wamrt.model.linalg2 import Vec2
from wamrt.protocol.units import joint_to_motor

N_HIDDEN = 8
N_IN = 6
N_OUT = 2
RIPPLE_MOTORS = (2, 3, 4)
"""The WAM motors (1-based) whose ripple reaches the planar joints: 2 and 3 (J2, through the differential
with J3), 4 (J4)."""
RIPPLE_ORDERS: tuple[int, ...] = (6, 12)
"""Orders of the ripple head ``wamrt train --ripple`` fits, cycles per motor turn: the first two multiples
of the WAM motors' 6 electrical cycles per turn (12 poles)."""


def ripple_features(q: Vec2, orders: tuple[int, ...]) -> list[float]:
    """(sin h m_k, cos h m_k) for each motor k of ``RIPPLE_MOTORS`` and order h, at the motor angles of
    the planar joint angles ``q`` (rad; J1 = J3 = 0)."""
    m = joint_to_motor((0.0, q[0], 0.0, q[1]))
    out: list[float] = []
    for k in RIPPLE_MOTORS:
        a = m[k - 1]
        for h in orders:
            out.append(math.sin(h * a))
            out.append(math.cos(h * a))
    return out


@dataclass(frozen=True, slots=True)
class NetworkWeights:
    """Weights and normalisation of the 6-8-2 sigmoid network (row-major lists)."""

    in_mean: tuple[float, ...]
    in_std: tuple[float, ...]
    W1: tuple[tuple[float, ...], ...]
    """Hidden weights, 8 rows of 6 (on normalised inputs); other hidden sizes are accepted (variants)."""
    b1: tuple[float, ...]
    W2: tuple[tuple[float, ...], ...]
    """Output weights, 2 rows of 8 (to normalised outputs)."""
    b2: tuple[float, ...]
    out_mean: tuple[float, ...]
    out_std: tuple[float, ...]
    ripple_orders: tuple[int, ...] = ()
    """Orders of the ripple head (cycles per motor turn; empty: none, the paper's network)."""
    Wr: tuple[tuple[float, ...], ...] = ()
    """Ripple head, 2 rows of 2 x len(RIPPLE_MOTORS) x len(ripple_orders) (N m per feature, in
    ``ripple_features`` order)."""

    def to_dict(self) -> dict[str, Any]:
        d = self._base_dict()
        if self.ripple_orders:
            d["ripple"] = {
                "motors": list(RIPPLE_MOTORS),
                "orders": list(self.ripple_orders),
                "W": [list(r) for r in self.Wr],
            }
        return d

    def _base_dict(self) -> dict[str, Any]:
        return {
            "format": "wamrt-compensator-v1",
            "inputs": ["q1", "q2", "qd1", "qd2", "qdd1", "qdd2"],
            "outputs": ["dtau1", "dtau2"],
            "activation": "sigmoid",
            "in_mean": list(self.in_mean),
            "in_std": list(self.in_std),
            "W1": [list(r) for r in self.W1],
            "b1": list(self.b1),
            "W2": [list(r) for r in self.W2],
            "b2": list(self.b2),
            "out_mean": list(self.out_mean),
            "out_std": list(self.out_std),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> NetworkWeights:
        def vec(name: str, n: int) -> tuple[float, ...]:
            v = tuple(float(x) for x in d[name])
            if len(v) != n or not all(math.isfinite(x) for x in v):
                raise ValueError(f"compensator {name}: expected {n} finite numbers")
            return v

        def mat(name: str, m: Any, rows: int, cols: int) -> tuple[tuple[float, ...], ...]:
            if len(m) != rows:
                raise ValueError(f"compensator {name}: expected {rows} rows")
            out = tuple(tuple(float(x) for x in r) for r in m)
            if any(len(r) != cols or not all(math.isfinite(x) for x in r) for r in out):
                raise ValueError(f"compensator {name}: expected rows of {cols} finite numbers")
            return out

        n_hidden = len(d["b1"])
        if n_hidden < 1:
            raise ValueError("compensator b1: expected at least one hidden unit")
        orders: tuple[int, ...] = ()
        wr: tuple[tuple[float, ...], ...] = ()
        rip = d.get("ripple")
        if rip is not None:
            if list(rip.get("motors", [])) != list(RIPPLE_MOTORS):
                raise ValueError(f"compensator ripple.motors: expected {list(RIPPLE_MOTORS)}")
            raw = rip.get("orders", [])
            if not raw or not all(isinstance(h, int) and h > 0 for h in raw):
                raise ValueError("compensator ripple.orders: expected positive integers")
            orders = tuple(int(h) for h in raw)
            wr = mat("ripple.W", rip.get("W", []), N_OUT, 2 * len(RIPPLE_MOTORS) * len(orders))
        w = cls(
            vec("in_mean", N_IN),
            vec("in_std", N_IN),
            mat("W1", d["W1"], n_hidden, N_IN),
            vec("b1", n_hidden),
            mat("W2", d["W2"], N_OUT, n_hidden),
            vec("b2", N_OUT),
            vec("out_mean", N_OUT),
            vec("out_std", N_OUT),
            orders,
            wr,
        )
        if min(w.in_std) <= 0.0 or min(w.out_std) <= 0.0:
            raise ValueError("compensator: standard deviations must be > 0")
        return w


def _sigmoid(z: float) -> float:
    if z >= 0.0:
        return 1.0 / (1.0 + math.exp(-z))
    e = math.exp(z)
    return e / (1.0 + e)


class NeuralCompensator:
    """Plain-float evaluation of exported weights (no torch, no numpy): about 5 us per call for the
    paper's 8 hidden units (unrolled); other sizes take a generic loop."""

    def __init__(self, weights: NetworkWeights) -> None:
        self.weights = weights
        m, s = weights.in_mean, weights.in_std
        # Fold the input normalisation: z_j = b1_j + sum_i W1_ji (x_i - m_i) / s_i.
        rows = []
        for w, b in zip(weights.W1, weights.b1, strict=True):
            ws = tuple(w[i] / s[i] for i in range(N_IN))
            rows.append((b - sum(ws[i] * m[i] for i in range(N_IN)), *ws))
        self._h = tuple(rows)
        om, osd = weights.out_mean, weights.out_std
        self._o = tuple(
            (weights.b2[k] * osd[k] + om[k], *(wk * osd[k] for wk in weights.W2[k])) for k in range(N_OUT)
        )
        self._orders = weights.ripple_orders
        self._wr = weights.Wr

    @classmethod
    def from_json(cls, path: str | Path) -> NeuralCompensator:
        data = json.loads(Path(path).read_text())
        return cls(NetworkWeights.from_dict(data))

    def to_json(self, path: str | Path, extra: dict[str, Any] | None = None) -> None:
        d = self.weights.to_dict()
        if extra:
            d["training"] = extra
        Path(path).write_text(json.dumps(d, indent=1) + "\n")

    def predict(self, q: Vec2, qd: Vec2, qdd: Vec2) -> Vec2:
        """dtau (N m) at q (rad), qd (rad/s), qdd (rad/s^2): the network's, plus the ripple head's."""
        y = self._predict_net(q, qd, qdd)
        if not self._orders:
            return y
        phi = ripple_features(q, self._orders)
        r0, r1 = self._wr
        a = b = 0.0
        for i in range(len(phi)):
            a += r0[i] * phi[i]
            b += r1[i] * phi[i]
        return (y[0] + a, y[1] + b)

    def _predict_net(self, q: Vec2, qd: Vec2, qdd: Vec2) -> Vec2:
        if len(self._h) != N_HIDDEN:
            return self._predict_any(q, qd, qdd)
        x0, x1 = q
        x2, x3 = qd
        x4, x5 = qdd
        hs = []
        exp = math.exp
        for r in self._h:
            z = r[0] + r[1] * x0 + r[2] * x1 + r[3] * x2 + r[4] * x3 + r[5] * x4 + r[6] * x5
            if z >= 0.0:
                hs.append(1.0 / (1.0 + exp(-z)))
            else:
                e = exp(z)
                hs.append(e / (1.0 + e))
        h0, h1, h2, h3, h4, h5, h6, h7 = hs
        a, b = self._o
        return (
            a[0]
            + a[1] * h0
            + a[2] * h1
            + a[3] * h2
            + a[4] * h3
            + a[5] * h4
            + a[6] * h5
            + a[7] * h6
            + a[8] * h7,
            b[0]
            + b[1] * h0
            + b[2] * h1
            + b[3] * h2
            + b[4] * h3
            + b[5] * h4
            + b[6] * h5
            + b[7] * h6
            + b[8] * h7,
        )

    def _predict_any(self, q: Vec2, qd: Vec2, qdd: Vec2) -> Vec2:
        x = (q[0], q[1], qd[0], qd[1], qdd[0], qdd[1])
        hs = [_sigmoid(r[0] + sum(r[i + 1] * x[i] for i in range(N_IN))) for r in self._h]
        a, b = self._o
        return (
            a[0] + sum(a[j + 1] * hs[j] for j in range(len(hs))),
            b[0] + sum(b[j + 1] * hs[j] for j in range(len(hs))),
        )


VELOCITY_SCALE = 0.1
"""rad/s: the default input scale of qd1, qd2, instead of their standard deviation (~0.6 rad/s): the
residual is a bump of width v_s = 0.05 rad/s at each side of qd = 0, which sigmoids on this scale resolve
from the start (why: docs/design.md, "The compensator's input scale")."""
DEFAULT_IN_SCALE: tuple[float | None, ...] = (None, None, VELOCITY_SCALE, VELOCITY_SCALE, None, None)


def train_network(
    inputs: np.ndarray,
    targets: np.ndarray,
    epochs: int = 3000,
    lr: float = 0.02,
    seed: int = 0,
    weight_decay: float = 0.0,
    progress: Any = None,
    in_scale: Sequence[float | None] | None = DEFAULT_IN_SCALE,
    hidden: int = N_HIDDEN,
    mask: np.ndarray | None = None,
    ripple_orders: tuple[int, ...] = (),
) -> NetworkWeights:
    """Fit the 6-8-2 sigmoid network to ``targets`` (n, 2) (N m) from ``inputs`` (n, 6) by full-batch
    back-propagation (Adam, mean-squared error on normalised outputs). ``in_scale``: a fixed scale per
    input (None: its standard deviation, with centring on the mean). ``mask`` (n, 2) bool: which targets
    enter the loss (e.g. not a joint's stiction samples). ``hidden``: 8 is the paper's network; other
    sizes are for reported variants. ``ripple_orders``: also fit the linear ripple head (module docstring)
    on the motor angles of inputs' q, jointly. ``progress(epoch, loss)`` is called every 50 epochs if given.
    Deterministic for a given seed."""
    import torch

    if inputs.ndim != 2 or inputs.shape[1] != N_IN or targets.shape != (inputs.shape[0], N_OUT):
        raise ValueError(f"expected inputs (n, {N_IN}) and targets (n, {N_OUT})")
    torch.manual_seed(seed)
    m_np = np.ones(targets.shape, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    if m_np.shape != targets.shape or not m_np.any(axis=0).all():
        raise ValueError("mask: expected (n, 2) bool with at least one sample per output")
    in_mean = inputs.mean(axis=0)
    in_std = np.maximum(inputs.std(axis=0), 1e-6)
    if in_scale is not None:
        # A fixed scale for an input (None: its standard deviation), and then no centring: e.g. velocities
        # scaled by the Stribeck velocity so that the initial sigmoids already resolve the friction curve
        # around qd = 0 instead of its mean.
        for i, sc in enumerate(in_scale):
            if sc is not None:
                in_std[i] = float(sc)
                in_mean[i] = 0.0
    out_mean = np.array([targets[m_np[:, k], k].mean() for k in range(N_OUT)])
    out_std = np.maximum([targets[m_np[:, k], k].std() for k in range(N_OUT)], 1e-6)
    xn = torch.tensor((inputs - in_mean) / in_std, dtype=torch.float64)
    yn = torch.tensor((targets - out_mean) / out_std, dtype=torch.float64)
    wt = torch.tensor(m_np / m_np.sum(axis=0), dtype=torch.float64)
    net = torch.nn.Sequential(
        torch.nn.Linear(N_IN, hidden), torch.nn.Sigmoid(), torch.nn.Linear(hidden, N_OUT)
    ).double()
    params = list(net.parameters())
    head: torch.nn.Linear | None = None
    phi = None
    if ripple_orders:
        phi = torch.tensor(
            [ripple_features((float(r[0]), float(r[1])), ripple_orders) for r in inputs], dtype=torch.float64
        )
        head = torch.nn.Linear(phi.shape[1], N_OUT, bias=False).double()
        torch.nn.init.zeros_(head.weight)
        params += list(head.parameters())
    opt = torch.optim.Adam(params, lr=lr, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=epochs, eta_min=lr * 0.02)
    for epoch in range(epochs):
        opt.zero_grad()
        pred = net(xn) if head is None else net(xn) + head(phi)
        loss = torch.sum(wt * (pred - yn) ** 2) / N_OUT
        loss.backward()
        opt.step()
        sched.step()
        if progress is not None and (epoch % 50 == 0 or epoch == epochs - 1):
            progress(epoch, float(loss.detach()))
    l1 = net[0]
    l2 = net[2]
    assert isinstance(l1, torch.nn.Linear) and isinstance(l2, torch.nn.Linear)
    w1 = l1.weight.detach().numpy()
    c1 = l1.bias.detach().numpy()
    w2 = l2.weight.detach().numpy()
    c2 = l2.bias.detach().numpy()
    # The head acts on normalised outputs; in N m its rows scale by the outputs' standard deviations.
    wr = (
        ()
        if head is None
        else tuple(
            tuple(float(v) * float(out_std[k]) for v in head.weight.detach().numpy()[k]) for k in range(N_OUT)
        )
    )
    return NetworkWeights(
        tuple(float(v) for v in in_mean),
        tuple(float(v) for v in in_std),
        tuple(tuple(float(v) for v in r) for r in w1),
        tuple(float(v) for v in c1),
        tuple(tuple(float(v) for v in r) for r in w2),
        tuple(float(v) for v in c2),
        tuple(float(v) for v in out_mean),
        tuple(float(v) for v in out_std),
        tuple(ripple_orders),
        wr,
    )
