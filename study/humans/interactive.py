"""A real person pushing the simulated arm through MuJoCo's viewer (``--human interactive``).

The participant double-clicks the arm and Ctrl+right-drags; the viewer turns that into a
force in ``data.xfrc_applied``, the arm's observer measures it and the learner learns from it,
exactly as from a simulated person. ``HeadlessViewer`` makes the same perturbation without a
display (the calls the viewer makes), for tests and scripted demonstrations.
"""

from __future__ import annotations

import contextlib
import copy
import time
from collections.abc import Callable
from typing import Any, Protocol

import mujoco
import numpy as np

from study.arms.base import ArmState
from study.robot.scene import Scene, hand_pose
from study.robot.types import Trajectory

INSTRUCTIONS = ("Double-click the arm (the cup or the hand) to select it, then hold Ctrl and "
                "drag with the right mouse button to push it. Close the window to abort.")
PLAN_RGBA = (0.1, 0.8, 0.3, 0.8)  # the current plan's hand path
VIEWER_RATE = 60.0  # Hz: viewer syncs (the perturbation is held between two syncs)
MAX_PLAN_GEOMS = 400


class ViewerHandle(Protocol):
    """The part of ``mujoco.viewer.Handle`` the interactive person uses."""

    @property
    def perturb(self) -> mujoco.MjvPerturb: ...

    @property
    def user_scn(self) -> mujoco.MjvScene | None: ...

    def is_running(self) -> bool: ...

    def lock(self) -> Any: ...

    def sync(self) -> None: ...

    def close(self) -> None: ...


def display_model(model: mujoco.MjModel, *, push_stiffness: float | None = None
                  ) -> mujoco.MjModel:
    """A copy of ``model`` for the viewer: no shadows and no reflections (software rendering
    pays about 5x for them), optionally another mouse-spring stiffness. Physics is
    untouched: the viewer renders the arm's MjData with it and never steps it."""
    shown = copy.deepcopy(model)
    shown.light_castshadow[:] = 0
    shown.mat_reflectance[:] = 0.0
    shown.vis.quality.shadowsize = 0
    if push_stiffness is not None:
        if not push_stiffness > 0:
            raise ValueError(f"push_stiffness must be positive, got {push_stiffness}")
        shown.vis.map.stiffness = push_stiffness
    return shown


def open_viewer(model: mujoco.MjModel, data: mujoco.MjData, *, hand_position: np.ndarray,
                push_stiffness: float | None = None) -> ViewerHandle:
    """MuJoCo's passive viewer on the arm's ``data`` (needs a display), looking at the hand,
    shadows and reflections off."""
    import mujoco.viewer

    viewer = mujoco.viewer.launch_passive(display_model(model, push_stiffness=push_stiffness),
                                          data, show_left_ui=False, show_right_ui=False)
    with viewer.lock():
        viewer.cam.lookat[:] = hand_position
        viewer.cam.distance, viewer.cam.azimuth, viewer.cam.elevation = 1.8, 150.0, -25.0
        if viewer.user_scn is not None:
            viewer.user_scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            viewer.user_scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    return viewer


