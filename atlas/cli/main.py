"""The command group, with one error path: every invalid input is one line on stderr, exit 2.

Commands load lazily: ``grm-atlas --help`` imports click and this module only (no sympy, networkx,
pynauty, matplotlib or SQLAlchemy), and ``grm-atlas counts`` imports the module of ``counts``
only. LAZY maps a command name to "module:attribute" and its short help, which ``--help`` lists
without importing the module (tests/test_cli_grammar.py checks the short help against the
command's own).
"""
from __future__ import annotations

import difflib
import errno
import importlib
import os
import sys

import click

from ..model import GRMError

# name -> ("module:attribute", the first paragraph of the command's help; --help shortens it as click does)
LAZY: dict[str, tuple[str, str]] = {
    "analyze": ("atlas.cli.analyze_cmd:analyze_command",
                "Analyse the GRM in FILE (JSON; '-' reads stdin): validation, canonical form, key, "
                "decomposition into units, structure matrix unit by unit and by Tsai's method, torques, jump-over."),
    "cad": ("atlas.cli.cad_cmd:cad_command",
            "Write design N of a gear train as a 3D model (STEP, glTF or STL): involute gears with bores "
            "and hubs, shafts, carrier plates; then check it for clashes with the CAD kernel (pip install "
            "'grm-atlas[cad]')."),
    "counts": ("atlas.cli.atlas_cmd:counts_command",
               "Table of the atlas: GRMs per DOF and number of links (total, disjointed, jointed, jump-over capable)."),
    "design": ("atlas.cli.design_cmd:design_command",
               "GRMs of the atlas that can realise the pattern, with the gear-ratio conditions to impose."),
    "draw": ("atlas.cli.draw_cmd:draw_command",
             "Draw the GRM stored under KEY, or given in FILE (JSON; '-' reads stdin), in the paper's style."),
    "enumerate": ("atlas.cli.atlas_cmd:enumerate_command",
                  "Enumerate every GRM up to --max-links links and store it in the atlas (new ones only)."),
    "evaluate": ("atlas.cli.design_cmd:evaluate_command",
                 "Numeric A for given gear ratios, tau = A xi, and whether each jump-over condition holds."),
    "export": ("atlas.cli.atlas_cmd:export_command",
               "Export GRMs (graph in canonical numbering, structure matrix, decompositions, jump-over)."),
    "gears": ("atlas.cli.gears_cmd:gears_command", "Gear trains (teeth, kinds, idlers, shared gears) that make the structure matrix of KEY|FILE "
              "meet --pattern or --jump-over exactly, ranked, each checked exactly."),
    "list": ("atlas.cli.atlas_cmd:list_command", "List GRMs of the atlas that pass the filters."),
    "report": ("atlas.cli.report_cmd:report_command",
               "Write a self-contained HTML atlas (counts, cards loaded as you scroll, filters, pattern "
               "search, sorting, downloads, one anchor per GRM: index.html#KEY)."),
    "serve": ("atlas.cli.serve_cmd:serve_command",
              "Browse the atlas in Datasette (pip install 'grm-atlas[serve]'): tables and views with facets, "
              "canned queries (pattern, unit, jump-over by size), a page per GRM at /-/grm/KEY. Read-only "
              "(immutable mode); SQLite atlases only. Ctrl-C stops it."),
    "show": ("atlas.cli.atlas_cmd:show_command",
             "One GRM by key (a unique prefix is enough): graph, decompositions, A (and LaTeX), jump-over."),
    "units": ("atlas.cli.units_cmd:units_command",
              "List the units: links, forward gain (matrix for JUs) and provenance."),
    "verify": ("atlas.cli.atlas_cmd:verify_command",
               "Re-derive everything stored and compare; exit 1 on any difference."),
}


def load(name: str) -> click.Command:
    """The command object of a LAZY entry (imports its module)."""
    module, attr = LAZY[name][0].split(":")
    return getattr(importlib.import_module(module), attr)


class Interrupted(Exception):
    """A KeyboardInterrupt (Ctrl-C) that ended a command: exit 130 with one line."""


