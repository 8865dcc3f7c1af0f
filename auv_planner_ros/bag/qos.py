"""QoS profiles as rosbag2 stores them (``offered_qos_profiles``), and their rclpy form.

rosbag2 records, per topic, the QoS every publisher offered. Metadata version 9 (Jazzy) writes
the policies by name (``keep_last``, ``reliable``, ``transient_local``, ``automatic``);
versions up to 8 wrote the rmw enum integers. Both forms are read here. In ``metadata.yaml``
v9 the profiles are a YAML sequence; in an MCAP channel's metadata they are that sequence
dumped to a string. Durations are rmw_time_t ``{sec, nsec}``; the "infinite" values Foxy-era
RMWs reported are mapped to ``RMW_DURATION_INFINITE`` as rosbag2_storage's ``qos.cpp`` does.

The record/replay QoS choices follow rosbag2 as well: the recorder requests reliable (or
transient_local) only if *every* publisher offers it, so it connects to all of them; replay
offers the recorded profile when all recorded publishers agreed, else the default. Replay also
reads rosbag2's QoS override files (``ros2 bag play --qos-profile-overrides-path``: a mapping
of topic name to policies by short name, durations as ``{sec, nsec}``; policies not given take
rclpy's defaults), and offers an ``OccupancyGrid`` recorded without QoS reliable +
transient_local, as Nav2's map_server publishes maps, so late subscribers still get it.
"""
from __future__ import annotations

from typing import Any, Iterable, Mapping, Sequence

import yaml

__all__ = ['QosDict', 'DURATION_INFINITE', 'default_profile', 'normalize_profile',
           'parse_profiles', 'dump_profiles', 'profile_to_dict', 'profile_from_dict',
           'metadata_profiles', 'adapt_request_to_offers', 'adapt_offer_to_recorded',
           'is_transient_local', 'is_reliable', 'MAP_SERVER_PROFILE', 'load_qos_overrides',
           'parse_qos_overrides', 'replay_offer']

QosDict = dict[str, Any]

DURATION_INFINITE = {'sec': 9223372036, 'nsec': 854775807}
_FOXY_INFINITES = ({'sec': 2147483647, 'nsec': 4294967295},
                   {'sec': 2147483647, 'nsec': 2147483647})
_INT64_MAX = 0x7FFFFFFFFFFFFFFF

# rmw enum values (rmw/types.h), index = integer value
_HISTORY = ('system_default', 'keep_last', 'keep_all', 'unknown')
_RELIABILITY = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
_DURABILITY = ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available')
_LIVELINESS = ('system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
               'best_available')
_POLICIES = {'history': _HISTORY, 'reliability': _RELIABILITY, 'durability': _DURABILITY,
             'liveliness': _LIVELINESS}
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')
_ORDER = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
          'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions')


# what Nav2's map_server offers on ``map``: the last map, latched for late subscribers
MAP_SERVER_PROFILE = {'history': 'keep_last', 'depth': 1, 'reliability': 'reliable',
                      'durability': 'transient_local'}
_LATCHED_TYPES = ('nav_msgs/msg/OccupancyGrid',)


def default_profile(depth: int = 10) -> QosDict:
    """rclcpp's default: keep_last(depth), reliable, volatile, unspecified durations."""
    zero = {'sec': 0, 'nsec': 0}
    return {'history': 'keep_last', 'depth': depth, 'reliability': 'reliable',
            'durability': 'volatile', 'deadline': dict(zero), 'lifespan': dict(zero),
            'liveliness': 'system_default', 'liveliness_lease_duration': dict(zero),
            'avoid_ros_namespace_conventions': False}


def _policy_name(kind: str, value: Any) -> str:
    names = _POLICIES[kind]
    if isinstance(value, bool):
        value = int(value)
    if isinstance(value, int):
        return names[value] if 0 <= value < len(names) else 'unknown'
    text = str(value).strip().lower()
    return text if text in names else 'unknown'