class InteractiveHuman:
    """The ``Human`` of a real participant in front of the viewer (implements
    ``study.humans.simulated.Human``).

    ``act`` is called every control cycle; every 1/``viewer_rate`` s of trial time it
    paces the simulation to the wall clock (a person needs real time), syncs the viewer --
    which zeroes ``data.xfrc_applied`` and writes the mouse perturbation into the selected
    body's entry, so MuJoCo applies it in the next ``mj_step`` and the arm's observer
    measures it -- and redraws the current plan (the hand's path) when it changed. It
    returns None: the person acts on the arm physically, nothing is applied for them.

    scene: for the plan's hand path; data: the arm's MjData (``MuJoCoArm.data``); viewer:
    the handle (``open_viewer`` or ``HeadlessViewer``); realtime: pace to the wall clock
    (False in tests); clock: a monotonic clock in seconds.
    """

    def __init__(self, scene: Scene, data: mujoco.MjData, viewer: ViewerHandle, *,
                 viewer_rate: float = VIEWER_RATE, realtime: bool = True,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not viewer_rate > 0:
            raise ValueError(f"viewer_rate must be positive, got {viewer_rate}")
        self.scene = scene
        self.data = data
        self.viewer = viewer
        self.period = 1.0 / viewer_rate
        self.realtime = realtime
        self._clock = clock
        self._pin_data = scene.pin_model.createData()
        self._next_sync = -np.inf
        self._wall_start: float | None = None
        self._t_start = 0.0
        self._drawn: Trajectory | None = None
        self.push = np.zeros(6)  # the perturbation of the last sync (body frame origin: com)
        self.push_body = -1

    @classmethod
    def open(cls, arm: Any, scene: Scene, *, push_stiffness: float | None = None,
             **options: Any) -> InteractiveHuman:
        """Open the viewer on a ``MuJoCoArm`` and return the person in front of it."""
        viewer = open_viewer(scene.mj_model, arm.data, hand_position=arm.read().ee_position,
                             push_stiffness=push_stiffness)
        return cls(scene, arm.data, viewer, **options)

    def should_abort(self) -> bool:
        """True once the participant closed the viewer window."""
        return not self.viewer.is_running()

    def act(self, t: float, state: ArmState, plan: Trajectory) -> None:
        if t < self._next_sync - self.period:
            # the trial clock started again: a new trial with the same person and viewer
            self._next_sync = -np.inf
        if t < self._next_sync:
            return None
        self._next_sync = t + self.period - 1e-9
        if self.realtime:
            self._pace(t)
        if plan is not self._drawn:
            self._draw_plan(plan)
        self.viewer.sync()
        # read after sync: this is what the next mj_step applies
        body = int(self.viewer.perturb.select)
        self.push_body = body
        self.push = self.data.xfrc_applied[body].copy() if body > 0 else np.zeros(6)
        return None

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.viewer.close()

    def _pace(self, t: float) -> None:
        now = self._clock()
        if self._wall_start is None or t < self._t_start:
            self._wall_start, self._t_start = now, t
        ahead = (t - self._t_start) - (now - self._wall_start)
        if ahead > 0:
            time.sleep(ahead)

    def _draw_plan(self, plan: Trajectory) -> None:
        """The plan's hand path as spheres joined by lines in the viewer's user scene."""
        scn = self.viewer.user_scn
        self._drawn = plan
        if scn is None:
            return
        times = np.linspace(plan.times[0], plan.times[-1], min(60, MAX_PLAN_GEOMS // 2))
        points = [hand_pose(self.scene, plan.at(float(t)), self._pin_data)[0] for t in times]
        rgba = np.array(PLAN_RGBA, dtype=np.float32)
        identity = np.eye(3).ravel()
        with self.viewer.lock():
            scn.ngeom = 0
            for k, point in enumerate(points):
                if scn.ngeom >= scn.maxgeom:
                    break
                geom = scn.geoms[scn.ngeom]
                mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE, [0.008, 0, 0],
                                    point, identity, rgba)
                scn.ngeom += 1
                if k and scn.ngeom < scn.maxgeom:
                    geom = scn.geoms[scn.ngeom]
                    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3),
                                        np.zeros(3), identity, rgba)
                    mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, 2.0,
                                         points[k - 1], point)
                    scn.ngeom += 1


class PhysicalHuman:
    """A participant pushing a real arm with their hands (implements ``Human``): nothing to
    simulate, the arm's own sensing (the observer on a Franka) measures the push.

    should_abort: an optional check polled by the trial (e.g. the experimenter's key)."""

    def __init__(self, should_abort: Callable[[], bool] | None = None) -> None:
        self._should_abort = should_abort

    def act(self, t: float, state: ArmState, plan: Trajectory) -> None:
        return None

    def should_abort(self) -> bool:
        return bool(self._should_abort()) if self._should_abort is not None else False


