"""Message <-> core conversions at the node boundary: maps, poses, paths, yaw quaternions.

``nav_msgs/OccupancyGrid`` -> :class:`~auv_planner_ros.core.terrain.Terrain`:

- cell values 0..100 are elevation x 100 (Nav2's trinary/scale maps are the special case
  0 = free, 100 = occupied), so ``elevation = value / 100``;
- ``-1`` (unknown) becomes elevation 1.0, i.e. unsafe at every ``tau``: a vehicle must not plan
  through seabed nobody has surveyed;
- any other value (-128..-2, 101..127) is a malformed map and is refused;
- ``info.origin`` is read as the world position of cell (0, 0) itself, the package's contract
  (``world = origin + resolution * (x, y)``, cell (0, 0) at x = y = 0), the same reading
  ``core.maps`` gives a map_server YAML origin. Nav2's costmaps take the origin as that cell's
  outer corner, so positions agree with theirs to within half a cell. Rotated map origins are
  refused (the planners work on axis-aligned grids).

The value mapping itself is ``core.maps.occupancy_terrain`` / ``core.maps.terrain_occupancy``
(the latter keeps the unsafe mask exact at the terrain's tau); this module adds the message
checks around them.

Every refusal raises :class:`~auv_planner_ros.core.errors.MapFormatError` with a sentence a
user can act on; the nodes put it on ``diagnostics`` and keep running.

Path messages of thousands of poses are slow to build and serialise through rclpy's generic
converter (~20 us per pose), so :func:`path_cdr` writes a ``nav_msgs/Path`` directly as CDR
bytes with numpy (publishers accept serialised bytes); :func:`path_msg` builds the message
object for callers that need one. Both produce the same message.

The other way, a map of 4096^2 cells takes rclpy ~60 ms to deserialise, all of it holding the
interpreter lock, on the executor thread that also runs the control timer; the nodes take the
map serialised (``raw=True``, on the map thread: ``ros.map_take``) and :func:`map_from_cdr`
reads it there: the fixed fields with ``struct``, the cells as a view of the bytes
(:func:`occupancy_grid_from_cdr` gives the whole message, the cells copied).
"""
from __future__ import annotations

import array
import hashlib
import math
import struct
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Quaternion
from nav_msgs.msg import OccupancyGrid, Odometry, Path
import numpy as np
from sensor_msgs.msg import Image

from ..core.currents import CurrentField
from ..core.episode_types import GoalRequest
from ..core.errors import AuvPlannerError, CurrentsError, MapFormatError
from ..core.maps import occupancy_terrain, terrain_occupancy
from ..core.terrain import Terrain

__all__ = ['terrain_from_occupancy_grid', 'occupancy_grid_from_terrain', 'yaw_to_quaternion',
           'quaternion_to_yaw', 'pose_to_grid', 'odometry_to_grid', 'odometry_fields',
           'goal_request', 'map_key', 'convert_map', 'path_msg', 'path_cdr', 'currents_image',
           'currents_from_image', 'CURRENTS_ENCODING', 'occupancy_grid_from_cdr', 'map_from_cdr']


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def terrain_from_occupancy_grid(msg: OccupancyGrid, *, tau: float = 0.6,
                                cells: np.ndarray | None = None) -> Terrain:
    """The Terrain an OccupancyGrid describes (see the module docstring for the mapping);
    ``cells``: its cells when ``msg.data`` is left empty (:func:`map_from_cdr`)."""
    info = msg.info
    w, h = int(info.width), int(info.height)
    if w == 0 or h == 0:
        raise MapFormatError(f'empty map: width x height is {w} x {h}')
    n = len(msg.data) if cells is None else len(cells)
    if n != w * h:
        raise MapFormatError(f'map data has {n} cells but width x height is {w} x {h} = '
                             f'{w * h}')
    res = float(info.resolution)
    if not math.isfinite(res) or res <= 0.0:
        raise MapFormatError(f'map resolution must be a positive number of metres, got {res}')
    o = info.origin
    ox, oy = float(o.position.x), float(o.position.y)
    if not _finite(ox, oy):
        raise MapFormatError(f'map origin must be finite, got ({ox}, {oy})')
    q = o.orientation
    if not _finite(q.x, q.y, q.z, q.w):
        raise MapFormatError('map origin orientation is not finite')
    if abs(quaternion_to_yaw(q)) > 1e-6 or abs(q.x) > 1e-6 or abs(q.y) > 1e-6:
        raise MapFormatError('rotated map origins are not supported: the map must be axis '
                             'aligned with its frame')
    if h < 2 or w < 2:
        raise MapFormatError(f'map must be at least 2 x 2 cells, got {w} x {h}')
    if cells is not None:
        data = cells.view(np.int8)
    else:
        try:  # array.array / bytes: zero-copy
            data = np.frombuffer(msg.data, dtype=np.int8)
        except TypeError:  # a plain list
            data = np.asarray(msg.data, dtype=np.int8)
    # values outside -1..100 are refused there, with the first one and its index
    return occupancy_terrain(data.reshape(h, w), tau=tau, resolution=res, origin=(ox, oy),
                             unknown='unsafe')


