"""The ``cog-ros`` command line and its subcommands."""

from cog_ros._threads import limit_blas_threads

limit_blas_threads()  # before any tool module imports numpy (see cog_ros/_threads.py)