def _duration(value: Any) -> dict[str, int]:
    if isinstance(value, Mapping):
        t = {'sec': int(value.get('sec', 0)), 'nsec': int(value.get('nsec', 0))}
    elif isinstance(value, int):
        t = {'sec': value // 1_000_000_000, 'nsec': value % 1_000_000_000}
    else:
        t = {'sec': 0, 'nsec': 0}
    if t in _FOXY_INFINITES or t['sec'] * 1_000_000_000 + t['nsec'] >= _INT64_MAX:
        return dict(DURATION_INFINITE)
    return t


def normalize_profile(item: Mapping[str, Any]) -> QosDict:
    """One stored profile (any metadata version) -> the v9 named form, all keys present."""
    out = default_profile(int(item.get('depth', 0) or 0))
    for kind in _POLICIES:
        if kind in item:
            out[kind] = _policy_name(kind, item[kind])
    for key in _DURATIONS:
        if key in item:
            out[key] = _duration(item[key])
    out['avoid_ros_namespace_conventions'] = bool(item.get('avoid_ros_namespace_conventions',
                                                           False))
    return out


def parse_profiles(stored: str | Sequence[Mapping[str, Any]] | None) -> list[QosDict]:
    """``offered_qos_profiles`` as stored (YAML text, a list, '' or None) -> list of dicts."""
    if stored is None or stored == '':
        return []
    if isinstance(stored, (str, bytes)):
        loaded = yaml.safe_load(stored)
        if loaded is None:
            return []
        if not isinstance(loaded, list):
            raise ValueError(f'offered_qos_profiles is not a list: {stored!r:.80}')
        stored = loaded
    return [normalize_profile(p) for p in stored if isinstance(p, Mapping)]


def _encode(profile: Mapping[str, Any], version: int) -> QosDict:
    p = normalize_profile(profile)
    if version < 9:
        for kind, names in _POLICIES.items():
            p[kind] = names.index(p[kind])
    return {k: p[k] for k in _ORDER}


def dump_profiles(profiles: Iterable[Mapping[str, Any]], version: int = 9) -> str:
    """The YAML text rosbag2 puts into MCAP channel metadata (and v<=8 ``metadata.yaml``)."""
    items = [_encode(p, version) for p in profiles]
    if not items:
        return ''
    lines: list[str] = []
    for item in items:
        first = True
        for key, value in item.items():
            lead = '- ' if first else '  '
            first = False
            if isinstance(value, dict):
                lines.append(f'{lead}{key}:')
                lines.append(f'    sec: {value["sec"]}')
                lines.append(f'    nsec: {value["nsec"]}')
            elif isinstance(value, bool):
                lines.append(f'{lead}{key}: {"true" if value else "false"}')
            else:
                lines.append(f'{lead}{key}: {value}')
    return '\n'.join(lines)


def metadata_profiles(profiles: Iterable[Mapping[str, Any]], version: int = 9
                      ) -> list[QosDict] | str:
    """``offered_qos_profiles`` for ``metadata.yaml``: a list in v9, a YAML string before."""
    if version >= 9:
        return [_encode(p, version) for p in profiles]
    return dump_profiles(profiles, version)


def is_reliable(profile: Mapping[str, Any]) -> bool:
    """Whether a stored profile offers reliable delivery."""
    return normalize_profile(profile)['reliability'] == 'reliable'


def is_transient_local(profile: Mapping[str, Any]) -> bool:
    """Whether a stored profile is latched (late joiners get the last messages)."""
    return normalize_profile(profile)['durability'] == 'transient_local'


# -- rclpy conversions (rclpy is imported lazily so the YAML side works without ROS) -----------

def profile_to_dict(qos: Any) -> QosDict:
    """An ``rclpy.qos.QoSProfile`` -> stored form."""
    return normalize_profile({
        'history': int(qos.history), 'depth': int(qos.depth),
        'reliability': int(qos.reliability), 'durability': int(qos.durability),
        'deadline': int(qos.deadline.nanoseconds), 'lifespan': int(qos.lifespan.nanoseconds),
        'liveliness': int(qos.liveliness),
        'liveliness_lease_duration': int(qos.liveliness_lease_duration.nanoseconds),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    })


def profile_from_dict(profile: Mapping[str, Any], *, depth: int | None = None) -> Any:
    """Stored form -> ``rclpy.qos.QoSProfile``; ``depth`` overrides the stored depth.

    An unknown history or a keep_last depth of 0 (what older rosbag2 recorded) becomes
    keep_last with the given or default depth, as rosbag2's ``default_history()`` does.
    """
    from rclpy.duration import Duration
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                           ReliabilityPolicy)
    p = normalize_profile(profile)

    def dur(t: Mapping[str, int]) -> Duration:
        return Duration(nanoseconds=min(t['sec'] * 1_000_000_000 + t['nsec'], _INT64_MAX))

    def policy(enum: Any, name: str, fallback: Any) -> Any:
        try:
            return enum[name.upper()]
        except KeyError:
            return fallback

    history = policy(HistoryPolicy, p['history'], HistoryPolicy.KEEP_LAST)
    d = depth if depth is not None else p['depth']
    if history not in (HistoryPolicy.KEEP_LAST, HistoryPolicy.KEEP_ALL) or (
            history == HistoryPolicy.KEEP_LAST and d <= 0):
        history = HistoryPolicy.KEEP_LAST
        d = d if d > 0 else 10
    reliability = policy(ReliabilityPolicy, p['reliability'], ReliabilityPolicy.RELIABLE)
    if reliability == ReliabilityPolicy.UNKNOWN:
        reliability = ReliabilityPolicy.RELIABLE
    durability = policy(DurabilityPolicy, p['durability'], DurabilityPolicy.VOLATILE)
    if durability == DurabilityPolicy.UNKNOWN:
        durability = DurabilityPolicy.VOLATILE
    liveliness = policy(LivelinessPolicy, p['liveliness'], LivelinessPolicy.SYSTEM_DEFAULT)
    if liveliness == LivelinessPolicy.UNKNOWN:
        liveliness = LivelinessPolicy.SYSTEM_DEFAULT
    return QoSProfile(history=history, depth=max(int(d), 1), reliability=reliability,
                      durability=durability, deadline=dur(p['deadline']),
                      lifespan=dur(p['lifespan']), liveliness=liveliness,
                      liveliness_lease_duration=dur(p['liveliness_lease_duration']),
                      avoid_ros_namespace_conventions=p['avoid_ros_namespace_conventions'])


