"""The ``blendatten`` command, whole: the core's commands (``blendatten_core.cli``) plus the ones
that need GL or a window, which the app registers here: ``render``, ``demo``, and the posing
tool (a command line that names no command).  The console script points here.

The GL and window code is imported only when one of these runs, so that the other commands work
where the GUI extras are missing, and these say in one line what to install.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from blendatten_core import cli as core
from blendatten_core.cli.options import part_options
from blendatten_core.errors import InputError, SetupError

COMMANDS = {
    "render": "render a pose, or every frame of a clip, offscreen to PNGs (EGL, no display)",
    "demo": "reproduce the paper's figures (interference before and after) as PNGs",
    "blender-extension": "build the Blender extension zip (Blender 4.2 and newer)",
}


def add_commands(commands) -> None:
    """The app's subcommands, on the core's command line."""
    shared = [core.model_options(), part_options(), _look_options()]
    render = commands.add_parser(
        "render",
        parents=shared,
        help=COMMANDS["render"],
        description="Render a pose to a PNG; with --frames, every frame of a clip (a curve or "
        "capture CSV, a glTF animation) to numbered PNGs in a folder.",
    )
    render.add_argument(
        "--weights",
        required=True,
        metavar="W.json|CLIP.csv|ANIM.glb",
        help="the pose, or with --frames the clip",
    )
    render.add_argument(
        "--frames", action="store_true", help="render every frame of the clip into the --out folder"
    )
    render.add_argument(
        "--before",
        metavar="CLIP.csv|ANIM.glb|W.json",
        help="with --frames: each PNG shows this clip's frame (or pose) left, --weights right",
    )
    core.add_clip_options(render)
    render.add_argument("--select", metavar="SEL.json", help="draw these selected coordinates")
    render.add_argument(
        "--view", default="front", choices=("front", "left", "right", "three-quarter")
    )
    render.add_argument(
        "--frame",
        default="face",
        choices=("face", "all", "selection"),
        help="what the view frames: what the targets move (default), the whole model, or the "
        "--select points",
    )
    render.add_argument("--size", default="800x800", type=core.parse_size, metavar="WxH")
    render.add_argument(
        "--heatmap", metavar="REF.json", help="colour by how far each vertex moved from REF"
    )
    render.add_argument("--wireframe", action="store_true", help="draw the edges over the mesh")
    render.add_argument("--flat", action="store_true", help="flat shading")
    render.add_argument("--out", required=True, metavar="PNG|DIR")
    render.set_defaults(handler=_gl_command("render_command"))

    demo = commands.add_parser("demo", parents=shared, help=COMMANDS["demo"])
    demo.add_argument("--out", required=True, metavar="DIR")
    demo.add_argument(
        "--unbounded",
        action="store_true",
        help="correct by the paper's formula as written (default: within the slider ranges)",
    )
    demo.add_argument(
        "--size", default="400x400", type=core.parse_size, metavar="WxH", help="of each panel"
    )
    demo.set_defaults(handler=_gl_command("demo_command"))
    from .extension import add_command as add_blender_extension

    add_blender_extension(commands)


def _look_options() -> argparse.ArgumentParser:
    options = argparse.ArgumentParser(add_help=False)
    options.add_argument(
        "--shading", choices=("material", "clay"), default="material",
        help="material: the file's colours, textures and transparency (where it has them); "
        "clay: one colour, for judging shape",
    )  # fmt: skip
    return options


def _gl_command(name: str):
    """A handler that loads the GL side only when the command runs."""

    def handler(args: argparse.Namespace) -> int:
        try:
            from . import commands
        except ImportError as error:
            raise SetupError(
                f"the rendering extras are missing ({error}); pip install 'blendatten[gui]'"
            ) from None
        return getattr(commands, name)(args, core.load_model_arguments(args))

    return handler


def window_parser() -> argparse.ArgumentParser:
    """The posing tool's command line (one that names no command)."""
    every = {**core.COMMANDS, **COMMANDS}
    listing = "\n".join(f"  {name:<10} {text}" for name, text in every.items())
    parser = argparse.ArgumentParser(
        prog="blendatten",
        usage="blendatten [MODEL] [options]\n       blendatten COMMAND [options] (below)",
        parents=[core.model_options()],
        description="Pose blendshape faces without interference: open the posing tool (with no "
        "MODEL, on the embedded face).",
        epilog=f"commands (blendatten COMMAND --help for each):\n{listing}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--session", metavar="FILE", help="reopen a saved session")
    parser.add_argument("--frames", type=int, metavar="N", help="run N frames, then exit")
    parser.add_argument("--screenshot", metavar="PNG", help="with --frames: save the last frame")
    parser.add_argument(
        "--size", default="1280x800", type=core.parse_size, metavar="WxH", help="window size"
    )
    parser.add_argument(
        "--msaa",
        type=int,
        choices=(0, 2, 4, 8),
        help="multisampling of the 3D view (default: 4 on a GPU, 0 on a software renderer)",
    )
    parser.set_defaults(handler=_window)
    return parser


def _window(args: argparse.Namespace) -> int:
    from .gui.window import require_gui_extras

    require_gui_extras()
    from .gui.session import Source
    from .gui.window import run_window

    if args.screenshot and args.frames is None:
        raise InputError(None, "--screenshot needs --frames N")
    if args.screenshot and Path(args.screenshot).suffix.lower() != ".png":
        raise InputError(args.screenshot, "the screenshot must be a .png file")
    error = ""
    try:
        model = core.load_model_arguments(args)
        title = args.model or "embedded face"
    except InputError as problem:
        # The window still opens, on the embedded face, and shows what went wrong.
        from blendatten_core.resources import default_model

        model, title, error = default_model(), "embedded face", str(problem)
    screenshot = Path(args.screenshot) if args.screenshot else None
    source = (
        Source()
        if args.model is None or error
        else Source(str(Path(args.model).resolve()), args.targets, args.delta, args.units)
    )
    return run_window(
        model, title=title, error=error, frames=args.frames, screenshot=screenshot, size=args.size,
        samples=args.msaa, source=source, session=Path(args.session) if args.session else None,
    )  # fmt: skip


EXTENSION = core.Extension(commands=COMMANDS, add=add_commands, default=window_parser)


def main(argv: Sequence[str] | None = None) -> int:
    """``blendatten``: every command, and the posing tool."""
    return core.main(argv, extension=EXTENSION)


if __name__ == "__main__":
    sys.exit(main())
