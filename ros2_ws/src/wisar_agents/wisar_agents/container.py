"""Several vehicle nodes in one process, on one executor, like a component container.

    vehicle_container --vehicles uav_1,ugv_2,ugv_3 --ros-args --params-file uav_1.params.yaml \
        --params-file ugv_2.params.yaml --params-file ugv_3.params.yaml

Each vehicle stays a node of its own: its namespace (``/uav_1``), its topics, its parameters
(the section of its fully qualified name, ``/uav_1/uav_node``, in the params files), its
heartbeat and its watchdogs; only the process, the executor, the mission context (the
terrain and curves, mapped in once) and the subscriptions to the two team-wide inputs
(``/world/observations`` and ``/search/commands``, each record decoded once for all:
:class:`~wisar_agents.vehicle_node.SharedInputs`) are shared.  Killing the process loses exactly these
vehicles; the coordinator re-plans the rest.  ``scripts/run_team.sh
--vehicles-per-process K`` starts the team this way.
"""

from __future__ import annotations

import argparse
import sys

from rclpy.utilities import remove_ros_args

from wisar_msgs_py.node_common import run_nodes
from wisar_msgs_py.topics import is_vehicle_name, vehicle_namespace

LABEL = 'vehicle_container'


def parse_vehicles(argv) -> list[str]:
    """The ``--vehicles`` list of a container's command line (its ROS arguments left out);
    ValueError with one line for a bad one."""
    p = argparse.ArgumentParser(prog=LABEL, add_help=False)
    p.add_argument('--vehicles', required=True)
    a, rest = p.parse_known_args(remove_ros_args(list(argv)))
    if rest:
        raise ValueError(f'unknown arguments: {" ".join(rest)}')
    names = [n.strip() for n in a.vehicles.split(',') if n.strip()]
    if not names:
        raise ValueError('--vehicles: must name at least one vehicle')
    for n in names:
        if not is_vehicle_name(n):
            raise ValueError(f'--vehicles: not a vehicle name: {n!r}')
    if len(set(names)) != len(names):
        raise ValueError('--vehicles: a vehicle is named twice')
    return names


def main(args=None) -> int:
    from wisar_agents.uav_node import UavNode
    from wisar_agents.ugv_node import UgvNode
    from wisar_agents.vehicle_node import SharedInputs
    argv = sys.argv if args is None else args
    try:
        names = parse_vehicles(argv[1:])
    except ValueError as exc:
        print(f'{LABEL}: {exc}', file=sys.stderr)
        return 2
    shared = {}
    inputs = SharedInputs()

    def maker(name):
        cls = UavNode if name.startswith('uav') else UgvNode

        def make():
            node = cls(ctx=shared.get('ctx'), inputs=inputs, namespace=vehicle_namespace(name))
            if node.name != name:
                raise ValueError(f'vehicle: the node in {vehicle_namespace(name)} drives '
                                 f'{node.name} (its params file section names another)')
            shared.setdefault('ctx', node.ctx)  # the first node maps the context in
            return node
        return make

    return run_nodes([maker(n) for n in names], LABEL, argv)


if __name__ == '__main__':
    sys.exit(main())
