"""Fast DDS settings for a team's processes: a profiles file that gives the writers of the
latched topics that are written now and then a short heartbeat period.

A transient-local writer hands its history to a reader that joins later.  When the writer
learns of the reader before the reader has learnt of the writer (discovery runs both ways,
each at its own pace), the reader drops the history it is sent, and it gets the history again
only after the writer's next periodic heartbeat, to which it answers with a negative
acknowledgement.  Fast DDS's default heartbeat period is 3 s, so a latecomer to the world's
terrain (the recorder, whose readiness the team waits for; a map joining the team; ``ros2
topic echo``) waited up to 3 s for it: measured on example1, the recorder's terrain came
3.2-3.4 s after its subscriptions had matched, against 0.1-0.2 s with these profiles.

rmw_fastrtps looks a publisher's profile up by its topic name (the ROS name, before
mangling) in the file that ``FASTRTPS_DEFAULT_PROFILES_FILE`` names, and lays the ROS QoS
over it: the heartbeat period, which ROS does not set, stays the profile's.  A writer
whose readers have acknowledged everything sends no periodic heartbeats, so the short
period costs nothing once the latched message is in.  Plain text and the standard library:
no rclpy here.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

from wisar_msgs_py.topics import REPORTS

#: The environment variable through which Fast DDS 2 (Jazzy) reads a profiles file.
PROFILES_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: The latched writers' heartbeat period (s).
LATCHED_HEARTBEAT_PERIOD_S = 0.1

_NS = 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'


def latched_profiles_xml(topics, period_s: float = LATCHED_HEARTBEAT_PERIOD_S) -> str:
    """A Fast DDS profiles document: one ``<publisher>`` profile per topic of ``topics``
    (names, each once, in the order given), with the heartbeat period ``period_s``."""
    if not (isinstance(period_s, (int, float)) and math.isfinite(period_s) and period_s > 0):
        raise ValueError(f'period_s: must be a positive number of seconds, got {period_s!r}')
    sec = int(period_s)
    nanosec = int(round((period_s - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    names = list(dict.fromkeys(topics))
    for n in names:
        if not isinstance(n, str) or not n.startswith('/'):
            raise ValueError(f'topics: a fully qualified topic name is needed, got {n!r}')
    period = f'<sec>{sec}</sec><nanosec>{nanosec}</nanosec>'
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<dds xmlns="{_NS}">', '  <profiles>']
    for n in names:
        lines += [f'    <publisher profile_name={quoteattr(n)}>',
                  f'      <times><heartbeatPeriod>{period}</heartbeatPeriod></times>',
                  '    </publisher>']
    lines += ['  </profiles>', '</dds>', '']
    return '\n'.join(lines)


def latched_topics(specs) -> list[str]:
    """The names of the latched topics among ``specs``
    (:class:`~wisar_msgs_py.topics.TopicSpec`) that are written now and then: the maps, the
    origin, the curves, the plans and the events.  Not the reports: they are latched only so
    that the world gets the current step's, and each vehicle writes one every step, so that
    its writers nearly always have a sample in flight, and would send the short heartbeat
    all through the search."""
    return [s.name for s in specs if s.qos.latched and s.name != REPORTS]
