"""Antipodal swap: starts on a circle, each goal diametrically opposite."""

from __future__ import annotations

from .common import circle, jitter
from .registry import register_scenario


@register_scenario("antipodal", "starts on a circle, each goal diametrically opposite: the symmetric swap")
def layout(cfg, rng):
    c = circle(cfg)
    return jitter(c, rng), -c, None
