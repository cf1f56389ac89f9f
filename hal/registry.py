"""The one registry from backend name to class, imported lazily.

Backends are registered as strings (``"module:Class"``) and imported only when chosen, as
python-can does, so that the robot's onboard computer never imports pybullet. A failed import
of an optional dependency becomes one clear error that names the extra to install.
"""

from __future__ import annotations

import importlib

from hal.errors import BackendNotFoundError, MissingExtraError

#: kind -> backend name -> "module:Class"
BACKENDS: dict[str, dict[str, str]] = {
    "drive": {
        "fake": "hal.fake:FakeDrive",
        "pybullet": "hal.pybullet_backends:PybulletDrive",
        "can": "hal.can_drive:CanDrive",
        # the CAN drive talking to simulated motor controllers (hal.can_sim_node) that move
        # the pybullet robot (hal.can_pybullet); its config is the CAN drive's, on the
        # "virtual" interface
        "can_pybullet": "hal.can_drive:CanDrive",
    },
    "camera": {
        "fake": "hal.fake:FakeCamera",
        "pybullet": "hal.pybullet_backends:PybulletCamera",
        "opencv": "hal.opencv_camera:OpencvCamera",
        "replay": "hal.replay_camera:ReplayCamera",
    },
}

#: kind -> the backends that move or render the pybullet world (they are handed the world,
#: and a config that chooses one needs the simulator)
WORLD_BACKENDS: dict[str, frozenset[str]] = {
    "drive": frozenset({"pybullet", "can_pybullet"}),
    "camera": frozenset({"pybullet"}),
}
#: backend -> further modules it needs at run time (imported by :func:`load_backend`, so that
#: their absence is the same clear error)
REQUIRES: dict[tuple[str, str], tuple[str, ...]] = {
    ("drive", "can_pybullet"): ("hal.can_pybullet",),
}

#: third-party module -> the extra of ``soccerbot`` that installs it
EXTRAS: dict[str, str] = {"pybullet": "sim", "pybullet_data": "sim", "ray": "ray",
                          "matplotlib": "train", "gymnasium": "train"}


def backend_names(kind: str) -> list[str]:
    """Registered backend names of ``kind`` (``"drive"`` or ``"camera"``)."""
    if kind not in BACKENDS:
        raise BackendNotFoundError(f"unknown device kind {kind!r}; valid kinds: {sorted(BACKENDS)}")
    return sorted(BACKENDS[kind])


def load_backend(kind: str, name: str) -> type:
    """Import and return the class registered as ``name`` for ``kind``.

    Raises:
        BackendNotFoundError: no such backend; the message lists the valid names.
        MissingExtraError: the backend needs an optional dependency; the message names the
            extra (``pip install 'soccerbot[sim]'``).
    """
    names = backend_names(kind)
    if name not in BACKENDS[kind]:
        raise BackendNotFoundError(
            f"unknown {kind} backend {name!r}; valid {kind} backends: {', '.join(names)}"
        )
    module_name, _, class_name = BACKENDS[kind][name].partition(":")
    try:
        module = importlib.import_module(module_name)
        for extra_module in REQUIRES.get((kind, name), ()):
            importlib.import_module(extra_module)
    except ModuleNotFoundError as err:
        top = (err.name or "").split(".")[0]
        if top in EXTRAS:
            raise MissingExtraError(
                f"the {kind} backend {name!r} needs {top}, which is not installed; "
                f"install the '{EXTRAS[top]}' extra: pip install 'soccerbot[{EXTRAS[top]}]'"
            ) from err
        raise
    return getattr(module, class_name)


def needs_world(kind: str, name: str) -> bool:
    """Whether the backend ``name`` of ``kind`` moves or renders the pybullet world."""
    return name in WORLD_BACKENDS.get(kind, ())


def create(kind: str, name: str, config: object | None = None, **kwargs):
    """Instantiate a backend; ``config`` is its ``<Class>Config`` (or None for defaults),
    ``kwargs`` go to its constructor (``world=`` for the pybullet backends)."""
    cls = load_backend(kind, name)
    return cls(config, **kwargs) if config is not None else cls(**kwargs)
