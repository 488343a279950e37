"""A trial's timeline (experiment show) and one trial's metrics out of a many-trial export."""

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def session(tmp_path, cli_inprocess):
    """A pilot session, run headless and exported, by ``experiment`` in this process."""
    cli = cli_inprocess
    data = tmp_path
    cli("participant", "new", "--protocol", str(ROOT / "protocols" / "pilot.yaml"), "--id", "S1", "--data", str(data))
    cli("run", "S1", "--inputs", "sim", "--clock", "sim", "--no-view", "--data", str(data))
    cli("export", "S1", "--format", "csv", "--out", str(data / "export"), "--data", str(data))
    return data


def test_show_draws_a_png_and_a_self_contained_html_page(session, cli, cli_inprocess):
    png = session / "t.png"
    out = cli(  # show's one run by the real `python -m experiment`; the rest in this process
        "show", "S1", "--trial", "1", "--out", str(png), "--algorithm", "iampdm", "--data", str(session), "--unblind"
    )
    assert out.stdout.strip() == str(png)
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 50_000
    page = session / "t.html"
    cli_inprocess("show", "S1", "--trial", "S1-t002a1", "--out", str(page), "--data", str(session))
    text = page.read_text()
    assert "S1-t002a1" in text and "data:image/png;base64," in text and "T_end" in text and "trial_stored" in text
    words = re.sub(r"base64,[A-Za-z0-9+/=]*", "", text)  # the picture's bytes may spell anything
    assert not any(a in words for a in ("iampdm", "rbdm", "nia", "algorithm", "fallbacks"))  # blinded by default
    cli_inprocess("show", "S1", "--trial", "S1-t002a1", "--out", str(page), "--data", str(session), "--unblind")
    assert "color / algorithm" in page.read_text()
    blind = cli_inprocess("show", "S1", "--trial", "1", "--algorithm", "rbdm", "--data", str(session), check=False)
    assert blind.returncode == 2 and "add --unblind" in blind.stderr
    bad = cli_inprocess(
        "show", "S1", "--trial", "1", "--out", str(session / "t.pdf"), "--data", str(session), check=False
    )
    assert bad.returncode == 2 and "allowed: .png, .html" in bad.stderr and "Traceback" not in bad.stderr


def test_metrics_of_one_trial_of_an_export_holding_many(session, cli, cli_inprocess):
    ticks = session / "export" / "ticks.csv"
    many = cli("metrics", str(ticks), check=False)  # metrics' one run by the real `python -m experiment`
    assert many.returncode == 2 and "holds 6 trials; choose one with --trial" in many.stderr
    m = json.loads(cli_inprocess("metrics", str(ticks), "--trial", "S1-t001a1", "--json").stdout)
    stored = json.loads(
        cli_inprocess(
            "replay", "S1", "--trial", "1", "--algorithm", "rbdm", "--json", "--data", str(session), "--unblind"
        ).stdout
    )
    assert m["T_end"] == pytest.approx(stored["recorded"]["T_end"], abs=1e-9)
    gone = cli_inprocess("metrics", str(ticks), "--trial", "S1-t099a1", check=False)
    assert gone.returncode == 2 and "no trial 'S1-t099a1'" in gone.stderr
