"""Fault injection for the multi-process tests (imported at start-up by every Python process
that has this folder on PYTHONPATH; does nothing unless ``WISAR_TEST_FAULTS`` is set).

``WISAR_TEST_FAULTS`` is a JSON list of faults, each applied only in the node process whose
command line names ``<node>.params.yaml``::

    {"node": "world", "at": "wisar_sim.world:World.observe", "k": 40, "action": "raise"}
    {"node": "uav_2", "at": "wisar_agents.uav:UavBehaviour.step", "flag": "/tmp/x",
     "action": "hang"}

    {"node": "coordinator", "at": "wisar_coordinator.decisions:default_team_replanner",
     "action": "delay", "seconds": 5}

``at`` is the function to wrap (``module:function`` or ``module:Class.method``).  The fault
fires on the call whose first argument after ``self`` is step ``k`` (a step number, or an
object with ``.k``), on every call while the file ``flag`` exists, or (neither given) on
every call.  ``raise`` raises ``RuntimeError('injected fault')``; ``hang`` never returns (a
computation that is stuck, inside the node's own code, while its heartbeat thread goes on);
``delay`` makes the call ``seconds`` slower (a long computation that does end).  No
production code knows about any of this.
"""

import json
import os
import sys


def _install(fault):
    import functools
    import importlib
    import time
    mod_name, qual = fault['at'].split(':')
    owner = importlib.import_module(mod_name)
    parts = qual.split('.')
    for part in parts[:-1]:
        owner = getattr(owner, part)
    attr = parts[-1]
    original = getattr(owner, attr)

    def fires(args):
        if 'k' in fault:
            if len(args) < 2:
                return False
            k = getattr(args[1], 'k', args[1])
            return isinstance(k, int) and k == int(fault['k'])
        if 'flag' in fault:
            return os.path.exists(fault['flag'])
        return True

    @functools.wraps(original)
    def wrapper(*args, **kwargs):
        if fires(args):
            if fault['action'] == 'raise':
                raise RuntimeError('injected fault')
            if fault['action'] == 'delay':
                time.sleep(float(fault['seconds']))
            else:
                while True:
                    time.sleep(0.05)
        return original(*args, **kwargs)

    setattr(owner, attr, wrapper)


def _main():
    spec = os.environ.get('WISAR_TEST_FAULTS')
    if not spec:
        return
    argv = ' '.join(sys.argv)
    for fault in json.loads(spec):
        if f"/{fault['node']}.params.yaml" in argv:
            _install(fault)


_main()
