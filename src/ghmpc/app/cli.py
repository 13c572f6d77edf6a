"""``ghmpc app``: start the Streamlit app (``streamlit run .../main.py``), headless by default.

Extra arguments are forwarded to ``streamlit run``, e.g. ``ghmpc app --server.port 8600``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import typer

#: The Streamlit script.
MAIN_SCRIPT = Path(__file__).with_name("main.py")
#: Defaults added unless the caller gives the same option.
DEFAULT_OPTIONS: dict[str, str] = {
    "--server.headless": "true",
    "--browser.gatherUsageStats": "false",
    "--server.maxUploadSize": "20",  # MB; the app checks the weather file's size again
    # an exception that escapes the page's own guards shows a generic message, never a
    # traceback with the server's paths (the traceback goes to the server's log)
    "--client.showErrorDetails": "none",
    # no full garbage collection after every page run: in a server holding the model, dask and
    # the cached figures it cost more than the page run itself (about 0.1 CPU-s per run; the
    # 1-s polls of a running job's page are runs too); Python's own collector still runs
    "--runner.postScriptGC": "false",
}


def streamlit_command(extra: list[str]) -> list[str]:
    """The ``streamlit run`` command line for ``extra`` forwarded arguments."""
    given = {arg.split("=", 1)[0] for arg in extra if arg.startswith("--")}
    defaults: list[str] = []
    for option, value in DEFAULT_OPTIONS.items():
        if option not in given:
            defaults += [option, value]
    return [sys.executable, "-m", "streamlit", "run", str(MAIN_SCRIPT), *defaults, *extra]


def app_command(ctx: typer.Context) -> None:
    """Start the educational web app (extra options go to ``streamlit run``)."""
    try:
        import streamlit  # noqa: F401
    except ImportError:
        typer.secho("error: the app needs the 'app' extra: pip install 'ghmpc[app]'",
                    fg=typer.colors.RED, err=True)
        raise typer.Exit(code=2) from None
    from ghmpc.app.config import AppConfigError, load

    try:
        config = load()  # the host's GHMPC_APP_* settings: a bad one stops here, named
    except AppConfigError as exc:
        typer.secho(f"error: {exc} (docs/deploy.md lists the app's settings)",
                    fg=typer.colors.RED, err=True)
        raise typer.Exit(code=2) from None
    typer.echo(f"ghmpc app: runs go to {config.where}; at most {config.max_jobs} queued or "
               f"running per browser session", err=True)
    cmd = streamlit_command(list(ctx.args))
    if os.name == "posix":
        # become streamlit, so that signals (Ctrl-C, SIGTERM from a test or a service
        # manager) reach the server itself rather than a parent that would leave it orphaned
        sys.stdout.flush()
        sys.stderr.flush()
        os.execv(cmd[0], cmd)
    try:  # pragma: no cover - non-POSIX
        code = subprocess.call(cmd)
    except KeyboardInterrupt:  # pragma: no cover
        code = 130
    raise typer.Exit(code=code)  # pragma: no cover
