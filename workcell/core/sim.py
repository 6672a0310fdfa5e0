"""One pybullet client per workcell, with the simulated clock and per-step hooks.

Everything that advances physics goes through :meth:`Simulation.step`, so that the simulated time,
the stems' break checks and the video recorder see every step. The client id is passed explicitly to
every pybullet call; there is no global client.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import pybullet as p

from perception.capture import Renderer, release_renderer, select_renderer
from workcell.core.native import native_output_discarded

log = logging.getLogger(__name__)

StepHook = Callable[["Simulation"], None]


def connect(gui: bool = False) -> int:
    """Open a pybullet client: DIRECT (headless) by default, GUI on request."""
    if gui:
        client = p.connect(p.GUI)
        if client < 0:
            raise RuntimeError("could not open pybullet's GUI (is there a display?)")
        p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=client)
        return client
    return p.connect(p.DIRECT)


def _plugin_output_kept_quiet() -> contextlib.AbstractContextManager:
    """The EGL plugin's lines discarded, unless ``--verbose`` (debug logging) asks to see them."""
    if logging.getLogger("workcell").isEnabledFor(logging.DEBUG):
        return contextlib.nullcontext()
    return native_output_discarded()


def open_renderer(client: int, prefer: str = "auto") -> Renderer:
    """:func:`perception.capture.select_renderer` with the EGL plugin's start-up lines ("EGL device
    choice", the GL strings) kept off the terminal; they show with ``--verbose`` (debug logging)."""
    with _plugin_output_kept_quiet():
        renderer = select_renderer(client, prefer)
        # the plugin opens its GL context on the first frame, and says so: that frame is this one
        p.getCameraImage(8, 8, renderer=renderer.flag, flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=client)
    return renderer


def close_client(client: int, renderer: Renderer | None = None) -> None:
    """Unload the renderer (if any) and disconnect ``client``, the EGL plugin's farewell line kept off the
    terminal as in :func:`open_renderer`."""
    if not p.isConnected(physicsClientId=client):
        return
    with _plugin_output_kept_quiet():
        if renderer is not None:
            release_renderer(renderer)
        p.disconnect(physicsClientId=client)


@dataclass
class Simulation:
    """A pybullet client with its time step and hooks called after every physics step."""

    client: int
    time_step_s: float = 1.0 / 240.0
    gravity_m_s2: float = 9.81
    solver_iterations: int = 100
    sim_time_s: float = 0.0
    steps: int = 0
    hooks: list[StepHook] = field(default_factory=list)

    def __post_init__(self) -> None:
        p.setTimeStep(self.time_step_s, physicsClientId=self.client)
        p.setGravity(0.0, 0.0, -self.gravity_m_s2, physicsClientId=self.client)
        p.setPhysicsEngineParameter(
            numSolverIterations=self.solver_iterations,
            deterministicOverlappingPairs=1,
            physicsClientId=self.client,
        )

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.client)
            self.steps += 1
            self.sim_time_s = self.steps * self.time_step_s
            for hook in tuple(self.hooks):
                hook(self)

    def run_for(self, duration_s: float, until: Callable[[], bool] | None = None) -> bool:
        """Step for ``duration_s`` of simulated time, or until ``until()`` is true (returns True then)."""
        n = max(1, round(duration_s / self.time_step_s))
        for _ in range(n):
            self.step()
            if until is not None and until():
                return True
        return False

    def add_hook(self, hook: StepHook) -> None:
        self.hooks.append(hook)

    def remove_hook(self, hook: StepHook) -> None:
        if hook in self.hooks:
            self.hooks.remove(hook)

    def disconnect(self) -> None:
        if p.isConnected(physicsClientId=self.client):
            p.disconnect(physicsClientId=self.client)
