"""The command group, with one error path: every invalid input is one line on stderr, exit 2."""
from __future__ import annotations

import sys

import click

from ..model import GRMError


class AtlasGroup(click.Group):
    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.ClickException as exc:
            click.echo(f"grm-atlas: error: {exc.format_message()}", err=True)
            sys.exit(exc.exit_code)
        except GRMError as exc:
            click.echo(f"grm-atlas: error: {exc}", err=True)
            sys.exit(2)
        except click.Abort:
            click.echo("grm-atlas: aborted", err=True)
            sys.exit(130)
        except BrokenPipeError:  # `grm-atlas list | head`
            sys.exit(0)
        if not standalone_mode:
            return rv
        sys.exit(rv if isinstance(rv, int) else 0)


@click.group(cls=AtlasGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="grm-atlas")
def cli():
    """Geared robot manipulators: unit atlas, structure matrices and jump-over design."""


def main():  # console-script entry point
    cli()


def register(module_names):
    import importlib

    for nm in module_names:
        mod = importlib.import_module(f"atlas.cli.{nm}")
        for obj in getattr(mod, "COMMANDS", ()):
            cli.add_command(obj)


register(["units_cmd", "analyze_cmd", "atlas_cmd", "design_cmd", "draw_cmd", "report_cmd", "gears_cmd"])
