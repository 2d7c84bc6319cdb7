"""Throughput of the bag I/O core: write, read, fast CDR parsers vs rosbags deserialization.

Also the streaming reader process_bag uses: chunks read, decompressed and their joint-state
columns decoded with numpy (``bag.mcap_chunks`` + ``bag.columns``).

Run: python benchmarks/bench_bagio.py [N]   (prints msgs/s figures)
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'src' / 'needle_force_estimator'))

import numpy as np  # noqa: E402

from needle_force_estimator.bag import (  # noqa: E402
    BagReader,
    BagWriter,
    make_header,
    make_message,
    parse_joint_state,
    parse_wrench,
    read_joint_states,
    read_wrench,
    serialize,
)
from needle_force_estimator.bag.columns import JointColumns, locate  # noqa: E402
from needle_force_estimator.bag.mcap_chunks import McapChunks  # noqa: E402

JOINTS = ['rcm_yaw', 'rcm_pitch', 'needle_insertion', 'needle_rotation', 'stylet_insertion']


def main(n: int = 200_000) -> None:
    js = [
        serialize(
            make_message(
                'sensor_msgs/msg/JointState', header=make_header(i * 1_000_000),
                name=JOINTS, position=[0.0, 0.0, i * 1e-6, 0.0, 0.0],
            ),
            'sensor_msgs/msg/JointState',
        )
        for i in range(1000)
    ]
    wr = serialize(
        make_message('geometry_msgs/msg/WrenchStamped', header={'frame_id': 'ft_sensor'}),
        'geometry_msgs/msg/WrenchStamped',
    )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'bench'
        t0 = time.perf_counter()
        with BagWriter(path) as bag:
            tj = bag.add_topic('/needle/joint_states', 'sensor_msgs/msg/JointState')
            tw = bag.add_topic('/needle/wrench', 'geometry_msgs/msg/WrenchStamped')
            for i in range(n):
                bag.write(tj, i * 1_000_000, js[i % 1000])
                if i % 5 == 0:
                    bag.write(tw, i * 1_000_000, wr)
        total = n + n // 5
        print(f'write (zstd):              {total / (time.perf_counter() - t0):>10,.0f} msgs/s')
        with BagReader(path) as reader:
            t0 = time.perf_counter()
            raw = [m.data for m in reader.messages(['/needle/joint_states'])]
            print(f'read raw JointState:       {n / (time.perf_counter() - t0):>10,.0f} msgs/s')
            t0 = time.perf_counter()
            read_joint_states(reader, '/needle/joint_states', 'needle_insertion')
            print(f'read_joint_states:         {n / (time.perf_counter() - t0):>10,.0f} msgs/s')
            t0 = time.perf_counter()
            read_wrench(reader, '/needle/wrench')
            rate = n / 5 / (time.perf_counter() - t0)
            print(f'read_wrench:               {rate:>10,.0f} msgs/s')
            decode = reader.decoder('sensor_msgs/msg/JointState')
            t0 = time.perf_counter()
            for data in raw[:20_000]:
                decode(data)
            rate = 20_000 / (time.perf_counter() - t0)
            print(f'rosbags deserialize:       {rate:>10,.0f} msgs/s')
        t0 = time.perf_counter()
        columns, count = JointColumns('needle_insertion'), 0
        with McapChunks(path / 'bench_0.mcap') as chunks:
            jid = next(c for c, ch in chunks.channels.items() if ch.topic.endswith('states'))
            for chunk in chunks.chunks():
                if jid in chunk.entries:
                    data = chunk.records()
                    records = np.frombuffer(data, dtype=np.uint8)
                    count += columns.decode(data, records,
                                            locate(records, chunk.entries[jid]))[1].size
        rate = count / (time.perf_counter() - t0)
        print(f'streamed JointState cols:  {rate:>10,.0f} msgs/s')
        t0 = time.perf_counter()
        for data in raw:
            parse_joint_state(data, 'needle_insertion')
        print(f'fast JointState parse:     {n / (time.perf_counter() - t0):>10,.0f} msgs/s')
        t0 = time.perf_counter()
        for _ in range(n):
            parse_wrench(wr)
        print(f'fast WrenchStamped parse:  {n / (time.perf_counter() - t0):>10,.0f} msgs/s')


if __name__ == '__main__':
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200_000)
