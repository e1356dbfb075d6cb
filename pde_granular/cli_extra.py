"""Further ``pde-granular`` commands (resume, show, plot, sweep): see issue 6."""

HANDLERS: dict = {}


def add_commands(sub) -> None:
    """Register extra subcommands on the argparse `sub` parsers object."""