class AtlasGroup(click.Group):
    def list_commands(self, ctx):
        return sorted(set(self.commands) | set(LAZY))

    def resolve_command(self, ctx, args):
        name = args[0] if args else None
        if name is not None and not name.startswith("-") and self.get_command(ctx, name) is None:
            names = self.list_commands(ctx)
            near = [n for n in names if n.startswith(name)] or difflib.get_close_matches(name, names, n=3, cutoff=0.6)
            hint = f"; did you mean {' or '.join(repr(n) for n in near)}?" if near else ""
            raise click.UsageError(f"no such command {name!r}{hint} (grm-atlas --help lists them)", ctx)
        return super().resolve_command(ctx, args)

    def get_command(self, ctx, name):
        cmd = self.commands.get(name)
        if cmd is None and name in LAZY:
            cmd = load(name)
            self.add_command(cmd, name)
        return cmd

    def format_commands(self, ctx, formatter):
        """The command list of --help, from LAZY's short help for commands not loaded yet."""
        names = self.list_commands(ctx)
        limit = formatter.width - 6 - max(map(len, names), default=0)  # as click.Group.format_commands
        rows = []
        for name in names:
            cmd = self.commands.get(name)
            if cmd is None:
                # a stand-in command shortens the text exactly as click shortens a command's help
                rows.append((name, click.Command(name, help=LAZY[name][1]).get_short_help_str(limit)))
            elif not cmd.hidden:
                rows.append((name, cmd.get_short_help_str(limit)))
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:
            # past click, which would turn it into Abort after writing an empty line to stderr
            raise Interrupted(ctx.invoked_subcommand) from None

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
            sys.stdout.flush()  # here, not at exit: a full disk is reported like any other error
        except click.ClickException as exc:
            click.echo(f"grm-atlas: error: {exc.format_message()}", err=True)
            sys.exit(exc.exit_code)
        except GRMError as exc:
            click.echo(f"grm-atlas: error: {exc}", err=True)
            sys.exit(2)
        except (click.Abort, Interrupted) as exc:  # Ctrl-C, in any command (gears' solver included)
            cmd = sys.modules.get("atlas.cli.atlas_cmd")  # loaded only if an atlas command ran
            other = isinstance(exc, Interrupted) and exc.args[0] != "enumerate"
            if cmd is not None and not other and cmd.interrupted_after_done():
                click.echo(cmd.AFTER_DONE, err=True)  # Ctrl-C in the command's last moments
            else:
                click.echo("grm-atlas: interrupted", err=True)
            sys.exit(130)
        except BrokenPipeError:  # `grm-atlas list | head`: the reader has what it wanted
            _drop_stdout()
            sys.exit(0)
        except OSError as exc:
            if exc.errno not in OUTPUT_ERRNOS:
                raise
            _drop_stdout()  # what is still buffered cannot be written either
            click.echo(f"grm-atlas: error: cannot write the output: {exc.strerror}", err=True)
            sys.exit(1)
        except Exception as exc:
            # a stop signal whose raise waited for a line of the project's own code (atlas_cmd's
            # _raise_for) may land here, once enumerate has returned: exit 130 as a stop does
            cmd = sys.modules.get("atlas.cli.atlas_cmd")
            if cmd is None or not isinstance(exc, cmd._Terminated):
                raise
            click.echo(cmd.AFTER_DONE if cmd.interrupted_after_done() else "grm-atlas: interrupted; run the same command again to complete it", err=True)
            sys.exit(130)
        if not standalone_mode:
            return rv
        sys.exit(rv if isinstance(rv, int) else 0)


# errors of a write that the disk or the device refused (`> /dev/full`), not of bad input
OUTPUT_ERRNOS = {errno.ENOSPC, errno.EIO, errno.EFBIG, errno.EDQUOT, errno.EPIPE}


def _drop_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's flush at exit, which would fail the
    same way, has nothing to report."""
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError, AttributeError):  # not a real file (a test's CliRunner)
        pass


@click.group(cls=AtlasGroup, invoke_without_command=True, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="grm-atlas")
@click.pass_context
def cli(ctx):
    """Geared robot manipulators: unit atlas, structure matrices and jump-over design."""
    if ctx.invoked_subcommand is None:  # bare `grm-atlas`: the help, as asked for, not an error
        click.echo(ctx.get_help())


def main():  # console-script entry point
    from ..runtime import process_collections

    with process_collections():
        cli()


def register(module_names):
    """Add every command in the COMMANDS list of atlas.cli.<name> at import time (eagerly; an
    entry in LAZY is the way that keeps --help fast)."""
    for nm in module_names:
        mod = importlib.import_module(f"atlas.cli.{nm}")
        for obj in getattr(mod, "COMMANDS", ()):
            cli.add_command(obj)


register([])
