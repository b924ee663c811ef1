"""Errors that the command line answers with one line: exit status 2 for the user's input
(:class:`UsageError`, :class:`DatasetError`), 1 for what the machine ran out of
(:class:`ResourceError` and its kinds); see :func:`simgen.cli.exit_status`."""


class UsageError(Exception):
    """Bad input from the user: the message names the value, the valid ones and the fix.

    The CLI prints it as ``simgen <command>: error: <message>`` and exits with status 2,
    having written nothing.
    """


class DatasetError(UsageError):
    """A path that is not a simgen dataset or shard (the message names what is missing)."""


class ResourceError(Exception):
    """The machine ran out of something the command needs (disk space, a worker process): the
    message names what and how to finish. The CLI prints it as one line, exit status 1."""


class WorkerError(ResourceError):
    """A worker process died (a signal, the OOM killer): the message names what was lost and
    how to finish (``--resume``)."""


class DiskFullError(ResourceError):
    """No space left on the device while writing (or before: the output cannot fit). The
    message names the path, the space needed and free, and how to finish."""


class RenderError(ResourceError):
    """Rendering cannot start or failed for a reason that is not the user's input (no GL
    backend, Filament without Vulkan): the message names what to install or pass instead."""


class BusyError(ResourceError):
    """Another simgen process is writing the output folder: the message names its PID."""
