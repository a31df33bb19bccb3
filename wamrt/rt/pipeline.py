"""One control cycle's computation, bus-free: observer -> nominal terms -> compensator -> controller.

The daemon runs it every cycle; everything here is plain floats (no numpy, no allocation beyond tuples).
Controller switches are bumpless: at a switch (and when a controller takes over from a held torque) the
output cross-fades from the old source to the new controller with a first-order blend of time constant
``blend_s``, both controllers running meanwhile, so neither a torque difference between the controllers nor
the new controller's own start-up transient appears as a step.
"""

from __future__ import annotations

import math
from typing import Protocol

from wamrt.control.base import ControlInput, Controller
from wamrt.control.impedance import ImpedanceParams
from wamrt.estimation.base import Observer, ObserverOutput
from wamrt.model import linalg2 as la
from wamrt.model.cartesian import damped_inverse
from wamrt.model.dynamics import DynamicsTerms, compute_all_terms, friction_with_sign, slewed_sign
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.trajectory import CartesianRef

FRICTION_SLEW_S = 0.004
"""Default ``ControlPipeline.friction_slew_s``, s."""
REF_RATE_MIN = 1e-3
"""A reference joint rate below this (rad/s) gives a held joint no friction direction."""
REST_RATE = 1e-3
"""After a start at rest, a joint whose estimated rate has not yet left +-this (rad/s) counts as at rest
for the friction feed-forward's direction."""


class TorqueCompensator(Protocol):
    def predict(self, q: Vec2, qd: Vec2, qdd: Vec2) -> Vec2: ...


