r"""``process_bag``: run observer -> friction -> cutting over a bag offline, write a result bag.

    ros2 run needle_force_estimator process_bag INPUT_BAG OUTPUT_BAG \\
        [--params-file YAML] [--csv FILE] [--joint-topic T] [--wrench-topic T] [--namespace NS]
    ros2 run needle_force_estimator process_bag BAG_OR_FOLDER [...] OUTPUT_FOLDER \\
        [--workers N | --scheduler ADDRESS] [--csv FOLDER] ...

With several bags, or a folder of bags, every bag is processed in parallel on Dask distributed
(a LocalCluster of ``--workers`` processes, or the cluster at ``--scheduler``) into
``OUTPUT_FOLDER/<bag name>`` (and ``--csv FOLDER/<bag name>.csv``), with a progress bar over
bags; a bag that fails is reported by name and the others go on (exit 2 if any failed).

The output bag holds every input topic (copied byte for byte, with its QoS and definition) plus
``NS/velocity``, ``NS/friction`` and ``NS/cutting_force``, stamped with their input samples'
stamps and logged at their input messages' log times, so it replays and views like a live run.
Input topics that the run re-computes (an earlier estimate on the same topic) are replaced.
``--params-file`` takes the ROS 2 parameter file the live nodes take.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from needle_common.params import ConfigError

from .. import bag
from ..offline import batch
from ..offline.workflow import ProcessRequest, run, run_batch
from .help_format import DefaultsHelpFormatter


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='process_bag', description=__doc__.split('\n')[0],
                                     formatter_class=DefaultsHelpFormatter)
    parser.add_argument('input_bag', nargs='+', help='rosbag2 directory (MCAP or sqlite3) or '
                        '.mcap file; several, or a folder of bags, for a batch')
    parser.add_argument('output_bag', help='output rosbag2 directory (MCAP); must not exist '
                        '(a batch: the folder of the outputs)')
    parser.add_argument('--params-file', action='append', default=None,
                        help='ROS 2 parameter YAML (velocity_observer, friction_estimator, '
                        'cutting_estimator or needle_pipeline keys); repeat to merge in order')
    parser.add_argument('--csv', help='also write one row per wrench sample to this CSV file '
                        '(columns with units; truth columns when the bag has sim/truth)')
    parser.add_argument('--joint-topic', default='/needle/joint_states',
                        help='sensor_msgs/JointState topic in the bag')
    parser.add_argument('--wrench-topic', default='/needle/wrench',
                        help='geometry_msgs/WrenchStamped topic in the bag')
    parser.add_argument('--namespace', default='/needle', help='namespace of the output topics')
    parser.add_argument('--overwrite', '--force', action='store_true',
                        help='replace an existing output bag and CSV file')
    parser.add_argument('--quiet', action='store_true', help='no progress output')
    parser.add_argument('--workers', type=int, help='batch: LocalCluster worker processes '
                        '(default: one per bag, at most the cores)')
    parser.add_argument('--scheduler', help='batch: address of an existing Dask scheduler')
    parser.add_argument('--causal', action='store_true',
                        help="the live observers' causal velocity, as the nodes compute it "
                        "(default: the params file's offline_velocity, zero_lag unless set)")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run needle_force_estimator process_bag``."""
    args = vars(_parser().parse_args(argv))
    paths = [Path(p) for p in args.pop('input_bag')]
    try:
        if len(paths) > 1 or (paths[0].is_dir() and not batch.is_bag(paths[0])
                              and any(batch.is_bag(p) for p in paths[0].iterdir())):
            result = run_batch(ProcessRequest(input_bag='', **args), batch.find_bags(paths))
            for done, text in result.bags:
                print(text, file=sys.stdout if done else sys.stderr)
            print(result.summary)
            return 2 if result.failed else 0
        one = run(ProcessRequest(input_bag=str(paths[0]), **args))
    except (bag.BagError, ConfigError, OSError, batch.BatchError) as exc:
        print(f'process_bag: error: {exc}', file=sys.stderr)
        return 2
    print(one.summary)
    if one.dropped:
        print(one.dropped, file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
