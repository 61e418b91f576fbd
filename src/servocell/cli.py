"""The ``servocell`` command line."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from servocell.errors import ServocellError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Model, design, simulate and stress-test visual-servoing positioning cells.",
)
err = Console(stderr=True)
out_console = Console()


@app.callback()
def _root() -> None:
    """Model, design, simulate and stress-test visual-servoing positioning cells."""


def _fail(exc: Exception) -> None:
    """Report a user-facing error and exit with code 2 (no traceback)."""
    err.print(f"[bold red]error:[/] {exc}", highlight=False)
    raise typer.Exit(code=2)


@app.command()
def reproduce(
    ids: Annotated[list[str] | None, typer.Argument(help="Scenario ids (default: all).")] = None,
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("out"),
    list_: Annotated[bool, typer.Option("--list", help="List the scenario ids and exit.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="Print nothing but errors.")] = False,
) -> None:
    """Reproduce registered paper scenarios into OUT (figures and metrics.json)."""
    from servocell import scenarios
    from servocell.reproduce import reproduce as run_all

    if list_:
        for sc in scenarios.all_scenarios():
            typer.echo(f"{sc.id:<20} {sc.title}")
        return
    try:
        for i in ids or []:
            scenarios.get(i)

        def started(sid: str) -> None:
            if not quiet:
                out_console.print(f"running {sid} ...", highlight=False)

        def done(sid: str, seconds: float) -> None:
            if not quiet:
                out_console.print(f"  {sid} done in {seconds:.1f} s", highlight=False)

        run_all(ids, out, on_start=started, on_done=done)
    except ServocellError as exc:
        _fail(exc)
    except OSError as exc:
        _fail(f"--out: expected a writable folder, got {exc}")
    if not quiet:
        out_console.print(f"wrote {out}/metrics.json", highlight=False)


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except KeyboardInterrupt:
        err.print("interrupted: finished scenarios' outputs are intact")
        sys.exit(130)


if __name__ == "__main__":
    main()
