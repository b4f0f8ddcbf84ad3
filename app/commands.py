"""The ``render`` and ``demo`` commands (GL side of the CLI; blendatten_core.cli calls these)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from blendatten_core.errors import InputError
from blendatten_core.selection import Selection

from .camera import Camera
from .images import save_png
from .renderer import OffscreenTarget, Renderer, RenderOptions, create_offscreen_context


def parse_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if not (16 <= width <= 8192 and 16 <= height <= 8192):
        raise argparse.ArgumentTypeError(f"size must be between 16 and 8192 pixels, got {text}")
    return width, height


def render_command(args, model) -> int:
    from blendatten_core.io import read_selection, read_weights

    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise InputError(out, "the output must be a .png file")
    if not out.parent.is_dir():
        raise InputError(out, "the output folder does not exist")
    weights = read_weights(args.weights, model)
    selection = read_selection(args.select, model) if args.select else Selection()
    reference = read_weights(args.heatmap, model) if args.heatmap else None
    ctx = create_offscreen_context()
    renderer = Renderer(ctx, model)
    heat_scale = renderer.update_pose(weights, reference_weights=reference)
    renderer.set_selection(selection)
    width, height = args.size
    positions = renderer.positions
    camera = Camera.framing(
        positions.min(axis=0), positions.max(axis=0), view=args.view, aspect=width / height
    )
    target = OffscreenTarget(ctx, args.size)
    target.use()
    options = RenderOptions(
        heat_map=reference is not None, wireframe=args.wireframe, flat=args.flat
    )
    renderer.draw(camera, options)
    save_png(out, target.read())
    note = (
        f"; heat map: {1000 * heat_scale:.2f} mm of motion is the hottest colour"
        if reference is not None
        else ""
    )
    print(f"wrote {out} ({width}x{height}, {args.view} view{note})")
    return 0


def demo_command(args, model) -> int:
    from .demo import write_demo

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    start = time.perf_counter()
    ctx = create_offscreen_context()
    try:
        composites = write_demo(ctx, model, out, size=args.size)
    except ValueError as error:  # a rig without the ARKit names the cases use
        raise InputError(args.model, f"the demo needs ARKit target names ({error})") from None
    seconds = time.perf_counter() - start
    print(f"wrote the demo to {out} in {seconds:.1f} s:")
    for path in composites:
        print(f"  {path}")
    print(f"  {out / 'metrics.json'} (and one PNG per panel)")
    return 0
