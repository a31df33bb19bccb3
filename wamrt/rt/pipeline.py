"""One control cycle's computation, bus-free: observer -> nominal terms -> compensator -> controller.

The daemon runs it every cycle; everything here is plain floats (no numpy, no allocation beyond tuples).
Controller switches are bumpless: at a switch the torque difference between the old command and the new
controller's first output becomes an offset that decays with time constant ``blend_s``.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

from wamrt.control.base import ControlInput, Controller
from wamrt.control.impedance import ImpedanceParams
from wamrt.estimation.base import Observer, ObserverOutput
from wamrt.model import linalg2 as la
from wamrt.model.cartesian import damped_inverse
from wamrt.model.dynamics import DynamicsTerms, compute_all_terms
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.trajectory import CartesianRef


class TorqueCompensator(Protocol):
    def predict(self, q: Vec2, qd: Vec2, qdd: Vec2) -> Vec2: ...


class CycleResult(NamedTuple):
    tau: Vec2
    """Torque command, N m (before safety clamping)."""
    est: ObserverOutput
    terms: DynamicsTerms
    dtau: Vec2


class ControlPipeline:
    """Holds the observer, the compensator and the active controller of one arm."""

    def __init__(
        self,
        model: PlanarWamModel,
        observer: Observer,
        controller: Controller,
        compensator: TorqueCompensator | None = None,
        blend_s: float = 0.2,
    ) -> None:
        self.model = model
        self.observer = observer
        self.controller = controller
        self.compensator = compensator
        self.blend_s = blend_s
        self._pending: Controller | None = None
        self._offset: Vec2 = (0.0, 0.0)
        self._active = False
        self.tau: Vec2 = (0.0, 0.0)
        self.dtau: Vec2 = (0.0, 0.0)
        self.last_est: ObserverOutput | None = None

    def reset(self, q: Vec2) -> None:
        """Restart the observer at q (rad) at rest; the controller is inactive."""
        self.observer.reset(q)
        self.tau = (0.0, 0.0)
        self.dtau = (0.0, 0.0)
        self._offset = (0.0, 0.0)
        if self._active:
            self.controller.deactivate()
        self._active = False

    def estimate(self, q: Vec2, dt: float) -> tuple[ObserverOutput, DynamicsTerms]:
        """Observer update with the torque applied over the last period, then the nominal terms."""
        est = self.observer.update(q, self.tau, dt, self.dtau)
        self.last_est = est
        return est, compute_all_terms(self.model, q, est.qd_hat)

    def switch(self, controller: Controller) -> None:
        """Use ``controller`` from the next ``control`` call (a cycle boundary)."""
        self._pending = controller

    def control(
        self,
        t: float,
        dt: float,
        q: Vec2,
        est: ObserverOutput,
        terms: DynamicsTerms,
        ref: CartesianRef,
        imp: ImpedanceParams,
    ) -> Vec2:
        """The torque for this cycle (N m). Activates the controller on the first call after ``reset`` and
        performs a pending switch, both bumpless."""
        dtau: Vec2 = (0.0, 0.0)
        if self.compensator is not None:
            qdd_ref = la.matvec(
                damped_inverse(terms.J, 0.0 if abs(la.det(terms.J)) > 1e-3 else 0.05),
                la.sub(ref.xdd, terms.Jd_qd),
            )
            dtau = self.compensator.predict(q, est.qd_hat, qdd_ref)
        inp = ControlInput(t, dt, q, est.qd_hat, est.f_ext_hat, ref, terms, imp, dtau)
        if self._pending is not None:
            if self._active:
                self.controller.deactivate()
            self.controller = self._pending
            self._pending = None
            self._active = False
        if not self._active:
            self.controller.activate(inp, self.tau)
            self._active = True
            first = self.controller.update(inp)
            self._offset = (self.tau[0] - first[0], self.tau[1] - first[1])
            raw = first
        else:
            raw = self.controller.update(inp)
        off = self._offset
        if off != (0.0, 0.0):
            decay = math.exp(-dt / self.blend_s) if self.blend_s > 0.0 else 0.0
            off = (off[0] * decay, off[1] * decay)
            if abs(off[0]) < 1e-6 and abs(off[1]) < 1e-6:
                off = (0.0, 0.0)
            self._offset = off
        tau = (raw[0] + off[0], raw[1] + off[1])
        self.tau = tau
        self.dtau = dtau
        return tau

    def hold(self, tau: Vec2) -> None:
        """Record a torque applied without the controller (idle, hold on lost replies, fault)."""
        self.tau = tau

    def deactivate(self) -> None:
        if self._active:
            self.controller.deactivate()
        self._active = False
        self._offset = (0.0, 0.0)

    @property
    def active(self) -> bool:
        return self._active
