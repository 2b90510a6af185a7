"""``tsmc render MOTION --model M -o movie.mp4|.gif|frame.png``: the motion drawn by MuJoCo."""

from __future__ import annotations

import argparse
import time

from tsmc.errors import InputError

from ._common import GAIT, add_subcommand, check_outputs

_HELP = (
    "draw a coordinates file (.mot/.sto) on its model with MuJoCo's offscreen renderer, with "
    "the experimental markers of a .trc beside the model's; the camera follows the root "
    "body; writes an .mp4 or .gif movie, or one .png frame (--frame T); headless it uses "
    "MUJOCO_GL=egl (or osmesa)"
)


def _size(text: str) -> tuple[int, int]:
    width, sep, height = text.lower().partition("x")
    try:
        if not sep:
            raise ValueError
        return int(width), int(height)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid size '{text}': give WIDTHxHEIGHT in "
                                         "pixels, e.g. 640x480") from None


def register(sub) -> None:
    """Add the ``render`` subcommand to the ``tsmc`` parser."""
    parser = add_subcommand(
        sub,
        "render",
        help=_HELP,
        examples=(
            "tsmc render examples/data/arm26_swing_rk4.mot --model models/arm26.xml "
            "-o out/render/arm26_swing.gif --size 320x240 --fps 10",
            f"tsmc render {GAIT}/reference/subject01_walk1_ik.mot "
            f"--model {GAIT}/subject01_simbody.osim --markers {GAIT}/subject01_walk1.trc "
            "--frame 1.0 -o out/render_walk1/frame.png",
        ),
    )
    parser.add_argument("motion", metavar="MOTION",
                        help="coordinates (.mot/.sto; OpenSim names, degrees per inDegrees)")
    parser.add_argument("--model", required=True, metavar="MODEL",
                        help="MJCF file or OpenSim model (.osim)")
    parser.add_argument("-o", "--output", required=True, metavar="FILE",
                        help="movie (.mp4, .gif) or, with --frame, one image (.png, .gif)")
    parser.add_argument("--markers", metavar="TRIAL.trc", default=None,
                        help="experimental markers drawn beside the model's")
    parser.add_argument("--size", type=_size, default=(640, 480), metavar="WxH",
                        help="image size in pixels (default 640x480)")
    parser.add_argument("--fps", type=float, default=30.0,
                        help="frames per second of the movie (default 30)")
    parser.add_argument("--frame", type=float, default=None, metavar="T",
                        help="draw one still at time T [s]")
    parser.add_argument("--azimuth", type=float, default=0.0, metavar="DEG",
                        help="camera turn about the vertical [deg]; 0: the subject's right "
                        "side, 90: the front (default 0)")
    parser.add_argument("--elevation", type=float, default=10.0, metavar="DEG",
                        help="camera angle above the horizontal [deg] (default 10)")
    parser.add_argument("--distance", type=float, default=None, metavar="M",
                        help="camera distance [m] (default: the whole motion in view)")
    parser.add_argument("--lenient", action="store_true",
                        help="for .osim models: drop unsupported constraints instead of failing")
    parser.set_defaults(run=run, needs_gl=True)


def run(args: argparse.Namespace) -> int:
    """Plan the frames, draw them and write the file."""
    from tsmc.render.backend import choose_backend

    choose_backend()  # before MuJoCo is imported
    from tsmc.model.loading import load_model_any
    from tsmc.render.scene import RenderConfig, render_motion
    from tsmc.render.video import check_target, write_render

    if args.frame is None and args.fps <= 0:
        raise InputError(f"--fps {args.fps!r} must be positive")
    check_target(args.output, still=args.frame is not None)
    check_outputs(files=[(args.output, "-o/--output")])
    width, height = args.size
    config = RenderConfig(width=width, height=height, fps=args.fps, frame_time=args.frame,
                          distance=args.distance, azimuth=args.azimuth,
                          elevation=args.elevation)
    model = load_model_any(args.model, lenient=args.lenient)
    rendering = render_motion(model, args.motion, markers=args.markers, config=config)
    start = time.perf_counter()
    path = write_render(rendering, args.output)
    elapsed = time.perf_counter() - start
    frames = rendering.time.size
    print(f"wrote {path}")
    print(f"{frames} frame{'s' * (frames != 1)} of {width}x{height} px, "
          f"{1e3 * elapsed / frames:.0f} ms per frame")
    return 0
