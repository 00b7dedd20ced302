"""Where the learned models' folders are, and how they are loaded (local files only, never a hub).

Every learned backend reads a folder written by ``save_pretrained`` (the model's
``config.json`` and weights, plus its tokenizer's files for the detectors). The folder is
the backend's ``*_dir`` setting; left unset, it is ``<models root>/<default folder>`` where
the models root is ``$TOGRASP_MODELS_DIR`` or ``~/.cache/tograsp/models``
(:func:`default_model_folder`). Loading passes ``local_files_only=True``: nothing is ever
downloaded. How to fill a folder on a machine with internet is in ``docs/learned_backends.md``.

Loaded models are shared within the process per (architecture, folder, device) while some
backend holds them (:func:`load_model`), so ``grounded-sam`` and ``sam-parts`` pointing at one
SAM folder hold one copy of it.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import weakref
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from tograsp.core.errors import BackendUnavailableError, ConfigError, describe
from tograsp.core.registry import module_available

__all__ = [
    "INSTALL_HINT",
    "MODELS_ENV",
    "MODEL_SPECS",
    "ModelSpec",
    "models_root",
    "default_model_folder",
    "resolve_model_folder",
    "require_transformers",
    "check_model_folder",
    "load_model",
    "load_tokenizer",
    "model_folder_status",
    "clear_model_cache",
    "torch_threads",
    "check_common",
    "check_fraction",
    "check_count",
]

logger = logging.getLogger(__name__)

#: How to install what the learned backends need.
INSTALL_HINT = "pip install 'tograsp[models]' (torch and transformers>=4.40)"
#: Environment variable naming the folder that holds the default model folders.
MODELS_ENV = "TOGRASP_MODELS_DIR"


@dataclass(frozen=True)
class ModelSpec:
    """One learned architecture: what it is, where it is looked for by default, what to download.

    Attributes
    ----------
    key : str
        ``"owlv2"``, ``"grounding-dino"`` or ``"sam"``.
    title : str
        Its name in messages.
    model_type : str
        ``config.json``'s ``model_type`` of a folder of this architecture.
    model_class : str
        The ``transformers`` class that loads it.
    folder : str
        Default folder name under the models root.
    hub_id : str
        The checkpoint to download elsewhere and save into the folder.
    needs_tokenizer : bool
        Whether the folder must hold a tokenizer too (the text-prompted detectors).
    """

    key: str
    title: str
    model_type: str
    model_class: str
    folder: str
    hub_id: str
    needs_tokenizer: bool


#: The architectures the learned backends load.
MODEL_SPECS: dict[str, ModelSpec] = {
    "owlv2": ModelSpec("owlv2", "OWLv2", "owlv2", "Owlv2ForObjectDetection", "owlv2-base-patch16-ensemble",
                       "google/owlv2-base-patch16-ensemble", True),
    "grounding-dino": ModelSpec("grounding-dino", "Grounding DINO", "grounding-dino",
                                "GroundingDinoForObjectDetection", "grounding-dino-tiny",
                                "IDEA-Research/grounding-dino-tiny", True),
    "sam": ModelSpec("sam", "SAM", "sam", "SamModel", "sam-vit-base", "facebook/sam-vit-base", False),
}

_LOCK = threading.RLock()
_MODELS: weakref.WeakValueDictionary[tuple[str, str, str], Any] = weakref.WeakValueDictionary()


def models_root(environ: Mapping[str, str] | None = None) -> Path:
    """``$TOGRASP_MODELS_DIR``, or ``~/.cache/tograsp/models``."""
    env = os.environ if environ is None else environ
    value = env.get(MODELS_ENV)
    return Path(value).expanduser() if value else Path("~/.cache/tograsp/models").expanduser()


def default_model_folder(key: str, environ: Mapping[str, str] | None = None) -> Path:
    """The folder a backend reads ``key``'s model from when its ``*_dir`` setting is unset."""
    return models_root(environ) / MODEL_SPECS[key].folder


def resolve_model_folder(key: str, model_dir: str | None) -> Path:
    """``model_dir`` (``~`` expanded), or the default folder of ``key``."""
    return Path(model_dir).expanduser() if model_dir else default_model_folder(key)


