"""Where the vehicles' MJCF templates are: ``mjcf/<vehicle>/`` at the top of the repository, installed as the
package ``mjcf`` (``scene.xml`` the vehicle on its posts, which includes the vehicle's own model)."""

from __future__ import annotations

import importlib.resources
from pathlib import Path


def mjcf_path(name: str) -> Path:
    """A file of the MJCF templates (``mjcf/`` at the top of the repository, installed as the package ``mjcf``)."""
    return Path(str(importlib.resources.files("mjcf") / name))
