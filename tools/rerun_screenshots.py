"""Screenshots of the Rerun views of a demo recording, taken in a real viewer under Xvfb.

    python tools/rerun_screenshots.py [--bag BAG] [--out docs/rerun] [--only NAME ...]

The recording is ``rerun_view --bag`` of the newest demo bag under ``bags/demo/`` (``make demo``
makes one; without any, this script runs ``tools/demo.py --pipeline`` first). Each shot opens the
recording with a blueprint -- the full layout (`rerun_blueprint.build_blueprint`) at 1920x1080, or
one view of `rerun_blueprint.VIEWS` alone at 1280x720 -- in ``rerun --screenshot-to`` on an Xvfb
display (``-extension Composite``, Vulkan through Mesa's software rasteriser), with the time
cursor following the end of the recording. The viewer renders at 2 pixels per point; with
ImageMagick's ``convert`` the PNGs are scaled to the window size and reduced to 256
colours. Needs Debian's ``xvfb`` and ``mesa-vulkan-drivers``.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
FULL = 'layout'


def slug(name: str) -> str:
    """File name of a view's screenshot (``Tip depth [m]`` -> ``tip_depth``)."""
    text = re.sub(r'\[.*?\]|\(.*?\)', '', name.split(':')[0]).strip().lower()
    return re.sub(r'[^a-z0-9]+', '_', text).strip('_')


def newest_demo_bag() -> Path | None:
    """The newest bag directory under bags/demo/, or None."""
    demo = ROOT / 'bags' / 'demo'
    bags = sorted((p for p in demo.glob('*') if (p / 'metadata.yaml').is_file()),
                  key=lambda p: p.stat().st_mtime)
    return bags[-1] if bags else None


def start_xvfb(size: str) -> tuple[subprocess.Popen[bytes], str]:
    """An Xvfb server on a free display; returns (process, ``:N``)."""
    xvfb = shutil.which('Xvfb')
    if xvfb is None:
        raise SystemExit('rerun_screenshots: Xvfb not found (apt-get install -y xvfb '
                         'mesa-vulkan-drivers)')
    read, write = os.pipe()
    proc = subprocess.Popen([xvfb, '-displayfd', str(write), '-screen', '0', f'{size}x24',
                             '-extension', 'Composite', '-dpi', '96', '-nolisten', 'tcp'],
                            pass_fds=(write,), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()
    if not number:
        proc.kill()
        raise SystemExit('rerun_screenshots: Xvfb did not start')
    return proc, f':{number}'


def park_pointer(display: str) -> None:
    """Move the X pointer to the screen's corner, off the viewer window.

    The window is centred on the screen, and a pointer over it shows a tooltip. Through
    libX11's XWarpPointer; skipped without libX11.
    """
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library('X11')
    if name is None:
        return
    xlib = ctypes.CDLL(name)
    xlib.XOpenDisplay.restype = ctypes.c_void_p
    xlib.XOpenDisplay.argtypes = [ctypes.c_char_p]
    xlib.XDefaultRootWindow.restype = ctypes.c_ulong
    xlib.XDefaultRootWindow.argtypes = [ctypes.c_void_p]
    xlib.XWarpPointer.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_int,
                                  ctypes.c_int, ctypes.c_uint, ctypes.c_uint, ctypes.c_int,
                                  ctypes.c_int]
    xlib.XSync.argtypes = [ctypes.c_void_p, ctypes.c_int]
    xlib.XCloseDisplay.argtypes = [ctypes.c_void_p]
    dpy = xlib.XOpenDisplay(display.encode())
    if not dpy:
        return
    root = xlib.XDefaultRootWindow(dpy)
    xlib.XWarpPointer(dpy, 0, root, 0, 0, 0, 0, 1, 1)
    xlib.XSync(dpy, 0)
    xlib.XCloseDisplay(dpy)


def shoot(rrd: Path, blueprint: Path, png: Path, size: str, env: dict[str, str]) -> None:
    """One screenshot of ``rrd`` laid out by ``blueprint``."""
    rerun = Path(sys.executable).parent / 'rerun'
    cmd = [str(rerun if rerun.exists() else 'rerun'), '--renderer', 'vulkan', '--window-size',
           size, '--screenshot-to', str(png), str(rrd), str(blueprint)]
    result = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300,
                            check=False)
    if result.returncode != 0 or not png.is_file():
        raise SystemExit(f'rerun_screenshots: {png.name}: rerun exited {result.returncode}: '
                         f'{result.stderr.strip()[-800:]}')
    convert = shutil.which('convert')
    if convert is not None:  # the viewer renders at 2 pixels per point: back to the window size
        subprocess.run([convert, str(png), '-resize', size, '-colors', '256', f'PNG8:{png}'],
                       check=True, timeout=120)


def main(argv: list[str] | None = None) -> int:
    """Take the screenshots; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--bag', type=Path, help='bag to show (default: newest bags/demo/*)')
    parser.add_argument('--out', type=Path, default=ROOT / 'docs' / 'rerun',
                        help='folder of the PNGs (default docs/rerun)')
    parser.add_argument('--only', nargs='*', default=None,
                        help=f'file names (without .png) to take: {FULL} or view slugs')
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))

    from needle_force_estimator.cli.rerun_view import APPLICATION_ID
    from needle_force_estimator.rerun.analytics import disable_analytics
    from needle_force_estimator.rerun.blueprint import VIEWS, build_blueprint, view_blueprint

    env = disable_analytics(dict(os.environ))
    bag = args.bag or newest_demo_bag()
    if bag is None:
        print('rerun_screenshots: no demo bag under bags/demo/: running the demo', flush=True)
        subprocess.run([sys.executable, str(ROOT / 'tools' / 'demo.py'), '--pipeline'],
                       check=True, env=env)
        bag = newest_demo_bag()
        if bag is None:
            raise SystemExit('rerun_screenshots: the demo left no bag under bags/demo/')
    shots: dict[str, tuple[object, str]] = {FULL: (build_blueprint(), '1920x1080')}
    shots.update({slug(name): (view_blueprint(name), '1280x720') for name in VIEWS})
    if args.only is not None:
        unknown = sorted(set(args.only) - set(shots))
        if unknown:
            parser.error(f'unknown shots {unknown}; known: {sorted(shots)}')
        shots = {k: v for k, v in shots.items() if k in args.only}
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / 'demo.rrd'
        print(f'rerun_screenshots: {bag} -> {rrd}', flush=True)
        subprocess.run([sys.executable, '-m', 'needle_force_estimator.cli.rerun_view',
                        '--bag', str(bag), '--save', str(rrd)], check=True, env=env)
        xvfb, display = start_xvfb('1920x1080')
        park_pointer(display)
        env.update(DISPLAY=display, WGPU_BACKEND='vulkan', WINIT_X11_SCALE_FACTOR='1')
        env.pop('WAYLAND_DISPLAY', None)
        try:
            for name, (blueprint, size) in tqdm(shots.items(), desc='screenshots', unit='view'):
                rbl = Path(tmp) / f'{name}.rbl'
                blueprint.save(APPLICATION_ID, rbl)  # type: ignore[attr-defined]
                shoot(rrd, rbl, args.out / f'{name}.png', size, env)
        finally:  # (SIGTERM too: the handler below turns it into SystemExit)
            xvfb.terminate()
            xvfb.wait(timeout=10)
    total = sum((args.out / f'{n}.png').stat().st_size for n in shots)
    print(f'rerun_screenshots: {len(shots)} PNGs in {args.out} ({total / 1e6:.1f} MB)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
