r"""``identify``: fit the friction models and the slow observer to bags; ``--predict`` scores them.

    ros2 run needle_force_estimator identify BAG [BAG ...] --params-file BASE.yaml \\
        --output FITTED.yaml --report DIR [--model III-B --model II ...] [--starts N]
    ros2 run needle_force_estimator identify --predict BAG [BAG ...] \\
        --params-file FITTED.yaml --report DIR

BASE holds what the user knows: the needle mass (``cutting_estimator: mass``), the contact
geometry (``friction_estimator``: ``contact_mode`` fixed or tracked, ``contact_length`` or
``entry_position``/``tissue_thickness``, ``ramp_width``, ``reference_length``) and the observer.
The bags must hold back-and-forth motion with the needle in the tissue. A bag whose tip cuts
fresh tissue somewhere (an insertion, or a calibration stroke that goes deeper than its start)
is scored where the tip is behind its deepest point (``--tip-free`` forces that for every bag).
Without a tissue state in BASE (``tissue: unknown``, the default) the suite's model fits one
(``tissue: kelvin_voigt`` with ``tissue_stiffness``, ``tissue_damping``, its structure chosen by
the fit: ``--tissue``; or ``tissue: rigid``), so FITTED runs the suite's estimator everywhere.
With the needle spinning (``needle_radius`` in BASE and the ``needle_rotation`` joint turning)
the models run the spin and ``torque.z`` is fitted too (the shaft's friction torque;
``--no-torque``: the force alone). FITTED is BASE plus the fitted values under the nodes' own
keys (see
:mod:`needle_force_estimator.identify.report`); it loads unchanged into
``friction_estimator``, ``needle_pipeline`` and ``process_bag``. The report directory gets
``report.md`` (002 Tables 2-5, or Table 6 with ``--predict``) and PNG plots.

With ``--predict``, every fitted model in FITTED runs over each bag; the RMSE against the measured
interaction force is taken outside the cutting windows: where the tip advances into fresh tissue
(contact geometry), and, in simulated bags, where ``/needle/sim/truth`` reports a cutting or tip
force (truth is used for this scoring mask only).
"""

from __future__ import annotations

import argparse
import os
import sys

# The fits solve many small (n x 7) least-squares steps: threaded BLAS only adds contention
# (3x slower on a busy 2-core machine). Set before numpy loads; an explicit setting wins.
for _variable in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_variable, '1')

import yaml  # noqa: E402

from needle_common.params import ConfigError  # noqa: E402

from .. import bag  # noqa: E402
from ..core.friction_config import MODELS  # noqa: E402
from ..identify import IdentificationError  # noqa: E402
from ..identify.workflow import TISSUE_STRUCTURES, IdentifyRequest, predict, run  # noqa: E402
from ..offline.batch import BagFailedError, BatchError  # noqa: E402
from .help_format import DefaultsHelpFormatter  # noqa: E402


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='identify', description=__doc__.split('\n')[0],
                                     formatter_class=DefaultsHelpFormatter)
    parser.add_argument('bags', nargs='+', help='rosbag2 directories (MCAP or sqlite3)')
    parser.add_argument('--params-file', required=True,
                        help='BASE.yaml (identify) or FITTED.yaml (--predict)')
    parser.add_argument('--output', help='FITTED.yaml to write (required unless --predict)')
    parser.add_argument('--report', required=True, help='report directory')
    parser.add_argument('--predict', action='store_true', help='score FITTED on the bags')
    parser.add_argument('--model', action='append', choices=MODELS,
                        help='model to fit (repeat; default all, III-B first). The first is '
                        "the friction_estimator's model in FITTED")
    parser.add_argument('--starts', type=int, default=3,
                        help='starts per pooled fit (>= 1; default: %(default)s)')
    parser.add_argument('--slow-gain', type=float,
                        help='use this a1s instead of choosing it (1/s)')
    parser.add_argument('--no-cycles', action='store_true', help='skip the per-cycle fits')
    parser.add_argument('--no-stribeck', action='store_true',
                        help='fit no Stribeck hump (mu_s = mu_c, alpha = 0): constant-speed '
                        'runs cannot separate one from mu_c')
    parser.add_argument('--tip-free', action='store_true',
                        help='insertion bags: fit on the samples whose tip is behind its '
                        'deepest point (the retraction: friction only); the model runs over the '
                        'whole bag. Chosen by itself for a bag whose tip cuts fresh tissue')
    parser.add_argument('--tissue', choices=('choose', *TISSUE_STRUCTURES), default='choose',
                        help="the tissue state's structure (the suite's model): 'choose' "
                        "(default) fits 'rigid' (none), 'contact' (the tissue along the shaft "
                        "dragged) and 'whole' (dragged as a whole) with the first model and "
                        'keeps the lowest RMSE (the report compares them); a BASE with a '
                        "tissue (tissue: rigid or kelvin_voigt) keeps its own")
    parser.add_argument('--no-torque', action='store_true',
                        help="a spinning needle (the needle_rotation joint turning, BASE's "
                        'needle_radius > 0): fit the force alone; by default torque.z is a '
                        'second output (its bias fitted, each output weighted by its noise)')
    parser.add_argument('--joint-topic', default='/needle/joint_states',
                        help='sensor_msgs/JointState topic in the bags')
    parser.add_argument('--wrench-topic', default='/needle/wrench',
                        help='geometry_msgs/WrenchStamped topic in the bags (default: '
                        '%(default)s)')
    parser.add_argument('--workers', type=int,
                        help='read the bags and run the fits in parallel on a Dask LocalCluster '
                        'of N worker processes (also the default when a folder of bags is '
                        'named); a bag that cannot be read is reported by name and the fit '
                        'goes on with the others')
    parser.add_argument('--scheduler', help='run on the Dask scheduler at ADDRESS '
                        '(tcp://host:8786) instead of a LocalCluster')
    parser.add_argument('--quiet', action='store_true', help='no progress bars')
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run needle_force_estimator identify``."""
    args = vars(_parser().parse_args(argv))
    request = IdentifyRequest(**args)
    try:
        result = predict(request) if request.predict else run(request)
    except (bag.BagError, ConfigError, IdentificationError, OSError,
            yaml.YAMLError, BagFailedError, BatchError) as exc:
        print(f'identify: error: {exc}', file=sys.stderr)
        return 2
    print(result.summary)
    return 0


if __name__ == '__main__':
    sys.exit(main())
