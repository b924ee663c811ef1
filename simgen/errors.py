"""Errors that the command line answers with one line and exit status 2."""


class UsageError(Exception):
    """Bad input from the user: the message names the value, the valid ones and the fix.

    The CLI prints it as ``simgen <command>: error: <message>`` and exits with status 2,
    having written nothing.
    """


class DatasetError(UsageError):
    """A path that is not a simgen dataset or shard (the message names what is missing)."""


class WorkerError(Exception):
    """A worker process died (a signal, the OOM killer): the message names what was lost and
    how to finish (``--resume``). The CLI prints it as one line and exits with status 1."""