def map_key(msg: OccupancyGrid, cells: np.ndarray | None = None) -> bytes:
    """What makes two maps the same map: geometry and cell values (not the stamp), as a
    digest. The cells (``msg.data``, or ``cells`` when given) are hashed through the buffer
    protocol, without a copy (a 4096^2 grid is 16 MB), and hashlib releases the interpreter
    lock while it hashes them."""
    i, o = msg.info, msg.info.origin
    head = repr((i.width, i.height, i.resolution, o.position.x, o.position.y, o.position.z,
                 o.orientation.x, o.orientation.y, o.orientation.z, o.orientation.w,
                 msg.header.frame_id)).encode()
    h = hashlib.blake2b(head, digest_size=20)
    data = msg.data if cells is None else cells
    h.update(data if isinstance(data, (bytes, bytearray, memoryview, array.array, np.ndarray))
             else bytes(array.array('b', data)))
    return h.digest()


def convert_map(msg: OccupancyGrid, *, tau: float, frame: str,
                cells: np.ndarray | None = None) -> tuple[Terrain | None, str, str]:
    """(terrain, frame, '') or (None, frame, why it is refused); the masks every tick reads
    are computed here too, so no tick pays for them. ``cells``: as for
    :func:`terrain_from_occupancy_grid`."""
    try:
        terrain = terrain_from_occupancy_grid(msg, tau=tau, cells=cells)
    except (AuvPlannerError, ValueError) as e:
        return None, frame, str(e)
    terrain.unsafe_u8  # noqa: B018 — computed now, on this thread
    return terrain, frame, ''


def occupancy_grid_from_cdr(raw: bytes) -> OccupancyGrid:
    """The ``nav_msgs/OccupancyGrid`` of serialised little-endian CDR bytes (what every rmw
    on x86 and ARM writes), as rclpy's ``deserialize_message`` gives it;
    :class:`MapFormatError` for bytes that are not one."""
    msg, cells = map_from_cdr(raw)
    data = array.array('b')
    data.frombytes(cells)
    msg.data = data
    return msg


def map_from_cdr(raw: Any) -> tuple[OccupancyGrid, np.ndarray]:
    """:func:`occupancy_grid_from_cdr` without copying the cells: the message with its
    ``data`` left empty, and the cells as a uint8 view of ``raw`` (bytes or a buffer; valid
    while it is). A node's map thread reads a 16 MB map this way: copying the cells into the
    message's array holds the interpreter lock."""
    buf = memoryview(raw)
    if len(buf) < 4 or buf[0] != 0 or buf[1] != 1:
        raise MapFormatError('map message: not little-endian CDR (encapsulation header '
                             f'{bytes(buf[:4]).hex() or "missing"})')
    end = '<'
    pos = 4

    def take(fmt: str, align: int) -> tuple:
        nonlocal pos
        pos += (-(pos - 4)) % align       # CDR aligns relative to the encapsulated body
        size = struct.calcsize(end + fmt)
        if pos + size > len(buf):
            raise MapFormatError(f'map message truncated: {len(buf)} bytes')
        out = struct.unpack_from(end + fmt, buf, pos)
        pos += size
        return out

    def text() -> str:
        nonlocal pos
        (n,) = take('I', 4)
        if n == 0 or pos + n > len(buf):
            raise MapFormatError('map message truncated in its frame_id')
        out = bytes(buf[pos:pos + n - 1]).decode('utf-8', 'replace')
        pos += n
        return out

    msg = OccupancyGrid()
    msg.header.stamp.sec, msg.header.stamp.nanosec = take('iI', 4)
    msg.header.frame_id = text()
    i = msg.info
    i.map_load_time.sec, i.map_load_time.nanosec = take('iI', 4)
    (i.resolution,) = take('f', 4)
    i.width, i.height = take('II', 4)
    p, q = i.origin.position, i.origin.orientation
    p.x, p.y, p.z, q.x, q.y, q.z, q.w = take('7d', 8)
    (n,) = take('I', 4)
    if pos + n > len(buf):
        raise MapFormatError(f'map message truncated: {n} cells announced, '
                             f'{len(buf) - pos} bytes follow')
    return msg, np.frombuffer(buf, dtype=np.uint8, count=n, offset=pos)


