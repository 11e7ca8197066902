"""`vospoof-companion install` and `uninstall`: the service on a companion computer in one command.

Install makes the system user (in the camera and serial groups), the state directory the recordings
go to, the config (an operator's existing one is kept; the new one goes beside it as `.new`), the unit
from the template shipped in this package with ExecStart set to the interpreter install runs from (a
venv or pipx), and the Jetson drop-in when the root is a Jetson; then reloads systemd and enables and
starts the service. Uninstall removes all of it but the recordings (and, without --purge, the config
and the user). Both only plan steps here (`steps.py` does them), so `--dry-run` prints exactly what a
real run does and `--root DIR` does it under a directory.
"""

from __future__ import annotations

import os
import shutil
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path, PurePosixPath

from vospoof_companion.install.accounts import device_groups, groups, lookup_user
from vospoof_companion.install.steps import InstallError, MakeDir, Note, Remove, Run, Step, WriteFile

SERVICE = "vospoof-companion.service"
# Paths as the running system sees them (the unit holds these); under --root they are prefixed.
UNIT_PATH = PurePosixPath("/etc/systemd/system") / SERVICE
CONFIG_PATH = PurePosixPath("/etc/vospoof-companion/config.yaml")
STATE_DIR = PurePosixPath("/var/lib/vospoof-companion")
JETSON_MARKER = PurePosixPath("/etc/nv_tegra_release")
JETSON_DROPIN = "jetson-argus.conf"
PREFLIGHT_DROPIN = "preflight.conf"
DROPINS = (JETSON_DROPIN, PREFLIGHT_DROPIN)
PREFLIGHT_SECONDS = 10
CONFIG_MODE = 0o640  # root:<the service user's group>
# what install created and uninstall may remove: the user, when install made it (one name a line)
CREATED_USERS_PATH = PurePosixPath("/etc/vospoof-companion/.created-users")

STARTER_CONFIG = """\
# vospoof-companion configuration, written by `vospoof-companion install`. Every key, its default and
# what it means: {defaults}
mavlink:
  # the flight controller's serial port for the companion (ArduPilot: SERIAL2_PROTOCOL = 2, MAVLink2)
  connect: /dev/ttyAMA0,921600
camera:
  source: v4l2:/dev/video0
failsafe:
  action: none  # report only; read docs/daemon.md before choosing mode or ekf_source_set
"""


@dataclass(frozen=True)
class InstallOptions:
    root: Path = Path("/")
    user: str = "vospoof"
    config: Path | None = None  # None: keep the installed one, or write the starter
    start: bool = True  # daemon-reload and enable --now (or enable for the next boot under --root)
    program: tuple[str, ...] = ()  # the daemon's argv prefix; () = the interpreter this runs from
    preflight: bool = False  # `check` as ExecStartPre: the service does not start when a check fails


def under(root: Path, path: PurePosixPath) -> Path:
    return root / path.relative_to("/")


def daemon_program() -> tuple[str, ...]:
    """The `vospoof-companion` script beside this interpreter (a venv's or pipx's bin/), else `python -m`.

    sys.executable is not resolved: a venv's python is a symlink whose target has no venv.
    """
    script = Path(sys.executable).parent / "vospoof-companion"
    if script.is_file() and os.access(script, os.X_OK):
        return (str(script),)
    return (sys.executable, "-m", "vospoof_companion")


def systemd_running(root: Path) -> bool:
    """Only a real / with systemd as init gets daemon-reload and --now; otherwise enable works offline."""
    return root == Path("/") and Path("/run/systemd/system").is_dir()


def _quote(arg: str, executable: bool = False) -> str:
    """One word of ExecStart as systemd.syntax(7) reads it back: `%` (a specifier, `%h` is a home) as
    `%%`; in an argument `$` (an environment variable) as `$$`, and `\\` and `\"` in double quotes;
    quoted when it has a space, a quote, a backslash or a `;`. systemd takes an executable's `$`
    literally and refuses one with a quote or a backslash: that is an InstallError, said plainly."""
    if executable and any(c in "\"'\\" for c in arg):
        raise InstallError(
            f"the interpreter's path {arg!r} has a quote or a backslash, which systemd does not run: "
            "install from a venv at a plain path (/opt/vospoof-companion/.venv)"
        )
    word = arg.replace("%", "%%") if executable else arg.replace("%", "%%").replace("$", "$$")
    if not any(c.isspace() or c in "\"'\\;" for c in arg):
        return word
    return '"' + word.replace("\\", "\\\\").replace('"', '\\"') + '"'


def render_unit(template: str, values: dict[str, str]) -> str:
    """The template with the given `Key=` lines' values replaced; every key must be in the template."""
    seen = set()
    lines = []
    for line in template.splitlines():
        key = line.split("=", 1)[0]
        if "=" in line and key in values:
            line = f"{key}={values[key]}"
            seen.add(key)
        lines.append(line)
    if missing := set(values) - seen:
        raise InstallError(f"the unit template has no {', '.join(sorted(missing))}")
    return "\n".join(lines) + "\n"


