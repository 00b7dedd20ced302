"""Lazy, checked import of MuJoCo with a headless OpenGL backend.

``MUJOCO_GL`` defaults to ``egl`` (Mesa, rendering on the CPU) when the user has
not set it. Because MuJoCo and PyOpenGL fix the backend when they are imported,
the EGL check runs once in a short subprocess before :mod:`mujoco` is imported;
if it fails, OSMesa (Debian ``libosmesa6``) is used instead. The backend chosen,
and why, is reported by :func:`gl_backend` and :func:`gl_fallback_reason`.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from types import ModuleType
from typing import Any

from tograsp.core.errors import BackendUnavailableError, describe

__all__ = ["load_mujoco", "gl_backend", "gl_fallback_reason", "make_renderer"]

logger = logging.getLogger(__name__)

_STATE: dict[str, Any] = {"gl": None, "fallback_reason": None, "chosen": False}

_EGL_PROBE = (
    "import os; os.environ['MUJOCO_GL']='egl'; os.environ['PYOPENGL_PLATFORM']='egl'\n"
    "from mujoco.egl import GLContext\n"
    "c = GLContext(8, 8); c.make_current(); c.free()\n"
)


def _choose_gl() -> None:
    if _STATE["chosen"]:
        return
    _STATE["chosen"] = True
    if "MUJOCO_GL" in os.environ:  # the user's choice is kept as it is
        if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
            os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
        return
    try:
        probe = subprocess.run([sys.executable, "-c", _EGL_PROBE], capture_output=True, text=True, timeout=60,
                               env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
        ok = probe.returncode == 0
        reason = probe.stderr.strip().splitlines()[-1] if probe.stderr.strip() else f"exit {probe.returncode}"
    except (OSError, subprocess.SubprocessError) as exc:
        ok, reason = False, f"{type(exc).__name__}: {exc}"
    backend = "egl" if ok else "osmesa"
    if not ok:
        _STATE["fallback_reason"] = f"EGL context creation failed ({reason})"
        logger.warning("%s; using OSMesa", _STATE["fallback_reason"])
    os.environ["MUJOCO_GL"] = backend
    os.environ["PYOPENGL_PLATFORM"] = backend
    if "mujoco" in sys.modules:
        _rebind_gl_backend()


def _rebind_gl_backend() -> None:
    """MuJoCo was imported before MUJOCO_GL was set: reload its GL-context modules for the chosen backend."""
    import importlib

    try:
        import mujoco
        from mujoco.rendering.classic import gl_context, renderer

        importlib.reload(gl_context)
        importlib.reload(renderer)
        mujoco.Renderer = renderer.Renderer  # type: ignore[attr-defined]
        mujoco.GLContext = gl_context.GLContext  # type: ignore[attr-defined]
    except Exception as exc:  # noqa: BLE001 - reported, then the renderer creation reports the failure
        logger.warning("could not switch MuJoCo's GL backend after import: %s", exc)


def load_mujoco() -> ModuleType:
    """Import and return :mod:`mujoco`, after choosing a headless GL backend.

    Also sets ``OPENBLAS_NUM_THREADS=1`` unless the user set it.

    Raises
    ------
    BackendUnavailableError
        If MuJoCo is not installed.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import importlib.util

    if importlib.util.find_spec("mujoco") is not None:
        _choose_gl()
    if "mujoco" not in sys.modules:
        try:
            import mujoco  # noqa: F401
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise BackendUnavailableError(
                describe("mujoco", "the MuJoCo Python package", f"ImportError: {exc}",
                         "Install the simulator extra: pip install 'tograsp[sim]'.")
            ) from exc
    import mujoco

    return mujoco


def gl_backend() -> str | None:
    """The OpenGL backend of the renderers (``"egl"``, ``"osmesa"``), None before the first renderer."""
    return _STATE["gl"]


def gl_fallback_reason() -> str | None:
    """Why EGL was replaced by OSMesa, None when it was not."""
    return _STATE["fallback_reason"]


def make_renderer(model: Any, height: int, width: int) -> Any:
    """Create a :class:`mujoco.Renderer` of ``height`` x ``width`` pixels on the chosen GL backend.

    Raises
    ------
    BackendUnavailableError
        If no GL context can be created.
    """
    mujoco = load_mujoco()
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:  # noqa: BLE001 - any GL failure is reported the same way
        raise BackendUnavailableError(
            describe("OpenGL context", f"a working MUJOCO_GL={os.environ.get('MUJOCO_GL')} backend",
                     f"{type(exc).__name__}: {exc}",
                     "Install Mesa EGL (libegl1 libgl1-mesa-dri) or OSMesa (libosmesa6), or set MUJOCO_GL.")
        ) from exc
    _STATE["gl"] = os.environ.get("MUJOCO_GL")
    return renderer
