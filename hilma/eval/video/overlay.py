"""What is burnt into a video frame besides the scene: a text band above it and an optional inset image."""

from __future__ import annotations

from functools import lru_cache
from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont

BAND_RGB = (24, 26, 30)
TEXT_RGB = (240, 240, 240)
PAD_PX = 4


@lru_cache(maxsize=8)
def _font(size_px: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    return ImageFont.load_default(size=size_px)


def font_px(width: int) -> int:
    """[choice] Text size from the frame width: about 80 characters fit a line, readable at 640 px."""
    return max(10, round(width / 40))


def band_height(width: int, lines: int) -> int:
    """Pixel height of a band holding `lines` text lines (even, as H.264's 4:2:0 frames need)."""
    if lines <= 0:
        return 0
    h = lines * round(font_px(width) * 1.3) + 2 * PAD_PX
    return h + h % 2


def _fit(draw: ImageDraw.ImageDraw, text: str, font, width: int) -> str:
    """The text, cut with an ellipsis where it would run past the band's right edge."""
    if draw.textlength(text, font=font) <= width:
        return text
    while text and draw.textlength(text + "...", font=font) > width:
        text = text[:-1]
    return text + "..."


def text_band(width: int, height: int, lines: Sequence[str]) -> np.ndarray:
    """An RGB band (height, width, 3) with one text line per entry, top to bottom."""
    image = Image.new("RGB", (width, height), BAND_RGB)
    draw = ImageDraw.Draw(image)
    font = _font(font_px(width))
    step = round(font_px(width) * 1.3)
    for k, line in enumerate(lines):
        draw.text((PAD_PX + 2, PAD_PX + k * step), _fit(draw, line, font, width - 2 * PAD_PX - 2), fill=TEXT_RGB,
                  font=font)
    return np.asarray(image)


def paste_inset(scene: np.ndarray, inset: np.ndarray, max_fraction: float = 1 / 3) -> np.ndarray:
    """`scene` with `inset` (an RGB image, or a 2-D array such as a depth image, shown grey from its own range)
    in its top right corner, scaled to at most `max_fraction` of the scene's width and height, framed white."""
    img = np.asarray(inset)
    if img.ndim == 2:
        finite = np.isfinite(img)
        lo, hi = (float(img[finite].min()), float(img[finite].max())) if finite.any() else (0.0, 1.0)
        grey = np.where(finite, (img - lo) / (hi - lo if hi > lo else 1.0), 0.0)
        img = np.repeat((grey * 255).astype(np.uint8)[..., None], 3, axis=2)
    h, w = scene.shape[:2]
    scale = min(max_fraction * w / img.shape[1], max_fraction * h / img.shape[0])
    size = (max(1, round(img.shape[1] * scale)), max(1, round(img.shape[0] * scale)))
    small = np.asarray(Image.fromarray(img.astype(np.uint8)).resize(size, Image.Resampling.NEAREST))
    out = scene.copy()
    x0, y0 = w - size[0] - PAD_PX, PAD_PX
    out[y0 - 1:y0 + size[1] + 1, x0 - 1:x0 + size[0] + 1] = 255
    out[y0:y0 + size[1], x0:x0 + size[0]] = small[..., :3]
    return out
