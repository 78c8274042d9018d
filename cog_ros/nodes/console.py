"""Console-script entry for the nodes: default params file first, one-line start-up errors."""

from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Callable
from pathlib import Path

import rclpy
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from cog_ros.core.errors import CogError
from cog_ros.nodes.package_files import find_config_file


def default_params_file(node_name: str) -> Path | None:
    """``config/<node>.yaml`` from the work tree or the installed share/cog_ros/config."""
    return find_config_file(f'{node_name}.yaml')


def _debug_requested(argv: list[str]) -> bool:
    """``--log-level debug`` (or ``NAME:=debug``) among the ROS arguments, or COG_ROS_DEBUG=1."""
    if os.environ.get('COG_ROS_DEBUG', '') not in ('', '0'):
        return True
    levels = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == '--log-level']
    return any(level.rpartition(':=')[2].lower() == 'debug' for level in levels)


class _BadRosArguments(Exception):
    """rclpy.init refused the command line (a malformed -p, -r or --params-file)."""


# What a user can cause at start-up (arguments, parameter values, files): one line, exit code 2.
STARTUP_ERRORS = (CogError, ParameterException, NameValidationException, _BadRosArguments)


def run_node(node_factory: Callable[..., Node], node_name: str, args: list[str] | None) -> None:
    """Console-script main: spin one node with the package's default params file applied first.

    A start-up error caused by the user (a bad parameter value or file) prints one line and
    exits with code 2; the traceback only with ``--ros-args --log-level debug``.
    """
    argv = list(sys.argv if args is None else args)
    params_file = default_params_file(node_name)
    if params_file is not None:
        # The packaged YAML goes first so that a user's --params-file / -p override it.
        argv = [argv[0], '--ros-args', '--params-file', str(params_file), *argv[1:]]
    node = None
    try:
        try:
            rclpy.init(args=argv)
        except Exception as err:  # rclpy's RCLError has no public name
            raise _BadRosArguments(str(err)) from err
        try:
            node = node_factory()
        except Exception:
            if not rclpy.ok():  # Ctrl-C while the node was being built: not an error
                return
            raise
        try:
            rclpy.spin(node)
        except Exception:
            # Ctrl-C's handler can shut the context down between two waits; spin then fails
            # to build its next wait set (RCLError) instead of raising ExternalShutdownException.
            if not rclpy.ok():
                return
            raise
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except STARTUP_ERRORS as err:
        if _debug_requested(argv):
            traceback.print_exc()
        message = ' '.join(str(err).split()) or type(err).__name__
        print(
            f'{node_name}: error: {message} (--ros-args --log-level debug for the traceback)',
            file=sys.stderr,
        )
        raise SystemExit(2) from None
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
