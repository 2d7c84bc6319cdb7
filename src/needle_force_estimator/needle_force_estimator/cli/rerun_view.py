"""``rerun_view``: live topics or a bag -> Rerun (viewer, gRPC URL, web viewer or .rrd file).

Usage::

    rerun_view [--bag BAG] [--topics-namespace /needle] [--duration S] [--robot-rate HZ]
               [--save FILE.rrd | --connect [URL] | --serve | --headless]
               [--bind ADDR] [--port PORT] [--web-port PORT]

Sources: without ``--bag`` the contract's topics (relative names under ``--topics-namespace``;
best effort with a deep history for joint_states and wrench, reliable for the estimates) until
Ctrl-C or ``--duration``, drained and logged in column batches (`..rerun.live`); at the end one
line per topic says how many messages arrived and how many samples are missing (stamp gaps).
With ``--bag`` the bag is read as fast as it goes, column by column (`..rerun.bag_source`); a
raw recording (no estimate topic) gets a line saying to view process_bag's output to see the
estimates. Both use the same blueprint (`..rerun.blueprint.build_blueprint`) and the same
decoding (`..rerun.decode`).

Sinks: ``--save FILE.rrd``; ``--connect [URL]`` (a running viewer; default
``rerun+http://127.0.0.1:9876/proxy``); ``--serve`` (a ``rerun --serve-web`` child bound to
``--bind``, loopback by default, that a browser opens); default: a native viewer bound to
``--bind`` when a display exists, else ``--save <bag name or needle_<time>>.rrd``
(``--headless`` forces the file). The SDK's own ``serve_grpc``/``spawn`` always bind 0.0.0.0,
so the network sinks run the ``rerun`` CLI with ``--bind`` instead. Rerun analytics are turned
off (`rerun.analytics.disable_analytics`: ``CI=1`` for this process and its children, unless
``NEEDLE_RERUN_ANALYTICS=1``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from needle_force_estimator.cli.help_format import DefaultsHelpFormatter
from needle_force_estimator.rerun.analytics import disable_analytics
from needle_force_estimator.rerun.bag_source import (
    check_bag_topics,
    estimates_hint,
    log_bag,
    read_mcap_messages,
)
from needle_force_estimator.rerun.blueprint import build_blueprint
from needle_force_estimator.rerun.decode import (
    DEFAULT_NAMESPACE,
    MISSING_VIEWS,
    TOPICS,
    Messages,
    decode_columns,
    topic_name,
)
from needle_force_estimator.rerun.live import LiveSource, run_live
from needle_force_estimator.rerun.robot import load_forward_kinematics
from needle_force_estimator.rerun.views import NeedleRerunLogger

APPLICATION_ID = 'needle_force_estimator'
DEFAULT_CONNECT_URL = 'rerun+http://127.0.0.1:9876/proxy'


class RerunViewError(Exception):
    """Bad command-line input or an unreadable bag."""


def has_display() -> bool:
    """Whether a native viewer window can open (X11/Wayland on Linux; assumed elsewhere)."""
    if sys.platform.startswith('linux'):
        return bool(os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY'))
    return True



# ----------------------------------------------------------------------------------------------
# Sinks and main
# ----------------------------------------------------------------------------------------------

def add_sink_args(parser: argparse.ArgumentParser) -> None:
    """Add the standard Rerun script flags, with ``--connect [URL]`` and a bind address."""
    group = parser.add_argument_group('Rerun sink (one of; default: viewer if a display '
                                      'exists, else --save)')
    sinks = group.add_mutually_exclusive_group()
    sinks.add_argument('--save', metavar='FILE.rrd', help='write a .rrd file')
    sinks.add_argument('--connect', metavar='URL', nargs='?', const=DEFAULT_CONNECT_URL,
                       help=f'stream to a running viewer (default {DEFAULT_CONNECT_URL})')
    sinks.add_argument('--serve', action='store_true',
                       help='host a web viewer and gRPC server (bound to --bind)')
    sinks.add_argument('--headless', action='store_true',
                       help='never open a viewer: save to the default file')
    group.add_argument('--bind', default='127.0.0.1',
                       help='address the viewer/servers listen on (default loopback)')
    group.add_argument('--port', type=int, default=9876, help='gRPC port (default 9876)')
    group.add_argument('--web-port', type=int, default=9090,
                       help='web viewer port for --serve (default 9090)')


def _rerun_cli() -> str:
    here = Path(sys.executable).parent / 'rerun'
    return str(here) if here.exists() else (shutil.which('rerun') or 'rerun')


def _wait_port(host: str, port: int, timeout: float = 15.0) -> None:
    import socket

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as sock:
            sock.settimeout(0.2)
            if sock.connect_ex((host, port)) == 0:
                return
        time.sleep(0.1)
    raise RerunViewError(f'rerun did not start listening on {host}:{port}')


def open_sink(args: argparse.Namespace, blueprint: Any, default_save: str
              ) -> tuple[Any, subprocess.Popen[bytes] | None, str]:
    """Create the recording and attach the chosen sink; return (recording, child, text)."""
    import rerun as rr

    rec = rr.RecordingStream(APPLICATION_ID)
    child: subprocess.Popen[bytes] | None = None
    if args.connect:
        rec.connect_grpc(args.connect, default_blueprint=blueprint)
        return rec, None, f'streaming to {args.connect}'
    if args.serve or (not args.save and not args.headless and has_display()):
        cmd = [_rerun_cli(), '--bind', args.bind, '--port', str(args.port)]
        if args.serve:
            cmd += ['--serve-web', '--web-viewer-port', str(args.web_port)]
        child = subprocess.Popen(cmd, env=disable_analytics(dict(os.environ)),
                                 start_new_session=True)
        _wait_port(args.bind, args.port)
        url = f'rerun+http://{args.bind}:{args.port}/proxy'
        rec.connect_grpc(url, default_blueprint=blueprint)
        text = (f'web viewer at http://{args.bind}:{args.web_port}/?url={url}' if args.serve
                else f'viewer on {url}')
        return rec, child, text
    path = args.save or default_save
    rec.save(path, default_blueprint=blueprint)
    return rec, None, f'saving to {path}'


def build_parser() -> argparse.ArgumentParser:
    """Build the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='rerun_view', description='Live needle topics or a bag -> Rerun views.',
        formatter_class=DefaultsHelpFormatter)
    parser.add_argument('--bag', metavar='BAG',
                        help="read this bag (directory, .mcap, .db3); the estimates are in "
                             "process_bag's output, a raw recording has none")
    parser.add_argument('--topics-namespace', default=DEFAULT_NAMESPACE,
                        help=f'namespace of the contract topics (default {DEFAULT_NAMESPACE})')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help='live mode: stop after S seconds (default: until Ctrl-C)')
    parser.add_argument('--robot-rate', type=float, default=50.0, metavar='HZ',
                        help='rate of the 3D robot view [Hz] (default: %(default)s)')
    add_sink_args(parser)
    return parser


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``rerun_view``; returns the exit code."""
    disable_analytics()
    if hasattr(signal, 'SIGTERM'):  # SIGTERM ends us like Ctrl-C: the servers we started stop
        signal.signal(signal.SIGTERM, _raise_interrupt)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.duration is not None and args.duration <= 0:
        parser.error(f'--duration must be > 0, got {args.duration}')
    if args.robot_rate <= 0:
        parser.error(f'--robot-rate must be > 0, got {args.robot_rate}')
    child = None
    rec = None
    robot = load_forward_kinematics() is not None  # the shared geometry: always there
    try:
        if args.bag:
            from needle_force_estimator.bag import BagError, BagReader

            try:
                reader_cm = BagReader(args.bag)
                reader = reader_cm.__enter__()
            except BagError as exc:
                print(f'rerun_view: {exc}', file=sys.stderr)
                return 2
            try:
                if reader.message_count == 0:
                    print(f'rerun_view: {args.bag}: the bag has no messages', file=sys.stderr)
                    return 2
                present, missing = check_bag_topics(reader.topics, args.topics_namespace)
                if not present:
                    have = ', '.join(f'{t} ({info.typename})'
                                     for t, info in sorted(reader.topics.items()))
                    print(f'rerun_view: {args.bag}: none of the needle topics under '
                          f'{args.topics_namespace} (topics: {have})', file=sys.stderr)
                    return 2
                hint = estimates_hint(args.bag, present)
                if hint is not None:
                    print(hint, file=sys.stderr)
                default_save = Path(args.bag).resolve().name.removesuffix('.mcap') + '.rrd'
                rec, child, text = open_sink(args, build_blueprint(missing=missing, robot=robot),
                                             default_save)
                print(f'rerun_view: {text}')
                logger = NeedleRerunLogger(rec, robot_rate=args.robot_rate)
                if 'joint_states' in present:
                    logger.warm_up()  # numba start-up, before the timed part
                from needle_force_estimator.bag import typestore

                typestore()  # start-up too: the Jazzy + needle_msgs type definitions
                start = time.perf_counter()
                counts = log_bag(logger, reader, present)
                rec.flush()
                elapsed = time.perf_counter() - start
                span = reader.duration * 1e-9
                speed = span / max(elapsed, 1e-9)
                print(f'rerun_view: {sum(counts.values())} messages, {span:.1f} s of bag in '
                      f'{elapsed:.2f} s ({speed:.0f}x real time after start-up)')
            except BagError as exc:
                print(f'rerun_view: {exc}', file=sys.stderr)
                return 2
            finally:
                reader_cm.__exit__(None, None, None)
        else:
            default_save = f'needle_{datetime.now():%Y%m%d-%H%M%S}.rrd'
            rec, child, text = open_sink(args, build_blueprint(robot=robot), default_save)
            print(f'rerun_view: {text}; live from {args.topics_namespace} (Ctrl-C stops)')
            logger = NeedleRerunLogger(rec, robot_rate=args.robot_rate)
            source = run_live(logger, args.topics_namespace, args.duration)
            for line in [] if source is None else source.summary():
                print(f'rerun_view: {line}', file=sys.stderr if line.startswith('no ') else
                      sys.stdout, flush=True)
            rec.flush()
        if args.serve and child is not None:
            print('rerun_view: serving; Ctrl-C stops')
            try:
                child.wait()
            except KeyboardInterrupt:
                pass
        return 0
    except RerunViewError as exc:
        print(f'rerun_view: {exc}', file=sys.stderr)
        return 2
    finally:
        if rec is not None:
            rec.flush()
            rec.disconnect()
        if child is not None and args.serve and child.poll() is None:
            os.killpg(child.pid, signal.SIGTERM)


__all__ = [
    'APPLICATION_ID',
    'DEFAULT_CONNECT_URL',
    'DEFAULT_NAMESPACE',
    'MISSING_VIEWS',
    'TOPICS',
    'LiveSource',
    'Messages',
    'RerunViewError',
    'build_parser',
    'check_bag_topics',
    'decode_columns',
    'log_bag',
    'main',
    'read_mcap_messages',
    'run_live',
    'topic_name',
]

if __name__ == '__main__':
    sys.exit(main())

