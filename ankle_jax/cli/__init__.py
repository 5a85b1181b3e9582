"""``ankle-jax`` command line: parse, call the library, print. One module per command.

Bad input is reported as one line on stderr with exit status 2 (``InputError`` from the
library, its field mapped to the command's flag), never as a traceback. The command's process
keeps JAX's compiled kernels on disk (``ankle_jax.enable_compilation_cache``; off with
``ANKLE_JAX_NO_CACHE=1``), so a rerun does not compile again.
"""

from __future__ import annotations

import importlib
import os
import sys
import warnings

import click

from ankle_jax._cache import enable_compilation_cache
from ankle_jax._precision import float64
from ankle_jax._version import __version__
from ankle_jax.errors import InputError, InputWarning


_SHOWN: set[str] = set()


def _show_warning(message, category, filename, lineno, file=None, line=None, _default=warnings.showwarning):
    """``InputWarning`` as one 'warning: ...' line on stderr; other warnings as Python shows them."""
    if issubclass(category, InputWarning):
        if str(message) not in _SHOWN:  # once per run (a catalog may be read more than once)
            _SHOWN.add(str(message))
            click.echo(f"warning: {message}", err=True)
    else:
        _default(message, category, filename, lineno, file, line)


#: Exit status when the reader closed stdout (``ankle-jax catalog list | head -1``): 128 + SIGPIPE,
#: what a command killed by the signal reports (``ls | head``), with nothing printed.
CLOSED_STDOUT_STATUS = 141


def _closed_stdout():
    """End quietly: point stdout at /dev/null so the exit's flush cannot fail again, and exit 141."""
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError):  # no file descriptor (a test runner's stream): nothing to flush
        pass
    sys.exit(CLOSED_STDOUT_STATUS)


class Group(click.Group):
    """Turns ``InputError``, usage errors and file errors into a one-line message, exit 2."""

    def main(self, args=None, prog_name=None, **extra):
        enable_compilation_cache()  # the CLI's process is ours to configure; the library never does this
        try:
            with float64(), warnings.catch_warnings():  # the CLI's process is ours: the library's float64 API
                warnings.showwarning = _show_warning
                _SHOWN.clear()
                warnings.simplefilter("always", InputWarning)
                out = super().main(args, prog_name, standalone_mode=False, **extra)
                sys.stdout.flush()  # a closed pipe shows here when the output was still buffered
                return out
        except BrokenPipeError:
            _closed_stdout()
        except click.exceptions.Exit as e:
            sys.exit(e.exit_code)
        except click.Abort:
            click.echo("aborted", err=True)
            sys.exit(130)
        except click.ClickException as e:
            hint = f" (see '{e.ctx.command_path} --help')" if getattr(e, "ctx", None) else ""
            click.echo(f"error: {e.format_message()}{hint}", err=True)
            sys.exit(2)

    def get_command(self, ctx, name):
        """The command, its ``--json`` checked against its inputs before it runs (``outputs_checked``)."""
        from ankle_jax.cli._options import outputs_checked

        cmd = super().get_command(ctx, name)
        if cmd is not None and cmd.callback is not None and not getattr(cmd.callback, "outputs_checked", False):
            cmd.callback = outputs_checked(cmd.callback)
        return cmd

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except InputError as e:
            click.echo(f"error: {e}", err=True)
            sys.exit(2)
        except BrokenPipeError:
            _closed_stdout()
        except OSError as e:  # a file the command could not read or write; never an empty field
            what = e.strerror or str(e) or type(e).__name__
            click.echo(f"error: {e.filename}: {what}" if e.filename else f"error: {what}", err=True)
            sys.exit(2)
        except MemoryError:
            click.echo("error: out of memory (use smaller grids, fewer samples or a smaller run.chunk_cells)",
                       err=True)
            sys.exit(2)


@click.group(cls=Group)
@click.version_option(__version__, prog_name="ankle-jax")
def main():
    """Design-space explorer for active ankle prosthesis actuators (motor, gear ratio, springs)."""


#: Command modules of ankle_jax.cli, each exporting COMMANDS; one per line.
MODULES = (
    "evaluate",
    "reproduce",
    "sweep",
    "best",
    "refine",
    "pareto",
    "plot",
    "plot_design",
    "report",
    "explore",
    "catalog",
    "drives",
    "gait",
)

for _name in MODULES:
    for _cmd in importlib.import_module(f"ankle_jax.cli.{_name}").COMMANDS:
        main.add_command(_cmd)
