"""A rerun recording written to an `.rrd` file atomically, and a screenshot of one in the real
viewer, headless."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Iterator

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from chairs_gen.errors import ChairsGenError
from chairs_gen.files import atomic_path

SCREENSHOT_SIZE = "1600x1000"
# a drawn scene has coloured geometry; a view shot before the recording loaded is the viewer's greys
COLOURFUL_SHARE = 0.002

APPLICATION_ID = "chairs_gen"


@contextlib.contextmanager
def recording(path: str | os.PathLike, blueprint: rrb.Blueprint | None = None) -> Iterator[rr.RecordingStream]:
    """Yield a recording stream saving to `path`; the file appears only when the block succeeds."""
    rec = rr.RecordingStream(APPLICATION_ID)
    with atomic_path(path) as tmp:
        rec.save(tmp, default_blueprint=blueprint)
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        yield rec
        rec.flush()
        rec.disconnect()


def viewer_executable() -> str | None:
    """The rerun viewer of this environment (beside its Python, activated or not), else on PATH."""
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.is_file() else shutil.which("rerun")


def colourful_share(image: np.ndarray) -> float:
    """The share of an (H, W, 3) image's pixels that are saturated (not the viewer's greys)."""
    image = image.astype(np.int16)
    return float(((image.max(-1) - image.min(-1)) > 60).mean())


def screenshot(recording_path: str | os.PathLike, out: str | os.PathLike, size: str = SCREENSHOT_SIZE,
               tries: int = 3, timeout: float = 120.0) -> bool:
    """Render a recording in the real rerun viewer, headless (`--screenshot-to`), into the PNG
    `out` (written whole or not at all). The viewer shoots on its own schedule and on a loaded
    machine can shoot before the recording is drawn: a shot without coloured geometry is taken
    again, up to `tries` times. Returns whether the last shot shows the scene."""
    from PIL import Image

    viewer = viewer_executable()
    if viewer is None:
        raise ChairsGenError("no rerun viewer installed to take the screenshot (pip install rerun-sdk)")
    drawn = False
    for _ in range(tries):
        with atomic_path(out) as tmp:
            try:
                result = subprocess.run([viewer, "--headless", "--window-size", size, "--screenshot-to", str(tmp),
                                         str(recording_path)], capture_output=True, text=True, timeout=timeout)
            except subprocess.TimeoutExpired:
                raise ChairsGenError(f"the viewer took over {timeout:.0f} s to render {recording_path}") from None
            if not tmp.exists() or tmp.stat().st_size == 0:
                last = (result.stderr.strip().splitlines() or ["no output"])[-1]
                raise ChairsGenError(f"the viewer cannot render here; it needs Vulkan (on Debian: apt-get install "
                                     f"libvulkan1 mesa-vulkan-drivers): {last[-200:]}")
            with Image.open(tmp) as image:
                drawn = colourful_share(np.asarray(image.convert("RGB"))) > COLOURFUL_SHARE
        if drawn:
            break
    return drawn