def occupancy_grid_from_terrain(terrain: Terrain, *, frame_id: str = 'map',
                                stamp: Time | None = None) -> OccupancyGrid:
    """The OccupancyGrid of a Terrain: elevation x 100 rounded to 0..100, unsafe mask exact."""
    msg = OccupancyGrid()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
        msg.info.map_load_time = stamp
    h, w = terrain.shape
    res = float(terrain.resolution)
    msg.info.resolution = res
    msg.info.width = w
    msg.info.height = h
    msg.info.origin.position.x = float(terrain.origin[0])
    msg.info.origin.position.y = float(terrain.origin[1])
    msg.info.origin.orientation.w = 1.0
    msg.data = array.array('b', terrain_occupancy(terrain).ravel().tobytes())
    return msg


def yaw_to_quaternion(yaw: float) -> Quaternion:
    """The rotation about +z by ``yaw`` radians."""
    q = Quaternion()
    q.z = math.sin(0.5 * yaw)
    q.w = math.cos(0.5 * yaw)
    return q


def quaternion_to_yaw(q: Quaternion) -> float:
    """Yaw (rotation about +z) of a quaternion, radians in (-pi, pi]."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_to_grid(terrain: Terrain, pose) -> tuple[np.ndarray, float]:
    """A geometry_msgs/Pose (map frame, metres) as a grid point (cells) and yaw (rad)."""
    x, y = float(pose.position.x), float(pose.position.y)
    if not _finite(x, y):
        raise ValueError(f'pose position is not finite: ({x}, {y})')
    return terrain.to_grid(np.array([x, y])), quaternion_to_yaw(pose.orientation)


def odometry_to_grid(terrain: Terrain, odom: Odometry) -> tuple[np.ndarray, float, float, float]:
    """Odometry as (grid point, yaw, surge m/s, yaw rate rad/s)."""
    p, yaw = pose_to_grid(terrain, odom.pose.pose)
    tw = odom.twist.twist
    return p, yaw, float(tw.linear.x), float(tw.angular.z)


def odometry_fields(odom: Odometry) -> tuple[tuple[float, float], tuple[float, ...],
                                             tuple[float, float]]:
    """The planar fields of an Odometry, unchecked: position (x, y), quaternion (x, y, z, w),
    twist (surge, yaw rate) — for ``core.pose_source.validate_odometry``."""
    p, q, tw = odom.pose.pose.position, odom.pose.pose.orientation, odom.twist.twist
    return ((float(p.x), float(p.y)), (float(q.x), float(q.y), float(q.z), float(q.w)),
            (float(tw.linear.x), float(tw.angular.z)))


def goal_request(msg: PoseStamped) -> GoalRequest:
    """A goal_pose message as the episode controller takes it (checked there)."""
    return GoalRequest(msg.header.frame_id, float(msg.pose.position.x),
                       float(msg.pose.position.y))


def _yaws(points: np.ndarray) -> np.ndarray:
    """Heading of each pose along a polyline (the last keeps the previous one)."""
    n = len(points)
    yaw = np.zeros(n)
    if n > 1:
        d = np.diff(points, axis=0)
        yaw[:-1] = np.arctan2(d[:, 1], d[:, 0])
        yaw[-1] = yaw[-2]
    return yaw


def path_msg(terrain: Terrain, points: np.ndarray, *, frame_id: str = 'map',
             stamp: Time | None = None) -> Path:
    """A nav_msgs/Path (world metres, headings along the path) from grid points."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    world = terrain.to_world(pts)
    yaws = _yaws(world)
    msg = Path()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    poses = []
    for (x, y), yaw in zip(world, yaws):
        ps = PoseStamped()
        ps.header = msg.header
        ps.pose.position.x = float(x)
        ps.pose.position.y = float(y)
        ps.pose.orientation = yaw_to_quaternion(float(yaw))
        poses.append(ps)
    msg.poses = poses
    return msg


def _cdr_string(s: str, offset: int) -> tuple[bytes, int]:
    """A CDR string (uint32 length with NUL, bytes, NUL) at ``offset``, 4-aligned."""
    raw = s.encode() + b'\0'
    pad = (-offset) % 4
    out = b'\0' * pad + np.uint32(len(raw)).tobytes() + raw
    return out, offset + len(out)


