"""The task sequencer: what the arm should track this cycle, and nothing else (it switches no controller).

The task (``[daemon] reference``):

- ``paper-loop``: the paper's motion in a loop, joined to wherever the arm was activated
  (``wamrt.rt.reference.LoopingReference``: approach, paper, stop, return, paper, ...). The approach and
  return are joint-space moves: while a tracking controller is selected the joint-space move
  (``[controller.move]``) drives the arm there, and the selected controller takes over when the move ends;
- ``hold``: hold the tool where the arm was activated.

Between two activations the operator may take the arm to a pose instead (:meth:`TaskSequencer.move_to`,
``rpc/move_to``, what ``wamrt calibrate`` drives): a rest-to-rest joint-space move there, then the hold of
that pose, both by the joint-space move's law in position control whatever controller is selected (phase
``pose``, free space), until :meth:`TaskSequencer.resume` restarts the task from where the arm rests.

Two options serve the lock-step experiments without a second loop: ``approach=False`` starts on the paper's
motion at once (the arm placed at its start pose), and ``trajectory`` gives the scenario's own reference.

The safety puck idles the arm when the elbow or the tool moves faster than its VL2 (1 m/s by default); the
paper's motion brings the elbow to 0.985 m/s at its own timing. So the paper's motion runs at most at
``speed_fraction`` of VL2 (elbow and tool, by the reference): slower, by a constant factor over the whole
run, when it would go faster (``[safety] task_speed_fraction``; 0: always at the paper's timing).

Free space is known in two places, and the sequencer says so (:attr:`TaskSequencer.free_motion`, which the
loop hands to the observer before each update): during a joint-space move, and at a task's start from rest
until the arm has moved (``START_FREE_S``): a joint creeping out of stiction is held by friction, not by the
environment. While that start window is open (:attr:`Task.free_start`) the friction feed-forward takes a
stuck joint's direction from its reference (``wamrt.rt.friction_feedforward``).
"""

from __future__ import annotations

from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.rt.reference import JointSegment, LoopingReference, peak_speeds
from wamrt.trajectory import CartesianRef, PaperTrajectory
from wamrt.trajectory_settings import TrajectorySettings
from wamrt.values import Value
from wamrt.wire.modes import Phase

START_FREE_S = (0.2, 0.5)
"""After a start at rest in free space, the observer keeps its free-motion friction treatment for the first
of these (s), then until no joint is stuck, for at most the second."""
T_PAPER = 10.0
"""The paper's motion, s (at its own timing), in each pass of the loop."""
TASKS = ("paper-loop", "hold")
"""The tasks ``[daemon] reference`` names."""
_AT_REST = CartesianRef((0.0, 0.0), (0.0, 0.0), (0.0, 0.0))


class Task(Value):
    """What one cycle should track (a value class: ``wamrt.values``)."""

    FIELDS = ("ref", "phase", "joint", "move", "handover", "free_start")

    ref: CartesianRef
    """The tool point reference (world x-z; m, m/s, m/s^2)."""
    phase: Phase
    joint: tuple[Vec2, Vec2, Vec2] | None
    """The joint-space move's reference (q rad, qd rad/s, qdd rad/s^2) while ``move``."""
    move: bool
    """The joint-space move drives the arm this cycle."""
    handover: bool
    """The move ended this cycle at rest in free space: the observer restarts at the measured state and the
    selected controller takes over at once (both give the holding torque there; a blend would overlap the
    task's first acceleration)."""
    free_start: bool
    """A task that started at rest in free space has not got going yet."""

    def __init__(
        self,
        ref: CartesianRef,
        phase: Phase,
        joint: tuple[Vec2, Vec2, Vec2] | None,
        move: bool,
        handover: bool,
        free_start: bool,
    ) -> None:
        self.ref = ref
        self.phase = phase
        self.joint = joint
        self.move = move
        self.handover = handover
        self.free_start = free_start


