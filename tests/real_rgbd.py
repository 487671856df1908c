"""Real RGB-D folders in their real layouts (TUM, NAME.rgb.png + NAME.depth.png), written with OpenCV, for the
tests of models/depth/real/."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

W, H = 64, 48
INTR = "intrinsics=60,60,31.5,23.5"


def rgb_image(k: int) -> np.ndarray:
    """A distinct RGB image per k (a horizontal ramp in red, k in green, a vertical ramp in blue)."""
    img = np.zeros((H, W, 3), np.uint8)
    img[..., 0] = np.linspace(0, 255, W, dtype=np.uint8)[None, :]
    img[..., 1] = 10 * k
    img[..., 2] = np.linspace(0, 255, H, dtype=np.uint8)[:, None]
    return img


def raw_depth(k: int, units_per_m: float) -> np.ndarray:
    """(1 + k) metres everywhere, with the sensor's invalid codes in the first row: 0, 65535 and 12 m."""
    raw = np.full((H, W), round((1.0 + k) * units_per_m), np.uint16)
    raw[0, 0], raw[0, 1], raw[0, 2] = 0, 65535, round(12.0 * units_per_m)
    return raw


def write_rgb(path: Path, rgb: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def write_depth(path: Path, raw: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), raw)


def write_tum(root: Path, n: int = 3, units_per_m: float = 5000.0, lists: bool = False,
              depth_offset_s: float = 0.004) -> Path:
    """A TUM folder: rgb/ and depth/ PNGs and associations.txt, or (``lists``) rgb.txt + depth.txt whose depth
    stamps lag by ``depth_offset_s``."""
    rgb_lines, depth_lines, assoc = ["# colour images", "# timestamp filename"], ["# depth maps"], []
    for k in range(n):
        t, td = 1628069033.5 + 0.1 * k, 1628069033.5 + 0.1 * k + depth_offset_s
        write_rgb(root / "rgb" / f"{t:.6f}.png", rgb_image(k))
        write_depth(root / "depth" / f"{td:.6f}.png", raw_depth(k, units_per_m))
        rgb_lines.append(f"{t:.6f} rgb/{t:.6f}.png")
        depth_lines.append(f"{td:.6f} depth/{td:.6f}.png")
        assoc.append(f"{t:.6f} rgb/{t:.6f}.png {td:.6f} depth/{td:.6f}.png")
    if lists:
        (root / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
        (root / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    else:
        (root / "associations.txt").write_text("\n".join(assoc) + "\n")
    return root


def write_pairs(root: Path, names: tuple[str, ...] = ("a", "b")) -> Path:
    """A pairs folder: NAME.rgb.png + NAME.depth.png in millimetres."""
    for k, name in enumerate(names):
        write_rgb(root / f"{name}.rgb.png", rgb_image(k))
        write_depth(root / f"{name}.depth.png", raw_depth(k, 1000.0))
    return root
