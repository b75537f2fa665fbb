"""The environment the hub libraries read: offline mode, the hub endpoint and cache, library versions.

Offline mode is decided before any hub library is imported and re-read at every call:
``HF_HUB_OFFLINE`` / ``TRANSFORMERS_OFFLINE`` in the environment, the ``local_files_only``
argument, or an already-imported ``huggingface_hub`` that was started offline.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.metadata
import os
import sys
from pathlib import Path
from typing import Iterator, Sequence

_TRUE = {"1", "on", "yes", "true"}


def offline_requested(local_files_only: bool | None = None) -> bool:
    """Whether the network is off limits for this call.

    ``local_files_only`` wins when given; otherwise ``HF_HUB_OFFLINE`` / ``TRANSFORMERS_OFFLINE``
    as they are now, or an already-imported ``huggingface_hub`` that read them at its import.
    """
    if local_files_only is not None:
        return bool(local_files_only)
    for name in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE"):
        if os.environ.get(name, "").strip().lower() in _TRUE:
            return True
    constants = sys.modules.get("huggingface_hub.constants")
    return bool(getattr(constants, "HF_HUB_OFFLINE", False))


PICKLE_WEIGHTS_VARIABLE = "SKETCHMOTION_ALLOW_PICKLE_WEIGHTS"
"""Set to ``1`` to load a model part that has only ``.bin`` (pickle) weights; without it only
safetensors are read (:func:`~.loading.weights_format`)."""


def pickle_weights_allowed() -> bool:
    """Whether the user opted in to ``.bin`` weights (:data:`PICKLE_WEIGHTS_VARIABLE`, read at every call)."""
    return os.environ.get(PICKLE_WEIGHTS_VARIABLE, "").strip().lower() in _TRUE


def hub_endpoint() -> str:
    """The hub's base URL: ``HF_ENDPOINT`` (mirrors, private hubs) or ``https://huggingface.co``."""
    return (os.environ.get("HF_ENDPOINT") or "https://huggingface.co").rstrip("/")


def probe_hub(endpoint: str | None = None, timeout: float = 3.0) -> str | None:
    """``None`` when the hub answers an HTTP request within ``timeout`` seconds, else why not.

    Any HTTP status counts as reachable (the download reports the status itself); proxies from the
    environment are honoured (urllib reads ``HTTPS_PROXY``/``NO_PROXY``). Without this probe a
    machine with no network waits ~25 s in huggingface_hub's own retries before failing.
    """
    import urllib.error
    import urllib.request

    url = endpoint or hub_endpoint()
    request = urllib.request.Request(url, method="HEAD", headers={"User-Agent": "sketchmotion"})
    try:
        with urllib.request.urlopen(request, timeout=timeout):
            return None
    except urllib.error.HTTPError:
        return None
    except (urllib.error.URLError, OSError, ValueError) as exc:
        reason = getattr(exc, "reason", exc)
        return f"{url} is unreachable ({reason})"


def hub_cache_dir() -> Path:
    """The Hugging Face hub cache folder, from the environment as it is now.

    Same precedence as ``huggingface_hub``: ``HF_HUB_CACHE``, ``HUGGINGFACE_HUB_CACHE``,
    ``HF_HOME``/hub, ``XDG_CACHE_HOME``/huggingface/hub, ``~/.cache/huggingface/hub``.
    """
    for name in ("HF_HUB_CACHE", "HUGGINGFACE_HUB_CACHE"):
        if os.environ.get(name):
            return Path(os.path.expandvars(os.environ[name])).expanduser()
    home = os.environ.get("HF_HOME") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "huggingface"
    )
    return Path(os.path.expandvars(home)).expanduser() / "hub"


def library_versions(names: Sequence[str] = ("torch", "diffusers", "transformers", "huggingface_hub", "kornia")) -> dict[str, str | None]:
    """Installed versions (None when missing) of ``names``; by default the libraries whose behaviour
    the scores and gradients depend on."""
    versions: dict[str, str | None] = {}
    for name in names:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return versions


@contextlib.contextmanager
def quiet_progress_bars() -> Iterator[None]:
    """Hide diffusers' and transformers' per-file progress bars while loading or saving tiny files.

    Only the bars: warnings (e.g. weights that were not initialised) still show. Download bars
    are not affected. The previous state is restored.
    """
    modules = []
    for name in ("diffusers.utils.logging", "transformers.utils.logging"):
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        if module.is_progress_bar_enabled():
            module.disable_progress_bar()
            modules.append(module)
    try:
        yield
    finally:
        for module in modules:
            module.enable_progress_bar()

