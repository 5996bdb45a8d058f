#!/usr/bin/env python3
"""Render the WAM (lab mount, "right" rest posture) with the table in viser and save a screenshot.

Uses the system Chromium headless (``/usr/bin/chromium``) through the Python
``playwright`` package, as described in ``shared/browser-testing.md``; no
browser download. Output: ``docs/img/robot.png``::

    .venv/bin/python robots/wam7/render_screenshot.py [--out docs/img/robot.png] [--posture rest_right]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import viser

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


def build_scene(
    server: viser.ViserServer,
    posture: str = "rest_right",
    camera: tuple[float, float, float] = (-1.9, 1.25, -0.25),
    look_at: tuple[float, float, float] = (-0.3, -0.75, -0.62),
) -> None:
    """Robot (lab mount) + table + floor grid + lights, camera framed on the arm."""
    import numpy as np
    from viser.extras import ViserUrdf

    from app.robots import Table, add_table, get_robot

    robot = get_robot("wam7", mount="lab")
    server.scene.configure_environment_map(None)
    server.scene.set_up_direction("+z")
    server.scene.add_light_ambient("/lights/ambient", intensity=0.9)
    for light, intensity, position in (("key", 2.0, (-2.5, 2.0, 2.0)), ("fill", 0.9, (2.0, -1.0, 0.5)),
                                       ("top", 0.8, (0.0, 0.0, 3.0))):
        server.scene.add_light_directional(f"/lights/{light}", intensity=intensity, position=position,
                                           wxyz=_look_wxyz(position))
    server.scene.add_frame("/robot", show_axes=False)
    viz = ViserUrdf(server, robot.urdf, root_node_name="/robot")
    if posture not in robot.postures:
        raise SystemExit(f"unknown posture {posture!r}; choose from {', '.join(robot.postures)}")
    q = robot.postures[posture]
    viz.update_cfg(robot.urdf_cfg(q))
    table = Table.for_mount("lab")
    add_table(server.scene, table)
    server.scene.add_grid("/floor", width=6.0, height=7.0, position=(0.0, -1.9, table.floor_z),
                          cell_size=0.5, section_size=1.0, plane="xy")
    # a mounting plate above the hanging arm (display only)
    server.scene.add_box("/mount_plate", dimensions=(0.5, 0.4, 0.03), position=(-0.0, 0.0, 0.015),
                         color=(90, 90, 95))
    server.initial_camera.position = camera
    server.initial_camera.look_at = look_at
    server.initial_camera.up = (0.0, 0.0, 1.0)
    server.initial_camera.fov = 45.0 * np.pi / 180.0
    # the screenshot is of the scene, not the controls
    server.gui.configure_theme(show_logo=False, show_share_button=False)
    server.gui.main_panel.minimize()


def _look_wxyz(position: tuple[float, float, float]) -> tuple[float, float, float, float]:
    """Orientation whose local +z points from ``position`` to the origin (for a directional light)."""
    import numpy as np
    import viser.transforms as tf

    p = np.asarray(position, dtype=float)
    z = -p / np.linalg.norm(p)  # direction the light points
    x = np.cross([0.0, 0.0, 1.0], z)
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(z, x)
    return tuple(tf.SO3.from_matrix(np.column_stack([x, y, z])).wxyz)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "img" / "robot.png")
    parser.add_argument("--posture", default="rest_right")
    parser.add_argument("--width", type=int, default=1200)
    parser.add_argument("--height", type=int, default=800)
    parser.add_argument("--camera", type=float, nargs=3, default=(-1.9, 1.25, -0.25), help="camera position, SL world, m")
    parser.add_argument("--look-at", type=float, nargs=3, default=(-0.3, -0.75, -0.62), help="camera target, m")
    parser.add_argument("--wait", type=float, default=6.0, help="seconds to let the scene render")
    args = parser.parse_args(argv)
    if not Path(CHROMIUM).exists():
        print(f"{CHROMIUM} not found: install Chromium (apt-get install chromium)", file=sys.stderr)
        return 2

    import viser
    from playwright.sync_api import sync_playwright

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        build_scene(server, args.posture, tuple(args.camera), tuple(args.look_at))
        url = f"http://127.0.0.1:{server.get_port()}/"
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
            page = browser.new_context(viewport={"width": args.width, "height": args.height}).new_page()
            page.goto(url)
            page.locator("canvas").first.wait_for(timeout=30_000)
            time.sleep(args.wait)
            # dismiss the "Software WebGL rendering detected" toast
            for button in page.locator(".mantine-Notification-root button").all():
                button.click()
            time.sleep(0.5)
            # leave out the minimised control-panel pill at the top
            top = 64
            page.screenshot(path=str(args.out),
                            clip={"x": 0, "y": top, "width": args.width, "height": args.height - top})
            browser.close()
        print(f"wrote {args.out}")
    finally:
        server.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