class HeadlessViewer:
    """What the viewer does with the mouse, without a display: a ``ViewerHandle``.

    ``select_at`` is the double-click (``mjv_updateScene`` + ``mjv_select`` through a free
    camera), ``begin_push`` the Ctrl+right press (``mjv_initPerturb``), ``drag`` the mouse
    motion (``mjv_movePerturb``, displacements relative to the window height), and ``sync``
    does what the passive viewer's sync does to the data: zero ``xfrc_applied``, then
    ``mjv_applyPerturbForce`` (the force comes from ``perturb.refselpos``).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, *,
                 lookat: np.ndarray, distance: float = 1.2, azimuth: float = 150.0,
                 elevation: float = -20.0, aspect: float = 4 / 3,
                 push_stiffness: float | None = None) -> None:
        self.model = display_model(model, push_stiffness=push_stiffness)
        self.data = data
        self.cam = mujoco.MjvCamera()
        self.cam.lookat[:] = lookat
        self.cam.distance, self.cam.azimuth, self.cam.elevation = distance, azimuth, elevation
        self.opt = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        self._perturb.select = -1
        self._scene = mujoco.MjvScene(self.model, maxgeom=2000)
        self._user_scn = mujoco.MjvScene(self.model, maxgeom=MAX_PLAN_GEOMS)
        self.aspect = aspect
        self._running = True
        self.syncs = 0

    @property
    def perturb(self) -> mujoco.MjvPerturb:
        return self._perturb

    @property
    def user_scn(self) -> mujoco.MjvScene:
        return self._user_scn

    def is_running(self) -> bool:
        return self._running

    def lock(self) -> contextlib.nullcontext:
        return contextlib.nullcontext()

    def close(self) -> None:
        self._running = False

    def select_at(self, relx: float = 0.5, rely: float = 0.5) -> int:
        """Double-click at (relx, rely) of the window (0..1, y up): the body hit, or -1."""
        self._update_scene()
        point = np.zeros(3)
        geom, flex, skin = (np.full(1, -1, dtype=np.int32) for _ in range(3))
        body = mujoco.mjv_select(self.model, self.data, self.opt, self.aspect, relx, rely,
                                 self._scene, point, geom, flex, skin)
        pert = self._perturb
        pert.select = body
        pert.flexselect, pert.skinselect = -1, int(skin[0])
        if body >= 0:
            # the picked point in the body's frame: the spring pulls at that point
            offset = point - self.data.xpos[body]
            pert.localpos[:] = self.data.xmat[body].reshape(3, 3).T @ offset
        return int(body)

    def begin_push(self) -> None:
        """Ctrl + right button down on the selected body."""
        if self._perturb.select <= 0:
            raise RuntimeError("select a body of the arm first (select_at)")
        self._update_scene()
        self._perturb.active = int(mujoco.mjtPertBit.mjPERT_TRANSLATE)
        mujoco.mjv_initPerturb(self.model, self.data, self._scene, self._perturb)

    def drag(self, dx: float, dy: float, *, horizontal: bool = False) -> None:
        """Mouse motion while pushing: (dx, dy) relative to the window height; in the
        camera's vertical plane (Shift: horizontal plane) like the viewer's right drag."""
        action = mujoco.mjtMouse.mjMOUSE_MOVE_H if horizontal else mujoco.mjtMouse.mjMOUSE_MOVE_V
        self._update_scene()
        mujoco.mjv_movePerturb(self.model, self.data, action, dx, dy, self._scene,
                               self._perturb)

    def end_push(self) -> None:
        """Buttons released: the spring is gone."""
        self._perturb.active = 0

    def sync(self) -> None:
        self.data.xfrc_applied[:] = 0.0
        if self._perturb.active and self._perturb.select > 0:
            mujoco.mjv_applyPerturbForce(self.model, self.data, self._perturb)
        self.syncs += 1

    def _update_scene(self) -> None:
        mujoco.mjv_updateScene(self.model, self.data, self.opt, self._perturb, self.cam,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scene)