class ControlPipeline:
    """Holds the observer, the compensator and the active controller of one arm."""

    def __init__(
        self,
        model: PlanarWamModel,
        observer: Observer,
        controller: Controller,
        compensator: TorqueCompensator | None = None,
        blend_s: float = 0.2,
        friction_slew_s: float = FRICTION_SLEW_S,
    ) -> None:
        self.model = model
        self.friction_slew_s = friction_slew_s
        """The controllers compensate the nominal friction at the estimated rate, F_v qd_hat + F_dry(qd_hat)
        sgn(qd_hat) (relay friction compensation: at a reversal or on a joint at rest the estimate's sign
        flips and the torque with it, which is what breaks stiction). The dry part's sign moves from -1 to
        +1 in at least this many s instead of in one cycle, which bounds a cycle's torque step to
        2 F_s dt / slew (0.52 N m on q2 at 500 Hz instead of 2.6); 0: the plain sgn."""
        self._fsign: Vec2 = (0.0, 0.0)
        self._at_rest = (False, False)
        """Per joint: started at rest and not moved since (see ``control``)."""
        self._no_blend = False
        self.observer = observer
        # An observer that evaluates this very model at (q, qd_hat) itself (the HOSM observer's
        # ``terms_at``) saves a second evaluation: the terms are a pure function of (model, q, qd).
        self._observer_terms = getattr(observer, "model", None) is model and hasattr(observer, "terms_at")
        self._observer_held = hasattr(observer, "held")
        self.free_start = False
        """Set by the daemon while a task that started at rest in free space has not got going (its
        joints not yet broken away): a joint the observer holds (``held``) is then compensated along its
        reference, not by the sign of its estimate."""
        self.controller = controller
        self.compensator = compensator
        self.blend_s = blend_s
        self._pending: Controller | None = None
        self._old: Controller | None = None
        self._blend_from: Vec2 = (0.0, 0.0)
        self._alpha = 1.0
        self._blending = False
        self._src_offset: Vec2 | None = None
        self._active = False
        self.tau: Vec2 = (0.0, 0.0)
        self.dtau: Vec2 = (0.0, 0.0)
        self.last_est: ObserverOutput | None = None

    def reset(self, q: Vec2) -> None:
        """Restart the observer at q (rad) at rest; the controller is inactive."""
        self.observer.reset(q)
        self._fsign = (0.0, 0.0)
        self.tau = (0.0, 0.0)
        self.dtau = (0.0, 0.0)
        self.deactivate()

    def estimate(self, q: Vec2, dt: float) -> tuple[ObserverOutput, DynamicsTerms]:
        """Observer update with the torque applied over the last period, then the nominal terms."""
        est = self.observer.update(q, self.tau, dt, self.dtau)
        self.last_est = est
        if self._observer_terms:
            at = self.observer.terms_at  # type: ignore[attr-defined]
            if at[0] == q and at[1] == est.qd_hat:
                return est, at[2]
        return est, compute_all_terms(self.model, q, est.qd_hat)

    def switch(self, controller: Controller, blend: bool = True) -> None:
        """Use ``controller`` from the next ``control`` call (a cycle boundary); ``blend``: cross-fade from
        the old one (False: a hand-over at rest, where both give about the same torque)."""
        self._pending = controller
        if not blend:
            self._no_blend = True
            self._at_rest = (True, True)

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
        """The torque for this cycle (N m). Activates the controller on the first call after ``reset`` /
        ``deactivate`` and performs a pending switch, both bumpless."""
        dtau: Vec2 = (0.0, 0.0)
        if self.compensator is not None:
            jd = abs(la.det(terms.J))
            j_inv = damped_inverse(terms.J, 0.0 if jd > 1e-3 else 0.05)
            dtau = self.compensator.predict(q, est.qd_hat, la.matvec(j_inv, la.sub(ref.xdd, terms.Jd_qd)))
        friction = terms.F
        if self.friction_slew_s > 0.0:
            step = 2.0 * dt / self.friction_slew_s
            qd = est.qd_hat
            # A joint the observer holds at rest (rate exactly zero) is compensated in the direction its
            # reference starts to move: at a start from rest sgn(qd_hat) is 0 until the joint has broken
            # free on the impedance error alone, which is a stick and then a jolt. After a start at rest
            # (``start_from``, a switch without blend) a joint counts as at rest until its estimated rate
            # first leaves +-REST_RATE: the estimate of a joint at rest is +-1e-5 rad/s of the observer's
            # own dynamics, not zero, and its sign pushed F_s the wrong way (a kick backwards, then the
            # joint held against the tracking law by its own compensation until it broke free, 1 rad/s).
            w0, w1 = qd
            r0, r1 = self._at_rest
            if r0 and not -REST_RATE < w0 < REST_RATE:
                r0 = False
            if r1 and not -REST_RATE < w1 < REST_RATE:
                r1 = False
            self._at_rest = (r0, r1)
            if self._observer_held and self.free_start:
                # A task's first moments from rest in known free space (``free_start``): a joint the
                # observer holds is at rest, whatever the sign of its estimate. Not in the task at large:
                # there the relay on the estimate's sign measured better in contact (every held joint, or
                # every one with an estimated force under 1 N: the force error along z 4.4 -> 5.8 % of the
                # peak, 16 start poses); nor in the joint-space moves, whose return starts in contact.
                held = self.observer.held  # type: ignore[attr-defined]
                r0 = r0 or held[0]
                r1 = r1 or held[1]
            if r0:
                w0 = 0.0
            if r1:
                w1 = 0.0
            if w0 == 0.0 or w1 == 0.0:
                jd = abs(la.det(terms.J))
                ji = damped_inverse(terms.J, 0.0 if jd > 1e-3 else 0.05)
                wr = la.matvec(ji, ref.xd)
                if w0 == 0.0 and abs(wr[0]) > REF_RATE_MIN:
                    w0 = wr[0]
                if w1 == 0.0 and abs(wr[1]) > REF_RATE_MIN:
                    w1 = wr[1]
            sg = self._fsign
            sg = (slewed_sign(sg[0], w0, step), slewed_sign(sg[1], w1, step))
            self._fsign = sg
            friction = friction_with_sign(self.model, qd, sg)
        inp = ControlInput(t, dt, q, est.qd_hat, est.f_ext_hat, ref, terms, imp, dtau, friction)
        if self._pending is not None:
            new = self._pending
            self._pending = None
            if self._old is not None:
                self._old.deactivate()
            self._old = self.controller if self._active else None
            self._blend_from = self.tau
            self.controller = new
            self._active = False
        if not self._active:
            self.controller.activate(inp, self.tau)
            self._active = True
            self._alpha = 0.0
            self._blending = not self._no_blend
            self._no_blend = False
            if not self._blending and self._old is not None:
                self._old.deactivate()
                self._old = None
            self._src_offset = None
            if self._old is None:
                self._blend_from = self.tau
        raw = self.controller.update(inp)
        if self._blending:
            src = self._old.update(inp) if self._old is not None else self._blend_from
            decay = math.exp(-dt / self.blend_s) if self.blend_s > 0.0 else 0.0
            off = self._src_offset
            if off is None:
                # The old source made continuous with the torque actually sent last cycle (which, after a
                # switch in the middle of a blend, was itself a mix); the offset fades with the blend.
                off = (self.tau[0] - src[0], self.tau[1] - src[1])
            else:
                off = (off[0] * decay, off[1] * decay)
            self._src_offset = off
            src = (src[0] + off[0], src[1] + off[1])
            a = 1.0 - (1.0 - self._alpha) * decay
            self._alpha = a
            tau = (src[0] + a * (raw[0] - src[0]), src[1] + a * (raw[1] - src[1]))
            if a > 0.995:
                self._blending = False
                if self._old is not None:
                    self._old.deactivate()
                    self._old = None
        else:
            tau = raw
        self.tau = tau
        self.dtau = dtau
        return tau

    def start_from(self, tau: Vec2) -> None:
        """The torque applied before the controller starts (N m): the next ``control`` activates the
        controller with no blend (a start, not a switch: the previous torque was not the controller's)."""
        self.tau = tau
        self._no_blend = True
        self._at_rest = (True, True)

    def hold(self, tau: Vec2) -> None:
        """Record a torque applied without the controller (idle, hold on lost replies, fault)."""
        self.tau = tau

    def deactivate(self) -> None:
        if self._active:
            self.controller.deactivate()
        if self._old is not None:
            self._old.deactivate()
            self._old = None
        self._active = False
        self._blending = False

    @property
    def active(self) -> bool:
        return self._active
