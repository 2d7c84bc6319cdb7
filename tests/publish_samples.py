"""Child process for the cross-process test: publish every needle_msgs sample type at 50 Hz."""

from __future__ import annotations

import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException

from msg_samples import TYPES, sample


def main() -> None:
    rclpy.init()
    node = rclpy.create_node('needle_msgs_sample_publisher')
    pubs = {name: node.create_publisher(cls, 'samples/' + name.rsplit('/', 1)[1], 10)
            for name, cls in TYPES.items()}
    seq = 0
    try:
        deadline = time.monotonic() + float(sys.argv[1] if len(sys.argv) > 1 else 60)
        while rclpy.ok() and time.monotonic() < deadline:
            for name, pub in pubs.items():
                pub.publish(sample(name, seq % 5))
            seq += 1
            rclpy.spin_once(node, timeout_sec=0.02)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
