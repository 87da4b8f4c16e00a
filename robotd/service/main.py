"""`robotd`: the robot's service (console script; also `python -m robotd`).

    robotd --config /etc/robotd/config.toml                # the service (systemd runs this)
    robotd --config config.toml --until-goal               # drive to the goal, print a summary, exit
    robotd --config config.toml --record run.mcap          # every telemetry message to MCAP
    robotd --check-config /etc/robotd/config.toml          # validate only (systemd ExecStartPre=)
    robotd --version

Exit status: 0 clean stop (or goal reached with --until-goal); 2 bad configuration or usage (one
line on stderr naming the key, the value and what was expected); 1 the daemon could not start
(zenoh, motors, simulator); with --until-goal 3 unreachable, 4 collision (sim), 5 timeout,
6 interrupted by a signal; 7 control cycles kept failing
(``control.max_failed_cycles`` in a row: wheels stopped, exit so that systemd restarts robotd). Logs go to
stderr, one line per event (journald adds the time; under systemd each line carries its syslog priority,
see journal_log). Without --config, ./config.toml is read if it exists, else the default configuration
shipped in the package (robotd/data/config.toml).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from robotd import __version__

from .config import ConfigError, DaemonConfig, load_config
from .daemon import Daemon, StartupError
from .journal_log import error_line, setup_logging
from .summary import RunSummary

log = logging.getLogger("robotd")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="robotd",
        description="Collision control for a two-wheel differential-drive robot (DWA + minimum pseudo distance + "
        "improved MPA) at 10 Hz, with zenoh telemetry and commands.",
    )
    p.add_argument("--version", action="version", version=f"robotd {__version__}")
    p.add_argument("--config", default=None, metavar="PATH",
                   help="the TOML configuration (default: ./config.toml if it exists, else the packaged default "
                   f"{DEFAULT_CONFIG}, which simulates the robot)")
    p.add_argument("--check-config", metavar="PATH",
                   help="validate PATH (and the files it names) and exit: 0 valid, 2 invalid (one line naming "
                   "the key); starts nothing (default: off)")
    p.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                   help="log verbosity on stderr (default INFO; priority prefixes <3>..<7> when stderr is the journal)")
    p.add_argument("--record", metavar="FILE",
                   help="record every telemetry message of the run to this one MCAP file (default: the config's "
                   "[recording] section, off in the default config)")
    p.add_argument("--until-goal", action="store_true",
                   help="exit when the goal is reached (0) or cannot be (3 unreachable, 4 collision, 5 timeout); "
                   "print a summary of the run (default: run until SIGTERM/SIGINT)")
    p.add_argument("--timeout", type=float, metavar="S",
                   help="with --until-goal: give up after S seconds (default with [sim]: the scenario's time limit)")
    p.add_argument("--json", "--summary-json", dest="json", metavar="FILE",
                   help="also write the run summary as JSON to FILE (default: none; --summary-json is the old name)")
    return p


#: the default configuration shipped in the package (the repository's config.toml)
DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "data" / "config.toml"


def resolve_config_path(arg: str | None, cwd: Path | None = None) -> Path:
    """The configuration to read: ``--config``, else ./config.toml if present, else `DEFAULT_CONFIG`."""
    if arg is not None:
        return Path(arg)
    local = (Path.cwd() if cwd is None else cwd) / "config.toml"
    return local if local.is_file() else DEFAULT_CONFIG


def check_config(path: str | Path) -> DaemonConfig:
    """Load and fully validate the configuration, including the files it names (zenoh auth)."""
    from .zenoh_config import ZenohConfigError, session_config

    cfg = load_config(path)
    try:
        session_config(cfg.zenoh)
    except ZenohConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return cfg


async def _serve(daemon: Daemon) -> RunSummary:
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, daemon.request_stop, sig.name)
    return await daemon.run()


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.log_level)
    if args.check_config is not None:
        try:
            check_config(args.check_config)
        except ConfigError as exc:
            error_line(f"robotd: {exc}")
            return 2
        print(f"robotd: {args.check_config}: configuration valid", flush=True)
        return 0
    if args.timeout is not None and not args.timeout > 0:
        error_line("robotd: --timeout must be > 0 seconds")
        return 2
    try:
        config_path = resolve_config_path(args.config)
        cfg = check_config(config_path)
    except ConfigError as exc:
        error_line(f"robotd: {exc}")
        return 2
    log.info("configuration %s", config_path)
    # The planner's worker process is spawned here: with SIGINT ignored it inherits that, so a
    # terminal's Ctrl-C (sent to the whole process group) stops robotd cleanly, not a plan mid-way.
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        daemon = Daemon(cfg, record=args.record, until_goal=args.until_goal, timeout=args.timeout)
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        summary = asyncio.run(_serve(daemon))
    except StartupError as exc:
        error_line(f"robotd: cannot start: {exc}")
        return 1
    print(summary.to_text(), flush=True)
    if args.json:
        try:
            Path(args.json).write_text(summary.to_json() + "\n", encoding="utf-8")
        except OSError as exc:
            error_line(f"robotd: cannot write {args.json}: {exc}")
    if daemon.exit_code:
        return daemon.exit_code
    return summary.exit_code if args.until_goal else 0


if __name__ == "__main__":
    sys.exit(main())
