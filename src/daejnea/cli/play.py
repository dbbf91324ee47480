"""``daejnea play``: a saved run replayed live in meshcat."""

from __future__ import annotations

import argparse

from daejnea.cli.common import Command
from daejnea.core.errors import DaejneaError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="runs.npz written by `daejnea simulate`")
    parser.add_argument("--robot", default=None, metavar="paper|baxter|FILE.toml",
                        help="show the runs on this robot (its joints must be the run's) instead of the robot "
                             "recorded in the run file (the default)")
    parser.add_argument("--allow-changed-urdf", action="store_true",
                        help="replay even if the URDF changed since the run was made")
    parser.add_argument("--no-realtime", action="store_true", help="stream as fast as possible")
    parser.add_argument("--open", action="store_true", help="open the viewer in a web browser")
    parser.add_argument("--no-wait", action="store_true",
                        help="stop the viewer once the runs have streamed (default: serve until Ctrl-C, so that "
                             "the viewer's Animations panel can replay them)")


def run(args: argparse.Namespace) -> int:
    from daejnea.config.provenance import replay_model
    from daejnea.study.outputs import load_runs
    from daejnea.viz import close_visualizer, play_live, scene_legend, start_visualizer

    saved = load_runs(args.file, allow_changed_urdf=args.allow_changed_urdf or args.robot is not None)
    if args.robot is not None:
        from daejnea.robots import load_robot

        robot = load_robot(args.robot)
        if list(robot.joint_names) != list(saved.provenance["robot"]["joint_names"]):
            raise DaejneaError(f"--robot {args.robot}: its joints {list(robot.joint_names)} are not those of the "
                               f"run {saved.provenance['robot']['joint_names']}")
        model, visuals = robot.viewer_models()
    else:
        model, visuals = replay_model(saved.provenance["robot"])
    import time

    vis = start_visualizer()
    print(f"daejnea: meshcat viewer at {vis.url()}", flush=True)
    for label, _ in scene_legend([r.name for r in saved.runs]):
        print(f"  {label}", flush=True)
    try:
        play_live(model, visuals, saved.runs, desired_object_pose=saved.desired_object_pose,
                  desired_t=saved.desired_t, payload_size=saved.payload_size, payload_com=saved.payload_com,
                  realtime=not args.no_realtime, open_browser=args.open, vis=vis)
        if not args.no_wait:
            print(f"streamed; serving at {vis.url()} until Ctrl-C (replay from the Animations panel)", flush=True)
            while True:
                time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        close_visualizer(vis)
    return 0


COMMAND = Command("play", "replay a saved run live in meshcat",
                  configure, run)
