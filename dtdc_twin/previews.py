"""Render each model's ``preview.png`` with MuJoCo's offscreen renderer.

The picture is what MuJoCo's viewer shows when it opens ``scene.xml``: the model at qpos0
(its ``home`` pose), seen from the default free camera (the scene's ``<statistic>`` centre
and extent, the ``<visual><global>`` azimuth and elevation).

    python -m dtdc_twin.previews [--out DIR]

writes ``<DIR>/<model>/preview.png`` for every ``models/<model>/scene.xml`` (default DIR: the
models folder itself). It needs an OpenGL backend: MUJOCO_GL unset or ``disable`` is taken
as ``egl`` (headless); ``glfw`` needs a display.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from dtdc_twin.output import atomic_path
from dtdc_twin.paths import MODELS_DIR

#: Preview size [pixels]: MuJoCo's default offscreen buffer.
WIDTH, HEIGHT = 640, 480


def scenes(models: Path = MODELS_DIR) -> list[Path]:
    """Every ``<model>/scene.xml`` under ``models``, sorted."""
    return sorted(models.glob("*/scene.xml"))


def render(scene: Path, out: Path) -> None:
    """Render ``scene`` at qpos0 from the default free camera into the PNG ``out``."""
    import matplotlib.image
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(scene))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    camera = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, camera)
    with mujoco.Renderer(model, HEIGHT, WIDTH) as renderer:
        renderer.update_scene(data, camera)
        pixels = renderer.render()
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        matplotlib.image.imsave(tmp, pixels, format="png")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dtdc_twin.previews", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=MODELS_DIR,
                        help="folder for <model>/preview.png (default: %(default)s)")
    args = parser.parse_args(argv)
    if os.environ.get("MUJOCO_GL", "disable") == "disable":
        os.environ["MUJOCO_GL"] = "egl"  # before mujoco is imported (in render)
    for scene in scenes():
        out = args.out / scene.parent.name / "preview.png"
        render(scene, out)
        print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