def package_text(name: str) -> str:
    return resources.files("vospoof_companion.install").joinpath(name).read_text()


def _command(program: tuple[str, ...], *args: str) -> str:
    words = (*program, *args, "--config", str(CONFIG_PATH))
    return " ".join(_quote(a, executable=i == 0) for i, a in enumerate(words))


def preflight_text(opts: InstallOptions) -> str:
    program = opts.program or daemon_program()
    return (
        "# `vospoof-companion install --preflight`: the preflight before every start; a failing check\n"
        "# (camera, link, streams, GPS fix, disk, failsafe mode) keeps the service from starting.\n"
        "[Service]\n"
        f"ExecStartPre={_command(program, 'check', '--seconds', str(PREFLIGHT_SECONDS))}\n"
    )


def unit_text(opts: InstallOptions, supplementary: list[str]) -> tuple[str, list[str]]:
    """The unit for this interpreter, user and groups, and notes for the operator."""
    program = opts.program or daemon_program()
    values = {
        "ExecStart": _command(program, "run"),
        "User": opts.user,
        "Group": opts.user,
        "SupplementaryGroups": " ".join(supplementary),
    }
    notes = []
    deny, allow, note = ip_policy(_connect_in_force(opts))
    values["IPAddressDeny"], values["IPAddressAllow"] = deny, allow
    if note:
        notes.append(note)
    if program[0].startswith(("/home/", "/root/")):
        # ProtectHome=yes would hide the interpreter from the service
        values["ProtectHome"] = "read-only"
        notes.append(
            f"the interpreter {program[0]} is in a home directory: the unit gets ProtectHome=read-only and "
            f"user {opts.user} must be able to read it (a venv under /opt avoids both)"
        )
    return render_unit(package_text(SERVICE), values), notes


def ip_policy(connect: str) -> tuple[str, str, str]:
    """IPAddressDeny, IPAddressAllow and a note for `mavlink.connect`: a serial link or a loopback
    endpoint (behind mavlink-router) needs loopback only; a named host, that host too; a listener on
    every interface (udp:0.0.0.0, the default) cannot be narrowed, and the operator is told."""
    _, _, rest = connect.partition(":")
    if not rest or connect.startswith("/"):  # a serial device: no network at all
        return "any", "localhost", ""
    host = rest.rsplit(":", 1)[0] if ":" in rest else rest
    if host in ("", "0.0.0.0", "::", "*"):
        return (
            "",
            "",
            f"mavlink.connect {connect} listens on every interface: any host that reaches the port can "
            "speak to the daemon, so the unit cannot restrict IP addresses; a loopback endpoint behind "
            "mavlink-router (udp:127.0.0.1:14550) can be (docs/daemon.md)",
        )
    if host in ("127.0.0.1", "localhost", "::1"):
        return "any", "localhost", ""
    return "any", f"localhost {host}", ""


def _connect_in_force(opts: InstallOptions) -> str:
    """`mavlink.connect` of the config the service will run with: the installed one (install keeps it),
    else the one given, else the starter config install writes."""
    import yaml

    from vospoof_companion.config import ConfigError, load_config

    installed = under(opts.root, CONFIG_PATH)
    path = installed if installed.is_file() else opts.config
    if path is None:
        return str(yaml.safe_load(STARTER_CONFIG)["mavlink"]["connect"])
    try:
        return str(load_config(path)["mavlink"]["connect"])
    except (ConfigError, OSError):
        return str(load_config()["mavlink"]["connect"])


def _config_steps(opts: InstallOptions) -> list[Step]:
    from vospoof_companion.config import load_config

    if opts.config is not None:
        load_config(opts.config)  # a bad or missing config stops the install, not the service at its start
        text = opts.config.read_text()
        source = str(opts.config)
    else:
        defaults = resources.files("vospoof_companion.config").joinpath("default.yaml")
        text = STARTER_CONFIG.format(defaults=defaults)
        source = "the starter config"
    installed = under(opts.root, CONFIG_PATH)
    if not installed.exists() or installed.read_text() == text:
        return [_config_file(installed, text, opts, show=opts.config is None)]
    if opts.config is None:
        return [Note(f"kept {installed}")]
    new = installed.with_name(installed.name + ".new")
    return [
        _config_file(new, text, opts, show=False),
        Note(f"kept {installed} (it differs from {source}, which is now {new.name} beside it)"),
    ]


def _config_file(path: Path, text: str, opts: InstallOptions, show: bool) -> WriteFile:
    """The config may hold the signing passphrase: root's, readable by the service's group only, and
    an operator's tighter mode is kept on every re-install."""
    return WriteFile(path, text, CONFIG_MODE, "root", show=show, group=opts.user, never_loosen=True)


