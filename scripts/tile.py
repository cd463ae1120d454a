"""Tiles images nx x ny times side by side (a periodic render must show no
seam where the copies meet). python3 scripts/tile.py OUT NX NY IN... (needs
numpy and pillow); the inputs go in a row, each tiled."""
import sys

import numpy as np
from PIL import Image

out, nx, ny, inputs = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4:]
tiles = [np.tile(np.array(Image.open(p).convert("L")), (ny, nx)) for p in inputs]
gap = np.full((tiles[0].shape[0], 8), 255, np.uint8)
row = [tiles[0]]
for t in tiles[1:]:
    row += [gap, t]
Image.fromarray(np.concatenate(row, axis=1)).save(out)
