"""``codesign dashboard RESULTS_DIR``: optuna-dashboard on a study's storage, on this machine only.

The optional extra ``pip install -e '.[dashboard]'`` installs optuna-dashboard. The server binds to
127.0.0.1 (the dashboard can also change trials, so it is not offered to the network) and runs
until Ctrl-C. Each trial shows its surrogate metrics (``surrogate.eta``, ...), its per-task results
(``flat.success_rate``, ...) and, when pruned, its ``prune_reason`` as user attributes.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from codesign.errors import UserError
from wsgiref.simple_server import WSGIRequestHandler, WSGIServer, make_server as wsgi_server
import yaml

HOST = "127.0.0.1"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dashboard", help="browse a study in optuna-dashboard (pip install -e '.[dashboard]')",
                       description="Start optuna-dashboard on the study in RESULTS_DIR (its optuna.journal, or the "
                                   "storage URL its spec names), bound to 127.0.0.1, and print the study's URL. "
                                   "Runs until Ctrl-C.")
    p.add_argument("directory", metavar="RESULTS_DIR", help="results folder of a study")
    p.add_argument("--port", type=int, default=8080, help="port to listen on (default 8080; 0 picks a free one)")
    p.set_defaults(func=run)


def study_storage(directory: Path) -> tuple[object, str]:
    """The Optuna storage of the study in ``directory`` and the study's name."""

    from codesign.results.store import SPEC_FILE
    from codesign.study.storage import JOURNAL_FILE

    if not directory.is_dir():
        raise UserError(f"{directory}: a results folder, got no such folder")
    spec_path = directory / SPEC_FILE
    if not spec_path.is_file():
        raise UserError(f"{directory}: a results folder written by codesign run, got no {SPEC_FILE}")
    spec = yaml.safe_load(spec_path.read_text(encoding="utf-8")) or {}
    name = str(spec.get("name") or directory.name)
    url = spec.get("storage")
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    if url:
        try:
            return optuna.storages.get_storage(url), name
        except Exception as exc:  # noqa: BLE001 - SQLAlchemy and drivers raise many kinds
            raise UserError(f"{spec_path}: storage: a reachable Optuna storage URL, got {url!r} ({exc})") from None
    journal = directory / JOURNAL_FILE
    if not journal.is_file():
        raise UserError(f"{directory}: a results folder with its {JOURNAL_FILE}, got none (a committed results "
                        "folder keeps only the tables)")
    from optuna.storages.journal import JournalFileBackend

    return optuna.storages.JournalStorage(JournalFileBackend(str(journal))), name


def make_server(storage: object, port: int):
    """A WSGI server for optuna-dashboard on ``HOST:port`` (not started)."""


    try:
        import optuna_dashboard
    except ImportError:
        raise UserError("the dashboard needs optuna-dashboard: pip install -e '.[dashboard]' "
                        "(or pip install optuna-dashboard)") from None

    class QuietHandler(WSGIRequestHandler):
        def log_message(self, format, *args):
            pass  # one line per request would bury the URL

    if not 0 <= port <= 65535:
        raise UserError(f"--port: expected 0-65535, got {port}")
    try:
        return wsgi_server(HOST, port, optuna_dashboard.wsgi(storage), server_class=WSGIServer,
                           handler_class=QuietHandler)
    except OSError as exc:
        raise UserError(f"--port: cannot listen on {HOST}:{port} ({exc.strerror or exc}); choose another port") from None


def run(args: argparse.Namespace) -> int:

    directory = Path(args.directory)
    storage, name = study_storage(directory)
    try:
        study_id = storage.get_study_id_from_name(name)
    except KeyError:
        raise UserError(f"{directory}: no study named {name!r} in its storage yet") from None
    server = make_server(storage, args.port)
    url = f"http://{HOST}:{server.server_port}/dashboard/studies/{study_id}"
    print(f"optuna-dashboard: study {name!r} at {url} (Ctrl-C stops it)", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass  # Ctrl-C is how the dashboard is meant to stop
    finally:
        server.server_close()
    return 0
