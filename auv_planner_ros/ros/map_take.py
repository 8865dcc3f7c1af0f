"""Taking large serialised messages off the executor thread, without the interpreter lock.

rclpy's executor takes a message (``rcl_take_serialized_message``, then a copy into Python
bytes) on the thread that runs the control timer, holding the interpreter lock: a 4096^2
``OccupancyGrid`` (16 MB) costs ~50 ms of it on a loaded machine, a whole 20 Hz period, so
maps made control ticks late (``py-spy record --gil`` on a node under map churn: the
executor's ``_take_subscription`` was the largest holder of the lock).

Here the subscription is created in a callback group the executor never runs
(:class:`NeverExecuted`: rclpy's documented extension point, ``CallbackGroup.can_execute``),
so the executor neither waits on it nor takes from it; the node's map thread takes instead
(:class:`SerializedTake`), calling rcl through ``ctypes``, which releases the interpreter lock
for the call, into one buffer. The bytes are then read by that thread in place (a numpy
view of the buffer) and converted, after which the buffer may be released
(:meth:`SerializedTake.release`) until the next take.

The subscription (its DDS reader, QoS, transient-local history) is rclpy's own; only who
takes from it changes. Where rcl cannot be bound (:func:`SerializedTake.available`), the
node keeps the executor's take.
"""
from __future__ import annotations

import ctypes
import ctypes.util
from typing import Any

import numpy as np
from rclpy.callback_groups import CallbackGroup

__all__ = ['NeverExecuted', 'SerializedTake']

_RCL_RET_OK = 0
_RCL_RET_SUBSCRIPTION_TAKE_FAILED = 401


class NeverExecuted(CallbackGroup):
    """A callback group whose entities the executor never waits on nor runs (module doc)."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        pass


class _Allocator(ctypes.Structure):       # rcutils_allocator_t
    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _Uint8Array(ctypes.Structure):      # rcutils_uint8_array_t == rcl_serialized_message_t
    _fields_ = [('buffer', ctypes.POINTER(ctypes.c_uint8)), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


def _library(name: str) -> ctypes.CDLL:
    """The already loaded library (rclpy loaded it), by soname, else by the loader's search."""
    try:
        return ctypes.CDLL(f'lib{name}.so')
    except OSError:
        found = ctypes.util.find_library(name)
        if found is None:
            raise
        return ctypes.CDLL(found)


_BINDING: tuple | None = None


def _binding() -> tuple:
    global _BINDING
    if _BINDING is None:
        rcl, rcutils = _library('rcl'), _library('rcutils')
        take = rcl.rcl_take_serialized_message
        take.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Uint8Array), ctypes.c_void_p,
                         ctypes.c_void_p]
        take.restype = ctypes.c_int
        default = rcutils.rcutils_get_default_allocator
        default.argtypes = []
        default.restype = _Allocator
        init = rcutils.rcutils_uint8_array_init
        init.argtypes = [ctypes.POINTER(_Uint8Array), ctypes.c_size_t,
                         ctypes.POINTER(_Allocator)]
        init.restype = ctypes.c_int
        fini = rcutils.rcutils_uint8_array_fini
        fini.argtypes = [ctypes.POINTER(_Uint8Array)]
        fini.restype = ctypes.c_int
        _BINDING = (take, default, init, fini)
    return _BINDING


class SerializedTake:
    """Takes the newest serialised message of an rclpy subscription into a buffer it keeps;
    call from one thread only (module doc)."""

    def __init__(self, subscription: Any) -> None:
        self._sub = subscription
        self._take, default, init, self._fini = _binding()
        self._msg = _Uint8Array()
        self.taken = 0          # messages taken so far (a newer one supersedes an older)
        alloc = default()
        if init(ctypes.byref(self._msg), 0, ctypes.byref(alloc)) != _RCL_RET_OK:
            raise RuntimeError('rcutils_uint8_array_init failed')

    @staticmethod
    def available() -> bool:
        """Whether rcl and rcutils can be bound in this process."""
        try:
            _binding()
        except (OSError, AttributeError):
            return False
        return True

    def take(self) -> np.ndarray | None:
        """The CDR bytes of the newest message not taken yet, as a uint8 view of the buffer
        (valid until the next call), or None when there is none. The interpreter lock is
        released while rcl copies the message. Raises ``rclpy`` ``InvalidHandle`` once the
        subscription is destroyed (rclpy defers its destruction while a take runs)."""
        newest = None
        with self._sub.handle:
            ptr = self._sub.handle.pointer
            while True:
                ret = self._take(ptr, ctypes.byref(self._msg), None, None)
                if ret == _RCL_RET_SUBSCRIPTION_TAKE_FAILED:
                    break
                if ret != _RCL_RET_OK:
                    raise RuntimeError(f'rcl_take_serialized_message returned {ret}')
                newest = int(self._msg.buffer_length)
                self.taken += 1
        if newest is None:
            return None
        return np.ctypeslib.as_array(self._msg.buffer, shape=(newest,))

    def release(self) -> None:
        """Free the buffer between takes (no view of it may be used afterwards): a one-shot
        node's map thread holds no 16 MB of it while a search runs; the next take allocates
        it again, on the map thread, with the interpreter lock released."""
        self.close()
        _, default, init, _ = _binding()
        alloc = default()
        if init(ctypes.byref(self._msg), 0, ctypes.byref(alloc)) != _RCL_RET_OK:
            raise RuntimeError('rcutils_uint8_array_init failed')

    def close(self) -> None:
        """Free the buffer (no view of it may be used afterwards)."""
        if self._msg.buffer:
            self._fini(ctypes.byref(self._msg))