def _save_command(spec: ModelSpec, folder: Path) -> str:
    tokenizer = (f"AutoTokenizer.from_pretrained('{spec.hub_id}').save_pretrained('{folder}'); "
                 if spec.needs_tokenizer else "")
    imports = f"{spec.model_class}, AutoTokenizer" if spec.needs_tokenizer else spec.model_class
    return (f"On a machine with internet: python -c \"from transformers import {imports}; "
            f"{spec.model_class}.from_pretrained('{spec.hub_id}').save_pretrained('{folder}'); {tokenizer}\" "
            f"and copy the folder here (see docs/learned_backends.md).")


def require_transformers(what: str) -> None:
    """Raise :class:`BackendUnavailableError` naming the extra to install when torch or transformers is missing."""
    for name in ("torch", "transformers"):
        if not module_available(name):
            raise BackendUnavailableError(describe(what, "torch and transformers installed",
                                                   f"no module named {name!r}", INSTALL_HINT))


def check_model_folder(key: str, model_dir: str | None, setting: str) -> Path:
    """The model folder of ``key``, checked: it exists, holds ``config.json`` of the right ``model_type``.

    Parameters
    ----------
    key : str
        A key of :data:`MODEL_SPECS`.
    model_dir : str or None
        The backend's setting (None: the default folder).
    setting : str
        The setting's name in messages (``"sam_dir"``).

    Raises
    ------
    BackendUnavailableError
        If the folder or its ``config.json`` is missing; the message says what to download and where to put it.
    ConfigError
        If the folder holds another architecture.
    """
    spec = MODEL_SPECS[key]
    folder = resolve_model_folder(key, model_dir)
    where = f"{spec.title} weights ({setting}={str(folder)!r}" + ("" if model_dir else f", the default under "
                                                                  f"${MODELS_ENV} or ~/.cache/tograsp/models") + ")"
    if not folder.is_dir():
        raise BackendUnavailableError(describe(where, f"a folder saved with save_pretrained from {spec.hub_id}",
                                               "no such folder", _save_command(spec, folder)))
    config_file = folder / "config.json"
    if not config_file.is_file():
        raise BackendUnavailableError(describe(where, "config.json and the weights written by save_pretrained",
                                               f"a folder without config.json ({len(list(folder.iterdir()))} entries)",
                                               _save_command(spec, folder)))
    try:
        model_type = json.loads(config_file.read_text()).get("model_type")
    except (OSError, ValueError, AttributeError) as exc:
        raise ConfigError(describe(f"{config_file}", "a JSON object written by save_pretrained", exc)) from exc
    if model_type != spec.model_type:
        raise ConfigError(describe(f"{setting}={str(folder)!r}", f"a {spec.title} folder (model_type "
                                   f"{spec.model_type!r})", f"model_type {model_type!r}",
                                   f"Point {setting} at a folder saved from {spec.hub_id} or a model of its type."))
    return folder


def load_model(key: str, model_dir: str | None, device: str, setting: str) -> Any:
    """The ``transformers`` model of ``key`` from its local folder, in eval mode on ``device``.

    Shared per (architecture, resolved folder, device) while a backend holds it.

    Raises
    ------
    BackendUnavailableError
        Without torch or transformers (the extra to install), or without the folder (what to download).
    ConfigError
        For a folder of another architecture, or one that transformers cannot read.
    """
    spec = MODEL_SPECS[key]
    require_transformers(f"the {spec.title} backend")
    folder = check_model_folder(key, model_dir, setting)
    cache_key = (spec.model_class, str(folder.resolve()), device)
    with _LOCK:
        model = _MODELS.get(cache_key)
        if model is not None:
            return model
        import transformers

        factory = getattr(transformers, spec.model_class)
        try:
            model = factory.from_pretrained(str(folder), local_files_only=True)
        except (OSError, ValueError, RuntimeError, KeyError) as exc:  # unreadable or mismatched weights
            raise ConfigError(describe(f"{spec.title} weights in {str(folder)!r}",
                                       "a folder transformers can load with local_files_only=True", exc,
                                       _save_command(spec, folder))) from exc
        model = model.to(device).eval()
        _MODELS[cache_key] = model
    logger.info("loaded %s from %s on %s", spec.title, folder, device)
    return model