class TaskSequencer:
    """The task of one activation (``start`` ... ``stop``); t is s since activation."""

    def __init__(
        self,
        model: PlanarWamModel,
        task: str = "paper-loop",
        trajectory: TrajectorySettings | None = None,
        approach: bool = True,
        speed_fraction: float = 0.0,
    ) -> None:
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r} (known: {', '.join(TASKS)})")
        self.model = model
        self.task = task
        self.trajectory = trajectory
        self.approach = approach
        self.speed_fraction = speed_fraction
        self._peak: Vec2 = (0.0, 0.0)
        if task == "paper-loop" and speed_fraction > 0.0:
            traj = PaperTrajectory(trajectory) if trajectory is not None else PaperTrajectory()
            self._peak = peak_speeds(model, traj, T_PAPER)
        self.time_scale = 1.0
        """The paper's motion runs at this fraction of its own speed (the last ``start``)."""
        self._ref: LoopingReference | None = None
        self._pose = _AT_REST
        self.moving = False
        """The joint-space move drives the arm."""
        self.free_motion = False
        """The arm is known to be in free space (the observer's ``free_motion``)."""
        self._start_free_at = -1.0
        """When the task started from rest (t, s), while the start window is open; < 0: closed."""
        self.last = Task(_AT_REST, Phase.NONE, None, False, False, False)
        """The task of the last cycle."""
        self._t = 0.0
        """t of the last ``next``, s since activation."""
        self._pose_move: JointSegment | None = None
        """The operator's pose move and hold (``move_to``), while it lasts; it started at ``_pose_t0``."""
        self._pose_t0 = 0.0
        self.restart_requested = False
        """``resume`` was asked: the cycle restarts the task (``start``) at its next update."""

    @property
    def posing(self) -> bool:
        """The arm is on its way to, or holds, an operator's pose (``move_to``)."""
        return self._pose_move is not None

    def move_to(self, q_now: Vec2, q: Vec2, speed: float) -> float:
        """From the arm's pose ``q_now`` to ``q`` (rad), a rest-to-rest joint-space move peaking at ``speed``
        (rad/s), then the hold of q, from the next cycle on. Returns the move's duration, s."""
        seg = JointSegment(self.model, q_now, q, speed)
        self._pose_move = seg
        self._pose_t0 = self._t
        self.restart_requested = False
        self._start_free_at = -1.0
        return seg.duration

    def resume(self) -> None:
        """End the operator's pose: the task starts again from where the arm rests (``restart_requested``)."""
        if self._pose_move is not None:
            self.restart_requested = True

    def speed_scale(self, vl2: float) -> float:
        """The fraction of its own speed the paper's motion may run at under a safety puck with VL2 = ``vl2``
        (m/s; 0: no velocity limit)."""
        peak = max(self._peak)
        if vl2 <= 0.0 or peak <= 0.0:
            return 1.0
        return min(1.0, self.speed_fraction * vl2 / peak)

    def start(self, q: Vec2, x: Vec2, vl2: float = 0.0) -> None:
        """Activation with the arm at rest at joint angles q (rad), tool point x (m); the safety puck's VL2
        (m/s; 0: none) bounds the task's speed."""
        self._pose = CartesianRef(x, (0.0, 0.0), (0.0, 0.0))
        self._ref = None
        from_pose = self._pose_move is not None and self.restart_requested
        self._pose_move = None
        self.restart_requested = False
        if self.task == "paper-loop":
            traj = PaperTrajectory(self.trajectory) if self.trajectory is not None else None
            self.time_scale = self.speed_scale(vl2)
            self._ref = LoopingReference(
                self.model, q, traj, T_PAPER, approach=self.approach, time_scale=self.time_scale
            )
        if from_pose:
            # The move's law holds the arm: the task's first cycle hands over from it (or keeps it moving).
            self._start_free_at = -1.0
            self.moving = True
            self.free_motion = True
        else:
            self.end_move()
        if self._ref is not None and not self.approach:
            self._open_start_window(0.0)

    def stop(self) -> None:
        """No task (idle, fault)."""
        self._ref = None
        self._pose_move = None
        self.restart_requested = False
        self.last = Task(self.last.ref, Phase.NONE, None, False, False, False)

    def end_move(self) -> None:
        """The move gives the arm up (another controller was selected, or a fallback): free space no longer
        known."""
        self.moving = False
        self._close_start_window()

    def _open_start_window(self, t: float) -> None:
        self._start_free_at = t
        self.free_motion = True

    def _close_start_window(self) -> None:
        self._start_free_at = -1.0
        self.free_motion = False

    def next(self, t: float, q: Vec2, tracking: bool, stuck: tuple[bool, bool]) -> Task:
        """The task at t (s since activation, never decreasing), the arm at q (rad); ``tracking``: the
        selected controller follows the reference; ``stuck``: the observer's stuck joints (last update)."""
        self._t = t
        pose = self._pose_move
        if pose is not None:
            u = t - self._pose_t0
            self.moving = True
            self.free_motion = True
            self.last = Task(pose.sample(u), Phase.POSE, pose.joints(u), True, False, False)
            return self.last
        ref = self._ref
        if ref is None:
            handover = self.moving  # after an operator's pose: the selected controller holds from here
            self.moving = False
            self.free_motion = False
            self.last = Task(self._pose, Phase.NONE, None, False, handover, False)
            return self.last
        sample = ref.sample(t, q)
        move = sample.joint is not None and tracking
        handover = False
        if move != self.moving:
            self.moving = move
            handover = not move
            self._start_free_at = -1.0 if move else t
            self.free_motion = True  # free space either way: the move's, or a task's start at rest
        elif self._start_free_at >= 0.0:
            since = t - self._start_free_at
            if since >= START_FREE_S[1] or (since >= START_FREE_S[0] and not (stuck[0] or stuck[1])):
                self._close_start_window()
        free_start = self.free_motion and self._start_free_at >= 0.0
        self.last = Task(sample.ref, sample.phase, sample.joint, move, handover, free_start)
        return self.last
