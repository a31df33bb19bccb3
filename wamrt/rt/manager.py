"""The controller manager: the one owner of the torque the arm is sent (ros2_control's controller manager).

It holds every operator-selectable controller (``wamrt.control.factory``), the joint-space move, the torque
compensator and the friction feed-forward, and decides each cycle's torque:

- ``control``: the running controller's law on this cycle's estimates and task, after a pending switch;
- ``hold``: the last command again (a cycle whose reading was incomplete);
- ``idle``: the holding torque (gravity of the nominal model) while the safety puck is idle;
- ``stop``: zero (a fault).

Every torque leaves through :meth:`ControllerManager.emit`, which applies the safety torque limit
(``wamrt.rt.supervisor.TorqueLimit``), so :attr:`ControllerManager.tau` is always what was sent. (``control``
returns the law's torque unlimited: the loop first checks that it is finite, which a clamp would hide.)

Switches are bumpless and happen at cycle boundaries: at a switch the output cross-fades from the old
source to the new controller with a first-order blend of time constant ``blend_s``, both controllers
running meanwhile, so neither a torque difference between the controllers nor the new controller's own
start-up transient appears as a step. A start (activation, a hand-over at rest) has no blend.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

from wamrt.control.base import ControlInput, Controller, TorqueCompensator
from wamrt.control.impedance import ImpedanceParams
from wamrt.control.joint_move import JointMoveController
from wamrt.estimation.base import ObserverOutput
from wamrt.model import linalg2 as la
from wamrt.model.cartesian import damped_inverse
from wamrt.model.dynamics import DynamicsTerms, gravity_torque
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.rt.friction_feedforward import FrictionFeedforward
from wamrt.rt.sequencer import Task
from wamrt.rt.supervisor import TorqueLimit
from wamrt.wire.modes import Phase

log = logging.getLogger(__name__)

FALLBACK = "gravity"
"""The controller a failing one falls back to."""


class ControllerManager:
    """Controllers, switching and the torque of one arm."""

    def __init__(
        self,
        model: PlanarWamModel,
        controllers: dict[str, Controller],
        tracking: frozenset[str],
        mover: JointMoveController,
        selected: str,
        limit: TorqueLimit,
        compensator: TorqueCompensator | None = None,
        blend_s: float = 0.2,
        friction: FrictionFeedforward | None = None,
        report: Callable[[str, dict[str, Any]], None] = lambda kind, detail: None,
    ) -> None:
        if selected not in controllers:
            raise ValueError(f"unknown controller {selected!r} (known: {', '.join(controllers)})")
        self.model = model
        self.controllers = controllers
        self.tracking_names = tracking
        self.mover = mover
        self.selected = selected
        """The operator's choice (the mover drives instead during the task's joint-space moves)."""
        self.tracking = selected in tracking
        """The selected controller follows the reference."""
        self.limit = limit
        self.compensator = compensator
        self.blend_s = blend_s
        self.friction = friction if friction is not None else FrictionFeedforward(model)
        self._report = report
        self.controller: Controller = controllers[selected]
        """The controller whose law runs (or is about to, after a pending switch)."""
        self._pending: Controller | None = None
        self._old: Controller | None = None
        self._blend_from: Vec2 = (0.0, 0.0)
        self._alpha = 1.0
        self._blending = False
        self._no_blend = False
        self._src_offset: Vec2 | None = None
        self._active = False
        self.tau: Vec2 = (0.0, 0.0)
        """The torque sent last (N m, after the limit), or the one assumed applied at a start."""
        self.dtau: Vec2 = (0.0, 0.0)
        """The compensator's part of it (N m), which the observer adds to the nominal model."""

    @property
    def s(self) -> Vec2:
        """The running controller's sliding variable (m/s; zero for the others)."""
        return self.controller.s

    # -- the torque ---------------------------------------------------------------------------------------

    def emit(self, tau: Vec2) -> Vec2:
        """``tau`` (N m) through the torque limit: the torque sent this cycle."""
        self.tau = self.limit.clamp(tau)
        return self.tau

    def stop(self) -> Vec2:
        """Zero torque; every controller deactivated (a fault)."""
        self.deactivate()
        self.dtau = (0.0, 0.0)
        return self.emit((0.0, 0.0))

    def hold(self) -> Vec2:
        """The last command again."""
        return self.tau

    def idle(self, q: Vec2) -> Vec2:
        """The holding torque at q (rad): gravity of the nominal model. The pucks ignore torques while the
        safety puck is idle; the one they hold when the operator activates the arm is the last sent, so the
        arm does not drop until the daemon learns of the activation (as libbarrett keeps gravity
        compensation running)."""
        self.deactivate()
        self.friction.reset()
        self.dtau = (0.0, 0.0)
        return self.emit(gravity_torque(self.model, q))

    def start(self, q: Vec2) -> None:
        """Activation at q (rad): the controller acts at once, from the holding torque the pucks had, without
        a blend (a blend from it would delay the friction compensation that breaks the arm free)."""
        self.deactivate()
        self.friction.reset()
        self.friction.from_rest()
        self.tau = gravity_torque(self.model, q)
        self.dtau = (0.0, 0.0)
        self._no_blend = True
        self._pending = self.controllers[self.selected]

    def select(self, name: str, now: bool = True) -> None:
        """The operator's choice; ``now``: switch at the next cycle (else when the task's move ends)."""
        self.selected = name
        self.tracking = name in self.tracking_names
        if now:
            self.switch(self.controllers[name])

    def fall_back(self) -> bool:
        """Select the gravity compensation after the running controller failed (False: it was that)."""
        if self.selected == FALLBACK:
            return False
        self.select(FALLBACK)
        return True

    def follow(self, task: Task) -> None:
        """The task's joint-space move: the mover's target, and the switches at the move's start and end."""
        if task.move:
            mover = self.mover
            mover.target = task.joint
            # An operator's pose is held as libbarrett's joint position control holds it, without friction
            # compensation: the arm rests held by its stiction from the side it came from (which a gravity
            # calibration cancels by coming from both sides), not at a point the compensation dithered to.
            mover.friction_on = mover.settings.friction and task.phase is not Phase.POSE
            upcoming = self._pending if self._pending is not None else self.controller
            if upcoming is not self.mover:
                self.switch(self.mover)
        elif task.handover:
            self.switch(self.controllers[self.selected], blend=False)

    def switch(self, controller: Controller, blend: bool = True) -> None:
        """Use ``controller`` from the next ``control`` call; ``blend``: cross-fade from the old one."""
        self._pending = controller
        if not blend:
            self._no_blend = True
            self.friction.from_rest()

    def deactivate(self) -> None:
        if self._active:
            self.controller.deactivate()
        if self._old is not None:
            self._old.deactivate()
            self._old = None
        self._active = False
        self._blending = False

    def control(
        self,
        t: float,
        dt: float,
        q: Vec2,
        est: ObserverOutput,
        terms: DynamicsTerms,
        task: Task,
        imp: ImpedanceParams,
        stuck: tuple[bool, bool],
    ) -> Vec2:
        """The law's torque for this cycle (N m, not yet limited: see :meth:`emit`). Performs a pending
        switch (bumpless) first."""
        ref = task.ref
        dtau: Vec2 = (0.0, 0.0)
        if self.compensator is not None:
            jd = abs(la.det(terms.J))
            j_inv = damped_inverse(terms.J, 0.0 if jd > 1e-3 else 0.05)
            dtau = self.compensator.predict(q, est.qd_hat, la.matvec(j_inv, la.sub(ref.xdd, terms.Jd_qd)))
        friction = self.friction.torque(dt, terms, est.qd_hat, ref.xd, stuck, task.free_start)
        inp = ControlInput(
            t, dt, q, est.qd_hat, est.f_ext_hat, ref, terms, imp, dtau, friction, est.injection
        )
        if self._pending is not None:
            self._take_pending()
        if not self._active:
            self._activate(inp)
        raw = self.controller.update(inp)
        self.dtau = dtau
        return self._blend(inp, raw, dt) if self._blending else raw

    def _take_pending(self) -> None:
        new = self._pending
        assert new is not None
        self._pending = None
        if self._old is not None:
            self._old.deactivate()
        self._old = self.controller if self._active else None
        self._blend_from = self.tau
        self.controller = new
        self._active = False

    def _activate(self, inp: ControlInput) -> None:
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

    def _blend(self, inp: ControlInput, raw: Vec2, dt: float) -> Vec2:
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
        return tau

    @property
    def active(self) -> bool:
        """A controller's law is running (activated since the last start, idle or stop)."""
        return self._active