def load_tokenizer(key: str, model_dir: str | None, setting: str) -> Any:
    """The tokenizer saved in ``key``'s folder (``AutoTokenizer``, local files only; no processor, no torchvision).

    Raises
    ------
    BackendUnavailableError
        As :func:`load_model`, and when the folder holds no tokenizer.
    """
    spec = MODEL_SPECS[key]
    require_transformers(f"the {spec.title} backend")
    folder = check_model_folder(key, model_dir, setting)
    from transformers import AutoTokenizer

    try:
        return AutoTokenizer.from_pretrained(str(folder), local_files_only=True)
    except (OSError, ValueError, TypeError, KeyError) as exc:
        raise BackendUnavailableError(describe(f"{spec.title} tokenizer in {str(folder)!r}",
                                               "the tokenizer files written by the tokenizer's save_pretrained",
                                               exc, _save_command(spec, folder))) from exc


def _version(distribution: str) -> str | None:
    try:
        return version(distribution)
    except PackageNotFoundError:
        return None


def model_folder_status(model_dirs: dict[str, str | None] | None = None,
                        environ: Mapping[str, str] | None = None) -> dict[str, Any]:
    """What ``tograsp doctor`` reports about the learned backends, without importing torch or transformers.

    Parameters
    ----------
    model_dirs : dict of str to str or None, optional
        Folders to check per key of :data:`MODEL_SPECS` (default: the default folders).
    environ : mapping, optional
        Environment to read ``$TOGRASP_MODELS_DIR`` from (default: this process's).

    Returns
    -------
    dict
        ``available`` (torch and transformers installed), ``missing``, ``versions``,
        ``install``, ``models_root``, ``env``, and per model key: ``folder``, ``exists``,
        ``config`` (``config.json`` present), ``model_type`` (read from it, or None),
        ``ready`` (folder of the right type and the packages installed), ``hub_id``.
    """
    dirs = model_dirs or {}
    missing = [name for name in ("torch", "transformers") if not module_available(name)]
    models: dict[str, Any] = {}
    for key, spec in MODEL_SPECS.items():
        given = dirs.get(key)
        folder = Path(given).expanduser() if given else default_model_folder(key, environ)
        config_file = folder / "config.json"
        model_type = None
        if config_file.is_file():
            try:
                model_type = json.loads(config_file.read_text()).get("model_type")
            except (OSError, ValueError, AttributeError):
                model_type = None
        models[key] = {"title": spec.title, "folder": str(folder), "exists": folder.is_dir(),
                       "config": config_file.is_file(), "model_type": model_type,
                       "ready": not missing and model_type == spec.model_type, "hub_id": spec.hub_id}
    return {"available": not missing, "missing": missing,
            "versions": {name: _version(name) for name in ("torch", "transformers", "tokenizers")},
            "install": INSTALL_HINT, "models_root": str(models_root(environ)), "env": MODELS_ENV, "models": models}


def clear_model_cache() -> None:
    """Forget the shared models (backends that hold one keep it); for tests."""
    with _LOCK:
        _MODELS.clear()


@contextmanager
def torch_threads(num_threads: int | None) -> Iterator[None]:
    """Run the block with ``num_threads`` torch intra-op threads (restored afterwards); None leaves torch's."""
    import torch

    if num_threads is None:
        with torch.inference_mode():
            yield
        return
    previous = torch.get_num_threads()
    torch.set_num_threads(num_threads)
    try:
        with torch.inference_mode():
            yield
    finally:
        torch.set_num_threads(previous)


def check_common(device: str, num_threads: int | None, owner: str) -> None:
    """Check the ``device`` and ``num_threads`` settings every learned backend has."""
    if not isinstance(device, str) or not device.strip():
        raise ConfigError(describe(f"{owner}.device", "a torch device string such as 'cpu' or 'cuda:0'", repr(device)))
    if num_threads is not None and (isinstance(num_threads, bool) or not isinstance(num_threads, int)
                                    or num_threads < 1):
        raise ConfigError(describe(f"{owner}.num_threads", "a positive integer or None", repr(num_threads)))


def check_fraction(value: float, name: str, low_open: bool = False) -> None:
    """Check a threshold in [0, 1] (or (0, 1] with ``low_open``)."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and (0.0 < value if low_open else
                                                                              0.0 <= value) and value <= 1.0
    if not ok:
        raise ConfigError(describe(name, "a number in (0, 1]" if low_open else "a number in [0, 1]", repr(value)))


def check_count(value: int, name: str, low: int = 1) -> None:
    """Check an integer setting ``>= low``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(describe(name, f"an integer >= {low}", repr(value)))
