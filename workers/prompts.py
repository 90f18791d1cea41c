"""What a video's text prompt says about its object."""

from __future__ import annotations

import re

ARTICLES = ("the", "a", "an")


def object_phrase(prompt: str | None) -> str | None:
    """The words after the prompt's last article ("pick up the red mug" -> "red mug"), else the whole prompt."""
    if not prompt or not prompt.strip():
        return None
    words = re.findall(r"[\w'-]+", prompt.lower())
    cut = max((k for k, w in enumerate(words) if w in ARTICLES), default=-1)
    return " ".join(words[cut + 1 :]) or " ".join(words)
