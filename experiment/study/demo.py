"""``experiment demo``, the live main job: a whole session of a protocol with a simulated
participant, in real time over Zenoh — the loop node, the participant, the participant's
page and the experimenter's monitor in processes of their own — into a fresh data folder."""

from __future__ import annotations

import tempfile
from pathlib import Path

import yaml

from ..core.params import ConfigError
from ..wire.flags import free_port_from
from .live import Live, View, live_session
from .locks import session_lock
from .protocol import load_protocol
from .registry import create_participant
from .store import StoreError, open_participant, participants


def with_parameters(protocol: Path, params: Path, data: Path) -> Path:
    """A copy of ``protocol`` in ``data`` whose algorithms take their sets from ``params``."""
    if not params.is_file():
        raise FileNotFoundError(f"--params {params}: no such file")
    text = yaml.safe_load(protocol.read_text())
    if not isinstance(text, dict) or not isinstance(text.get("algorithms"), dict):
        raise ConfigError(f"{protocol}: expected a protocol with an algorithms section")
    text["algorithms"] = {name: {"parameter_file": str(params.resolve())} for name in text["algorithms"]}
    data.mkdir(parents=True, exist_ok=True)
    out = data / f"{protocol.stem}-with-{params.stem}.yaml"
    out.write_text(yaml.safe_dump(text, sort_keys=False, allow_unicode=True))
    return out


def _only_demos(data: Path) -> None:
    """A demo never goes beside a person's data (nor a virtual study's)."""
    for pid in participants(data):
        try:
            with open_participant(data, pid, readonly=True) as st:
                kind = (st.meta("participant") or {}).get("simulated", "")
        except StoreError:
            kind = "damaged"
        if kind != "demo":
            raise ConfigError(
                f"--data {data} holds participant {pid}, not a demo's ({kind or 'a person'}); "
                "a demo writes only into an empty directory or one of earlier demos: choose another --data"
            )


def browser_views(participant_port: int, monitor_port: int, host: str, screen: str | None = None) -> list[View]:
    """The participant's page and the monitor on free ports from the ones asked for, each
    with a token of its own (in its address; the page refuses any other)."""
    from ..wire.flags import LOOPBACK, page_token, page_url

    pport = free_port_from(participant_port, host)
    mport = free_port_from(monitor_port if monitor_port != pport else pport + 1, host)
    beyond = () if host in LOOPBACK else ("--insecure",)  # the command that asked for it checked --insecure
    views = []
    for kind, port, extra, label in (
        ("participant", pport, ("--screen", screen) if screen else (), "participant's view"),
        ("monitor", mport, (), "experimenter's monitor"),
    ):
        token = page_token()
        args = ("--host", host, "--port", str(port), *beyond, *extra)
        views.append(View(kind, args, page_url(host, port, token), label, token))
    return views


def run_demo(
    protocol: Path,
    data: Path | None,
    participant_port: int,
    monitor_port: int,
    host: str = "127.0.0.1",
    screen: str | None = None,
    instruction_time: float = 3.0,
    answer_delay: float = 1.2,
    say=print,
    out=None,
    params: Path | None = None,
) -> dict:
    """The demo session; what ``--json`` prints. With ``params`` (a parameter file, e.g. from
    ``experiment tune``) every algorithm of the protocol runs with that file's sets."""
    data = Path(data) if data is not None else Path(tempfile.mkdtemp(prefix="hil-demo-"))
    _only_demos(data)
    if params is not None:
        protocol = with_parameters(Path(protocol), Path(params), data)
    p = load_protocol(protocol)
    pid = create_participant(data, p, None, None, None, {"kind": "simulated participant (demo)"}, simulated="demo")
    views = browser_views(participant_port, monitor_port, host, screen)
    urls = {"participant_url": views[0].url, "monitor_url": views[1].url}
    say(f"demo: {p.title} — {p.n_trials} trials with a simulated participant ({pid})")
    say("  the addresses follow once their pages answer; open both in a browser.")
    say("  Ctrl-C aborts the running trial (then Enter runs it again, q stops); twice stops the demo")
    with open_participant(data, pid) as store, session_lock(data, pid):
        live = Live(
            rig="demo",
            sim=True,
            auto_start=True,
            instruction_time=instruction_time,
            answer_delay=answer_delay,
            views=views,
            say=say,
            out=out,
        )
        out = live_session(store, p, live)
        complete = sum(t["status"] == "complete" for t in store.trials())
    if out["result"] != "preflight":
        say(
            f"demo {out['result']}: {complete} of {p.n_trials} trials complete; the data are in {data / pid} "
            f"(experiment export {pid} --data {data} --out DIR)"
        )
    return {
        "trials": complete,
        "deadline_misses": out["deadline_misses"],
        "miss_windows": out["miss_windows"],  # monotonic [s], to tell the loop's misses from the machine's pauses
        "slowest_ticks": out["slowest_ticks"],
        **urls,
        "data": str(data),
        "result": out["result"],
    }