def _user_steps(opts: InstallOptions, wanted: list[str]) -> list[Step]:
    prefix = () if opts.root == Path("/") else ("--root", str(opts.root))
    if not (opts.root / "etc" / "passwd").is_file():
        return [Note(f"no {opts.root / 'etc/passwd'}: user {opts.user} not created")]
    if os.geteuid() != 0 and opts.root != Path("/"):
        return [Note(f"not root: user {opts.user} not created under {opts.root}")]
    if lookup_user(opts.root, opts.user) is None:
        shell = "/usr/sbin/nologin"
        argv = ["useradd", *prefix, "--system", "--user-group", "--no-create-home"]
        argv += ["--home-dir", str(STATE_DIR), "--comment", "vospoof-companion"]
        if (opts.root / shell.lstrip("/")).exists():
            argv += ["--shell", shell]
        if wanted:
            argv += ["--groups", ",".join(wanted)]
        return [Run((*argv, opts.user))]
    present = groups(opts.root)
    lacking = [g for g in wanted if opts.user not in present.get(g, set())]
    if not lacking:
        return [Note(f"user {opts.user} exists, in {', '.join(wanted) or 'no device groups'}")]
    return [Run(("usermod", *prefix, "--append", "--groups", ",".join(lacking), opts.user))]


def install_steps(opts: InstallOptions) -> list[Step]:
    root = opts.root
    wanted, missing = device_groups(root)
    steps: list[Step] = [
        Note(f"no {m} group under {root}: the service will not reach those devices") for m in missing
    ]
    steps += _user_steps(opts, wanted)
    steps.append(MakeDir(under(root, CONFIG_PATH.parent), 0o755, "root"))
    if any(isinstance(st, Run) and st.argv[0] == "useradd" for st in steps):
        created = created_users(root) | {opts.user}
        steps.append(
            WriteFile(
                under(root, CREATED_USERS_PATH), "".join(f"{u}\n" for u in sorted(created)), 0o644, "root"
            )
        )
    steps += _config_steps(opts)
    steps.append(MakeDir(under(root, STATE_DIR), 0o750, opts.user))
    unit, notes = unit_text(opts, wanted)
    steps += [Note(n) for n in notes]
    steps.append(WriteFile(under(root, UNIT_PATH), unit, 0o644, "root"))
    dropins = under(root, UNIT_PATH).with_name(SERVICE + ".d")
    wanted_dropins = (
        {JETSON_DROPIN: package_text(JETSON_DROPIN)} if under(root, JETSON_MARKER).exists() else {}
    )
    if opts.preflight:
        wanted_dropins[PREFLIGHT_DROPIN] = preflight_text(opts)
    if wanted_dropins:
        steps.append(MakeDir(dropins, 0o755, "root"))
    steps += [WriteFile(dropins / name, text, 0o644, "root") for name, text in wanted_dropins.items()]
    steps += [Remove(dropins / name) for name in DROPINS if name not in wanted_dropins]
    steps += _systemctl_install(opts)
    return steps


def _systemctl_install(opts: InstallOptions) -> list[Step]:
    if systemd_running(opts.root):
        steps: list[Step] = [Run(("systemctl", "daemon-reload"))]
        if opts.start:
            steps.append(Run(("systemctl", "enable", "--now", SERVICE)))
        else:
            steps.append(Note(f"not started (--no-start): systemctl enable --now {SERVICE}"))
        return steps
    if not opts.start:
        return [Note(f"not enabled (--no-start): systemctl --root={opts.root} enable {SERVICE}")]
    if shutil.which("systemctl") is None:
        return [Note("no systemctl: enable the service yourself")]
    return [
        Note(f"systemd is not running on {opts.root}: the service is enabled for its next boot"),
        Run(("systemctl", f"--root={opts.root}", "enable", SERVICE)),
    ]


def created_users(root: Path) -> set[str]:
    """The users install created under `root` (recorded when it ran `useradd`)."""
    path = under(root, CREATED_USERS_PATH)
    if not path.is_file():
        return set()
    return {line.strip() for line in path.read_text().splitlines() if line.strip()}


def uninstall_steps(root: Path = Path("/"), user: str = "vospoof", purge: bool = False) -> list[Step]:
    unit = under(root, UNIT_PATH)
    dropins = unit.with_name(SERVICE + ".d")
    steps: list[Step] = []
    live = systemd_running(root)
    if live:
        steps.append(Run(("systemctl", "disable", "--now", SERVICE), check=False))
    elif unit.exists() and shutil.which("systemctl") is not None:
        steps.append(Run(("systemctl", f"--root={root}", "disable", SERVICE), check=False))
    steps += [Remove(dropins / name) for name in DROPINS]
    steps += [Remove(dropins), Remove(unit)]
    if live:
        steps.append(Run(("systemctl", "daemon-reload")))
    config = under(root, CONFIG_PATH)
    steps.append(Remove(config.with_name(config.name + ".new")))
    if purge:
        steps += [Remove(config), Remove(under(root, CREATED_USERS_PATH)), Remove(config.parent)]
        if lookup_user(root, user) is not None and user in created_users(root):
            prefix = () if root == Path("/") else ("--root", str(root))
            steps.append(Run(("userdel", *prefix, user)))
        elif lookup_user(root, user) is not None:
            steps.append(Note(f"kept user {user}: it was there before install (install did not create it)"))
    else:
        steps.append(Note(f"kept {config} and user {user} (--purge removes them)"))
    steps.append(Note(f"kept the recordings in {under(root, STATE_DIR)}"))
    return steps
