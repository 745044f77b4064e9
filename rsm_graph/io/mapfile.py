"""ROS map_server maps: a binary PGM (P5) image plus a YAML description, written and read back.

Trinary values as ``map_saver`` writes them: 0 occupied (black), 254 free (white), 205 unknown. With
``negate: 0`` map_server reads p = (255 − value) / 255: occupied when p > occupied_thresh (0 → 1.0),
free when p < free_thresh (254 → 0.004), unknown in between (205 → 0.196, just above free_thresh).
Image row 0 is the top of the map (largest y); ``origin`` is the world pose of the lower-left pixel.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import atomic_write, write_bytes
from ..errors import InputError
from .occupancy import OccupancyGrid

OCCUPIED, FREE, UNKNOWN = 0, 254, 205
OCCUPIED_THRESH, FREE_THRESH = 0.65, 0.196


@dataclass(frozen=True, eq=False)
class MapFile:
    image: np.ndarray          # (H, W) uint8, row 0 = top of the map
    resolution: float
    origin: tuple[float, float, float]
    occupied_thresh: float
    free_thresh: float
    negate: int
    image_path: Path

    def occupancy(self) -> np.ndarray:
        """(H, W) int8 with row 0 at the *bottom* (like OccupancyGrid): 1 occupied, 0 free, -1 unknown."""
        v = self.image.astype(float)
        p = v / 255.0 if self.negate else (255.0 - v) / 255.0
        out = np.full(self.image.shape, -1, dtype=np.int8)
        out[p > self.occupied_thresh] = 1
        out[p < self.free_thresh] = 0
        return out[::-1]


def grid_image(grid: OccupancyGrid) -> np.ndarray:
    tri = grid.trinary()
    img = np.full(tri.shape, UNKNOWN, dtype=np.uint8)
    img[tri == 1] = OCCUPIED
    img[tri == 0] = FREE
    return img[::-1].copy()  # PGM rows run top (max y) to bottom


def pgm_bytes(image: np.ndarray, comment: str = "rsm_graph occupancy grid") -> bytes:
    h, w = image.shape
    return f"P5\n# {comment}\n{w} {h}\n255\n".encode("ascii") + np.ascontiguousarray(image, dtype=np.uint8).tobytes()


def write_map(grid: OccupancyGrid, pgm_path: str | os.PathLike, yaml_path: str | os.PathLike,
              occupied_thresh: float = OCCUPIED_THRESH, free_thresh: float = FREE_THRESH) -> None:
    """Write the grid as map_server PGM + YAML (each atomically; the YAML names the PGM relative to itself).

    Cells are classified by :meth:`OccupancyGrid.trinary`; the YAML thresholds tell map_server how to read
    the pixel values back (the defaults are map_saver's, which read 0/205/254 as occupied/unknown/free)."""
    pgm_path, yaml_path = Path(pgm_path), Path(yaml_path)
    write_bytes(pgm_path, pgm_bytes(grid_image(grid)))
    try:
        image_ref = os.path.relpath(pgm_path.absolute(), yaml_path.absolute().parent)
    except ValueError:  # different drives (Windows)
        image_ref = str(pgm_path.absolute())
    text = (f"image: {image_ref}\n"
            f"resolution: {grid.resolution!r}\n"
            f"origin: [{grid.origin[0]!r}, {grid.origin[1]!r}, 0.0]\n"
            f"negate: 0\n"
            f"occupied_thresh: {occupied_thresh!r}\n"
            f"free_thresh: {free_thresh!r}\n"
            f"mode: trinary\n")
    with atomic_write(yaml_path, "w", encoding="utf-8") as fh:
        fh.write(text)


def read_pgm(path: str | os.PathLike) -> np.ndarray:
    """Read a binary PGM (P5, maxval ≤ 255) → (H, W) uint8."""
    p = Path(path)
    if not p.exists():
        raise InputError(p, "no such file")
    data = p.read_bytes()
    tokens, pos = [], 0
    while len(tokens) < 4:
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.find(b"\n", pos)
            if pos < 0:
                break
            continue
        end = pos
        while end < len(data) and not data[end:end + 1].isspace():
            end += 1
        if end == pos:
            break
        tokens.append(data[pos:end])
        pos = end
    if len(tokens) < 4 or tokens[0] != b"P5":
        raise InputError(p, "not a binary PGM (P5) image")
    try:
        w, h, maxval = int(tokens[1]), int(tokens[2]), int(tokens[3])
    except ValueError:
        raise InputError(p, "PGM header has a non-integer size or maxval") from None
    if maxval > 255:
        raise InputError(p, f"16-bit PGM (maxval {maxval}) not supported")
    body = data[pos + 1:pos + 1 + w * h]
    if len(body) != w * h:
        raise InputError(p, f"PGM body has {len(body)} bytes, expected {w}x{h} = {w * h}")
    return np.frombuffer(body, dtype=np.uint8).reshape(h, w)


def read_map(yaml_path: str | os.PathLike) -> MapFile:
    """Read a map_server YAML and the image it names."""
    import yaml

    yp = Path(yaml_path)
    if not yp.exists():
        raise InputError(yp, "no such file")
    try:
        meta = yaml.safe_load(yp.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise InputError(yp, f"invalid YAML: {exc}".replace("\n", " ")) from None
    if not isinstance(meta, dict):
        raise InputError(yp, "expected a mapping with image, resolution, origin, ...")
    missing = [k for k in ("image", "resolution", "origin") if k not in meta]
    if missing:
        raise InputError(yp, f"missing key(s): {', '.join(missing)}")
    origin = meta["origin"]
    if not (isinstance(origin, list) and len(origin) == 3):
        raise InputError(yp, f"origin must be [x, y, yaw], got {origin!r}")
    img_path = Path(meta["image"])
    if not img_path.is_absolute():
        img_path = yp.parent / img_path
    return MapFile(read_pgm(img_path), float(meta["resolution"]), tuple(float(v) for v in origin),
                   float(meta.get("occupied_thresh", OCCUPIED_THRESH)), float(meta.get("free_thresh", FREE_THRESH)),
                   int(meta.get("negate", 0)), img_path)