def path_cdr(terrain: Terrain, points: np.ndarray, *, frame_id: str = 'map',
             stamp: Time | None = None) -> bytes:
    """The serialised (CDR, little endian) nav_msgs/Path of :func:`path_msg`, built with numpy.

    Layout: encapsulation header, Path.header (stamp sec/nanosec, frame_id), uint32 pose
    count, then each PoseStamped (header, 3 + 4 float64 aligned to 8). Alignment is relative to
    the byte after the 4-byte encapsulation header; every pose after the first starts 8-aligned,
    so all of them share one layout and are written as a numpy structured array.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    world = terrain.to_world(pts)
    yaws = _yaws(world)
    sec = int(stamp.sec) if stamp is not None else 0
    nsec = int(stamp.nanosec) if stamp is not None else 0
    head = np.array([sec], dtype='<i4').tobytes() + np.array([nsec], dtype='<u4').tobytes()

    def header_bytes(offset: int) -> tuple[bytes, int]:
        pad = (-offset) % 4
        out = b'\0' * pad + head
        fid, end = _cdr_string(frame_id, offset + len(out))
        return out + fid, end

    body, off = header_bytes(0)
    pad = (-off) % 4
    body += b'\0' * pad + np.uint32(len(pts)).tobytes()
    off += pad + 4
    parts = [body]
    n = len(pts)
    if n:
        quat = np.zeros((n, 4))
        quat[:, 2] = np.sin(0.5 * yaws)
        quat[:, 3] = np.cos(0.5 * yaws)
        vals = np.zeros((n, 7))
        vals[:, 0:2] = world
        vals[:, 3:7] = quat
        # first pose: its own alignment
        hb, off = header_bytes(off)
        pad = (-off) % 8
        parts.append(hb + b'\0' * pad + vals[0].astype('<f8').tobytes())
        off += pad + 56
        if n > 1:
            hb2, off2 = header_bytes(off)  # off is 8-aligned now: the common layout
            pad2 = (-off2) % 8
            rec = len(hb2) + pad2 + 56
            arr = np.zeros((n - 1, rec), dtype=np.uint8)
            arr[:, :len(hb2)] = np.frombuffer(hb2, dtype=np.uint8)
            arr[:, len(hb2) + pad2:] = vals[1:].astype('<f8').view(np.uint8).reshape(n - 1, 56)
            parts.append(arr.tobytes())
    return b'\x00\x01\x00\x00' + b''.join(parts)


CURRENTS_ENCODING = '32FC2'


def currents_image(field: CurrentField, *, frame_id: str = 'map',
                   stamp: Time | None = None) -> Image:
    """The ``currents`` message: ``32FC2``, pixel (row, col) = (u, v) m/s of map cell
    (row, col) (row 0 first, as OccupancyGrid: not flipped like a camera image). A
    time-varying field is sent as its snapshot at the start."""
    msg = Image()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    h, w = field.shape
    msg.height, msg.width = h, w
    msg.encoding = CURRENTS_ENCODING
    msg.is_bigendian = 0
    msg.step = 8 * w
    uv = np.stack([field.u, field.v], axis=-1).astype('<f4')
    msg.data = array.array('B', uv.tobytes())
    return msg


def currents_from_image(msg: Image, terrain: Terrain) -> CurrentField:
    """The field a ``currents`` message carries, on the terrain's grid; :class:`CurrentsError`
    (one line) when its encoding, size or values are not what the map needs."""
    if msg.encoding != CURRENTS_ENCODING:
        raise CurrentsError(f'currents image encoding {msg.encoding!r}: expected '
                            f'{CURRENTS_ENCODING} (u, v in m/s)')
    h, w = terrain.shape
    if (msg.height, msg.width) != (h, w):
        raise CurrentsError(f'currents image is {msg.width}x{msg.height}; the map is {w}x{h}')
    if msg.step < 8 * w or len(msg.data) < msg.step * h:
        raise CurrentsError(f'currents image: step {msg.step} and {len(msg.data)} bytes do not '
                            f'hold {w}x{h} 32FC2 pixels')
    raw = np.frombuffer(bytes(msg.data), dtype='>f4' if msg.is_bigendian else '<f4',
                        count=msg.step * h // 4).reshape(h, msg.step // 4)[:, :2 * w]
    uv = raw.reshape(h, w, 2).astype(np.float32)
    return CurrentField(uv[..., 0], uv[..., 1], name='currents topic')