def adapt_request_to_offers(offers: Sequence[Mapping[str, Any]], depth: int = 1000) -> Any:
    """The subscription QoS that connects to every publisher (rosbag2's rule).

    Reliable only if all offer reliable, transient_local only if all offer it (so latched maps
    are received); deadline/liveliness unspecified. ``depth`` is large because a recorder must
    not lose messages while its writer thread is busy.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    reliable = bool(offers) and all(is_reliable(p) for p in offers)
    latched = bool(offers) and all(is_transient_local(p) for p in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                    else DurabilityPolicy.VOLATILE))


def adapt_offer_to_recorded(profiles: Sequence[Mapping[str, Any]], depth: int = 1000) -> Any:
    """The publisher QoS replay offers for a topic recorded with ``profiles``.

    When all recorded publishers agree on the policies that matter for matching, offer that
    profile (so a recorded latched ``map`` is latched again, with its own depth, or depth 1 when
    the recorder only learnt the policies from discovery); otherwise the rclcpp default.
    Volatile topics get ``depth`` so bursts of messages sharing one timestamp are not
    overwritten before a reliable subscriber acknowledges them.
    """
    if not profiles:
        return profile_from_dict(default_profile(depth))
    keys = ('reliability', 'durability', 'deadline', 'liveliness', 'liveliness_lease_duration')
    norm = [normalize_profile(p) for p in profiles]
    if any(any(p[k] != norm[0][k] for k in keys) for p in norm[1:]):
        return profile_from_dict(default_profile(depth))
    p = norm[0]
    if p['durability'] == 'transient_local':
        # latched: keep what the publisher kept; discovery reports no depth, then keep the
        # last message only, as map_server does
        keep = p['depth'] if p['history'] == 'keep_last' and p['depth'] > 0 else 1
        return profile_from_dict(p, depth=keep)
    return profile_from_dict(p, depth=max(depth, p['depth']))


def parse_qos_overrides(doc: Any, *, source: str = 'QoS overrides') -> dict[str, QosDict]:
    """rosbag2's override mapping (topic -> policies) -> {absolute topic: stored profile}.

    The checks of ``ros2 bag play``: known keys only, policies by their short names, durations
    with both ``sec`` and ``nsec``, no negative depth or duration.
    """
    if doc is None:
        return {}
    if not isinstance(doc, Mapping):
        raise ValueError(f'{source}: expected a mapping of topic names to QoS policies')
    out: dict[str, QosDict] = {}
    for topic, policies in doc.items():
        where = f'{source}: topic {topic}'
        if not isinstance(policies, Mapping):
            raise ValueError(f'{where}: expected a mapping of QoS policies')
        for key, value in policies.items():
            if key in _POLICIES:
                if str(value).lower() not in _POLICIES[key] or str(value).lower() == 'unknown':
                    raise ValueError(f'{where}: {key} {value!r} is not one of '
                                     f'{", ".join(n for n in _POLICIES[key] if n != "unknown")}')
            elif key in _DURATIONS:
                if not (isinstance(value, Mapping) and 'sec' in value and 'nsec' in value):
                    raise ValueError(f'{where}: {key} needs both sec and nsec')
                if int(value['sec']) < 0 or int(value['nsec']) < 0:
                    raise ValueError(f'{where}: {key} may not be negative')
            elif key == 'depth':
                if not isinstance(value, int) or value < 0:
                    raise ValueError(f'{where}: depth must be an integer >= 0')
            elif key != 'avoid_ros_namespace_conventions':
                raise ValueError(f'{where}: unexpected key {key!r} for a QoS profile')
        name = str(topic) if str(topic).startswith('/') else '/' + str(topic)
        out[name] = normalize_profile(policies)
    return out


def load_qos_overrides(path: str) -> dict[str, QosDict]:
    """Read a ``--qos-profile-overrides-path`` file; ValueError naming the file when invalid."""
    try:
        with open(path, encoding='utf-8') as fh:
            doc = yaml.safe_load(fh)
    except OSError as e:
        raise ValueError(f'cannot read QoS overrides {path}: {e.strerror or e}') from None
    except yaml.YAMLError as e:
        raise ValueError(f'QoS overrides {path} are not valid YAML: {e}') from None
    return parse_qos_overrides(doc, source=str(path))


def replay_offer(msgtype: str, recorded: Sequence[Mapping[str, Any]],
                 override: Mapping[str, Any] | None = None, depth: int = 1000
                 ) -> tuple[Any, str]:
    """The QoS replay offers for a topic, and why: ``override`` (from an overrides file)
    wins; a map type recorded without QoS is latched like map_server's; otherwise
    :func:`adapt_offer_to_recorded`."""
    if override is not None:
        return profile_from_dict(override), 'from the QoS overrides file'
    if not recorded and msgtype in _LATCHED_TYPES:
        return (profile_from_dict(MAP_SERVER_PROFILE),
                'no QoS recorded; offered reliable + transient_local (depth 1) as map_server '
                'does, so late subscribers get the map')
    return adapt_offer_to_recorded(recorded, depth), ('as recorded' if recorded else
                                                      'no QoS recorded; rclcpp default')
