"""The ManiSkill3 backend (``world.backend=maniskill3``): the paper's simulation platform (SAPIEN 3),
beside the embedded PyBullet world. Optional: the extra ``atap[maniskill]`` (requirements-maniskill.lock)
and a Vulkan driver for SAPIEN's renderer (docs/maniskill.md).
"""

from __future__ import annotations

from atap.errors import MissingDependencyError

#: What to run when the extra is missing (also printed by scripts/setup.sh).
INSTALL_HINT = ("install the extra: `.venv/bin/python -m pip install -r requirements-maniskill.lock` (or "
                "`ATAP_EXTRAS=1 make setup`), and give SAPIEN a Vulkan driver: on Debian 12, as root, add the "
                "bookworm-backports suite and `apt-get install -t bookworm-backports mesa-vulkan-drivers` "
                "(Mesa >= 24.3 lavapipe; docs/maniskill.md)")


def require_maniskill() -> None:
    """Raise MissingDependencyError naming the extra and the Mesa step when ManiSkill3 / SAPIEN is missing."""
    try:
        import mani_skill  # noqa: F401
        import sapien  # noqa: F401
    except ImportError as exc:
        raise MissingDependencyError(f"world.backend=maniskill3 needs ManiSkill3 and SAPIEN ({exc}); "
                                     + INSTALL_HINT) from exc


def vulkan_error(exc: Exception) -> Exception:
    """The error to raise when building the ManiSkill3 scene failed: a MissingDependencyError quoting
    SAPIEN and saying how to install lavapipe when no Vulkan device was found, else ``exc`` itself."""
    text = str(exc)
    if "rendering device" in text.lower() or "vulkan" in text.lower():
        return MissingDependencyError(f"SAPIEN found no Vulkan device: {text!r}. SAPIEN's renderer needs "
                                      "VK_KHR_external_semaphore_fd (Mesa >= 24.3 lavapipe on the CPU); "
                                      + INSTALL_HINT)
    return exc
