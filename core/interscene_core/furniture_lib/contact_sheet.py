"""A PNG grid of the library: one MuJoCo offscreen render per item, labelled id / category / split.

Each tile shows the item alone on a floor, seen from its front-left (the object faces +x) and
above, with the sit target as a red ball and the lie target as a blue one. With
``show_hulls`` the convex collision hulls are drawn (translucent red) instead of hidden.
Offscreen rendering needs a GL context: without a display set ``MUJOCO_GL=egl`` (env.sh does)
before mujoco is first imported.

Run: ``python -m interscene_core.furniture_lib.contact_sheet [--library-dir D] [--out F] [--hulls]``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from ..scene.compiler import CATEGORY_RGBA, DEFAULT_RGBA, PART_RGBA, look_at_quat
from .library import SPLITS, FurnitureLibrary, default_library_dir
from .mesh_geometry import MeshFurnitureGeometry, add_mesh_geoms

TILE_PIXELS = 240
VIEW_AZIMUTH_DEG, VIEW_ELEVATION_DEG, CAMERA_FOVY_DEG = 35.0, 25.0, 40.0
TARGET_RGBA = {"sit_target": (0.9, 0.1, 0.1, 1.0), "lie_target": (0.1, 0.3, 0.9, 1.0)}


def item_model(geometry, category: str, show_hulls: bool = False, pixels: int = TILE_PIXELS):
    """A MuJoCo model of one item on a floor with a light and camera ``view`` framing it."""
    import mujoco

    spec = mujoco.MjSpec()
    spec.visual.global_.offwidth = spec.visual.global_.offheight = pixels
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=(0.95, 0.95, 0.97), rgb2=(0.75, 0.78, 0.82), width=64, height=64)
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=(5.0, 5.0, 0.1),
                            rgba=(0.85, 0.85, 0.82, 1.0))
    spec.worldbody.add_light(name="key", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=(0.0, 0.0, 4.0),
                             dir=(-0.4, -0.3, -1.0), diffuse=(0.7, 0.7, 0.7), ambient=(0.35, 0.35, 0.35),
                             castshadow=False)
    body = spec.worldbody.add_body(name="item")
    if isinstance(geometry, MeshFurnitureGeometry):
        add_mesh_geoms(spec, body, "item", geometry, show_hulls=show_hulls)
    for part in geometry.parts:
        rgba = PART_RGBA.get(part.name, CATEGORY_RGBA.get(category, DEFAULT_RGBA))
        body.add_geom(name=f"item/{part.name}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=part.center,
                      size=part.half_size, rgba=rgba)
    for key, rgba in TARGET_RGBA.items():
        point = getattr(geometry, key)
        if point is not None:
            spec.worldbody.add_geom(name=key, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=(0.03, 0, 0), pos=point,
                                    rgba=rgba, contype=0, conaffinity=0)
    lo, hi = geometry.bbox_min, geometry.bbox_max
    centre, radius = (lo + hi) / 2, float(np.linalg.norm(hi - lo)) / 2
    distance = 1.1 * radius / math.sin(math.radians(CAMERA_FOVY_DEG) / 2)
    az, el = math.radians(VIEW_AZIMUTH_DEG), math.radians(VIEW_ELEVATION_DEG)
    eye = centre + distance * np.array([math.cos(az) * math.cos(el), math.sin(az) * math.cos(el), math.sin(el)])
    spec.worldbody.add_camera(name="view", pos=eye, quat=look_at_quat(eye, centre), fovy=CAMERA_FOVY_DEG)
    return spec.compile()


def render_item(geometry, category: str, show_hulls: bool = False, pixels: int = TILE_PIXELS) -> np.ndarray:
    """(pixels, pixels, 3) uint8 image of one item."""
    import mujoco

    model = item_model(geometry, category, show_hulls, pixels)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    options = mujoco.MjvOption()
    if show_hulls:
        options.geomgroup[:] = 1
    with mujoco.Renderer(model, pixels, pixels) as renderer:
        renderer.update_scene(data, camera="view", scene_option=options)
        return renderer.render().copy()


def write_contact_sheet(library: FurnitureLibrary, out_path: str | Path, columns: int = 12,
                        show_hulls: bool = False, item_ids: list[str] | None = None) -> Path:
    """Render every item (or ``item_ids``) into a labelled grid PNG at ``out_path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ids = item_ids if item_ids is not None else sorted(
        library.ids(), key=lambda i: (library.item(i)["category"], SPLITS.index(library.item(i)["split"]), i))
    rows = max(1, math.ceil(len(ids) / columns))
    figure, axes = plt.subplots(rows, columns, figsize=(columns * 1.6, rows * 1.85), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, item_id in zip(axes.ravel(), ids):
        item = library.item(item_id)
        ax.imshow(render_item(library.geometry(item_id), item["category"], show_hulls))
        seat = item.get("seat_height")
        ax.set_title(f"{item_id}\n{item['category']} / {item['split']}" + (f" / {seat:.2f} m" if seat else ""),
                     fontsize=5.5)
    figure.tight_layout(pad=0.3)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out_path, dpi=150)
    plt.close(figure)
    return out_path


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--library-dir", type=Path, default=None, help="library directory (default data/furniture)")
    parser.add_argument("--out", type=Path, default=None, help="PNG path (default <library>/contact_sheet.png)")
    parser.add_argument("--hulls", action="store_true", help="draw the collision hulls")
    parser.add_argument("--ids", nargs="*", default=None, help="only these item ids")
    args = parser.parse_args(argv)
    library = FurnitureLibrary(args.library_dir or default_library_dir())
    out = args.out or library.library_dir / ("contact_sheet_hulls.png" if args.hulls else "contact_sheet.png")
    print(write_contact_sheet(library, out, show_hulls=args.hulls, item_ids=args.ids))


if __name__ == "__main__":
    main()
