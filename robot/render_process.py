"""A camera that renders the pybullet world in a separate process.

pybullet holds the GIL for a whole ``getCameraImage`` (measured: a 640x480 TinyRenderer
frame blocked every other Python thread for its full 380 ms). On the wall clock that would
stall the control loop, the CAN receive thread and the recorder for the length of each
render. :class:`ProcessCamera` keeps a second, render-only copy of the world in a child
process: ``read()`` sends the current poses (learner, ball, keeper) of the simulated world,
the child places its bodies there and renders into shared memory, and the caller waits on a
pipe (without the GIL). Only the poses are mirrored (wheel steering angles are not), which is
all the camera sees of any consequence. Frames are stamped with ``clock_ns()`` when the
render completes. Used by ``soccerbot run`` on the wall clock with a pybullet camera
(``[loop] capture = "thread"`` or ``"triggered"``) and by ``benchmarks/bench_loop.py --in-process``.

:class:`SharedFrameCamera` is the parent side that this camera and the simulator process's
camera (:class:`robot.sim_process.SimProcessCamera`) share.
"""

from __future__ import annotations

import abc
import multiprocessing as mp
from multiprocessing import shared_memory

import numpy as np

from hal.base import LifecycleBase
from hal.errors import DeviceNotConnectedError, DeviceTimeoutError
from hal.types import Frame


def _serve(conn, shm_name: str, world_config, width: int, height: int) -> None:
    from sim.camera import DEFAULT_CAMERA
    from sim.world import PybulletWorld

    shm = shared_memory.SharedMemory(name=shm_name)
    image = np.ndarray((height, width, 3), np.uint8, buffer=shm.buf)
    camera = DEFAULT_CAMERA.with_resolution(width, height)
    world = PybulletWorld(world_config)
    world.reset()
    conn.send("ready")
    try:
        while True:
            poses = conn.recv()
            if poses is None:
                break
            world.place(learner=poses["learner"], ball=poses["ball"], keeper=poses["keeper"])
            image[...] = world.render(camera)
            conn.send("done")
    finally:
        world.close()
        del image
        shm.close()


class SharedFrameCamera(LifecycleBase, abc.ABC):
    """The parent side of a camera rendered in another process (shared memory + a pipe).

    ``read()`` sends :meth:`_request` down the pipe, waits for the reply without holding the
    GIL (``Connection.poll``), then copies the image out of the shared memory, which the other
    process writes only between a request and its reply (so there is no torn frame).
    Subclasses start or attach to the other process in ``_configure`` (setting ``_conn`` and
    ``_shm``) and say what to send (:meth:`_request`) and how to stamp (:meth:`_stamp`).

    Args:
        width, height: image size.
        timeout_s: longest wait for one frame.
    """

    def __init__(self, width: int, height: int, timeout_s: float = 5.0) -> None:
        super().__init__()
        self.width, self.height = int(width), int(height)
        self._timeout = timeout_s
        self._conn = self._shm = None
        self._seq = -1

    @abc.abstractmethod
    def _request(self):
        """What to send down the pipe to get one frame rendered."""

    @abc.abstractmethod
    def _stamp(self, reply) -> int:
        """The frame's stamp (ns) from the other process's reply."""

    def _gone(self) -> str:
        """What to say when the other process is gone (the pipe is closed)."""
        return "the render process is gone"

    def read(self) -> Frame:
        self._require_configured("read")
        try:
            self._conn.send(self._request())
            if not self._conn.poll(self._timeout):
                raise DeviceTimeoutError(f"{type(self).__name__}: no frame in {self._timeout} s")
            reply = self._conn.recv()
        except (EOFError, OSError) as err:
            raise DeviceNotConnectedError(self._gone()) from err
        image = np.ndarray((self.height, self.width, 3), np.uint8, buffer=self._shm.buf).copy()
        self._seq += 1
        return Frame(image, self._stamp(reply), self._seq)


class ProcessCamera(SharedFrameCamera):
    """The learner's camera on ``world``, rendered in a child process (module docstring).

    Args:
        world: the simulated world whose poses are mirrored.
        width, height: image size.
        clock_ns: stamps the frames (the loop's clock).
        timeout_s: longest wait for one render.
    """

    def __init__(self, world, width: int, height: int, clock_ns, timeout_s: float = 5.0) -> None:
        super().__init__(width, height, timeout_s)
        self.world = world
        self._clock_ns = clock_ns
        self._proc = None

    def _configure(self) -> None:
        ctx = mp.get_context("spawn")
        self._shm = shared_memory.SharedMemory(create=True, size=self.width * self.height * 3)
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, name="render", daemon=True, args=(
            child, self._shm.name, self.world.config, self.width, self.height))
        self._proc.start()
        if not self._conn.poll(60.0) or self._conn.recv() != "ready":
            self._close()
            raise DeviceNotConnectedError("the render process did not start")

    def _request(self):
        return self.world.poses()

    def _stamp(self, reply) -> int:
        return self._clock_ns()

    def _close(self) -> None:
        if self._conn is not None:
            try:
                self._conn.send(None)
            except (OSError, ValueError):
                pass
        if self._proc is not None:
            self._proc.join(5.0)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join()
        if self._shm is not None:
            self._shm.close()
            self._shm.unlink()
        self._proc = self._conn = self._shm = None
