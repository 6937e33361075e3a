"""Executor helpers (imports rclpy): EventsExecutor when this rclpy has it, driven by spin_once."""

from __future__ import annotations

import time
from typing import Callable

import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor


def make_executor(context=None) -> Executor:
    """rclpy's EventsExecutor (experimental in Jazzy) if present, else the single-threaded one."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def spin_until(executor: Executor, stop: Callable[[], bool], timeout_s: float | None = None,
               tick_s: float = 0.25, context=None) -> bool:
    """Spin until ``stop()`` (True) or ``timeout_s`` passes (False). EventsExecutor.spin()
    busy-loops, so this drives ``spin_once`` with a timeout instead."""
    end = None if timeout_s is None else time.monotonic() + timeout_s
    while rclpy.ok(context=context) and not stop():
        if end is not None and time.monotonic() >= end:
            return False
        executor.spin_once(timeout_sec=tick_s)
    return stop()
